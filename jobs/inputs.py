"""A job's inputs: references resolved to files (by path for the CLI, by id in the store for the service)
and read with freefree's own readers, each with its provenance (the reference and the file's sha256)."""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Collection, Optional

from freefree.errors import InputError
from freefree.formats.drawing import read_drawing
from freefree.formats.matrices import read_dof_table, read_matrix, sha256_file
from jobs.access import owned_matrix
from jobs.store import Store
from schemas.parts import MatrixRef, split_reference_key
from schemas.spec import JobSpec


@dataclass
class ResolvedInput:
    path: Path
    format: Optional[str] = None       # None: from the file name
    sha256: Optional[str] = None       # known already (uploads are hashed while streamed)


Resolver = Callable[[str, MatrixRef], ResolvedInput]


def local_resolver(base_dir: Path) -> Resolver:
    """CLI references: ``{"path": ...}`` relative to the spec file's folder; ids are refused."""
    def resolve(key: str, ref: MatrixRef) -> ResolvedInput:
        if ref.path is None:
            raise InputError(f"{key}: a matrix id ({ref.id!r}) can only be resolved by the service; "
                             "the CLI needs {\"path\": ...}")
        p = Path(ref.path)
        return ResolvedInput(p if p.is_absolute() else base_dir / p)
    return resolve


def store_resolver(store: Store, owner: str) -> Resolver:
    """Service references: ``{"id": ...}`` of a matrix the owner uploaded (or a job of theirs stored)."""
    def resolve(key: str, ref: MatrixRef) -> ResolvedInput:
        if ref.id is None:
            raise InputError(f"{key}: the service resolves matrices by id; a path ({ref.path!r}) "
                             "must be uploaded first")
        meta = owned_matrix(store, ref.id, owner)
        if meta is None:
            raise InputError(f"{key}: no uploaded matrix with id {ref.id!r} (deleted?)")
        return ResolvedInput(store.matrix_path(meta), meta["stored_format"], meta["sha256"])
    return resolve


def load_input(key: str, ref: MatrixRef, resolve: Resolver, inputs: dict) -> tuple[object, str]:
    """(the matrix or DOF table that ``ref`` names, its label for messages); its provenance is added to
    ``inputs`` under ``key``."""
    r = resolve(key, ref)
    label = f"{key} ({ref.id or ref.path})"
    if key.endswith(("dof_table", "dtm_dofs")):
        value = read_dof_table(r.path, label=label)
    elif key.endswith(".drawing"):
        value = read_drawing(r.path, label=label)
    else:
        value = read_matrix(r.path, r.format, label=label, name=ref.name)
    inputs[key] = _provenance(key, ref, r)
    return value, label


def _provenance(key: str, ref: MatrixRef, r: ResolvedInput) -> dict:
    """An input's provenance: its reference and its file's sha256 (hashed from the file where not known)."""
    return {"ref": ref.model_dump(exclude_none=True), "sha256": r.sha256 or _file_sha256(key, ref, r.path)}


def _file_sha256(key: str, ref: MatrixRef, path: Path) -> str:
    """sha256 of a file by path (the CLI's inputs), hashed once per version of the file (device, inode, size,
    modification and change times): a job hashes a part's files for its reduction key before it reads them,
    and records them after."""
    label = f"{key} ({ref.id or ref.path})"
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{label}: file not found ({path})")
    st = path.stat()
    try:
        return _sha256_of_version(str(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    except OSError as exc:
        raise InputError(f"{label}: cannot be read ({exc.strerror or exc})") from None


@functools.lru_cache(maxsize=1024)
def _sha256_of_version(path: str, *version: int) -> str:
    return sha256_file(path)


def load_inputs(spec: JobSpec, resolve: Resolver, only: Optional[str] = None,
                not_read: Collection[str] = (), drawings: bool = True
                ) -> tuple[dict[str, dict], dict[str, object], dict[str, dict]]:
    """Read every referenced input (with ``only``, those of that part alone): the matrices per part
    ("model" or "substructures[<name>]"), the FRF output matrices (OTMs) by output name, and each input's
    provenance (reference, sha256). The parts named in ``not_read`` (their reductions come from elsewhere)
    have their provenance recorded but their matrices not read, their drawing excepted; without
    ``drawings`` no drawing is read (a reduction does not use one)."""
    inputs: dict[str, dict] = {}
    parts: dict[str, dict] = {}
    otms: dict[str, object] = {}
    for key, ref in spec.references().items():
        head, rest = split_reference_key(key)
        if only is not None and head != only:
            continue
        if (head in not_read and rest != "drawing") or (rest == "drawing" and not drawings):
            inputs[key] = _provenance(key, ref, resolve(key, ref))
            continue
        value, label = load_input(key, ref, resolve, inputs)
        if head == "frf":                                    # outputs[<name>].otm
            otms[rest[len("outputs["):-len("].otm")]] = value
        else:
            parts.setdefault(head, {})[rest] = value
            parts[head].setdefault("_labels", {})[rest] = label
    return parts, otms, inputs


def input_sha256(spec: JobSpec, resolve: Resolver) -> Callable[[str], str]:
    """The sha256 of the file a reference key of ``spec`` names, without reading it where it is known (an
    upload is hashed as it is stored)."""
    refs = spec.references()

    def sha256_of(key: str) -> str:
        return _provenance(key, refs[key], resolve(key, refs[key]))["sha256"]
    return sha256_of

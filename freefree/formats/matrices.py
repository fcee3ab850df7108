"""Reading and writing model matrices: Matrix Market (.mtx), NumPy (.npy dense, .npz scipy.sparse or
dense), CSV DOF tables, Nastran OUTPUT4 (.op4).

Every reader checks what it is given before it allocates: the magic bytes of .npy/.npz/.op4, the Matrix
Market banner and size line (so a header that promises 10^12 entries is refused at once), the .npz zip
directory (each member's uncompressed size, before inflating) and array headers, and never unpickles
(``allow_pickle=False``). What a file declares is held against the memory budget ``max_bytes``
(:mod:`freefree.formats.limits`, ``FREEFREE_MAX_MATRIX_BYTES``) and the entry count ``max_entries``;
over either, :class:`~freefree.formats.limits.MatrixTooLarge`.
"""
from __future__ import annotations

import hashlib
import io
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import scipy.io
import scipy.sparse as sp

from ..dofsets import DofTable
from ..errors import InputError
from .limits import check_bytes, check_entries, default_max_matrix_bytes, dense_bytes, sparse_bytes

NPY_MAGIC = b"\x93NUMPY"
ZIP_MAGIC = b"PK\x03\x04"
DEFAULT_MAX_ENTRIES = 2_000_000_000        # stored entries (dense size or nnz) accepted in one matrix
FORMATS = ("mtx", "npy", "npz", "csv", "op4")


@dataclass
class LoadedMatrix:
    name: str
    matrix: "np.ndarray | sp.spmatrix"
    format: str


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            block = f.read(chunk)
            if not block:
                break
            h.update(block)
    return h.hexdigest()


def format_from_name(name: str) -> str:
    ext = Path(name).suffix.lower().lstrip(".")
    if ext in ("mtx", "mm"):
        return "mtx"
    if ext in ("op4", "op2x", "out4"):
        return "op4"
    if ext in FORMATS:
        return ext
    raise InputError(f"{name}: cannot tell the format from the file name; expected one of "
                     f".mtx, .npy, .npz, .csv, .op4 (or give the format explicitly)")


def _head(path: Path, n: int = 8) -> bytes:
    with open(path, "rb") as f:
        return f.read(n)


def _mtx_header(path: Path, label: str, max_entries: int, max_bytes: int) -> tuple[int, int, int, str]:
    """Read the Matrix Market banner and size line only; refuse an oversize or implausible declaration."""
    with open(path, "rb") as f:
        banner = f.readline(1024).decode("ascii", "replace").strip()
        parts = banner.split()
        if len(parts) != 5 or parts[0].lower() != "%%matrixmarket" or parts[1].lower() != "matrix":
            raise InputError(f"{label}: not a Matrix Market file (first line {banner[:60]!r}; expected "
                             "'%%MatrixMarket matrix coordinate|array real|integer|pattern general|symmetric')")
        layout, field, symmetry = (p.lower() for p in parts[2:])
        if field not in ("real", "integer", "double", "pattern"):
            raise InputError(f"{label}: Matrix Market field {field!r} is not supported; expected real or integer")
        line = b"%"
        while line.startswith(b"%") or not line.strip():
            line = f.readline(1024)
            if not line:
                raise InputError(f"{label}: Matrix Market file ends before its size line")
        body_bytes = os.fstat(f.fileno()).st_size - f.tell()
        try:
            dims = [int(v) for v in line.split()]
        except ValueError:
            raise InputError(f"{label}: Matrix Market size line {line[:60]!r} is not integers") from None
    if layout == "coordinate" and len(dims) == 3:
        rows, cols, entries = dims
    elif layout == "array" and len(dims) == 2:
        rows, cols = dims
        entries = rows * cols
    else:
        raise InputError(f"{label}: Matrix Market size line {dims} does not fit the {layout} layout")
    if min(rows, cols, entries) < 0:
        raise InputError(f"{label}: negative size in the Matrix Market header")
    declared = f"the Matrix Market header declares {entries} entries ({rows} x {cols})"
    check_entries(label, declared, entries, max_entries)
    mirrored = 2 if symmetry != "general" else 1          # the reader fills both triangles
    check_bytes(label, declared, sparse_bytes(entries * mirrored, rows, cols) if layout == "coordinate"
                else dense_bytes(entries), max_bytes)
    min_entry = 4 if layout == "coordinate" else 2        # "1 1\n" (pattern) or "0\n": the shortest entries
    if entries * min_entry > body_bytes:
        raise InputError(f"{label}: {declared}, but its {body_bytes} bytes after the size line cannot hold "
                         "them (a truncated file or a wrong size line)")
    return rows, cols, entries, layout


def read_mtx(path: Path, label: str, max_entries: int = DEFAULT_MAX_ENTRIES, max_bytes: Optional[int] = None):
    _mtx_header(path, label, max_entries, _budget(max_bytes))
    try:
        A = scipy.io.mmread(str(path))
    except (ValueError, IndexError, OSError, TypeError) as exc:
        raise InputError(f"{label}: cannot read the Matrix Market body ({_scrub(exc, path)}); the file may be "
                         "truncated") from None
    return A.tocsr() if sp.issparse(A) else np.asarray(A, dtype=float)


def _check_dense(label: str, what: str, header: "_NpyHeader", max_entries: int, max_bytes: int,
                 stored_bytes: int) -> None:
    """A dense array's header: numeric, within the limits, and its data within the bytes stored."""
    if header.dtype.hasobject:
        raise InputError(f"{label}: {what} holds Python objects (a pickle); only numeric arrays are accepted")
    declared = f"{what} declares shape {header.shape}"
    check_entries(label, declared, header.entries, max_entries)
    check_bytes(label, f"{declared} ({header.dtype})", dense_bytes(header.entries, header.dtype.itemsize),
                max_bytes)
    if header.offset + header.data_bytes > stored_bytes:
        raise InputError(f"{label}: {declared} ({header.data_bytes:,} bytes of data) but holds "
                         f"{max(0, stored_bytes - header.offset):,}; the file is truncated")


def read_npy(path: Path, label: str, max_entries: int = DEFAULT_MAX_ENTRIES,
             max_bytes: Optional[int] = None) -> np.ndarray:
    with open(path, "rb") as f:
        header = _npy_header(f, label)
        size = os.fstat(f.fileno()).st_size
    _check_dense(label, "the .npy header", header, max_entries, _budget(max_bytes), size)
    try:
        return np.load(path, allow_pickle=False, mmap_mode=None)
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{label}: cannot read the .npy data ({_scrub(exc, path)}); the file may be "
                         "truncated") from None


SPARSE_MEMBERS = ({"data", "indices", "indptr", "shape"}, {"row", "col", "data", "shape"})


def read_npz(path: Path, label: str, max_entries: int = DEFAULT_MAX_ENTRIES, max_bytes: Optional[int] = None):
    limit = _budget(max_bytes)
    members = _npz_members(path, label, limit)
    headers = _npz_headers(path, label, members)
    names = list(headers)
    if any(need <= set(names) for need in SPARSE_MEMBERS):
        return _read_sparse_npz(path, label, headers, max_entries, limit)
    if len(names) != 1:
        raise InputError(f"{label}: a dense .npz must hold exactly one array, found {names}; "
                         "a sparse one is written by scipy.sparse.save_npz")
    (name,) = names
    _check_dense(label, "the .npz array", headers[name], max_entries, limit, members[name].file_size)
    try:
        with np.load(path, allow_pickle=False) as data:
            return np.asarray(data[name])
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise InputError(f"{label}: cannot read the .npz data ({_scrub(exc, path)})") from None


def _read_sparse_npz(path: Path, label: str, headers: dict[str, "_NpyHeader"], max_entries: int, limit: int):
    """scipy.sparse.save_npz output: every member's declared size and the shape are checked first."""
    shape_header = headers["shape"]
    if shape_header.entries != 2 or shape_header.dtype.kind not in "iu":
        raise InputError(f"{label}: the sparse .npz 'shape' member is {shape_header.shape} "
                         f"{shape_header.dtype}; expected two integers")
    nnz = headers["data"].entries
    check_entries(label, f"the sparse .npz declares {nnz} stored entries", nnz, max_entries)
    member_bytes = sum(h.data_bytes for h in headers.values())
    check_bytes(label, f"the sparse .npz members ({', '.join(headers)})", member_bytes, limit)
    try:
        with np.load(path, allow_pickle=False) as data:
            shape = tuple(int(v) for v in np.asarray(data["shape"]).reshape(-1))
        if min(shape) < 0 or max(shape) > max_entries:
            raise InputError(f"{label}: sparse matrix shape {shape} is not a 2-D shape within {max_entries}")
        check_bytes(label, f"a sparse {shape[0]} x {shape[1]} matrix with {nnz} stored entries",
                    member_bytes + sparse_bytes(nnz, *shape), limit)
        A = sp.load_npz(path)
        if hasattr(A, "check_format"):      # CSR, CSC, BSR: every index in range, indptr non-decreasing
            A.check_format(full_check=True)
        A = A.tocsr()
        A.sum_duplicates()                  # entries given twice are their sum (which may overflow: checked after)
        return A
    except InputError:
        raise
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise InputError(f"{label}: cannot read the sparse .npz ({_scrub(exc, path)})") from None


@dataclass(frozen=True)
class _NpyHeader:
    shape: tuple
    dtype: np.dtype
    offset: int                      # bytes before the data

    @property
    def entries(self) -> int:
        return int(np.prod(self.shape, dtype=object))

    @property
    def data_bytes(self) -> int:
        return self.entries * self.dtype.itemsize


def _npy_header(f, label: str) -> _NpyHeader:
    if f.read(6) != NPY_MAGIC:
        raise InputError(f"{label}: not a NumPy .npy file (magic bytes missing)")
    f.seek(0)
    try:
        version = np.lib.format.read_magic(f)
        read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                       else np.lib.format.read_array_header_2_0)
        shape, _, dtype = read_header(f)
    except ValueError as exc:
        raise InputError(f"{label}: bad .npy header ({exc})") from None
    if any(int(n) < 0 for n in shape):
        raise InputError(f"{label}: the .npy header declares a negative size {shape}")
    return _NpyHeader(tuple(int(n) for n in shape), dtype, f.tell())


_EOCD = b"PK\x05\x06"
_MAX_NPZ_MEMBERS = 16                # a sparse .npz has 5 members, a dense one 1


def _npz_members(path: Path, label: str, limit: int) -> dict[str, zipfile.ZipInfo]:
    """The .npy members of a .npz from its zip directory, each one's uncompressed size within the budget,
    before anything is inflated. The member count is read from the end record first, so a directory of
    millions of entries is not parsed."""
    if _head(path, 4) != ZIP_MAGIC:
        raise InputError(f"{label}: not a NumPy .npz file (zip magic bytes missing)")
    with open(path, "rb") as f:
        f.seek(max(0, os.fstat(f.fileno()).st_size - (1 << 16) - 22))
        tail = f.read()
    at = tail.rfind(_EOCD)
    if at < 0 or at + 22 > len(tail):
        raise InputError(f"{label}: not a readable .npz archive (no zip end record)")
    count = int.from_bytes(tail[at + 10:at + 12], "little")
    if count > _MAX_NPZ_MEMBERS:
        raise InputError(f"{label}: the .npz archive lists {count} members; a matrix has at most 5 "
                         "(scipy.sparse.save_npz) or 1 (numpy.savez)")
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
    except zipfile.BadZipFile as exc:
        raise InputError(f"{label}: not a readable .npz archive ({exc})") from None
    other = [i.filename for i in infos if not i.filename.endswith(".npy")]
    if other or not infos or len(infos) > _MAX_NPZ_MEMBERS:
        raise InputError(f"{label}: a .npz archive must hold only .npy arrays; found {other or 'nothing'}")
    for info in infos:
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise InputError(f"{label}: member {info.filename} is compressed with method {info.compress_type}; "
                             "expected stored or deflated (numpy.savez, scipy.sparse.save_npz)")
        check_bytes(label, f"member {info.filename} (uncompressed size in the zip directory)", info.file_size,
                    limit)
    return {i.filename[:-4]: i for i in infos}


def _npz_headers(path: Path, label: str, members: dict[str, zipfile.ZipInfo]) -> dict[str, _NpyHeader]:
    """Shape and dtype of every array of a .npz, read from the member headers before anything is loaded."""
    out = {}
    try:
        with zipfile.ZipFile(path) as z:
            for name, info in members.items():
                with z.open(info) as f:
                    out[name] = _npy_header(f, f"{label} ({info.filename})")
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise InputError(f"{label}: not a readable .npz archive ({_scrub(exc, path)})") from None
    return out


def _budget(max_bytes: Optional[int]) -> int:
    return default_max_matrix_bytes() if max_bytes is None else max_bytes


def _scrub(exc: BaseException, path: Path) -> str:
    """A library's error text without the file's path (a server path says nothing to the uploader)."""
    return str(exc).replace(str(path), path.name)


def read_matrices(path: str | os.PathLike, fmt: str | None = None, *, label: str | None = None,
                  max_entries: int = DEFAULT_MAX_ENTRIES, max_bytes: Optional[int] = None) -> list[LoadedMatrix]:
    """All matrices in one file (OP4 files may hold several; the others hold one). ``max_bytes``: the
    memory budget (default: ``FREEFREE_MAX_MATRIX_BYTES`` or a quarter of physical memory)."""
    path = Path(path)
    label = label or path.name
    if not path.is_file():
        raise InputError(f"{label}: file not found ({path})")
    fmt = fmt or format_from_name(path.name)
    max_bytes = _budget(max_bytes)
    if fmt == "mtx":
        mats = [LoadedMatrix(path.stem, read_mtx(path, label, max_entries, max_bytes), fmt)]
    elif fmt == "npy":
        mats = [LoadedMatrix(path.stem, read_npy(path, label, max_entries, max_bytes), fmt)]
    elif fmt == "npz":
        mats = [LoadedMatrix(path.stem, read_npz(path, label, max_entries, max_bytes), fmt)]
    elif fmt == "op4":
        from .op4 import read_op4
        mats = [LoadedMatrix(m.name, m.matrix, fmt)
                for m in read_op4(path, max_entries=max_entries, max_bytes=max_bytes, label=f"OP4 file {label!r}")]
    elif fmt == "csv":
        raise InputError(f"{label}: a CSV file is a DOF table, not a matrix")
    else:
        raise InputError(f"{label}: unknown format {fmt!r}; expected one of {', '.join(FORMATS)}")
    for m in mats:
        A = m.matrix
        if A.ndim != 2:
            raise InputError(f"{label}: expected a 2-D matrix, got an array of shape {A.shape}")
        if np.iscomplexobj(A):
            raise InputError(f"{label}: matrix {m.name!r} is complex; expected a real matrix")
        if not sp.issparse(A):
            m.matrix = np.asarray(A, dtype=float)
        else:
            m.matrix = A.astype(float, copy=False)
    return mats


def read_matrix(path: str | os.PathLike, fmt: str | None = None, *, label: str | None = None,
                name: str | None = None, max_entries: int = DEFAULT_MAX_ENTRIES, max_bytes: Optional[int] = None):
    """One matrix from a file; for a multi-matrix OP4 file, ``name`` picks it."""
    mats = read_matrices(path, fmt, label=label, max_entries=max_entries, max_bytes=max_bytes)
    label = label or Path(path).name
    if name is not None:
        chosen = [m for m in mats if m.name.lower() == name.lower()]
        if not chosen:
            raise InputError(f"{label}: no matrix named {name!r}; the file holds {[m.name for m in mats]}")
        return chosen[0].matrix
    if len(mats) != 1:
        raise InputError(f"{label}: the file holds {len(mats)} matrices {[m.name for m in mats]}; name one")
    return mats[0].matrix


def read_csv_text(path: str | os.PathLike, label: str, what: str, max_bytes: int) -> str:
    """The text of a small CSV input (a DOF table, a drawing), refused with ``label`` named when it is
    missing, over ``max_bytes``, a matrix file or not text."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{label}: file not found ({path})")
    if path.stat().st_size > max_bytes:
        raise InputError(f"{label}: {what} larger than {max_bytes} bytes")
    raw = path.read_bytes()
    if raw.startswith((NPY_MAGIC, ZIP_MAGIC, b"%%MatrixMarket")):
        raise InputError(f"{label}: expected a CSV {what}, got a matrix file")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{label}: not a text CSV file") from None


# reading a CSV DOF table takes at most about this many times its size in memory (its text, the parse, the
# table and its checks; measured 12x for rows with long coordinates, 26x for short rows such as "7,1,0,0,0",
# 43x for short rows read by the row reader)
DOF_TABLE_READ_FACTOR = 45


def read_dof_table(path: str | os.PathLike, *, label: str | None = None, max_bytes: Optional[int] = None) -> DofTable:
    """The DOF table of a CSV file, refused (:class:`MatrixTooLarge`) when reading it would need more than the
    memory budget ``max_bytes`` (default ``FREEFREE_MAX_MATRIX_BYTES``): about DOF_TABLE_READ_FACTOR times
    its size."""
    label, path, budget = label or Path(path).name, Path(path), _budget(max_bytes)
    if path.is_file():
        check_bytes(label, f"a CSV DOF table of {path.stat().st_size:,} bytes",
                    DOF_TABLE_READ_FACTOR * path.stat().st_size, budget)
    return DofTable.from_csv_text(read_csv_text(path, label, "DOF table (grid,component,x,y,z)",
                                                budget // DOF_TABLE_READ_FACTOR), source=label)


def write_mtx(path: str | os.PathLike, A) -> None:
    buf = io.BytesIO()
    scipy.io.mmwrite(buf, sp.coo_matrix(A) if sp.issparse(A) else np.asarray(A), precision=17)
    Path(path).write_bytes(buf.getvalue())


def write_dof_table(path: str | os.PathLike, dofs: DofTable) -> None:
    Path(path).write_text(dofs.to_csv())

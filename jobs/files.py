"""The bytes of the store that are files: results, the partial results of chunks and the mode-shape
downloads, under ``results/`` of the data directory, each written atomically (a temporary file renamed)."""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import uuid
from pathlib import Path
from typing import Any, Optional

from jobs.chunks import ChunkKind

PARTIAL_KINDS = tuple(k.value for k in ChunkKind)      # the chunk kinds a partial result file may be of

ID_RE = re.compile(r"^(mat|job)_[0-9a-f]{32}$")


def new_id(kind: str) -> str:
    """A new record id of ``kind`` ("mat" or "job")."""
    return f"{kind}_{uuid.uuid4().hex}"


def valid_id(id_: str, kind: str) -> bool:
    return bool(ID_RE.match(id_ or "")) and id_.startswith(kind + "_")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_json(path: Path, obj: Any) -> None:
    """obj as compact JSON (the C encoder: an indented dump takes twice as long and a third more space)."""
    atomic_write_bytes(path, json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8"))


def _read_json(path: Path) -> Optional[dict]:
    try:
        return json.loads(path.read_text("utf-8"))
    except (FileNotFoundError, NotADirectoryError):
        return None


class ResultFiles:
    """The result files of the jobs of a :class:`jobs.store.Store` (its ``results`` folder)."""

    results: Path

    def put_result(self, jid: str, result: dict) -> None:
        atomic_write_json(self.results / f"{jid}.json", result)

    def _partial_path(self, jid: str, chunk: int, kind: str = "frf") -> Path:
        """One file per (chunk kind, chunk): the two stages of a job never share a file."""
        prefix = "" if kind == "frf" else f"{kind}-"
        return self.results / f"{jid}.{prefix}chunk{int(chunk)}.json"

    def put_partial(self, jid: str, chunk: int, result: dict, kind: str = "frf") -> None:
        """The partial result of chunk ``chunk`` of a job's chunks of ``kind`` (:class:`jobs.chunks.ChunkKind`)."""
        atomic_write_json(self._partial_path(jid, chunk, kind), result)

    def get_partial(self, jid: str, chunk: int, kind: str = "frf") -> Optional[dict]:
        return _read_json(self._partial_path(jid, chunk, kind))

    def remove_result_files(self, jid: str, chunks_of: Optional[int] = None) -> None:
        """Delete a job's result and the partial results of its ``chunks_of`` chunks (by name: no listing of
        the results folder)."""
        (self.results / f"{jid}.json").unlink(missing_ok=True)
        for i in range(int(chunks_of or 0)):
            for kind in PARTIAL_KINDS:
                self._partial_path(jid, i, kind).unlink(missing_ok=True)
        self.drop_shapes(jid)

    def drop_partials(self, jid: str) -> None:
        """Every partial result of the job, of every kind."""
        for p in self.results.glob(f"{jid}.*chunk*.json"):
            p.unlink(missing_ok=True)

    def put_shapes(self, jid: str, case_index: int, blob: bytes) -> None:
        """The mode-shape download of case ``case_index`` of a job (:mod:`freefree.shapes`)."""
        atomic_write_bytes(self.results / f"{jid}.shapes" / f"case{int(case_index)}.bin", blob)

    def shapes_path(self, jid: str, case_index: int) -> Optional[Path]:
        if not valid_id(jid, "job"):
            return None
        p = self.results / f"{jid}.shapes" / f"case{int(case_index)}.bin"
        return p if p.is_file() else None

    def drop_shapes(self, jid: str) -> None:
        shutil.rmtree(self.results / f"{jid}.shapes", ignore_errors=True)

    def result_path(self, jid: str) -> Optional[Path]:
        if not valid_id(jid, "job"):
            return None
        p = self.results / f"{jid}.json"
        return p if p.is_file() else None

    def get_result(self, jid: str) -> Optional[dict]:
        p = self.result_path(jid)
        return _read_json(p) if p else None

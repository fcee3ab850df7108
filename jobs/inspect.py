"""Inspect a stored upload in a short-lived process: ``python -m jobs.inspect PATH FORMAT [options]``.

The API server never loads an uploaded matrix itself (a 4 GB matrix would take its memory with it): it
runs this module as a subprocess, with a timeout, and reads one JSON document from its stdout::

    {"matrices": [{"name", "format", "stored_format", "kind", "shape", "nnz", "dtype", "symmetric",
                   "sparse", "op4_name"?, "n_dof"?, "n_elements"?, "source"}]}   exit status 0
    {"error": {"code": "invalid_input" | "too_large", "message": "..."}} exit status 2 (also on stderr)

``source`` is the file to store: the upload itself, or for OP4 files one ``<out-prefix>.<i>.npy`` (dense)
or ``.npz`` (scipy.sparse CSR, ``save_npz``) per matrix, written without pickle. The readers are
freefree's own (:mod:`freefree.formats.matrices`), the ones the workers use.

Importing this module is cheap (no numpy/scipy): the API imports :func:`choose_format` and
:func:`run_inspect` from here.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import re
import signal
import sys
from pathlib import Path
from typing import Optional

from freefree.errors import InputError

FORMATS = ("mtx", "npy", "npz", "csv", "op4")
EXIT_INPUT = 2
_BLOCK_ENTRIES = 4_000_000            # dense entries per block of the nnz / symmetry scan (32 MB float64)
_REPO = Path(__file__).resolve().parents[1]


# -- format choice (no numpy imports: runs in the API process) -----------------------------------------
def format_from_name(name: str) -> str:
    ext = Path(name).suffix.lower().lstrip(".")
    ext = {"mm": "mtx", "op2x": "op4", "out4": "op4"}.get(ext, ext)
    if ext in FORMATS:
        return ext
    raise InputError(f"{name}: cannot tell the format from the file name; expected one of "
                     f".mtx, .npy, .npz, .csv, .op4 (or give the format explicitly)")


def choose_format(fmt: Optional[str], filename: Optional[str]) -> str:
    if fmt:
        fmt = fmt.strip().lower().lstrip(".")
        fmt = {"mm": "mtx", "matrixmarket": "mtx", "out4": "op4", "op2x": "op4"}.get(fmt, fmt)
        if fmt not in FORMATS:
            raise InputError(f"format {fmt!r} is not supported; expected one of {', '.join(FORMATS)}")
        return fmt
    if not filename:
        raise InputError("the upload has no file name; give the format form field (mtx, npy, npz, csv, op4)")
    return format_from_name(filename)


# -- metadata (runs in the inspector process) -----------------------------------------------------------
SYMMETRIC = 1e-12     # max |A - A'| / max |A| up to which an upload is reported "symmetric"


def _dense_scan(A, label: str) -> tuple[int, float]:
    """nnz and asymmetry max |A - A'| / max |A| of a dense matrix (inf if not square), in row blocks (no
    full-size temporaries); an InputError naming the first entry that is not a finite number."""
    import numpy as np

    from freefree.checks import check_finite
    m, n = A.shape
    rows = max(1, _BLOCK_ENTRIES // max(n, 1))
    nnz, scale = 0, 0.0
    for i in range(0, m, rows):
        blk = A[i:i + rows]
        check_finite(blk, label, row_offset=i)
        nnz += int(np.count_nonzero(blk))
        if blk.size:
            scale = max(scale, float(np.max(np.abs(blk))))
    if m != n:
        return nnz, float("inf")
    if scale == 0.0:
        return nnz, 0.0
    diff = max((float(np.max(np.abs(A[i:i + rows] - A[:, i:i + rows].T), initial=0.0)) for i in range(0, m, rows)),
               default=0.0)
    return nnz, diff / scale


def _sparse_asymmetry(A) -> float:
    if A.shape[0] != A.shape[1]:
        return float("inf")
    A = A.tocsr()
    scale = abs(A).max() if A.nnz else 0.0
    if scale == 0:
        return 0.0
    D = (A - A.T).tocsr()
    return float(abs(D).max() if D.nnz else 0.0) / float(scale)


def describe(A, label: str) -> dict:
    """What an upload's listing says of a matrix (shape, nnz, dtype, symmetry); an InputError naming the
    first entry that is not a finite number (NaN, Inf, or a value beyond double precision read as Inf)."""
    import scipy.sparse as sp

    from freefree.checks import check_finite
    if sp.issparse(A):
        check_finite(A, label)
        nnz, asym = int(A.nnz), _sparse_asymmetry(A)
    else:
        nnz, asym = _dense_scan(A, label)
    return {"kind": "matrix", "shape": [int(A.shape[0]), int(A.shape[1])], "nnz": nnz, "dtype": str(A.dtype),
            "symmetric": bool(asym <= SYMMETRIC), "asymmetry": asym if math.isfinite(asym) else None,
            "sparse": bool(sp.issparse(A))}


_SAFE = re.compile(r"[^A-Za-z0-9_.+-]")


def safe_name(name: Optional[str], default: str = "matrix") -> str:
    """A stored file name from an upload's (or an OP4 matrix's) name."""
    stem = Path(name or "").name
    for suffix in (".mtx", ".mm", ".npy", ".npz", ".csv", ".op4", ".op2x", ".out4"):
        if stem.lower().endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    stem = _SAFE.sub("_", stem).strip("._")[:64]
    return stem or default


def inspect_file(path: Path, fmt: str, label: str, max_entries: int, out_prefix: Path,
                 max_bytes: Optional[int] = None) -> list[dict]:
    import numpy as np
    import scipy.sparse as sp

    from freefree.formats.drawing import csv_kind, read_drawing
    from freefree.formats.matrices import read_dof_table, read_matrices
    base = safe_name(label)
    if fmt == "csv" and csv_kind(path.open("rb").read(4096)) == "drawing":
        n = int(read_drawing(path, label=label).elements.shape[0])
        return [{"name": base, "format": "csv", "stored_format": "csv", "kind": "drawing", "shape": [n, 4],
                 "n_elements": n, "nnz": None, "dtype": None, "symmetric": None, "sparse": False,
                 "source": str(path)}]
    if fmt == "csv":
        dofs = read_dof_table(path, label=label, max_bytes=max_bytes)
        n = int(dofs.size)
        return [{"name": base, "format": "csv", "stored_format": "csv", "kind": "dof_table", "shape": [n, 5],
                 "n_dof": n, "nnz": None, "dtype": None, "symmetric": None, "sparse": False,
                 "source": str(path)}]
    mats = read_matrices(path, fmt, label=label, max_entries=max_entries, max_bytes=max_bytes)
    if not mats:
        raise InputError(f"{label}: the file holds no matrix")
    if fmt != "op4":
        return [{"name": base, "format": fmt, "stored_format": fmt, **describe(mats[0].matrix, label),
                 "source": str(path)}]
    out = []
    for i, m in enumerate(mats):
        A = m.matrix
        if sp.issparse(A):
            target = out_prefix.with_name(f"{out_prefix.name}.{i}.npz")
            sp.save_npz(target, A.tocsr(), compressed=False)
            stored = "npz"
        else:
            target = out_prefix.with_name(f"{out_prefix.name}.{i}.npy")
            np.save(target, np.ascontiguousarray(A), allow_pickle=False)
            stored = "npy"
        out.append({"name": safe_name(m.name, default=f"matrix{i + 1}"), "format": "op4",
                    "stored_format": stored, "op4_name": m.name, **describe(A, f"{label} ({m.name})"),
                    "source": str(target)})
        m.matrix = A = None                 # one matrix's copy at a time
    return out


def _public(message: str, path: Path, label: str) -> str:
    """A message for the uploader: the upload's server path (and its folder) replaced by its name."""
    return message.replace(str(path), label).replace(str(path.parent) + os.sep, "")


def inspect_doc(path: Path, fmt: str, label: str, max_entries: int, out_prefix: Path,
                max_bytes: Optional[int] = None) -> tuple[dict, int]:
    """The inspector's answer (JSON document) and exit status."""
    from freefree.formats.limits import MatrixTooLarge
    try:
        try:
            entries = inspect_file(path, fmt, label, max_entries, out_prefix, max_bytes)
        except (InputError, MemoryError):
            raise
        except Exception as exc:  # noqa: BLE001 - a reader tripping over a malformed file is bad input
            import traceback
            traceback.print_exc(file=sys.stderr)
            raise InputError(f"{label}: cannot read the file as {fmt} ({type(exc).__name__}: {exc})") from None
    except InputError as exc:
        print(f"jobs.inspect: {exc}", file=sys.stderr, flush=True)
        code = "too_large" if isinstance(exc, MatrixTooLarge) else "invalid_input"
        return {"error": {"code": code, "message": _public(str(exc), path, label)}}, EXIT_INPUT
    except MemoryError:
        return {"error": {"code": "too_large", "message": f"{label}: out of memory while reading the file"}}, \
            EXIT_INPUT
    return {"matrices": entries}, 0


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m jobs.inspect", description=__doc__.splitlines()[0])
    p.add_argument("path")
    p.add_argument("format", choices=FORMATS)
    p.add_argument("--label", help="the name the messages use (the uploaded file name)")
    p.add_argument("--max-entries", type=int, default=2_000_000_000)
    p.add_argument("--max-bytes", type=int, help="memory budget (default: FREEFREE_MAX_MATRIX_BYTES or a "
                   "quarter of physical memory)")
    p.add_argument("--out-prefix", help="OP4: write the matrices as <prefix>.<i>.npy|npz (default: PATH)")
    a = p.parse_args(argv)
    doc, rc = inspect_doc(Path(a.path), a.format, a.label or Path(a.path).name, a.max_entries,
                          Path(a.out_prefix or a.path), a.max_bytes)
    print(json.dumps(doc), flush=True)
    return rc


# -- the API side: run the inspector ----------------------------------------------------------------------
class InspectFailed(Exception):
    """The inspector could not give an answer (timeout, crash): ``status``, ``code``, ``message``."""

    def __init__(self, status: int, code: str, message: str):
        super().__init__(message)
        self.status, self.code, self.message = status, code, message


def _interpret(doc: dict, rc: Optional[int], label: str, fmt: str, tail: str = "") -> list[dict]:
    if rc == 0 and "matrices" in doc:
        return doc["matrices"]
    if "error" in doc:
        e = doc["error"]
        if e.get("code") == "invalid_input":
            raise InputError(e.get("message") or f"{label}: cannot read the file as {fmt}")
        if e.get("code") == "too_large":
            raise InspectFailed(413, "too_large", e.get("message") or f"{label}: the matrix is too large")
        raise InspectFailed(422, e.get("code") or "invalid_input", e.get("message") or "cannot read the file")
    if rc is not None and rc < 0:              # killed: the kernel's OOM killer, most likely
        raise InspectFailed(422, "inspect_failed", f"{label}: the file could not be read (its reader was "
                            f"killed by signal {-rc}; out of memory?)")
    raise InspectFailed(500, "inspect_failed", f"the matrix inspector failed (exit status {rc}) {tail}".strip())


def _timeout(label: str, timeout: float) -> InspectFailed:
    return InspectFailed(422, "inspect_timeout", f"{label}: reading the file took longer than {timeout:g} s "
                         "(FREEFREE_INSPECT_TIMEOUT_SECONDS)")


# A forkserver with numpy, scipy and freefree's readers imported: each upload is inspected in a fresh
# child forked from it (a few ms, instead of ~0.5 s of imports for ``python -m jobs.inspect``). The
# forkserver is a separate process started with a clean interpreter, so neither it nor its children
# count in the API server's memory.
_PRELOAD = ["jobs.inspect", "numpy", "scipy.sparse", "freefree.formats.matrices", "freefree.formats.op4"]
_ctx = None


def _context():
    global _ctx
    if _ctx is None:
        import multiprocessing
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(_PRELOAD)
        _ctx = ctx
    return _ctx


def _child(path: str, fmt: str, label: str, max_entries: int, max_bytes: Optional[int], out_prefix: str,
           answer: str) -> None:
    doc, rc = inspect_doc(Path(path), fmt, label, max_entries, Path(out_prefix), max_bytes)
    tmp = answer + ".tmp"
    with open(tmp, "w") as f:
        json.dump(doc, f)
    os.replace(tmp, answer)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


async def _wait_fd(fd: int) -> None:
    loop = asyncio.get_running_loop()
    done = loop.create_future()
    loop.add_reader(fd, lambda: done.done() or done.set_result(None))
    try:
        await done
    finally:
        loop.remove_reader(fd)


async def _run_forked(path: Path, fmt: str, label: str, max_entries: int, max_bytes: Optional[int],
                      timeout: float, out_prefix: Path) -> list[dict]:
    answer = str(out_prefix) + ".inspect.json"
    proc = _context().Process(target=_child, name="freefree-inspect", daemon=True,
                              args=(str(path), fmt, label, max_entries, max_bytes, str(out_prefix), answer))
    await asyncio.to_thread(proc.start)          # the first start launches the forkserver
    try:
        try:
            await asyncio.wait_for(_wait_fd(proc.sentinel), timeout)
        except asyncio.TimeoutError:
            raise _timeout(label, timeout) from None
        proc.join(5)
        rc = proc.exitcode
        try:
            with open(answer) as f:
                doc = json.load(f)
        except (FileNotFoundError, ValueError):
            doc = {}
        return _interpret(doc, rc, label, fmt)
    finally:
        if proc.exitcode is None:               # timed out, or the request was cancelled
            proc.kill()
            await asyncio.to_thread(proc.join, 5)
        try:
            os.unlink(answer)
        except FileNotFoundError:
            pass
        if proc.exitcode is not None:
            proc.close()


async def _run_exec(path: Path, fmt: str, label: str, max_entries: int, max_bytes: Optional[int],
                    timeout: float, out_prefix: Path) -> list[dict]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(_REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    cmd = [sys.executable, "-m", "jobs.inspect", str(path), fmt, "--label", label,
           "--max-entries", str(max_entries), "--out-prefix", str(out_prefix)]
    if max_bytes is not None:
        cmd += ["--max-bytes", str(max_bytes)]
    proc = await asyncio.create_subprocess_exec(*cmd, stdin=asyncio.subprocess.DEVNULL,
                                                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
                                                env=env, cwd=str(_REPO), start_new_session=True)
    try:
        out, err = await asyncio.wait_for(proc.communicate(), timeout)
    except asyncio.TimeoutError:
        raise _timeout(label, timeout) from None
    finally:
        if proc.returncode is None:          # timed out, or the request was cancelled
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            await proc.wait()
    text = out.decode("utf-8", "replace").strip()
    try:
        doc = json.loads(text.splitlines()[-1]) if text else {}
    except ValueError:
        doc = {}
    tail = (err.decode("utf-8", "replace").strip().splitlines()[-1:] or [""])[0][:300]
    return _interpret(doc, proc.returncode, label, fmt, tail)


async def run_inspect(path: Path, fmt: str, label: str, *, max_entries: int, timeout: float,
                      out_prefix: Optional[Path] = None, mode: str = "fork",
                      max_bytes: Optional[int] = None) -> list[dict]:
    """Inspect ``path`` in a short-lived child process (``mode`` "fork": forked from a preloaded
    forkserver; "exec": ``python -m jobs.inspect``); return its entries. Bad input raises InputError;
    a file over the memory budget ``max_bytes``, a timeout or a crash raise :class:`InspectFailed` (413,
    422, 500); the child is killed on timeout or cancellation."""
    run = _run_forked if mode == "fork" else _run_exec
    return await run(path, fmt, label, max_entries, max_bytes, timeout, out_prefix or path)


if __name__ == "__main__":
    sys.exit(main())

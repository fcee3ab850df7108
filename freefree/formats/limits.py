"""The memory budget of one matrix file: what a reader may allocate, checked against what the file
declares (headers, size lines, zip directory) before anything is allocated or inflated.

``FREEFREE_MAX_MATRIX_BYTES`` (environment; the service's setting of the same name) sets the budget;
unset, it is a quarter of the machine's physical memory. A file over it raises
:class:`MatrixTooLarge`, an :class:`~freefree.errors.InputError` (the CLI's exit status 2) that the
service answers with 413.
"""
from __future__ import annotations

import os

from ..errors import InputError

SETTING = "FREEFREE_MAX_MATRIX_BYTES"
MEMORY_FRACTION = 4                  # default budget: physical memory / MEMORY_FRACTION
FLOAT_BYTES = 8
SPARSE_ENTRY_BYTES = 40              # value + row and column index (COO, 24) + value and index (CSR, 16)
POINTER_BYTES = 8                    # one index pointer per row and per column (the CSR and its transpose)


class MatrixTooLarge(InputError):
    """A file declares a matrix larger than the memory budget (or the entry limit)."""

    def __init__(self, message: str, declared: int, limit: int):
        super().__init__(message)
        self.declared, self.limit = declared, limit


def physical_memory_bytes() -> int:
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):     # not POSIX: assume a modest machine
        return 8 * 1024 ** 3


def default_max_matrix_bytes() -> int:
    """``FREEFREE_MAX_MATRIX_BYTES`` when set, else a quarter of physical memory."""
    raw = os.environ.get(SETTING, "").strip()
    if not raw:
        return physical_memory_bytes() // MEMORY_FRACTION
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value <= 0:
        raise InputError(f"{SETTING}={raw!r} is not a positive number of bytes")
    return value


def sparse_bytes(nnz: int, rows: int, cols: int) -> int:
    """Working memory of a sparse matrix read from a file: its COO and CSR forms and the row and
    column pointers (the symmetry check builds the transpose)."""
    return nnz * SPARSE_ENTRY_BYTES + (rows + cols + 2) * POINTER_BYTES


def dense_bytes(entries: int, itemsize: int = FLOAT_BYTES) -> int:
    """A dense array as stored, plus its float64 copy when it is stored in another precision."""
    return entries * itemsize + (0 if itemsize == FLOAT_BYTES else entries * FLOAT_BYTES)


def _size(n: int) -> str:
    for unit, scale in (("TiB", 1024 ** 4), ("GiB", 1024 ** 3), ("MiB", 1024 ** 2), ("KiB", 1024)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} bytes"


def check_bytes(label: str, what: str, declared: int, limit: int) -> None:
    """Refuse ``declared`` bytes over ``limit``, naming what declared them, both sizes and the setting."""
    if declared > limit:
        raise MatrixTooLarge(f"{label}: {what} needs {declared:,} bytes ({_size(declared)}) to read, more than "
                             f"the limit of {limit:,} bytes ({_size(limit)}, {SETTING})", declared, limit)


def check_entries(label: str, what: str, entries: int, limit: int) -> None:
    if entries > limit:
        raise MatrixTooLarge(f"{label}: {what}, more than {limit} entries (the entry limit)", entries, limit)

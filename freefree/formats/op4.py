"""Streaming reader for Nastran OUTPUT4 (``.op4``) matrix files.

An OP4 file is a sequence of matrices. Each matrix is a header followed by one *column record* per
stored column and ends with an end-of-matrix column record whose column number is ``cols + 1``.

Header: ``cols, rows, form, type, name``. ``form`` is the Nastran form code (1 square, 2 rectangular,
6 symmetric, ...), ``type`` the precision: 1 real single, 2 real double, 3 complex single, 4 complex
double (complex values are stored as real/imaginary pairs). A negative ``rows`` flags the "bigmat"
sparse layout; the matrix has ``abs(rows)`` rows.

Column record: ``icol, irow, nw`` then ``nw`` words of data (1-based indices).

* ``irow > 0`` -- dense layout: the data are the consecutive values of column ``icol`` from row
  ``irow`` on (leading and trailing zeros of the column are not written; all-zero columns are skipped).
* ``irow == 0`` -- sparse layout: the data are *strings* of consecutive nonzero values, each led by
  its own header: one word ``IS = irow + (L + 1) * 65536`` (non-bigmat, for fewer than 65536 rows),
  or two words ``L + 1, irow`` (bigmat, used when ``rows < 0`` or ``rows >= 65536``); ``L`` is the
  number of data words in the string.

Binary files are Fortran unformatted sequential files: every record is framed by a 4-byte record
length before and after it, in the file's byte order. The header record is 24 bytes (4 int32 and an
8-character name) or, from 64-bit-integer Nastran builds, 48 bytes (4 int64 and a 16-character
name); the framing gives both the byte order and the integer size. A word is 4 bytes (8 in 64-bit
files): single precision values take one word, double precision two (one, as float64, in 64-bit
files, where "single" precision values are stored as float64 too).

ASCII files are Fortran formatted: the header line is ``4I8, A8`` plus a number format such as
``1P,5E16.9`` (numbers per line and field width; ``D`` exponents allowed); a trailing ``|I16`` means
``cols`` and ``rows`` are 16 characters wide. Column lines are ``3I8``; the values follow in fixed-width
fields, ``perline`` to a line. In the dense layout ``nw`` counts numbers; in the sparse layouts word
counts follow the binary convention (a double precision number counts two words). String headers are
one integer on its own line (non-bigmat) or ``2I8`` (bigmat).

:func:`read_op4` reads record by record (never the whole file), fills dense matrices into a
preallocated array and collects sparse ones column by column. Every inconsistency (truncation, record
framing, counts, indices out of range) raises :class:`~freefree.errors.InputError` naming the file,
the matrix and the byte offset or line number. Values are returned in double precision
(``float64``/``complex128``); single precision values are widened exactly.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from freefree.errors import InputError
from freefree.formats.limits import (FLOAT_BYTES, SPARSE_ENTRY_BYTES, MatrixTooLarge, check_bytes,
                                     default_max_matrix_bytes, dense_bytes, sparse_bytes)

__all__ = ["Op4Matrix", "read_op4", "op4_format"]

_BIGMAT_ROWS = 65536  # at or above this row count Nastran always uses the bigmat string headers
_SNIFF_BYTES = 256  # enough for the first binary record or the first ASCII line


@dataclass
class Op4Matrix:
    """One matrix read from an OP4 file."""

    name: str
    matrix: np.ndarray | sp.csc_matrix  # dense ndarray when stored dense; csc when stored sparse
    form: int  # Nastran form code (1 square, 2 rect, 6 symmetric, ...)
    precision: int  # 1..4 (real single/double, complex single/double)
    storage: str  # "dense", "sparse", or "bigmat"


def op4_format(path) -> str:
    """Return ``"binary-le"``, ``"binary-be"`` or ``"ascii"``; :class:`InputError` if not an OP4 file."""
    return _sniff_file(path, _label(path))


def _sniff_file(path, label: str) -> str:
    with _open(path, label) as f:
        head = f.read(_SNIFF_BYTES)
    return _sniff(head, label)


def read_op4(path, *, max_entries: int | None = None, max_bytes: int | None = None,
             label: str | None = None) -> list[Op4Matrix]:
    """Read every matrix of the OP4 file at *path*, in file order.

    *max_entries* bounds memory: a dense matrix counts ``rows * cols`` entries (checked from its
    header, before anything is allocated), a sparse one its stored values plus one per column (the
    CSC column pointers). The bound applies to all matrices of the file together, so a small file
    cannot declare many large matrices either. ``None`` means no bound. *max_bytes* is the memory
    budget in bytes, charged the same way (:mod:`freefree.formats.limits`; ``None``: the default
    budget, ``FREEFREE_MAX_MATRIX_BYTES``). Over either: :class:`~freefree.formats.limits.MatrixTooLarge`.
    *label* names the file in messages (default: its path).
    """
    if max_entries is not None and (isinstance(max_entries, bool) or not isinstance(max_entries, int)
                                    or max_entries < 0):
        raise ValueError(f"max_entries must be a non-negative int or None, got {max_entries!r}")
    label = label or _label(path)
    fmt = _sniff_file(path, label)
    budget = _Budget(label, max_entries, default_max_matrix_bytes() if max_bytes is None else max_bytes)
    from freefree.formats.op4_ascii import AsciiReader     # it builds on this module's shared pieces
    with _open(path, label) as f:
        if fmt == "ascii":
            reader = AsciiReader(f, label, budget)
        else:
            reader = _BinaryReader(f, label, budget, "<" if fmt == "binary-le" else ">")
        return reader.read_all()


# ---------------------------------------------------------------------------------------------------
# shared pieces


def _label(path) -> str:
    return f"OP4 file {os.fspath(path)!r}"


def _open(path, label):
    try:
        return open(path, "rb")
    except OSError as exc:
        raise InputError(f"{label} cannot be opened: {exc.strerror or exc}") from None


@dataclass
class _Header:
    """A matrix header as declared in the file."""

    name: str
    cols: int
    signed_rows: int  # negative flags bigmat
    form: int
    precision: int
    where: str  # "at byte N" / "at line N", for messages

    @property
    def rows(self) -> int:
        return abs(self.signed_rows)

    @property
    def is_complex(self) -> bool:
        return self.precision >= 3

    @property
    def bigmat_strings(self) -> bool:
        """Whether sparse strings use the two-word (bigmat) header."""
        return self.signed_rows < 0 or self.rows >= _BIGMAT_ROWS

    def storage_for(self, first_col: int, first_row: int) -> str:
        """Storage layout, judged (as Nastran writes it) from the first column record."""
        if first_row > 0:
            all_zero = first_col > self.cols
            return "bigmat" if all_zero and self.signed_rows < 0 else "dense"
        return "bigmat" if self.bigmat_strings else "sparse"


def _check_header(label: str, hdr: _Header) -> None:
    where = f"matrix {hdr.name!r} (header {hdr.where})"
    if hdr.precision not in (1, 2, 3, 4):
        raise InputError(f"{label}: {where} has precision type {hdr.precision}; "
                         "expected 1, 2, 3 or 4 (real/complex, single/double)")
    if hdr.cols < 0:
        raise InputError(f"{label}: {where} declares {hdr.cols} columns; expected a count >= 0")


class _Budget:
    """The max_entries and max_bytes bounds, shared by all matrices of one file."""

    def __init__(self, label: str, limit: int | None, limit_bytes: int):
        self.label = label
        self.limit, self.limit_bytes = limit, limit_bytes
        self.used = 0
        self.used_bytes = 0

    def _left(self) -> str:
        return f" ({self.used:,} already used by earlier matrices)" if self.used else ""

    def _charge_bytes(self, what: str, n: int) -> None:
        earlier = f" (with {self.used_bytes:,} bytes of earlier matrices)" if self.used_bytes else ""
        check_bytes(self.label, what + earlier, self.used_bytes + n, self.limit_bytes)
        self.used_bytes += n

    def charge_dense(self, hdr: _Header) -> None:
        n = hdr.rows * hdr.cols
        if self.limit is not None and self.used + n > self.limit:
            raise MatrixTooLarge(
                f"{self.label}: matrix {hdr.name!r} declares {hdr.rows} x {hdr.cols} dense "
                f"= {n:,} entries, more than max_entries={self.limit:,}{self._left()}", self.used + n, self.limit)
        self._charge_bytes(f"matrix {hdr.name!r} ({hdr.rows} x {hdr.cols} dense)",
                           dense_bytes(n, 2 * FLOAT_BYTES if hdr.is_complex else FLOAT_BYTES))
        self.used += n

    def charge_sparse(self, hdr: _Header, n: int, nbytes: int) -> None:
        if self.limit is not None and self.used + n > self.limit:
            raise MatrixTooLarge(
                f"{self.label}: sparse matrix {hdr.name!r} ({hdr.rows} x {hdr.cols}) needs more "
                f"than max_entries={self.limit:,} entries (stored values plus one per column)"
                f"{self._left()}", self.used + n, self.limit)
        self._charge_bytes(f"sparse matrix {hdr.name!r} ({hdr.rows} x {hdr.cols})", nbytes)
        self.used += n


class _DenseSink:
    """Preallocated column-major array that column segments are written into."""

    storage = "dense"

    def __init__(self, label: str, hdr: _Header, budget: _Budget):
        budget.charge_dense(hdr)
        dtype = np.complex128 if hdr.is_complex else np.float64
        try:
            self.array = np.zeros((hdr.rows, hdr.cols), dtype=dtype, order="F")
        except (MemoryError, ValueError):
            raise InputError(f"{label}: matrix {hdr.name!r} declares {hdr.rows} x {hdr.cols} "
                             "dense, too large to allocate") from None

    def put(self, row0: int, col0: int, values: np.ndarray) -> None:
        self.array[row0:row0 + values.size, col0] = values

    def result(self) -> np.ndarray:
        return self.array


class _SparseSink:
    """Collects the strings of a sparse matrix (first row, column, values) and builds CSC at the end."""

    def __init__(self, label: str, hdr: _Header, budget: _Budget, storage: str):
        self.label, self.hdr, self.budget, self.storage = label, hdr, budget, storage
        budget.charge_sparse(hdr, hdr.cols + 1, sparse_bytes(0, hdr.rows, hdr.cols))
        self.first_rows: list[int] = []
        self.cols: list[int] = []
        self.values: list[np.ndarray] = []

    def put(self, row0: int, col0: int, values: np.ndarray) -> None:
        self.budget.charge_sparse(self.hdr, values.size, values.size * SPARSE_ENTRY_BYTES)
        self.first_rows.append(row0)
        self.cols.append(col0)
        self.values.append(values)

    def result(self) -> sp.csc_matrix:
        dtype = np.complex128 if self.hdr.is_complex else np.float64
        lengths = np.array([v.size for v in self.values], dtype=np.int64)
        values = np.concatenate(self.values) if self.values else np.zeros(0, dtype)
        # row of each value: its string's first row plus its position within the string
        string_start = np.repeat(np.cumsum(lengths) - lengths, lengths)
        rows = np.repeat(np.array(self.first_rows, np.int64), lengths) + (
            np.arange(values.size, dtype=np.int64) - string_start)
        cols = np.repeat(np.array(self.cols, np.int64), lengths)
        try:
            return sp.csc_matrix((values, (rows, cols)), shape=(self.hdr.rows, self.hdr.cols))
        except MemoryError:
            raise InputError(f"{self.label}: sparse matrix {self.hdr.name!r} "
                             f"({self.hdr.rows} x {self.hdr.cols}) is too large to allocate") from None


def _make_sink(label: str, hdr: _Header, budget: _Budget, storage: str):
    if storage == "dense":
        return _DenseSink(label, hdr, budget)
    return _SparseSink(label, hdr, budget, storage)


def _check_column(label: str, hdr: _Header, col: int, where: str) -> None:
    if not 1 <= col <= hdr.cols + 1:
        raise InputError(f"{label}: matrix {hdr.name!r}, column record {where} has column {col}; "
                         f"expected 1 to {hdr.cols} (or {hdr.cols + 1} to end the matrix)")


def _check_rows(label: str, hdr: _Header, col: int, row: int, n: int, where: str) -> None:
    """Rows row .. row+n-1 (1-based) of column col must lie inside the matrix."""
    if row < 1 or row - 1 + n > hdr.rows:
        raise InputError(
            f"{label}: matrix {hdr.name!r}, column {col} {where}: values for rows {row} to "
            f"{row + n - 1} do not fit the declared {hdr.rows} rows")


def _matrix(hdr: _Header, sink) -> Op4Matrix:
    return Op4Matrix(hdr.name, sink.result(), hdr.form, hdr.precision, sink.storage)


def _sniff(head: bytes, label: str) -> str:
    if not head:
        raise InputError(f"{label} is empty, not an OP4 file")
    for endian, fmt in (("<", "binary-le"), (">", "binary-be")):
        if _looks_binary(head, endian, label):
            return fmt
    from freefree.formats.op4_ascii import parse_ascii_header
    line = head.split(b"\n", 1)[0]
    try:
        parse_ascii_header(line.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        raise InputError(
            f"{label} is not an OP4 file: it starts neither with a binary OUTPUT4 header record "
            "(a 24- or 48-byte Fortran record) nor with an ASCII OUTPUT4 header line "
            "(cols, rows, form, type as 8-character integers, then the name)") from None
    return "ascii"


def _looks_binary(head: bytes, endian: str, label: str) -> bool:
    if len(head) < 4:
        return False
    (reclen,) = struct.unpack(endian + "i", head[:4])
    if reclen not in (24, 48):
        return False
    if len(head) < reclen + 8:
        raise InputError(f"{label} is truncated: it ends inside its first (header) record")
    (trailer,) = struct.unpack_from(endian + "i", head, 4 + reclen)
    if trailer != reclen:
        return False
    int_code = "i" if reclen == 24 else "q"
    precision = struct.unpack_from(endian + int_code, head, 4 + 3 * (reclen // 6))[0]
    return precision in (1, 2, 3, 4)


# ---------------------------------------------------------------------------------------------------
# binary


def _binary_name(raw: bytes) -> str:
    """Matrix name from the header record: 8 characters, or in 64-bit files two 8-byte words of
    4 characters each ('MATD    22A     ' is MATD22A)."""
    if len(raw) == 16 and raw[4:8].strip(b" \x00") == b"" and raw[12:16].strip(b" \x00") == b"":
        raw = raw[0:4] + raw[8:12]
    return raw.decode("ascii", errors="replace").rstrip(" \x00")


class _BinaryReader:
    """Reads a binary OP4 file record by record."""

    def __init__(self, f, label: str, budget: _Budget, endian: str):
        self.f, self.label, self.budget, self.endian = f, label, budget, endian
        self.size = os.fstat(f.fileno()).st_size
        self.marker = struct.Struct(endian + "i")
        self.header_len = None  # 24 or 48, fixed by the first header record
        self.int_size = 4  # bytes per integer and per word

    def read_all(self) -> list[Op4Matrix]:
        matrices = []
        while self.f.tell() < self.size:
            matrices.append(self._read_matrix())
        return matrices

    def _record(self, what: str) -> tuple[int, bytes]:
        """Read one framed record; return (offset of its leading marker, body)."""
        offset = self.f.tell()
        lead = self.f.read(4)
        if len(lead) < 4:
            raise InputError(f"{self.label} is truncated: it ends at byte {self.size} in {what}")
        (length,) = self.marker.unpack(lead)
        if length < 0 or offset + 8 + length > self.size:
            raise InputError(
                f"{self.label}: {what} at byte {offset} declares a record of {length} bytes but "
                f"the file ends at byte {self.size} (truncated file or bad record length)")
        body = self.f.read(length)
        (trail,) = self.marker.unpack(self.f.read(4))
        if trail != length:
            raise InputError(f"{self.label}: {what} at byte {offset} has record length markers "
                             f"{length} and {trail}; expected equal values (bad record length)")
        return offset, body

    def _read_header(self) -> _Header:
        offset, body = self._record("a matrix header")
        if self.header_len is None and len(body) in (24, 48):
            self.header_len = len(body)
            self.int_size = 4 if len(body) == 24 else 8
        if len(body) != self.header_len:
            raise InputError(f"{self.label}: matrix header at byte {offset} is {len(body)} bytes; "
                             f"expected {self.header_len} like the first header")
        code = self.endian + ("4i" if self.int_size == 4 else "4q")
        cols, rows, form, precision = struct.unpack_from(code, body)
        name = _binary_name(body[4 * self.int_size:])
        hdr = _Header(name, cols, rows, form, precision, f"at byte {offset}")
        _check_header(self.label, hdr)
        return hdr

    def _value_dtype(self, hdr: _Header) -> np.dtype:
        single = hdr.precision in (1, 3) and self.int_size == 4
        return np.dtype(self.endian + ("f4" if single else "f8"))

    def _read_matrix(self) -> Op4Matrix:
        hdr = self._read_header()
        dtype = self._value_dtype(hdr)
        ints = struct.Struct(self.endian + ("3i" if self.int_size == 4 else "3q"))
        sink = None
        while True:
            offset, body = self._record(f"a column record of matrix {hdr.name!r}")
            where = f"at byte {offset}"
            if len(body) < ints.size:
                raise InputError(f"{self.label}: matrix {hdr.name!r}, column record {where} is "
                                 f"{len(body)} bytes; expected at least {ints.size}")
            col, row, nwords = ints.unpack_from(body)
            _check_column(self.label, hdr, col, where)
            if sink is None:
                sink = _make_sink(self.label, hdr, self.budget, hdr.storage_for(col, row))
            if col == hdr.cols + 1:  # end of matrix; writers disagree on its word count: ignore it
                return _matrix(hdr, sink)
            if nwords < 0 or ints.size + nwords * self.int_size != len(body):
                raise InputError(
                    f"{self.label}: matrix {hdr.name!r}, column record {where} declares {nwords} "
                    f"words but holds {len(body) - ints.size} bytes (bad record length)")
            data = memoryview(body)[ints.size:]
            if row > 0:
                self._put_dense(hdr, sink, dtype, col, row, data, where)
            elif row == 0:
                self._put_strings(hdr, sink, dtype, col, data, offset + 4 + ints.size)
            else:
                raise InputError(f"{self.label}: matrix {hdr.name!r}, column record {where} has "
                                 f"row {row}; expected a row >= 1 (dense) or 0 (sparse)")

    def _values(self, hdr, dtype, data, where: str) -> np.ndarray:
        per_entry = dtype.itemsize * (2 if hdr.is_complex else 1)
        if len(data) % per_entry:
            raise InputError(f"{self.label}: matrix {hdr.name!r} {where}: {len(data)} bytes of data "
                             f"is not a whole number of {per_entry}-byte values")
        values = np.frombuffer(data, dtype=dtype).astype(np.float64)
        return values.view(np.complex128) if hdr.is_complex else values

    def _put_dense(self, hdr, sink, dtype, col, row, data, where) -> None:
        values = self._values(hdr, dtype, data, where)
        _check_rows(self.label, hdr, col, row, values.size, where)
        sink.put(row - 1, col - 1, values)

    def _put_strings(self, hdr, sink, dtype, col, data, base: int) -> None:
        """Sparse column: strings of values, each led by a one- or two-word string header."""
        word = self.int_size
        code = self.endian + ("i" if word == 4 else "q")
        pos = 0
        while pos < len(data):
            where = f"string at byte {base + pos}"
            if hdr.bigmat_strings:
                if pos + 2 * word > len(data):
                    raise InputError(f"{self.label}: matrix {hdr.name!r}, column {col} {where}: "
                                     "string header runs past the end of the column record")
                nwords = struct.unpack_from(code, data, pos)[0] - 1
                row = struct.unpack_from(code, data, pos + word)[0]
                pos += 2 * word
            else:
                packed = struct.unpack_from(code, data, pos)[0]
                nwords, row = (packed >> 16) - 1, packed & 0xFFFF
                pos += word
            end = pos + nwords * word
            if nwords < 0 or end > len(data):
                raise InputError(f"{self.label}: matrix {hdr.name!r}, column {col} {where} declares "
                                 f"{nwords} words; expected 0 to {(len(data) - pos) // word} "
                                 "(the rest of the column record)")
            values = self._values(hdr, dtype, data[pos:end], where)
            _check_rows(self.label, hdr, col, row, values.size, where)
            sink.put(row - 1, col - 1, values)
            pos = end

"""The ASCII (Fortran formatted) layout of Nastran OUTPUT4 files, read line by line (the format and the
checks are those of :mod:`freefree.formats.op4`, whose :func:`~freefree.formats.op4.read_op4` uses this reader).

The header line is ``4I8, A8`` plus a number format such as ``1P,5E16.9`` (numbers per line and field
width; ``D`` exponents and Fortran's E-less ``1.5-100`` allowed); a trailing ``|I16`` means ``cols`` and
``rows`` are 16 characters wide. Column lines are ``3I8``; the values follow in fixed-width fields.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from freefree.errors import InputError
from freefree.formats.op4 import (Op4Matrix, _Budget, _check_column, _check_header, _check_rows, _Header,
                                  _make_sink, _matrix)

_MAX_LINE = 4096  # longest ASCII line accepted (real OP4 lines are about 80 characters)
_INT_FIELD = re.compile(r"\s*[-+]?\d+\s*")
_NUMBER_FORMAT = re.compile(r"(\d+)\s*[ED]\s*(\d+)(?:\s*\.\s*(\d+))?", re.IGNORECASE)
_FORTRAN_EXPONENT = re.compile(r"(?<=[0-9.])([-+]\d+)\s*$")  # "1.5-100": Fortran drops the E


@dataclass
class _AsciiLayout:
    """The number format of one ASCII matrix."""

    perline: int  # numbers per line
    width: int  # characters per number
    int_width: int  # 8, or 16 with the |I16 flag


def _int_field(text: str, start: int, stop: int, what: str) -> int:
    field = text[start:stop]
    if not _INT_FIELD.fullmatch(field):
        raise ValueError(f"{what} (characters {start + 1}-{stop}) is {field!r}; expected an integer")
    return int(field)


def parse_ascii_header(line: str) -> tuple[_Header, _AsciiLayout]:
    """Parse 'cols rows form type name format[|I16]'; ValueError when it is not a header line."""
    text = line.rstrip()
    w = 8
    if text.upper().endswith("|I16"):
        text, w = text[:-4], 16
    cols = _int_field(text, 0, w, "column count")
    rows = _int_field(text, w, 2 * w, "row count")
    form = _int_field(text, 2 * w, 2 * w + 8, "form")
    precision = _int_field(text, 2 * w + 8, 2 * w + 16, "type")
    if precision not in (1, 2, 3, 4):
        raise ValueError(f"type is {precision}; expected 1, 2, 3 or 4")
    name = text[2 * w + 16:2 * w + 24].rstrip(" \x00")
    perline, width = 5, 16  # Nastran's default 1P,5E16.9
    match = _NUMBER_FORMAT.search(text[2 * w + 24:])
    if match:
        perline, width = int(match[1]), int(match[2])
    if not (1 <= perline <= 100 and 1 <= width <= 100):
        raise ValueError(f"number format {text[2 * w + 24:].strip()!r} is not usable")
    return _Header(name, cols, rows, form, precision, ""), _AsciiLayout(perline, width, w)


def _parse_fortran_number(field: str) -> float:
    """One field the fast path rejected: D exponents, or Fortran's 'E'-less '1.5-100'."""
    text = field.strip().replace("D", "E").replace("d", "E")
    if "E" not in text.upper():
        text = _FORTRAN_EXPONENT.sub(r"E\1", text)
    return float(text)


class AsciiReader:
    """Reads an ASCII OP4 file line by line."""

    def __init__(self, f, label: str, budget: _Budget):
        self.f, self.label, self.budget = f, label, budget
        self.lineno = 0

    def read_all(self) -> list[Op4Matrix]:
        matrices = []
        while True:
            line = self._next_line()
            while line is not None and not line.strip():  # tolerate blank lines between matrices
                line = self._next_line()
            if line is None:
                return matrices
            matrices.append(self._read_matrix(line))

    # -- lines

    def _next_line(self) -> str | None:
        raw = self.f.readline(_MAX_LINE + 1)
        if not raw:
            return None
        self.lineno += 1
        if len(raw) > _MAX_LINE:
            raise InputError(f"{self.label}: line {self.lineno} is longer than {_MAX_LINE} "
                             "characters; expected OP4 text lines")
        try:
            return raw.decode("ascii").rstrip("\r\n")
        except UnicodeDecodeError:
            raise InputError(f"{self.label}: line {self.lineno} is not ASCII text") from None

    def _line(self, hdr: _Header, what: str) -> str:
        line = self._next_line()
        if line is None:
            raise InputError(f"{self.label} is truncated: it ends after line {self.lineno} "
                             f"while reading {what} of matrix {hdr.name!r}")
        return line

    def _ints(self, hdr: _Header, line: str, count: int, what: str) -> list[int]:
        """`count` integers in 8-character fields (16 when the line is too long for 8)."""
        width = max(8, len(line.rstrip())) if count == 1 else (
            16 if len(line.rstrip()) > 8 * count else 8)
        try:
            return [_int_field(line, i * width, (i + 1) * width, what) for i in range(count)]
        except ValueError as exc:
            raise InputError(f"{self.label}: matrix {hdr.name!r}, line {self.lineno}: {exc}") from None

    # -- matrices

    def _read_matrix(self, line: str) -> Op4Matrix:
        try:
            hdr, layout = parse_ascii_header(line)
        except ValueError as exc:
            raise InputError(f"{self.label}: line {self.lineno} should be a matrix header: {exc}") \
                from None
        hdr.where = f"at line {self.lineno}"
        _check_header(self.label, hdr)
        sink = None
        while True:
            col, row, nwords = self._ints(hdr, self._line(hdr, "a column header"), 3, "column line")
            where = f"at line {self.lineno}"
            _check_column(self.label, hdr, col, where)
            if nwords < 0:
                raise InputError(f"{self.label}: matrix {hdr.name!r}, line {self.lineno}: "
                                 f"word count {nwords}; expected a count >= 0")
            if row < 0:
                raise InputError(f"{self.label}: matrix {hdr.name!r}, line {self.lineno}: row {row}; "
                                 "expected a row >= 1 (dense) or 0 (sparse)")
            if sink is None:
                sink = _make_sink(self.label, hdr, self.budget, hdr.storage_for(col, row))
            if col == hdr.cols + 1:
                self._next_line()  # the end-of-matrix column's dummy value (word counts vary)
                return _matrix(hdr, sink)
            if row > 0:
                self._put_dense(hdr, layout, sink, col, row, nwords, where)
            else:
                self._put_strings(hdr, layout, sink, col, nwords)

    def _entries(self, hdr, count: int, where: str) -> int:
        """Number of matrix entries in `count` numbers (complex entries are number pairs)."""
        if hdr.is_complex and count % 2:
            raise InputError(f"{self.label}: complex matrix {hdr.name!r} {where}: {count} numbers; "
                             "expected real/imaginary pairs")
        return count // 2 if hdr.is_complex else count

    def _put_dense(self, hdr, layout, sink, col, row, count, where) -> None:
        # dense layout: the word count is the count of numbers
        _check_rows(self.label, hdr, col, row, self._entries(hdr, count, where), where)
        sink.put(row - 1, col - 1, self._values(hdr, layout, count, f"column {col}"))

    def _put_strings(self, hdr, layout, sink, col, nwords) -> None:
        words_per_number = 2 if hdr.precision in (2, 4) else 1
        left = nwords
        while left > 0:
            line = self._line(hdr, f"a string header of column {col}")
            where = f"string at line {self.lineno}"
            if hdr.bigmat_strings:
                length, row = self._ints(hdr, line, 2, "string header")
                data_words, left = length - 1, left - (length + 1)
            else:
                (packed,) = self._ints(hdr, line.strip(), 1, "string header")
                data_words, row = (packed >> 16) - 1, packed & 0xFFFF
                left -= data_words + 1
            if data_words < 0 or left < 0 or data_words % words_per_number:
                raise InputError(f"{self.label}: matrix {hdr.name!r}, column {col} {where} "
                                 f"declares {data_words} words; expected a whole number of values "
                                 "within the column's word count")
            count = data_words // words_per_number
            _check_rows(self.label, hdr, col, row, self._entries(hdr, count, where), where)
            sink.put(row - 1, col - 1, self._values(hdr, layout, count, f"column {col}"))

    def _values(self, hdr, layout, count, what) -> np.ndarray:
        values = self._numbers(hdr, layout, count, what)
        return values.view(np.complex128) if hdr.is_complex else values

    def _numbers(self, hdr, layout, count, what) -> np.ndarray:
        """Read `count` fixed-width numbers, `layout.perline` to a line."""
        first = self.lineno + 1
        pieces = []
        for start in range(0, count, layout.perline):
            line = self._line(hdr, f"the values of {what}")
            size = min(layout.perline, count - start) * layout.width
            if len(line) < size:
                raise InputError(
                    f"{self.label}: matrix {hdr.name!r}, {what}, line {self.lineno} has "
                    f"{len(line)} characters; expected {size // layout.width} numbers of "
                    f"{layout.width} characters")
            pieces.append(line[:size])
        fields = np.frombuffer("".join(pieces).encode("ascii"), dtype=f"S{layout.width}")
        try:
            return fields.astype(np.float64)
        except ValueError:
            return self._numbers_slow(hdr, fields, what, first)

    def _numbers_slow(self, hdr, fields, what, first) -> np.ndarray:
        out = np.empty(fields.size, dtype=np.float64)
        for i, field in enumerate(fields):
            try:
                out[i] = _parse_fortran_number(field.decode("ascii"))
            except ValueError:
                raise InputError(f"{self.label}: matrix {hdr.name!r}, {what}, lines {first}-"
                                 f"{self.lineno}: {field.decode('ascii')!r} is not a number") from None
        return out

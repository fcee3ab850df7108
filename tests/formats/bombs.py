"""Allocation bombs, made by the tests: small files that declare (or inflate to) gigabytes."""
from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import numpy as np

_CHUNK = 1 << 24


def npy_header(shape, descr: str = "<f8") -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def _deflated(head: bytes, zeros: int) -> tuple[bytes, int]:
    """Raw deflate of ``head`` + ``zeros`` zero bytes, and its CRC-32, built by repeating one fully
    flushed block of compressed zeros (a full flush makes every block independent), so a gigabyte
    costs milliseconds."""
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = c.compress(head) + c.flush(zlib.Z_FULL_FLUSH)
    block = c.compress(bytes(_CHUNK)) + c.flush(zlib.Z_FULL_FLUSH)
    whole, rest = divmod(zeros, _CHUNK)
    tail = c.compress(bytes(rest)) + c.flush(zlib.Z_FINISH)
    crc, zero = zlib.crc32(head), bytes(_CHUNK)
    for _ in range(whole):                     # CRC of the zeros, chunk by chunk (no compression: fast)
        crc = zlib.crc32(zero, crc)
    crc = zlib.crc32(bytes(rest), crc)
    return first + block * whole + tail, crc


def zip_bomb(path: Path, members: dict[str, tuple[bytes, int]]) -> Path:
    """A zip (a .npz) whose members are ``head`` followed by ``zeros`` zero bytes, deflated; under 4 GiB
    each (no zip64)."""
    out, central = io.BytesIO(), io.BytesIO()
    for name, (head, zeros) in members.items():
        data, crc = _deflated(head, zeros)
        size = len(head) + zeros
        offset = out.tell()
        fname = name.encode()
        out.write(struct.pack("<4sHHHHHIIIHH", b"PK\x03\x04", 20, 0, 8, 0, 0, crc, len(data), size,
                              len(fname), 0) + fname)
        out.write(data)
        central.write(struct.pack("<4sHHHHHHIIIHHHHHII", b"PK\x01\x02", 20, 20, 0, 8, 0, 0, crc, len(data),
                                  size, len(fname), 0, 0, 0, 0, 0, offset) + fname)
    start = out.tell()
    cd = central.getvalue()
    out.write(cd)
    out.write(struct.pack("<4sHHHHIIH", b"PK\x05\x06", 0, 0, len(members), len(members), len(cd), start, 0))
    path.write_bytes(out.getvalue())
    return path

"""The memory budget (FREEFREE_MAX_MATRIX_BYTES): bombs made here (a .npz inflating to a gigabyte, sparse
.npz and Matrix Market files declaring huge shapes, an OP4 header declaring a huge matrix) are refused
from what they declare, in a reader process whose peak memory stays small."""
from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from freefree.errors import InputError
from freefree.formats.limits import SETTING, MatrixTooLarge, default_max_matrix_bytes
from freefree.formats.matrices import read_matrix
from tests.formats.bombs import npy_header, zip_bomb

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc (Linux)")

MiB = 1024 ** 2
LIMIT = 128 * MiB
HUGE = 67_108_863
REPO = Path(__file__).resolve().parents[2]

# the reader reports its own peak RSS (VmHWM: of this process image only; ru_maxrss would count the forked
# pytest process it was exec'd from)
_READER = """
import json, sys
from freefree.formats.limits import MatrixTooLarge
from freefree.formats.matrices import read_matrices
try:
    read_matrices(sys.argv[1], max_bytes=int(sys.argv[2]))
    doc = {"ok": True}
except MatrixTooLarge as exc:
    doc = {"too_large": str(exc), "declared": exc.declared, "limit": exc.limit}
with open("/proc/self/status") as f:
    doc["peak_kib"] = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
print(json.dumps(doc))
"""


def read_in_child(path: Path, limit: int = LIMIT) -> tuple[dict, float, float]:
    """Read ``path`` in a fresh process: (its answer, its peak RSS in MiB, seconds)."""
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", _READER, str(path), str(limit)], capture_output=True, env=env,
                         cwd=REPO, timeout=60)
    assert out.returncode == 0, out.stderr
    answer = json.loads(out.stdout)
    return answer, answer["peak_kib"] / 1024, time.monotonic() - t0


def assert_refused(answer: dict, peak_mib: float, declared_at_least: int) -> None:
    assert "too_large" in answer, answer
    assert answer["limit"] == LIMIT and answer["declared"] >= declared_at_least, answer
    assert f"{LIMIT:,} bytes" in answer["too_large"] and SETTING in answer["too_large"], answer
    assert peak_mib < 150, f"reader peak RSS {peak_mib:.0f} MiB"


def small_npy(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def test_npz_inflating_to_a_gigabyte_is_refused_before_inflating(tmp_path):
    p = zip_bomb(tmp_path / "bomb.npz", {"arr_0.npy": (npy_header((16384, 8192)), 16384 * 8192 * 8)})
    assert p.stat().st_size < 2 * MiB
    answer, peak, took = read_in_child(p)
    assert_refused(answer, peak, 1024 ** 3)
    assert "bomb.npz: member arr_0.npy" in answer["too_large"] and "(1.0 GiB)" in answer["too_large"] and took < 10


def test_npz_member_whose_zip_directory_declares_a_gigabyte(tmp_path):
    # a small array followed by a gigabyte of padding: the directory's uncompressed size is refused
    p = zip_bomb(tmp_path / "padded.npz", {"arr_0.npy": (small_npy(np.eye(3)), 1024 ** 3)})
    answer, peak, _ = read_in_child(p)
    assert_refused(answer, peak, 1024 ** 3)
    assert "member arr_0.npy (uncompressed size in the zip directory)" in answer["too_large"]


@pytest.mark.parametrize("layout", ["csr", "coo"])
def test_sparse_npz_with_one_entry_and_a_huge_shape(tmp_path, layout):
    members = {"data.npy": (small_npy([1.0]), 0), "shape.npy": (small_npy(np.array([HUGE, HUGE])), 0),
               "format.npy": (small_npy(np.array(layout.encode())), 0)}
    if layout == "csr":     # the index pointers: one per row, declared (and inflating to 256 MiB)
        members.update({"indices.npy": (small_npy(np.array([0], np.int32)), 0),
                        "indptr.npy": (npy_header((HUGE + 1,), "<i4"), (HUGE + 1) * 4)})
    else:
        members.update({"row.npy": (small_npy(np.array([0], np.int32)), 0),
                        "col.npy": (small_npy(np.array([0], np.int32)), 0)})
    p = zip_bomb(tmp_path / f"{layout}.npz", members)
    assert p.stat().st_size < MiB
    answer, peak, _ = read_in_child(p)
    assert_refused(answer, peak, LIMIT)


def test_76_byte_matrix_market_declaring_1e8_squared(tmp_path):
    p = tmp_path / "big.mtx"
    p.write_bytes(b"%%MatrixMarket matrix coordinate real general\n100000000 100000000 1\n1 1 1.0\n")
    assert p.stat().st_size <= 76
    answer, peak, _ = read_in_child(p)
    assert_refused(answer, peak, 2 * 10 ** 8 * 8)
    assert "declares 1 entries (100000000 x 100000000)" in answer["too_large"]


def test_matrix_market_declaring_more_entries_than_its_bytes_hold(tmp_path):
    p = tmp_path / "short.mtx"
    p.write_bytes(b"%%MatrixMarket matrix coordinate real general\n1000 1000 1000000\n1 1 1.0\n")
    with pytest.raises(InputError, match=r"declares 1000000 entries .* cannot hold them"):
        read_matrix(p, max_bytes=1024 ** 3)


def test_op4_headers_declaring_huge_sizes(tmp_path):
    dense = tmp_path / "dense.op4"
    dense.write_text("   20000   20000       2       2HUGE     1P,5E16.9\n       1       1       1\n"
                     " 1.000000000E+00\n   20001       1       1\n 1.000000000E+00\n")
    answer, peak, _ = read_in_child(dense)
    assert_refused(answer, peak, 20000 ** 2 * 8)
    assert "OP4 file 'dense.op4': matrix 'HUGE' (20000 x 20000 dense)" in answer["too_large"]
    assert str(tmp_path) not in answer["too_large"]          # the file's name, never its folder
    sparse = tmp_path / "sparse.op4"                         # bigmat: 100 million columns of pointers
    sparse.write_text(f"{10 ** 8:16d}{-50:16d}{2:8d}{2:8d}WIDE    1P,5E16.9|I16\n"
                      "       1       0       4\n       3       1\n 1.000000000E+00\n"
                      f"{10 ** 8 + 1:16d}{1:16d}{1:16d}\n 1.000000000E+00\n")
    answer, peak, _ = read_in_child(sparse)
    assert_refused(answer, peak, 10 ** 8 * 8)


def test_the_budget_defaults_to_the_setting_or_a_quarter_of_memory(tmp_path, monkeypatch):
    p = tmp_path / "a.npy"
    np.save(p, np.ones((20, 20)))
    monkeypatch.setenv(SETTING, "1000")
    with pytest.raises(MatrixTooLarge, match=r"a\.npy: the \.npy header declares shape \(20, 20\) \(float64\) "
                                              r"needs 3,200 bytes .* limit of 1,000 bytes"):
        read_matrix(p)
    monkeypatch.setenv(SETTING, "lots")
    with pytest.raises(InputError, match=rf"{SETTING}='lots' is not a positive number of bytes"):
        read_matrix(p)
    monkeypatch.delenv(SETTING)
    assert default_max_matrix_bytes() == os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 4
    assert read_matrix(p).shape == (20, 20)


def test_a_truncated_npy_is_refused_before_allocating(tmp_path):
    p = tmp_path / "t.npy"
    p.write_bytes(npy_header((4000, 4000)) + bytes(64))
    with pytest.raises(InputError, match=r"128,000,000 bytes of data\) but holds 64; the file is truncated"):
        read_matrix(p, max_bytes=1024 ** 3)


def test_the_cli_exits_2_on_a_bomb(tmp_path, capsys, monkeypatch):
    from cli.main import main
    from cli.validate import write_beam_example
    spec = write_beam_example(tmp_path / "ex")
    (spec.parent / "beam" / "M.mtx").write_bytes(
        b"%%MatrixMarket matrix coordinate real symmetric\n100000000 100000000 1\n1 1 1.0\n")
    monkeypatch.setenv(SETTING, str(LIMIT))
    assert main(["run", str(spec), "-o", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert "M.mtx" in err and SETTING in err and f"{LIMIT:,} bytes" in err, err


def test_a_dof_table_that_would_take_more_than_the_memory_budget_to_read_is_refused(tmp_path):
    """Reading a CSV DOF table takes about DOF_TABLE_READ_FACTOR times its size: a table over the budget
    that leaves is refused before it is read (413 in the service), naming the size and the setting."""
    from freefree.formats.limits import MatrixTooLarge
    from freefree.formats.matrices import DOF_TABLE_READ_FACTOR, read_dof_table
    path = tmp_path / "dofs.csv"
    path.write_text("grid,component,x,y,z\n" + "".join(f"{g},{c},0,0,{g}\n" for g in range(1, 1001) for c in (1, 2, 3)))
    size = path.stat().st_size
    assert read_dof_table(path, max_bytes=DOF_TABLE_READ_FACTOR * size).size == 3000
    with pytest.raises(MatrixTooLarge, match=r"a CSV DOF table of .* bytes needs .* FREEFREE_MAX_MATRIX_BYTES"):
        read_dof_table(path, max_bytes=DOF_TABLE_READ_FACTOR * size - 1)

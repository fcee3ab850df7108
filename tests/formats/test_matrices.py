"""Matrix readers refuse what they must before allocating (headers first), and never unpickle."""
import io
import zipfile

import numpy as np
import pytest
import scipy.sparse as sp

from freefree.errors import InputError
from freefree.formats.matrices import read_matrices, read_matrix


def npy_header_only(shape) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return buf.getvalue()


def test_npz_declaring_a_huge_array_is_refused_from_its_header(tmp_path):
    p = tmp_path / "bomb.npz"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("arr_0.npy", npy_header_only((200_000, 200_000)))   # 320 GB declared, no data
    with pytest.raises(InputError, match=r"declares shape \(200000, 200000\), more than 1000000 entries"):
        read_matrix(p, max_entries=1_000_000)


def test_npz_with_other_members_and_object_arrays(tmp_path):
    p = tmp_path / "notes.npz"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("notes.txt", "hello")
    with pytest.raises(InputError, match="must hold only .npy arrays"):
        read_matrix(p)
    q = tmp_path / "obj.npz"
    np.savez(q, np.array([{"a": 1}], dtype=object))
    with pytest.raises(InputError, match="Python objects"):
        read_matrix(q)


def test_sparse_and_dense_npz_round_trip(tmp_path):
    A = sp.random(30, 30, density=0.1, random_state=2, format="csr")
    sp.save_npz(tmp_path / "s.npz", A)
    np.savez(tmp_path / "d.npz", A.toarray())
    np.testing.assert_array_equal(read_matrix(tmp_path / "s.npz").toarray(), A.toarray())
    np.testing.assert_array_equal(read_matrix(tmp_path / "d.npz"), A.toarray())


def test_npy_header_is_checked_before_loading(tmp_path):
    p = tmp_path / "big.npy"
    p.write_bytes(npy_header_only((100_000, 100_000)))
    with pytest.raises(InputError, match="more than 1000 entries"):
        read_matrix(p, max_entries=1000)


@pytest.mark.parametrize("members, message", [
    (dict(format=b"csr", indices=[0, -1, 2, 3], indptr=[0, 1, 2, 3, 4]), "indices must be >= 0"),
    (dict(format=b"csr", indices=[0, 10**9, 2, 3], indptr=[0, 1, 2, 3, 4]), "indices must be < 4"),
    (dict(format=b"csr", indices=[0, 1, 2, 3], indptr=[0, 3, 1, 4, 4]), "indptr must be a non-decreasing"),
    (dict(format=b"csc", indices=[0, 9, 2, 3], indptr=[0, 1, 2, 3, 4]), "indices must be < 4"),
])
def test_sparse_npz_with_indices_out_of_range_is_an_input_error_naming_them(tmp_path, members, message):
    """A hand-made CSR/CSC whose indices point outside the matrix (a crash of the reader when used)."""
    path = tmp_path / "bad.npz"
    np.savez(path, format=np.array(members["format"]), shape=np.array([4, 4]), data=np.ones(4),
             indices=np.array(members["indices"], dtype=np.int32), indptr=np.array(members["indptr"], dtype=np.int32))
    with pytest.raises(InputError, match=f"bad.npz: cannot read the sparse .npz \\({message}"):
        read_matrices(path)

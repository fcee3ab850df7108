"""ERD transformation against explicit dense T'AT, rigid-body vectors and rigid-body mass closed forms."""
import numpy as np
import pytest
import scipy.sparse as sp

from freefree.analysis import ErdSettings, prepare
from freefree.builders.beam3d import beam3d
from freefree.dofsets import DofTable
from freefree.erd import (absolute_shapes, erd_form_addition, erd_transform, free_rigid_motion,
                          rigid_body_mass, rigid_body_vectors)
from freefree.errors import InputError


def test_rigid_body_vectors_match_method_section3():
    # a grid at r = (1, 2, 3) from the ERD point
    t = DofTable([5] * 6, [1, 2, 3, 4, 5, 6], [[1.5, 2.0, 3.5]] * 6)
    X = rigid_body_vectors(t, [0.5, 0.0, 0.5]).toarray()
    rx, ry, rz = 1.0, 2.0, 3.0
    expected = np.zeros((6, 6))
    expected[:3, :3] = np.eye(3)
    expected[:3, 3] = [0, -rz, ry]
    expected[:3, 4] = [rz, 0, -rx]
    expected[:3, 5] = [-ry, rx, 0]
    expected[3:, 3:] = np.eye(3)
    np.testing.assert_array_equal(X, expected)


def test_beam_along_x_theta_z_moves_y_by_s():
    t = DofTable([1, 1], [2, 6], [[0.7, 0, 0]] * 2)
    assert rigid_body_vectors(t, [0, 0, 0], [2, 6]).toarray().tolist() == [[1.0, 0.7], [0.0, 1.0]]


def _frame():
    nodes = np.column_stack([np.zeros(9), np.zeros(9), np.linspace(0.0, 8.0, 9)])
    return beam3d(nodes=nodes, E=7e10, G=2.7e10, A=0.01, Iy=2e-5, Iz=3e-5, J=5e-5, mass_per_length=27.0,
                  compression=1.0e4, lumped_masses={9: (100.0, 1.0, 1.0, 1.0)})


def test_transform_equals_explicit_T_prime_A_T_dense_and_sparse():
    b = _frame()
    X = rigid_body_vectors(b.dofs, [0.1, -0.2, 0.0])
    c = b.dofs.indices([(1, 1), (1, 2), (1, 3), (1, 6), (9, 1), (9, 2)])
    m = np.setdiff1d(np.arange(b.dofs.size), c)
    N = b.dofs.size
    T = np.hstack([X.toarray(), np.eye(N)[:, m]])          # T = [X I] with the c-set columns deleted
    for A in (b.mass, b.stiffness + b.geometric_stiffness["dead"], b.follower_correction):
        explicit = T.T @ A.toarray() @ T
        for form in (A, A.toarray()):
            got = erd_transform(form, X, m).to_dense()
            np.testing.assert_allclose(got, explicit, rtol=0, atol=1e-9 * np.abs(explicit).max())


def test_rigid_body_mass_of_a_line_mass_and_point_mass():
    b = _frame()
    X = rigid_body_vectors(b.dofs, [0, 0, 0])
    rbm = rigid_body_mass(b.mass, X, (1, 2, 3, 4, 5, 6))
    m_line, L, m_tip = 27.0 * 8.0, 8.0, 100.0
    total = m_line + m_tip
    assert rbm.mass == pytest.approx([total] * 3, rel=1e-12)
    z_cg = (m_line * L / 2 + m_tip * L) / total
    assert rbm.cg == pytest.approx([0.0, 0.0, z_cg], abs=1e-12, rel=1e-12)
    # lateral inertia about the base: line mass m L^2/3, tip mass m L^2, its own Ixx = 1 (Euler-Bernoulli
    # consistent mass has no rotary inertia in bending); about the axis: rotary_inertia * L + tip Izz
    assert rbm.inertia_point[0, 0] == pytest.approx(m_line * L**2 / 3 + m_tip * L**2 + 1.0, rel=1e-12)
    assert rbm.inertia_point[1, 1] == pytest.approx(m_line * L**2 / 3 + m_tip * L**2 + 1.0, rel=1e-12)
    assert rbm.inertia_point[2, 2] == pytest.approx(27.0 * (2e-5 + 3e-5) / 0.01 * L + 1.0, rel=1e-12)
    # parallel-axis theorem back to the c.g.
    i_cg = rbm.inertia_point[0, 0] - total * z_cg**2
    assert rbm.inertia_cg[0, 0] == pytest.approx(i_cg, rel=1e-12)


def test_component_without_mass_is_an_error():
    t = DofTable([1, 1, 2, 2], [2, 6, 2, 6], [[0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0]])
    M = sp.diags([1.0, 0.0, 1.0, 0.0]).tocsr()    # point masses at the grids: there is rotational inertia
    X = rigid_body_vectors(t, [0, 0, 0], [1, 2, 6])
    with pytest.raises(InputError, match=r"ERD component 1 \(translation x\) has no mass"):
        rigid_body_mass(M, X, (1, 2, 6))


def test_cset_that_leaves_rotation_free_names_it(paper_model):
    with pytest.raises(InputError, match=r"does not restrain the rigid motion \+1 x rotation about z"):
        prepare(paper_model, ErdSettings((0, 0, 0), (2, 6), [(1, 2)]))
    with pytest.raises(InputError, match="erd.cset: grid 12 is not in the DOF table"):
        prepare(paper_model, ErdSettings((0, 0, 0), (2, 6), [(1, 2), (12, 2)]))


def test_free_rigid_motion_accepts_indeterminate_cset(paper_beam):
    X = rigid_body_vectors(paper_beam.dofs, [0, 0, 0], [2, 6])
    rows = paper_beam.dofs.indices([(1, 2), (6, 2), (11, 2)])
    assert free_rigid_motion(X, rows, (2, 6), paper_beam.dofs) is None


def test_erd_form_addition_is_added_after_the_transformation(paper_model):
    b = paper_model
    N, R = b.dofs.size, 2
    rng = np.random.default_rng(1)
    A = rng.standard_normal((R + N, R + N))
    A = A + A.T
    em0 = prepare(b, ErdSettings((0, 0, 0), (2, 6), [(1, 2), (11, 2)]))
    b.erd_stiffness = sp.csr_matrix(A)
    em1 = prepare(b, ErdSettings((0, 0, 0), (2, 6), [(1, 2), (11, 2)]))
    keep = np.concatenate([[0, 1], 2 + em0.m_rows])
    np.testing.assert_allclose(em1.K.to_dense() - em0.K.to_dense(), A[np.ix_(keep, keep)], atol=1e-9)
    with pytest.raises(InputError, match=r"must be \(R\+N\) square"):
        erd_form_addition(np.zeros((N, N)), R, N, em0.m_rows, "erd_stiffness")


def test_absolute_shapes_add_rigid_and_relative_motion(paper_beam):
    X = rigid_body_vectors(paper_beam.dofs, [0, 0, 0], [2, 6])
    c = paper_beam.dofs.indices([(1, 2), (11, 2)])
    m = np.setdiff1d(np.arange(22), c)
    q = np.zeros(2 + m.size)
    q[1] = 0.5                                   # rigid rotation 0.5 rad about the ERD point
    q[2 + 3] = 0.25                              # relative motion of the 4th m-set DOF
    rows = np.arange(22)
    xbar = absolute_shapes(q[:, None], X, m, rows)[:, 0]
    expected = 0.5 * X.toarray()[:, 1]
    expected[m[3]] += 0.25
    np.testing.assert_allclose(xbar, expected)


def test_scalar_points_do_not_move_under_rigid_motion():
    t = DofTable([1, 1, 1, 900], [1, 2, 6, 0], [[2.0, 1.0, 0.0]] * 3 + [[5.0, 5.0, 5.0]])
    X = rigid_body_vectors(t, [0, 0, 0]).toarray()
    assert np.all(X[3] == 0)                         # the modal coordinate
    np.testing.assert_array_equal(X[0], [1, 0, 0, 0, 0, -1.0])   # theta_z moves x by -r_y
    with pytest.raises(InputError, match="not in 0..6"):
        DofTable([1], [7], [[0, 0, 0]])


def test_bordered_products_of_a_vector_and_of_a_block_equal_the_dense_matrix():
    """A single vector goes through the whole matrix as one CSR (built at the first such product), a block
    through the four parts: both equal the dense matrix's product, and repeated products stay equal."""
    from freefree.erd import Bordered
    rng = np.random.default_rng(3)
    R, n = 3, 40
    mm = sp.random(n, n, density=0.1, random_state=4, format="csr") + sp.identity(n, format="csr")
    B = Bordered(rng.standard_normal((R, R)), rng.standard_normal((R, n)), rng.standard_normal((n, R)), mm)
    D = B.to_dense()
    x, X = rng.standard_normal(R + n), rng.standard_normal((R + n, 5))
    for _ in range(2):
        np.testing.assert_allclose(B.matvec(x), D @ x, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(B.matvec(X), D @ X, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(B.matvec(X[:, 2]), B.matvec(X)[:, 2], rtol=1e-13, atol=1e-13)

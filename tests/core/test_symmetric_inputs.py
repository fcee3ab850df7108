"""K, M, the damping and a dead-load K^g must be symmetric (within checks.INPUT_SYMMETRY_TOL, round-off then
removed); a follower K^g and K^cor may not be. A 1 % nonsymmetric K used to be solved as a follower case and
gave an 80 Hz 'unstable' mode."""
import numpy as np
import pytest
import scipy.sparse as sp

from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, Model, analyse_case, prepare
from freefree.builders.beam2d import planar_beam
from freefree.errors import InputError


def _beam():
    return planar_beam(n_elements=10, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)


def _model(K=None, **kw):
    b = _beam()
    return Model(dofs=b.dofs, mass=kw.pop("mass", b.mass), stiffness=b.stiffness if K is None else K,
                 geometric_stiffness=kw.pop("kg", {"dead": b.geometric_stiffness["dead"]}), **kw)


ERD = ErdSettings((0, 0, 0), [2, 6], [(1, 2), (11, 2)])


def _skewed(A, rel):
    A = sp.csr_matrix(A, copy=True).tolil()
    A[2, 3] += rel * abs(A).max()
    return A.tocsr()


@pytest.mark.parametrize("where", ["stiffness", "mass", "dead"])
def test_a_nonsymmetric_input_that_must_be_symmetric_is_refused_naming_it(where):
    b = _beam()
    kw = {"stiffness": {"K": _skewed(b.stiffness, 0.01)}, "mass": {"mass": _skewed(b.mass, 0.01)},
          "dead": {"kg": {"dead": _skewed(b.geometric_stiffness["dead"], 0.01)}}}[where]
    with pytest.raises(InputError) as err:
        prepare(_model(**kw), ERD)
    name = {"stiffness": "stiffness", "mass": "mass", "dead": "geometric_stiffness.dead"}[where]
    assert str(err.value).startswith(f"{name}: ") and "not symmetric" in str(err.value) and "1.00e-02" in str(err.value)


def test_round_off_is_removed_and_the_case_stays_symmetric():
    b = _beam()
    K = _skewed(b.stiffness, 1e-9)
    em = prepare(_model(K=K), ERD)
    ref = prepare(_model(K=0.5 * (K + K.T)), ERD)
    got = analyse_case(em, CaseSpec("c", ["dead"], True), EigenSettings(n_modes=6, method="dense"))
    want = analyse_case(ref, CaseSpec("c", ["dead"], True), EigenSettings(n_modes=6, method="dense"))
    assert got["symmetric"] and got["stiffness_asymmetry"] == 0.0
    np.testing.assert_allclose([m["frequency_hz"] for m in got["modes"]][2:],
                               [m["frequency_hz"] for m in want["modes"]][2:], rtol=1e-12)


def test_a_follower_prestress_and_its_correction_may_be_nonsymmetric():
    b = _beam()
    em = prepare(_model(kg={"follower": _skewed(b.geometric_stiffness["follower"], 0.01)},
                        follower_correction=b.follower_correction), ERD)
    res = analyse_case(em, CaseSpec("f", ["follower", "follower_correction"], False), EigenSettings(4, method="dense"))
    assert not res["symmetric"]

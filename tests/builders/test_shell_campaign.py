"""The shell launcher's campaign form: its parts partition the builder's vehicle, their unreduced assembly is the
builder's model (matrices to round-off, the exact dead-load pendulum term, the controlled modes to 1e-8), each
part's boundary is every grid it shares with another, and each reduction keeps every mode below its cutoff."""
import numpy as np
import pytest

from freefree.analysis import CaseSpec, EigenSettings, analyse_case, prepare
from freefree.builders import shell_campaign as C
from freefree.builders.shell_launcher import shell_launcher
from freefree.erd import rigid_body_vectors
from freefree.substructures import assemble_system, reduce_part

ALL = ["dead", "follower", "follower_correction"]


@pytest.fixture(scope="module")
def launcher():
    return shell_launcher()


def permutation(dofs, reference) -> np.ndarray:
    """Rows of ``dofs`` in the order of ``reference`` (both DOF tables of the same (grid, component) set)."""
    key = lambda d: list(zip(d.grid.tolist(), d.component.tolist()))          # noqa: E731
    pos = {k: i for i, k in enumerate(key(dofs))}
    assert sorted(pos) == sorted(key(reference))
    return np.array([pos[k] for k in key(reference)])


def relative_difference(A, B, p: np.ndarray) -> float:
    """max |A[p][:, p] - B| / max |B|."""
    return float(abs(A.tocsr()[p][:, p] - B).max() / abs(B).max())


def test_the_parts_partition_the_vehicle(launcher):
    """Every substructure of the builder's vehicle lies in exactly one part; each tank's part has its own liquid;
    each part's boundary holds every grid it shares with another part (the beam nodes at the tank ends), and the
    core's also the c-set grids, the booster tops and the payload ring."""
    parts = C.vehicle_parts(launcher)
    assert [p.name for p in parts] == ["LH2 tank", "LOX tank", "core"]
    owner = [id(s) for p in parts for s in p.substructures]
    assert sorted(owner) == sorted(id(s) for s in launcher.info["vehicle_parts"])
    assert [p.liquids for p in parts] == [(launcher.liquids["LH2"],), (launcher.liquids["LOX"],), ()]
    bounds = C.part_boundaries(launcher, parts)
    assert bounds["LH2 tank"] == [3, 21] and bounds["LOX tank"] == [22, 28]
    assert bounds["core"] == [1, 3, 21, 22, 28, 37, *launcher.booster_tops, 301, 311, 321, 331]
    for p in parts:
        others = set().union(*(q.grids for q in parts if q is not p))
        assert p.grids & others <= set(bounds[p.name])


def test_the_unreduced_parts_assemble_to_the_builders_vehicle(launcher):
    """The three parts unreduced, assembled at their shared grids: M, K, K^g_dead, K^g_follower and K^cor equal
    the builder's merged vehicle (every element, lumped mass and liquid counted once) to round-off, and the
    fluid set is the same."""
    system = assemble_system(C.campaign_inputs(launcher, reduction=None)[:-1]).model
    v = launcher.merged_vehicle()
    p = permutation(system.dofs, v.dofs)
    assert relative_difference(system.mass, v.mass, p) == 0.0
    assert relative_difference(system.stiffness, v.stiffness, p) < 1e-15                  # measured 1.4e-16
    for k in ("dead", "follower"):
        assert relative_difference(system.geometric_stiffness[k], v.geometric_stiffness[k], p) < 1e-15
    assert relative_difference(system.follower_correction, v.follower_correction, p) < 1e-15
    fluid = sorted(d for s in C.campaign_inputs(launcher, reduction=None) for d in map(tuple, s.fluid_set or []))
    assert fluid == sorted(map(tuple, v.fluid_set))


def test_with_the_payload_the_pendulum_term_and_the_modes_are_the_builders(launcher):
    """The unreduced parts with the payload's CB model: X'(K + K^g_dead)X about the engine is the exact
    -m a z_cg (exact_dead_load_alpha) for both lateral rotations, and the controlled modes of all prestress
    together equal those of the builder's own model to 1e-8."""
    model = assemble_system(C.campaign_inputs(launcher, reduction=None)).model
    X = rigid_body_vectors(model.dofs, (0.0, 0.0, 0.0)).toarray()
    krr = X.T @ ((model.stiffness + model.geometric_stiffness["dead"]) @ X)
    alpha = launcher.exact_dead_load_alpha()
    np.testing.assert_allclose(np.diag(krr)[3:5], alpha, rtol=1e-8)
    eigen, case = EigenSettings(n_modes=40, method="lanczos"), CaseSpec("all", ALL, True)
    ours, builders = (np.asarray(analyse_case(prepare(m, launcher.erd), case, eigen).solution.eigenvalues)
                      for m in (model, launcher.model))
    assert ours.size == builders.size == 40
    np.testing.assert_allclose(ours[6:], builders[6:], rtol=1e-8)
    assert np.abs(ours[:6]).max() < 1e-6 and np.abs(builders[:6]).max() < 1e-6           # the rigid modes


def test_each_part_keeps_every_mode_below_its_cutoff(launcher):
    """Each part's Lanczos run (the structure's share of PART_REDUCTION and one mode per surface DOF of its liquid)
    finds more modes than lie below its cutoff (so the cutoff, not the count, ends it): every kept mode below it,
    fewer kept than asked; boundaries of 6 DOF per grid."""
    asked = {s.name: s.reduce.n_modes for s in C.campaign_inputs(launcher)}
    assert [asked[k] for k in C.PART_REDUCTION] == [68 + 32, 48 + 32, 60]       # 32 surface DOF per liquid
    for sub in C.campaign_inputs(launcher)[:-1]:
        cutoff, asked = C.PART_REDUCTION[sub.name][0], sub.reduce.n_modes
        cb = reduce_part(sub, blocks=True).cb
        f = cb.frequencies_hz[:cb.n_modes]
        assert cb.n_modes < asked and f.max() < cutoff, (sub.name, cb.n_modes, f.max())
        assert cb.n_boundary == 6 * len(C.part_boundaries(launcher, C.vehicle_parts(launcher))[sub.name])

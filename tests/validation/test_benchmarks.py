"""The paper's beam benchmarks through the job code path (docs/method.md section 8)."""
import numpy as np
import pytest

from cli.validate import PUBLISHED, fe_rows, format_table, series_rows
from freefree.validation.semianalytic import beam_series


@pytest.fixture(scope="module")
def fe(tmp_path_factory):
    d = tmp_path_factory.mktemp("bench")
    return {cset: fe_rows(cset, d) for cset in ("ends", "clamped")}


def rounded(values):
    return [f"{v:.2f}" for v in values]


@pytest.mark.parametrize("case", ["unloaded", "dead", "dead-controlled"])
def test_benchmark1_semi_analytical_equals_published_digits(case):
    row = {r.case: r for r in series_rows("ends")}[case]
    assert rounded(row.frequencies) == rounded(PUBLISHED[("ends", case, "semi-analytical")])


def test_benchmark1_fe_controlled_against_published(fe):
    rows, result = fe["ends"]
    row = {r.case: r for r in rows}["dead-controlled"]
    published = PUBLISHED[("ends", "dead-controlled", "FE")]
    got = rounded(row.frequencies)
    # Modes 1-3, 5, 6, 8 equal the printed digits. Modes 4 and 7 come out 95.7474 and 475.4253 Hz
    # (published 95.74, 475.42): one unit in the last digit, not reproduced by any consistent variant of
    # the element (see README, validation); they are held to 0.01 Hz, the others to the digit.
    for i in (0, 1, 2, 4, 5, 7):
        assert got[i] == f"{published[i]:.2f}", f"mode {i + 1}"
    for i in (3, 6):
        assert abs(row.frequencies[i] - published[i]) < 0.01, f"mode {i + 1}"
    assert row.control_stiffness == pytest.approx(2000.0, rel=1e-9)
    assert row.max_rigid_hz < 1e-5
    assert row.unstable == [False] * 8


def test_benchmark1_fe_uncontrolled_has_one_pendulum_mode(fe):
    row = {r.case: r for r in fe["ends"][0]}["dead"]
    assert row.unstable[0] and not any(row.unstable[1:])
    assert f"{row.frequencies[0]:.2f}" == "7.84"        # semi-analytical 7.84 (unstable)


def test_benchmark2_fe_converges_to_the_semi_analytical_solution(tmp_path):
    """Benchmark 2 (clamped c-set, local sensing) derived two ways: FE with 80 elements vs the series."""
    series = beam_series(axial_force=-2000.0, cset="clamped", control=True, n_terms=240).frequencies_hz
    from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, Model, analyse_case, prepare
    from freefree.builders.beam2d import planar_beam
    b = planar_beam(n_elements=80, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)
    em = prepare(Model(b.dofs, b.mass, b.stiffness, {"dead": b.geometric_stiffness["dead"]}),
                 ErdSettings((0, 0, 0), (2, 6), [(1, 2), (1, 6)]))
    r = analyse_case(em, CaseSpec("dc", ["dead"], True), EigenSettings(n_modes=8))
    fe80 = np.array([m["frequency_hz"] for m in r["modes"]])
    np.testing.assert_allclose(fe80[2:], series[2:], atol=0.01)
    # the round-off floor of the rigid frequencies grows with the stiffest element (about
    # sqrt(eps lambda_max) / 2 pi): 80 elements near buckling still type them rigid (< 1e-3 Hz)
    assert [m["type"] for m in r["modes"][:2]] == ["rigid", "rigid"]


def test_benchmark2_local_sensing_stiffens_elastic_modes(fe):
    b1 = {r.case: r for r in fe["ends"][0]}["dead-controlled"]
    b2 = {r.case: r for r in fe["clamped"][0]}["dead-controlled"]
    assert b2.control_stiffness == pytest.approx(8957.78, abs=0.05)
    assert all(f2 > f1 + 1.0 for f1, f2 in zip(b1.frequencies[2:], b2.frequencies[2:]))
    # Benchmark 2 is controlled at 81 % of the clamped buckling load: its rigid-body frequencies sit on the
    # round-off floor of the eigen solve (1e-6 to 1.3e-5 Hz over shifts and factorizations, measured);
    # benchmark 1 reaches 4e-8 Hz.
    assert b2.max_rigid_hz < 2e-5
    # without control the c-set does not matter (the transformation is a change of coordinates)
    u1 = {r.case: r for r in fe["ends"][0]}["dead"]
    u2 = {r.case: r for r in fe["clamped"][0]}["dead"]
    np.testing.assert_allclose(u1.frequencies[2:], u2.frequencies[2:], rtol=1e-9)


def test_result_has_provenance_and_rigid_body_mass(fe):
    _, result = fe["ends"]
    prov = result["provenance"]
    assert set(prov["inputs"]) == {"model.dof_table", "model.mass", "model.stiffness", "model.geometric_stiffness.dead"}
    assert all(len(v["sha256"]) == 64 for v in prov["inputs"].values())
    assert prov["versions"]["numpy"] and prov["spec"]["erd"]["components"] == [2, 6]
    rbm = result["rigid_body_mass"]
    assert rbm["mass"][1] == pytest.approx(10.0) and rbm["cg"][0] == pytest.approx(0.5)
    for case in result["cases"]:
        assert case["solver"]["method"] in ("dense", "lanczos") and "shift" in case["solver"]


def test_table_prints(fe):
    text = format_table(fe["ends"][0] + series_rows("ends"))
    assert "| 1 | dead-controlled | FE, 10 elements | 2000.00 |" in text

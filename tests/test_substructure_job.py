"""Substructure jobs through the job code path (spec -> pipeline -> result): assembly, in-job Craig-Bampton
reduction, received CB models, the reduce-and-check job type, interface-force recovery and the launcher
example (issue 6)."""
import json

import numpy as np
import pytest
import scipy.sparse as sp

from cli.examples import LAUNCHER_CASES, write_launcher_job
from cli.main import main
from freefree.analysis import CaseSpec, EigenSettings, FrfSettings, analyse_case, analyse_frf, prepare
from freefree.builders.beam3d import beam3d
from freefree.builders.launcher import generic_launcher
from freefree.erd import rigid_body_vectors
from freefree.errors import InputError
from freefree.formats.matrices import write_dof_table
from schemas.spec import parse_spec, parse_spec_json
from jobs.inputs import local_resolver
from jobs.runners import run_job
from jobs.stored import finish_stored

PROPS = dict(E=7e10, G=2.7e10, A=0.01, Iy=2e-4, Iz=3e-4, J=4e-4, mass_per_length=30.0)
JOINT = 13
TIP = 25


def stick(n_el, z0, length, first_grid, compression=0.0, tip_mass=False):
    nodes = np.column_stack([np.zeros(n_el + 1), np.zeros(n_el + 1), np.linspace(z0, z0 + length, n_el + 1)])
    lumped = {first_grid + n_el: (50.0, 1.0, 2.0, 3.0)} if tip_mass else None
    return beam3d(nodes=nodes, first_grid=first_grid, compression=compression, lumped_masses=lumped, **PROPS)


def write_part(folder, name, model):
    d = folder / name
    d.mkdir(parents=True, exist_ok=True)
    write_dof_table(d / "dofs.csv", model.dofs)
    sp.save_npz(d / "M.npz", sp.csr_matrix(model.mass))
    sp.save_npz(d / "K.npz", sp.csr_matrix(model.stiffness))
    sp.save_npz(d / "KG.npz", sp.csr_matrix(model.geometric_stiffness["dead"]))
    return {"name": name, "dof_table": {"path": f"{name}/dofs.csv"}, "mass": {"path": f"{name}/M.npz"},
            "stiffness": {"path": f"{name}/K.npz"}, "geometric_stiffness": {"dead": {"path": f"{name}/KG.npz"}}}


ERD = {"point": [0, 0, 0], "components": [1, 2, 3, 4, 5, 6],
       "cset": [[1, 1], [1, 2], [1, 3], [1, 6], [JOINT, 1], [JOINT, 2]]}
CASES = [{"name": "K", "prestress": [], "control": True},
         {"name": "dead, no control", "prestress": ["dead"], "control": False},
         {"name": "dead", "prestress": ["dead"], "control": True}]


@pytest.fixture(scope="module")
def beams(tmp_path_factory):
    """A 24-element free-free stick (z 0..10, tip mass) as one model and as two substructures joined at grid
    13 (z = 5), axially compressed by 2 kN (dead-load K^g)."""
    folder = tmp_path_factory.mktemp("sticks")
    whole = stick(24, 0.0, 10.0, 1, compression=2e3, tip_mass=True)
    lower = stick(12, 0.0, 5.0, 1, compression=2e3)
    upper = stick(12, 5.0, 5.0, JOINT, compression=2e3, tip_mass=True)
    return folder, write_part(folder, "whole", whole), write_part(folder, "lower", lower), \
        write_part(folder, "upper", upper)


def run_spec(folder, spec, name="job.json", **kw):
    path = folder / name
    path.write_text(json.dumps(spec))
    return run_job(parse_spec_json(path.read_text()), local_resolver(folder), **kw)


def freqs(result, case=0):
    return np.array([m["frequency_hz"] for m in result["cases"][case]["modes"]])


def eigen_spec(parts, n_modes=24, **extra):
    body = {"erd": ERD, "eigen": {"n_modes": n_modes, "method": "dense"}, "cases": CASES, **extra}
    if isinstance(parts, dict):
        body["model"] = {k: v for k, v in parts.items() if k != "name"}
    else:
        body["substructures"] = parts
    return body


BOUNDARY = [[JOINT, c] for c in range(1, 7)]


def test_assembled_substructures_equal_the_whole_model(beams):
    folder, whole, lower, upper = beams
    ref = run_spec(folder, eigen_spec(whole))
    asm = run_spec(folder, eigen_spec([lower, upper]))
    assert asm["erd"]["n_dof"] == ref["erd"]["n_dof"]
    assert set(asm["substructures"]) == {"lower", "upper"}
    for i in range(len(CASES)):
        np.testing.assert_allclose(freqs(asm, i)[6:], freqs(ref, i)[6:], rtol=1e-9)
    # the uncontrolled dead-load case has the pendulum modes, the controlled ones six rigid modes
    assert sum(m["unstable"] for m in asm["cases"][1]["modes"]) >= 1
    assert asm["cases"][2]["max_rigid_frequency_hz"] < 1e-5


def test_in_job_reduction_with_all_modes_is_exact_and_truncation_converges(beams):
    folder, whole, lower, upper = beams
    ref = freqs(run_spec(folder, eigen_spec(whole)), 2)
    n_i = (12 + 1) * 6 - 6                                # interior DOF of the upper stick
    exact = run_spec(folder, eigen_spec([lower, dict(upper, reduce={"boundary": BOUNDARY, "n_modes": n_i})]))
    np.testing.assert_allclose(freqs(exact, 2)[6:], ref[6:], rtol=1e-8)
    assert exact["erd"]["n_dof"] == 13 * 6 + n_i
    errors = []
    for n_modes in (4, 10, 24):
        red = run_spec(folder, eigen_spec([lower, dict(upper, reduce={"boundary": BOUNDARY, "n_modes": n_modes})],
                                          n_modes=16))
        errors.append(np.max(np.abs(freqs(red, 2)[6:16] / ref[6:16] - 1)))
        assert red["substructures"]["upper"]["cb"]["n_modes"] == n_modes
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-3


def test_reduce_job_stores_a_checked_cb_model_that_a_later_job_uses(beams, tmp_path):
    folder, whole, lower, upper = beams
    reduce = {"type": "reduce", "name": "upper", "substructures": [
        dict(upper, reduce={"boundary": BOUNDARY, "n_modes": 10, "residual_dofs": [[TIP, 1]], "damping": 0.02,
                            "reference_point": [0, 0, 5.0]})]}
    raw = run_spec(folder, reduce, "reduce.json", output_dir=folder / "upper.cb")
    refs = {k: {"path": str(__import__("pathlib").Path(p).relative_to(folder))} for k, p in raw["files"].items()}
    result = finish_stored(raw, refs)
    check = result["check"]
    assert check["ok"], check["messages"]
    assert check["free_free"]["max_rigid_frequency_hz"] < 1e-4
    assert result["cb"]["n_modes"] == 10 and result["cb"]["n_residual"] == 1
    sub = result["substructure_spec"]
    assert sub["form"] == "cb" and sub["n_boundary"] == 6 and set(sub["geometric_stiffness"]) == {"dead"}
    assert "damping" in sub                       # 2 % modal damping stored as diag(2 zeta omega)
    B = np.load(folder / sub["damping"]["path"])
    K = np.load(folder / sub["stiffness"]["path"])
    np.testing.assert_allclose(np.diag(B)[6:], 2 * 0.02 * np.sqrt(np.diag(K)[6:]), rtol=1e-12)
    # the received CB model (form cb) gives the same system as the in-job reduction with the same settings
    received = run_spec(folder, eigen_spec([lower, dict(sub, name="upper")]))
    in_job = run_spec(folder, eigen_spec([lower, dict(upper, reduce=reduce["substructures"][0]["reduce"])]))
    for i in range(len(CASES)):
        np.testing.assert_allclose(freqs(received, i), freqs(in_job, i), rtol=1e-10, atol=1e-9)


def test_cli_runs_a_reduce_job_and_writes_files_next_to_the_spec(beams, capsys):
    folder, _, _, upper = beams
    path = folder / "reduce_cli.json"
    path.write_text(json.dumps({"type": "reduce", "name": "upper_cli", "substructures": [
        dict(upper, reduce={"boundary": BOUNDARY, "cutoff_hz": 400.0})]}))
    out = folder / "reduce_cli_result.json"
    assert main(["run", str(path), "-o", str(out)]) == 0
    result = json.loads(out.read_text())
    assert (folder / "upper_cli.cb" / "stiffness.npy").is_file()
    assert result["matrices"]["stiffness"]["path"] == "upper_cli.cb/stiffness.npy"
    assert max(result["cb"]["frequencies_hz"]) <= 400.0
    assert "checks ok" in capsys.readouterr().out


def test_interface_force_of_a_cb_substructure_is_newtons_law_at_low_frequency(beams):
    """Below the first elastic mode the upper half moves rigidly: the resultant joint force equals its mass
    times its rigid acceleration; the force excitation is at the lower end (axial, so no rotation)."""
    folder, _, lower, upper = beams
    spec = eigen_spec([lower, dict(upper, reduce={"boundary": BOUNDARY, "n_modes": 12})], n_modes=40)
    spec["cases"] = [{"name": "K", "prestress": [], "control": True}]
    spec["frf"] = {"frequencies": {"values": [0.05, 0.1]}, "damping": {"modal": 0.0}, "method": "direct",
                   "excitation": [{"dof": [1, 3], "amplitude": 1.0}],
                   "outputs": [{"name": "Fz", "interface_force": {"substructure": "upper", "component": 3}}]}
    result = run_spec(folder, spec)
    fz = np.array(result["cases"][0]["frf"]["outputs"][0]["real"])
    total = result["rigid_body_mass"]["mass"][0]
    m_upper = 30.0 * 5.0 + 50.0
    # a = F / m_total everywhere; F_b, the force the lower half applies to the upper one, accelerates it:
    # F_b = m_upper a
    np.testing.assert_allclose(fz, m_upper / total, rtol=1e-6)


def test_substructure_bad_inputs_name_the_part(beams):
    folder, whole, lower, upper = beams
    shifted = json.loads(json.dumps(upper))
    moved = stick(12, 5.5, 5.0, JOINT)        # grid 13 at z = 5.5, not 5.0
    shifted.update(write_part(folder, "moved", moved), name="upper")
    with pytest.raises(InputError, match="grid 13 is at"):
        run_spec(folder, eigen_spec([lower, shifted]))
    with pytest.raises(InputError, match=r"substructure 'upper'.*boundary"):
        run_spec(folder, eigen_spec([lower, dict(upper, reduce={"boundary": [[999, 1]], "n_modes": 4})]))
    wrong = dict(upper, stiffness=whole["stiffness"])
    with pytest.raises(InputError, match=r"substructure 'upper': stiffness is 150 x 150, expected 78 x 78"):
        run_spec(folder, eigen_spec([lower, wrong]))
    with pytest.raises(InputError, match="row 1 .*scalar point among the 6 boundary|not a scalar point"):
        run_spec(folder, eigen_spec([lower, dict(upper, form="cb", n_boundary=6)]))


def test_spec_refuses_inconsistent_substructure_parts():
    sub = {"name": "a", "dof_table": {"path": "d.csv"}, "mass": {"path": "m.npz"}, "stiffness": {"path": "k.npz"}}
    base = {"erd": ERD}
    bad = [
        ({**base, "substructures": [sub, sub]}, "unique"),
        ({**base, "model": {k: v for k, v in sub.items() if k != "name"}, "substructures": [sub]}, "exactly one"),
        ({"type": "reduce", "substructures": [sub]}, "reduce"),
        ({**base, "substructures": [dict(sub, form="cb")]}, "n_boundary"),
        ({**base, "substructures": [dict(sub, fluid_set=[[1, 3]], form="cb", n_boundary=1)]},
         "fluid_set needs the physical fluid DOF"),
        ({"substructures": [sub]}, "needs erd"),
        ({**base, "substructures": [sub], "frf": {"frequencies": {"values": [1.0]}, "excitation": [{"dof": [1, 1]}],
                                                 "outputs": [{"name": "f", "interface_force": {
                                                     "substructure": "a", "component": 1}}]}}, "not a CB model"),
    ]
    for body, msg in bad:
        with pytest.raises(ValueError, match=msg):
            parse_spec(body)


# ---- the launcher example -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def launcher_job(tmp_path_factory):
    folder = tmp_path_factory.mktemp("launcher")
    paths = write_launcher_job(folder)
    return folder, paths, run_job(parse_spec_json(paths["analysis"].read_text()), local_resolver(folder))


def test_launcher_job_equals_the_builders_assembled_model(launcher_job):
    """The job assembles "vehicle" + "payload" (reduced in the job) in its own order; the builder's model
    (payload CB assembled with the beams, liquids merged after) must give the same modes, controlled and
    not, and the same payload interface force."""
    folder, paths, result = launcher_job
    L = generic_launcher()
    em = prepare(L.model, L.erd)
    eig = EigenSettings(n_modes=220, method="dense")
    spec = json.loads(paths["analysis"].read_text())
    for case_res, (name, ps, ctrl) in zip(result["cases"], LAUNCHER_CASES):
        ref = analyse_case(em, CaseSpec(name, ps, ctrl), eig)
        f_job = np.array([m["frequency_hz"] for m in case_res["modes"]])
        f_ref = np.array([m["frequency_hz"] for m in ref["modes"]])
        np.testing.assert_allclose(f_job, f_ref, rtol=1e-7, atol=1e-6)
        assert [m["type"] for m in case_res["modes"]] == [m["type"] for m in ref["modes"]]
        settings = FrfSettings(frequencies=spec["frf"]["frequencies"], excitation=spec["frf"]["excitation"],
                               outputs=[{"name": "payload_iface_Fx", "unit": "N/N",
                                         "otm": lambda p: L.interface_force_otm(p)}],
                               damping=spec["frf"]["damping"])
        block = analyse_frf(em, ref, settings)
        z_ref = np.array(block["outputs"][0]["real"]) + 1j * np.array(block["outputs"][0]["imag"])
        out = case_res["frf"]["outputs"][0]
        z_job = np.array(out["real"]) + 1j * np.array(out["imag"])
        np.testing.assert_allclose(block["frequency_hz"], case_res["frf"]["frequency_hz"], rtol=1e-9)
        np.testing.assert_allclose(z_job, z_ref, rtol=1e-6, atol=1e-8 * np.abs(z_ref).max())


def test_launcher_job_shows_pendulum_modes_control_and_the_comparison(launcher_job):
    _, _, result = launcher_job
    by_name = {c["name"]: c for c in result["cases"]}
    for name in ("K, no control", "K+Kg_dead, no control"):
        assert sum(m["type"] == "unstable" for m in by_name[name]["modes"]) == 2
    for name in ("K, control", "K+Kg_dead, control"):
        assert by_name[name]["max_rigid_frequency_hz"] < 1e-5
        assert sum(m["type"] == "rigid" for m in by_name[name]["modes"]) == 6
    # the dead load deepens the pendulum: K_rr(rx) more negative, control moment larger
    k = np.array(by_name["K, control"]["control"]["krr_before"])
    kd = np.array(by_name["K+Kg_dead, control"]["control"]["krr_before"])
    assert kd[3, 3] < k[3, 3] < 0
    comp = result["comparison"]["outputs"][0]
    assert comp["name"] == "payload_iface_Fx" and len(comp["cases"]) == 4
    assert result["substructures"]["payload"]["cb"]["n_boundary"] == 24
    assert 0.0 < result["cases"][0]["frf"]["frequency_hz"][0] and result["cases"][0]["frf"]["frequency_hz"][-1] <= 54.0


def test_substructure_dof_output_recovers_inside_a_reduced_substructure(beams):
    """The tip acceleration of the upper half, recovered through its DTM, against the whole model's direct
    output at the same DOF: exact with all modes kept; with 6 modes and a residual vector at the loaded DOF
    close below the cutoff; an unknown DOF names the substructure."""
    folder, whole, lower, upper = beams
    frf = {"frequencies": {"start": 2.0, "stop": 60.0, "count": 30}, "damping": {"structural": 0.02},
           "method": "direct", "excitation": [{"dof": [TIP, 2], "amplitude": 1.0}]}
    ref = run_spec(folder, eigen_spec(whole, cases=CASES[:1], frf=dict(frf, outputs=[{"name": "tip", "dof": [TIP, 2]}])))
    z_ref = np.array(ref["cases"][0]["frf"]["outputs"][0]["real"]) + 1j * np.array(ref["cases"][0]["frf"]["outputs"][0]["imag"])
    out = [{"name": "tip", "substructure_dof": {"substructure": "upper", "dof": [TIP, 2]}}]
    for reduce, tol in (({"boundary": BOUNDARY + [[TIP, 2]], "n_modes": 71}, 1e-8),
                        ({"boundary": BOUNDARY + [[TIP, 2]], "n_modes": 6}, 2e-2)):
        res = run_spec(folder, eigen_spec([lower, dict(upper, reduce=reduce)], cases=CASES[:1], frf=dict(frf, outputs=out)))
        o = res["cases"][0]["frf"]["outputs"][0]
        z = np.array(o["real"]) + 1j * np.array(o["imag"])
        np.testing.assert_allclose(z, z_ref, rtol=tol, atol=tol * np.abs(z_ref).max())
    # an interior DOF (grid 19, y: the middle of the upper half) is recovered through Psi and Phi
    mid = [{"name": "mid", "substructure_dof": {"substructure": "upper", "dof": [19, 2]}}]
    ref_mid = run_spec(folder, eigen_spec(whole, cases=CASES[:1], frf=dict(frf, outputs=[{"name": "mid", "dof": [19, 2]}])))
    res = run_spec(folder, eigen_spec([lower, dict(upper, reduce={"boundary": BOUNDARY + [[TIP, 2]], "n_modes": 71})],
                                      cases=CASES[:1], frf=dict(frf, outputs=mid)))
    np.testing.assert_allclose(res["cases"][0]["frf"]["outputs"][0]["magnitude"],
                               ref_mid["cases"][0]["frf"]["outputs"][0]["magnitude"], rtol=1e-7)
    bad = [{"name": "x", "substructure_dof": {"substructure": "upper", "dof": [2, 1]}}]
    with pytest.raises(InputError, match="grid 2.*upper"):
        run_spec(folder, eigen_spec([lower, dict(upper, reduce={"boundary": BOUNDARY + [[TIP, 2]], "n_modes": 6})],
                                    cases=CASES[:1], frf=dict(frf, outputs=bad)))


def test_per_mode_damping_of_a_reduced_substructure_is_carried_into_the_system(beams):
    """reduce.damping as one value per kept mode: the stored CB damping matrix is diag(2 zeta_i omega_i) on q;
    a negative ratio is refused."""
    folder, _, _, upper = beams
    zetas = [0.01 * (k + 1) for k in range(5)]
    raw = run_spec(folder, {"type": "reduce", "name": "upper_z", "substructures": [
        dict(upper, reduce={"boundary": BOUNDARY, "n_modes": 5, "damping": zetas})]}, "red_z.json",
        output_dir=folder / "upper_z.cb")
    K = np.load(raw["files"]["stiffness"])
    B = np.load(raw["files"]["damping"])
    np.testing.assert_allclose(np.diag(B)[6:], 2 * np.array(zetas) * np.sqrt(np.diag(K)[6:]), rtol=1e-12)
    with pytest.raises(ValueError, match="damping ratios must be >= 0"):
        parse_spec({"type": "reduce", "substructures": [
            dict(upper, reduce={"boundary": BOUNDARY, "n_modes": 5, "damping": [0.01, -0.02]})]})


def test_frequency_dependent_damping_of_a_reduced_substructure(beams):
    """reduce.damping_table [[f_hz, zeta], ...]: each kept mode (and residual vector) gets zeta interpolated at
    its fixed-interface frequency f = sqrt(K_qq) / (2 pi), constant beyond the table's ends, so the stored CB
    damping is diag(2 zeta(f) omega); giving damping too, or a decreasing table, is refused."""
    folder, _, _, upper = beams
    table = [[11.0, 0.01], [80.0, 0.03]]
    raw = run_spec(folder, {"type": "reduce", "name": "upper_t", "substructures": [
        dict(upper, reduce={"boundary": BOUNDARY, "n_modes": 5, "damping_table": table})]}, "red_t.json",
        output_dir=folder / "upper_t.cb")
    omega = np.sqrt(np.diag(np.load(raw["files"]["stiffness"]))[6:])
    f = omega / (2 * np.pi)
    zeta = np.where(f <= 11.0, 0.01, np.where(f >= 80.0, 0.03, 0.01 + 0.02 * (f - 11.0) / 69.0))
    assert f.min() < 11.0 < np.median(f) < 80.0 < f.max()           # below, inside and beyond the table
    np.testing.assert_allclose(np.diag(np.load(raw["files"]["damping"]))[6:], 2 * zeta * omega, rtol=1e-12)
    for bad, msg in (({"damping": 0.01, "damping_table": table}, "not both"),
                     ({"damping_table": [[50.0, 0.01], [20.0, 0.02]]}, "strictly increasing")):
        with pytest.raises(ValueError, match=msg):
            parse_spec({"type": "reduce", "substructures": [
                dict(upper, reduce={"boundary": BOUNDARY, "n_modes": 5, **bad})]})


def test_launcher_tank_pressure_is_a_self_equilibrated_follower_prestress(launcher_job):
    """The ullage pressure's K^g_follower + K^cor: no rigid-body residual (so K_rr is that of K), a
    nonsymmetric system solved by the general eigen solver, tension stiffening the lateral bending; the job
    (vehicle with K^cor as a substructure matrix, payload reduced in the job) equals the builder's model."""
    folder, paths, _ = launcher_job
    L = generic_launcher()
    X = rigid_body_vectors(L.model.dofs, (0.0, 0.0, 0.0))
    KF = L.model.geometric_stiffness["follower"] + L.model.follower_correction
    assert abs(KF @ X).max() < 1e-6 * abs(KF).max()
    assert abs(KF - KF.T).max() > 1e-3 * abs(KF).max()                 # nonsymmetric
    spec = json.loads(paths["prestress"].read_text())
    spec.pop("frf")
    spec["eigen"] = {"n_modes": 220, "method": "dense"}
    p = folder / "prestress_modes.json"
    p.write_text(json.dumps(spec))
    result = run_job(parse_spec_json(p.read_text()), local_resolver(folder))
    by = {c["name"]: c for c in result["cases"]}
    follower = by["K+Kg_follower+Kcor"]
    assert not follower["symmetric"] and follower["solver"]["method"].startswith("dense")
    np.testing.assert_allclose(follower["control"]["krr_before"], by["K"]["control"]["krr_before"],
                               rtol=1e-9, atol=1e-6 * abs(np.array(by["K"]["control"]["krr_before"])).max())
    bend = lambda c: [m["frequency_hz"] for m in c["modes"] if m["type"] == "structural"][0]     # noqa: E731
    assert bend(follower) > bend(by["K"]) > bend(by["K+Kg_dead"])
    em = prepare(L.model, L.erd)
    for name, ps in (("K+Kg_follower+Kcor", ["follower", "follower_correction"]),
                     ("all: K+Kg_dead+Kg_follower+Kcor", ["dead", "follower", "follower_correction"])):
        ref = analyse_case(em, CaseSpec(name, ps, True), EigenSettings(n_modes=220, method="dense"))
        np.testing.assert_allclose([m["frequency_hz"] for m in by[name]["modes"][6:]],     # general eig: 1e-6
                                   [m["frequency_hz"] for m in ref["modes"][6:]], rtol=1e-5)
        assert by[name]["max_rigid_frequency_hz"] < 1e-5


def test_viscous_damping_of_reduced_parts_is_used_and_balances_the_joint(beams):
    """Both halves reduced (lower on grids 1 and 13 with 5 % modal damping, upper on 13 with a physical,
    stiffness-proportional damping matrix C), frf viscous: the two resultant interface forces add up to the
    external force at grid 1 (the joint's forces cancel). T'CT has boundary rows, so this holds only with the
    damping forces [B_bb B_bq] xd in the recovery. The damping changes the response; without
    frf.damping.viscous the spec is refused rather than the damping ignored."""
    folder, _, lower, upper = beams
    K = sp.load_npz(folder / upper["stiffness"]["path"])
    sp.save_npz(folder / "upper" / "C.npz", (2e-5 * K).tocsr())
    b_low = [[1, c] for c in range(1, 7)] + BOUNDARY
    subs = [dict(lower, reduce={"boundary": b_low, "n_modes": 20, "damping": 0.05}),
            dict(upper, damping={"path": "upper/C.npz"}, reduce={"boundary": BOUNDARY, "n_modes": 20})]
    frf = {"frequencies": {"start": 20.0, "stop": 400.0, "count": 40}, "damping": {"viscous": True},
           "method": "direct", "excitation": [{"dof": [1, 2], "amplitude": 1.0}],
           "outputs": [{"name": n, "interface_force": {"substructure": n, "component": 2}} for n in ("lower", "upper")]}
    res = run_spec(folder, eigen_spec(subs, cases=CASES[:1], frf=frf))
    o = res["cases"][0]["frf"]["outputs"]
    z = [np.array(c["real"]) + 1j * np.array(c["imag"]) for c in o]
    np.testing.assert_allclose(z[0] + z[1], 1.0, atol=1e-8)
    assert o[1]["quantity"] == "acceleration+displacement+velocity" and np.abs(z[1]).max() > 0.1
    undamped = [dict(lower, reduce={"boundary": b_low, "n_modes": 20}), dict(upper, reduce={"boundary": BOUNDARY,
                                                                                            "n_modes": 20})]
    ru = run_spec(folder, eigen_spec(undamped, cases=CASES[:1], frf=dict(frf, damping={"structural": 0.0})))
    zu = np.array(ru["cases"][0]["frf"]["outputs"][1]["magnitude"])
    assert np.abs(np.abs(z[1]) - zu).max() > 1e-2 * zu.max()
    with pytest.raises(ValueError, match="frf.damping.viscous"):
        parse_spec(eigen_spec(subs, cases=CASES[:1], frf=dict(frf, damping={"modal": 0.01})))


def test_a_received_cb_model_with_its_dtm_recovers_inside(beams):
    """A reduce job's stored CB model with dtm + dtm_dofs (form cb) recovers an interior DOF like the in-job
    reduction."""
    folder, _, lower, upper = beams
    red = {"boundary": BOUNDARY + [[TIP, 2]], "n_modes": 10}
    raw = run_spec(folder, {"type": "reduce", "name": "upper_d", "substructures": [dict(upper, reduce=red)]},
                   "red_d.json", output_dir=folder / "upper_d.cb")
    stored = finish_stored(raw, {k: {"path": str(__import__("pathlib").Path(p).relative_to(folder))}
                                 for k, p in raw["files"].items()})
    sub = dict(stored["substructure_spec"], name="upper")
    assert "dtm" in sub and "dtm_dofs" in sub
    frf = {"frequencies": {"start": 2.0, "stop": 60.0, "count": 20}, "damping": {"structural": 0.02},
           "method": "direct", "excitation": [{"dof": [TIP, 2], "amplitude": 1.0}],
           "outputs": [{"name": "mid", "substructure_dof": {"substructure": "upper", "dof": [19, 2]}}]}
    got = run_spec(folder, eigen_spec([lower, sub], cases=CASES[:1], frf=frf))
    ref = run_spec(folder, eigen_spec([lower, dict(upper, reduce=red)], cases=CASES[:1], frf=frf))
    np.testing.assert_allclose(got["cases"][0]["frf"]["outputs"][0]["magnitude"],
                               ref["cases"][0]["frf"]["outputs"][0]["magnitude"], rtol=1e-9)

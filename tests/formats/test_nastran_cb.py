"""Nastran EXTSEOUT CB models (pyyeti's nas2cam_extseout): bulk-data reader, model checks, frequencies
against the Nastran output files, rigid-body mass against Nastran's weight check, assembly of two CB models
against Nastran's system modes."""
import os

import numpy as np
import pytest

from freefree.assembly import assemble
from freefree.errors import InputError
from freefree.formats.nastran import extseout_dofs, parse_real, read_bulk, read_cards, read_extseout_cb
from freefree.modelcheck import check_cb, free_free_frequencies

pyyeti = pytest.importorskip("pyyeti")
DATA = os.path.join(os.path.dirname(pyyeti.__file__), "tests", "nas2cam_extseout")


def path(name):
    return os.path.join(DATA, name)


def model(stem, basic=True):
    return read_extseout_cb(path(stem + ".op4"), [path(stem + ".asm"), path(stem + ".pch")], basic=basic)


# ---- .out parsing (tests only) ------------------------------------------------------------------
def eigen_tables(out_file):
    """[(title line, cycles array)] of every REAL EIGENVALUES table in a Nastran .out/.f06."""
    lines = open(out_file, encoding="utf-8", errors="replace").read().splitlines()
    tables = []
    k = 0
    while k < len(lines):
        if "R E A L   E I G E N V A L U E S" in lines[k]:
            title = lines[k + 1].strip() if "AUGMENTATION" in lines[k + 1] else ""
            rows = []
            j = k + 1
            while j < len(lines) and not lines[j].startswith("1"):   # "1" in column 1: next page
                parts = lines[j].split()
                if len(parts) == 7 and parts[0].isdigit() and parts[1].isdigit():
                    rows.append(float(parts[4]))
                j += 1
            if rows:
                tables.append((title, np.array(rows)))
            k = j
        k += 1
    return tables


def weight_check_mo(out_file):
    """The first MO matrix (rigid-body mass about the reference point, g-set) of the weight check."""
    lines = open(out_file, encoding="utf-8", errors="replace").read().splitlines()
    k = next(i for i, line in enumerate(lines) if "O U T P U T   F R O M   W E I G H T   C H E C K" in line)
    k = next(i for i in range(k, len(lines)) if lines[i].strip() == "M O")
    rows = [[float(v) for v in lines[k + 1 + r].replace("*", " ").split()] for r in range(6)]
    return np.array(rows)


def hz(lam):
    return np.sign(lam) * np.sqrt(np.abs(lam)) / (2 * np.pi)


# ---- the bulk data reader -----------------------------------------------------------------------
def test_reader_handles_free_small_and_large_fields(tmp_path):
    f = tmp_path / "x.pch"
    f.write_text(
        "$ comment\n"
        "GRID           1       0      1.    2.-1  3.0D+0\n"
        "grid,2,,4.,5.,6.,7\n"
        "GRID*                  3               7 0.100000000E+01 0.000000000E+00\n"
        "*        0.000000000E+00               0\n"
        "CORD2R         7       0      0.      0.      0.      0.      1.      0.\n"
        "              0.      0.      1.\n"
        "SPOINT       101    THRU     104\n"
        "EXTRN          1     123       2  123456       3       1     101       0\n"
        "            102       0\n"
        "QSET1          0     101    THRU     104\n")
    cards = read_cards(f)
    assert [c.name for c in cards] == ["GRID", "GRID", "GRID", "CORD2R", "SPOINT", "EXTRN", "QSET1"]
    bd = read_bulk([f])
    np.testing.assert_allclose(bd.position(1), [1.0, 0.2, 3.0])
    # CORD2R 7: z along basic y, x along basic z, so y along basic x
    np.testing.assert_allclose(bd.coord(7).axes, [[0, 1, 0], [0, 0, 1], [1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(bd.position(3), [0.0, 0.0, 1.0])      # x = 1 in CP 7 is basic z = 1
    assert bd.spoints == {101, 102, 103, 104}
    dofs = extseout_dofs(bd)
    assert dofs.ids.tolist() == [1, 1, 1, 2, 2, 2, 2, 2, 2, 3, 101, 102, 103, 104]
    assert dofs.components.tolist() == [1, 2, 3, 1, 2, 3, 4, 5, 6, 1, 0, 0, 0, 0]
    R = dofs.to_basic().toarray()
    # grid 2 is displaced in CD 7: u_basic = axes u_cd for its translations and rotations
    np.testing.assert_allclose(R[3:6, 3:6], bd.coord(7).axes)
    np.testing.assert_allclose(R[6:9, 6:9], bd.coord(7).axes)
    assert parse_real("6.894+7") == pytest.approx(6.894e7) and parse_real("-1.5-3") == pytest.approx(-1.5e-3)
    with pytest.raises(InputError, match="the a-set has 14 DOF"):
        extseout_dofs(bd, n_expected=15)


def test_element_cards_become_the_drawing(tmp_path):
    f = tmp_path / "e.blk"
    f.write_text(
        "CBAR,10,1,1,2,0.,1.,0.\n"
        "CQUAD4        20       2       2       3       4       5\n"
        "CTRIA3,21,2,3,4,6\n"
        "CELAS2,30,1.+6,5,1,,\n"                         # a grounded spring: no line
        "CELAS1,31,7,5,1,6,1\n"
        "RBE2,40,1,123456,7,8,THRU,9,1.-6\n")
    bd = read_bulk([f])
    assert bd.elements == [[1, 2], [2, 3, 4, 5], [3, 4, 6], [5, 6], [1, 7], [1, 8], [1, 9]]
    assert bd.drawing().edges().tolist() == [[1, 2], [1, 7], [1, 8], [1, 9], [2, 3], [2, 5], [3, 4], [3, 6],
                                             [4, 5], [4, 6], [5, 6]]
    assert read_bulk([path("inboard.asm"), path("inboard.pch")]).drawing() is None   # EXTSEOUT: grids only


def test_reader_errors_name_the_card(tmp_path):
    f = tmp_path / "bad.asm"
    f.write_text("GRID           1       0     abc      0.      0.\n")
    with pytest.raises(InputError, match=r"bad.asm line 1 \(GRID\): cannot read 'abc'"):
        read_bulk([f])
    g = tmp_path / "nocd.pch"
    g.write_text("GRID           1       0      0.      0.      0.       9\nEXTRN          1  123456\n")
    with pytest.raises(InputError, match="coordinate system 9 is not defined"):
        extseout_dofs(read_bulk([g])).to_basic()


def test_cylindrical_and_spherical_systems(tmp_path):
    """CORD2C 5 (standard axes, origin (0, 0, 1)) and CORD2S 6 (origin 0, z along basic x): positions from
    (r, theta, z) and (r, theta, phi) and displacement directions e_r, e_theta, e_z / e_r, e_theta, e_phi at
    the grid; CORD2R 8 given in cylindrical RID 5 (points in r, theta, z)."""
    f = tmp_path / "c.pch"
    f.write_text(
        "CORD2C         5       0      0.      0.      1.      0.      0.      2.\n"
        "              1.      0.      1.\n"
        "CORD2S         6       0      0.      0.      0.      1.      0.      0.\n"
        "              0.      1.      0.\n"
        "CORD2R         8       5      1.     90.      0.      1.     90.      1.\n"
        "              2.     90.      0.\n"
        "GRID,1,5,2.,90.,3.,5\n"
        "GRID,2,6,2.,90.,90.,6\n"
        "GRID,3,8,1.,0.,0.,8\n")
    bd = read_bulk([f])
    np.testing.assert_allclose(bd.position(1), [0.0, 2.0, 4.0], atol=1e-12)       # r = 2 at 90 deg, z = 3 + 1
    np.testing.assert_allclose(bd.displacement_axes(1), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    # CORD2S 6: e3 = basic x, e1 = basic y, e2 = basic z; theta = 90, phi = 90 -> local (0, 2, 0) = basic z 2
    np.testing.assert_allclose(bd.position(2), [0.0, 0.0, 2.0], atol=1e-12)
    # at local (0, r, 0): e_r = local y = basic z, e_theta = -local z = -basic x, e_phi = -local x = -basic y
    np.testing.assert_allclose(bd.displacement_axes(2), [[0, -1, 0], [0, 0, -1], [1, 0, 0]], atol=1e-12)
    # CORD2R 8: A = (0, 1, 1), B = (0, 1, 2), C = (0, 2, 1) in basic: x along basic y, z along basic z
    np.testing.assert_allclose(bd.coord(8).origin, [0.0, 1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(bd.position(3), [0.0, 2.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(bd.displacement_axes(3), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    for gid in (1, 2, 3):                                           # orthonormal, right-handed
        Q = bd.displacement_axes(gid)
        np.testing.assert_allclose(Q.T @ Q, np.eye(3), atol=1e-12)
        assert np.linalg.det(Q) == pytest.approx(1.0)


def test_a_nastran_cb_model_in_a_cylindrical_cd_frame_passes_the_checks(tmp_path):
    """Re-express the inboard model's boundary DOF in a cylindrical CD frame (u_cyl = Q' u_basic per grid)
    and write the bulk data with CORD2C: read back and rotated to basic, it equals the original and passes."""
    from freefree.cb import CBModel
    cb, dofs = model("inboard")
    gids = sorted(set(cb.boundary.grid.tolist()))
    lines = ["CORD2C         9       0      0.      0.      0.      0.      0.      1.",
             "              1.      0.      0."]
    for g in gids:
        lines.append(f"GRID,{g},0,{','.join(repr(float(v)) for v in cb.boundary.grid_position(g))},9")
    ids, comps = dofs.ids[dofs.physical_rows], dofs.components[dofs.physical_rows]
    q_ids = dofs.ids[dofs.modal_rows]
    ext = [f"{g},{''.join(str(c) for c in comps[ids == g])}" for g in gids] + [f"{q},0" for q in q_ids]
    lines.append("SPOINT," + ",".join(str(q) for q in q_ids))
    lines.append("EXTRN," + ",".join(ext))
    bulk = tmp_path / "cyl.pch"
    bulk.write_text("\n".join(lines) + "\n")
    # the frame by hand: at grid p (axis basic z, through the origin) e_r = (x, y, 0)/r, e_theta = (-y, x, 0)/r
    Rh = np.eye(cb.size)
    for g in gids:
        x, y, _ = cb.boundary.grid_position(g)
        r = np.hypot(x, y)
        Q = np.array([[x / r, -y / r, 0.0], [y / r, x / r, 0.0], [0.0, 0.0, 1.0]])
        rows = np.flatnonzero(cb.boundary.grid == g)
        for triple in (rows[cb.boundary.component[rows] <= 3], rows[cb.boundary.component[rows] > 3]):
            if triple.size:
                assert triple.size == 3, "the inboard model has full translation/rotation triples"
                Rh[np.ix_(triple, triple)] = Q
    K_cd, M_cd = Rh.T @ cb.K @ Rh, Rh.T @ cb.M @ Rh              # the model as written in CD 9
    assert np.abs(K_cd - cb.K).max() > 1e-3 * np.abs(cb.K).max()       # the frame matters
    dcyl = extseout_dofs(read_bulk([bulk]), n_expected=cb.size)
    R = dcyl.to_basic().toarray()                     # the reader's u_basic = R u_cd
    K_back, M_back = R @ K_cd @ R.T, R @ M_cd @ R.T
    np.testing.assert_allclose(K_back, cb.K, atol=1e-9 * np.abs(cb.K).max())
    np.testing.assert_allclose(M_back, cb.M, atol=1e-9 * np.abs(cb.M).max())
    back = CBModel(K=K_back, M=M_back, boundary=dcyl.boundary, n_modes=cb.n_modes, n_residual=0,
                   eigenvalues=np.diag(K_back)[cb.n_boundary:].copy())
    assert check_cb(back)["ok"]


# ---- the Nastran-written CB models --------------------------------------------------------------
@pytest.mark.parametrize("stem, n_b, n_q", [("inboard", 24, 8), ("outboard", 24, 22),
                                            ("reduced_bset_notall6", 19, 10)])
def test_nastran_cb_models_read_and_pass_the_checks(stem, n_b, n_q):
    cb, dofs = model(stem)
    assert (cb.n_boundary, cb.n_q) == (n_b, n_q)
    r = check_cb(cb)
    assert r["ok"], r["messages"]
    assert r["cb_form"]["modal_mass_error"] < 1e-6
    assert r["free_free"]["n_rigid_expected"] == 6
    assert r["free_free"]["max_rigid_frequency_hz"] < 1e-4
    frac = r["modal_effective_mass"]["total_fraction"]
    assert all(0.0 <= v <= 1.0 + 1e-9 for v in frac.values())


@pytest.mark.parametrize("stem", ["inboard", "outboard"])
def test_fixed_interface_frequencies_match_the_nastran_output(stem):
    cb, _ = model(stem)
    tables = eigen_tables(path(stem + ".out"))
    after = [t for title, t in tables if "AFTER AUGMENTATION" in title]
    assert after, "no table after augmentation of residual vectors"
    expected = after[0][:cb.n_q]               # the q-set holds the first n_q modes and residual vectors
    np.testing.assert_allclose(cb.frequencies_hz, expected, rtol=2e-6)
    # same from an eigen solve of the CB model with its boundary fixed
    lam = np.linalg.eigvalsh(np.linalg.solve(cb.M[cb.n_boundary:, cb.n_boundary:],
                                             cb.K[cb.n_boundary:, cb.n_boundary:]))
    np.testing.assert_allclose(np.sort(hz(lam)), expected, rtol=2e-6)


@pytest.mark.parametrize("stem", ["inboard", "outboard"])
def test_rigid_body_mass_matches_the_nastran_weight_check(stem):
    cb, _ = model(stem)
    r = check_cb(cb, point=(0.0, 0.0, 0.0))
    mo = weight_check_mo(path(stem + ".out"))
    got = np.array(r["rigid_body_mass"]["matrix"])
    np.testing.assert_allclose(got, mo, rtol=1e-5, atol=1e-5 * np.abs(mo).max())


def test_cd_frames_matter_for_the_geometric_checks():
    """Grid 11 is displaced in CORD2R 10: left in CD, the geometric rigid-body vectors are wrong there
    and the grounding check flags the model; rotated to basic it passes."""
    cb_cd, dofs = model("inboard", basic=False)
    assert dofs.boundary_cd[11] == 10
    r = check_cb(cb_cd)
    assert not r["grounding"]["ok"] and "grid 11" in " ".join(r["messages"])
    cb, _ = model("inboard")
    assert check_cb(cb)["grounding"]["ok"]


def test_assembled_nastran_cb_models_reproduce_the_system_modes():
    """assemble.dat joins outboard (SE 101) and inboard (SE 102) at grids 3, 11, 19, 27; assemble.out
    lists the free-free system modes. Both models keep grid 11 in CD 10, so they are joined as written
    and also after rotation to basic."""
    expected = eigen_tables(path("assemble.out"))[0][1]
    for basic in (False, True):
        out_cb, _ = model("outboard", basic=basic)
        in_cb, _ = model("inboard", basic=basic)
        asm = assemble([("outboard", out_cb), ("inboard", in_cb)])
        assert asm.K.shape == (24 + 22 + 8,) * 2
        f = hz(free_free_frequencies(asm.K.toarray(), asm.M.toarray()))
        assert np.all(np.abs(f[:6]) < 1e-4) and np.all(np.abs(expected[:6]) < 1e-4)
        np.testing.assert_allclose(f[6:expected.size], expected[6:], rtol=5e-6)


def test_cli_converts_a_nastran_cb_model_that_a_job_then_assembles(tmp_path, capsys):
    """freefree nastran-cb writes the inboard and outboard models as files; a substructure job assembles them
    (form cb) and reproduces the free-free system modes of assemble.out."""
    import json

    from cli.main import main
    from schemas.spec import parse_spec_json
    from jobs.inputs import local_resolver
    from jobs.runners import run_job
    entries = []
    for stem in ("outboard", "inboard"):
        assert main(["nastran-cb", path(stem + ".op4"), path(stem + ".asm"), path(stem + ".pch"),
                     "-o", str(tmp_path / stem)]) == 0
        rep = json.loads((tmp_path / stem / "substructure.json").read_text())
        assert rep["check"]["ok"], rep["check"]["messages"]
        entries.append(rep["substructure_spec"])
    assert "checks ok" in capsys.readouterr().out
    expected = eigen_tables(path("assemble.out"))[0][1]
    cb_out, _ = model("outboard")
    grid = int(cb_out.boundary.grid[0])
    spec = {"substructures": entries, "erd": {"point": [0, 0, 0], "cset": [[grid, c] for c in range(1, 7)]},
            "eigen": {"n_modes": int(expected.size), "method": "dense"}, "cases": [{"name": "free", "control": False}]}
    p = tmp_path / "system.json"
    p.write_text(json.dumps(spec))
    result = run_job(parse_spec_json(p.read_text()), local_resolver(tmp_path))
    f = np.array([m["frequency_hz"] for m in result["cases"][0]["modes"]])
    assert result["cases"][0]["max_rigid_frequency_hz"] < 1e-3
    np.testing.assert_allclose(f[6:], expected[6:], rtol=5e-6)

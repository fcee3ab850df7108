"""Mode shapes at every grid (freefree.shapes) against the shapes at named DOF (eigen.shape_dofs, the
same xbar = T q evaluated DOF by DOF), the paper's box-tank pictures as numbers, and the download format."""
import numpy as np
import pytest

from freefree.analysis import CaseSpec, EigenSettings, analyse_case, prepare
from freefree.builders.box_tank import flexible_box_tank, rigid_box_tank
from freefree.shapes import decode, encode, even_grids, mode_shapes


def _shapes(em, res, **kw):
    return mode_shapes(res.solution.vectors, em.X, em.m_rows, em.model.dofs, kw.pop("n", 8),
                       fluid_set=em.model.fluid_set, **{"max_grids": 10 ** 6, **kw})


@pytest.fixture(scope="module")
def flexible():
    tank = flexible_box_tank(n=4)
    em = prepare(tank.model, tank.erd)
    dofs = em.model.dofs
    structural = [(int(g), int(c)) for g, c in zip(dofs.grid, dofs.component)
                  if (int(g), int(c)) not in set(map(tuple, tank.model.fluid_set))]
    named = structural[::37][:20]
    res = analyse_case(em, CaseSpec("c", [], True), EigenSettings(n_modes=10, shape_dofs=named))
    return em, res, named


def test_every_grid_shapes_equal_the_named_dof_shapes(flexible):
    em, res, named = flexible
    s = _shapes(em, res, n=10)
    values = np.array(res["mode_shapes"]["values"])            # modes x named DOF
    for row, (g, c) in enumerate(named):
        i, j = int(np.flatnonzero(s.grids == g)[0]), s.components.index(c)
        np.testing.assert_allclose(s.values[:, i, j], values[:, row], rtol=1e-5, atol=1e-6 * np.abs(values).max())
    assert s.values.dtype == np.float32 and s.values.shape == (10, s.grids.size, len(s.components))
    assert s.components == [1, 2, 3, 4, 5, 6] and s.surface.size == len(em.model.fluid_set)


def test_decimation_keeps_the_values_of_the_grids_it_keeps(flexible):
    em, res, _ = flexible
    full, few = _shapes(em, res), _shapes(em, res, max_grids=40)
    assert few.grids.size <= 40 < full.grids.size and few.n_grids_model == full.grids.size
    idx = np.searchsorted(full.grids, few.grids)
    np.testing.assert_array_equal(full.values[:, idx], few.values)
    # spread over the model: every side of the box keeps grids (the points span the box in x, y and z)
    assert np.all(np.ptp(few.xyz, axis=0) >= 0.8 * np.ptp(full.xyz, axis=0))


def test_even_grids_covers_the_cloud():
    rng = np.random.default_rng(3)
    xyz = rng.random((20000, 3)) * [4.0, 2.0, 1.0]
    keep = even_grids(xyz, 500)
    assert 250 <= keep.size <= 500 and np.all(np.diff(keep) > 0)
    # every point is near a kept one: within a few cell sizes of (volume / kept)^(1/3)
    h = (8.0 / keep.size) ** (1 / 3)
    from scipy.spatial import cKDTree
    d, _ = cKDTree(xyz[keep]).query(xyz)
    assert d.max() < 2.0 * h


@pytest.mark.parametrize("builder", [rigid_box_tank, flexible_box_tank])
def test_controlled_rotation_keeps_the_free_surface_level_the_pendulum_tilts_it(builder):
    """The paper's picture: with control, the rigid rotation of the tank leaves the liquid's surface level
    (its slope, fitted to the free-surface heights, is zero to round-off); without control the rotation is
    the unstable pendulum mode, whose surface tilts by about the rotation itself."""
    tank = builder(n=4)
    em = prepare(tank.model, tank.erd)
    out = {}
    for control in (False, True):
        res = analyse_case(em, CaseSpec("c", [], control), EigenSettings(n_modes=8))
        s = _shapes(em, res)
        A = np.c_[np.ones(s.surface.size), s.surface_xyz[:, :2]]
        rot = [s.components.index(c) for c in (4, 5)]
        for k, m in enumerate(res["modes"]):
            slope = np.linalg.lstsq(A, s.surface_heights[k].astype(float), rcond=None)[0][1:]
            theta = float(np.nanmax(np.abs(s.values[k][:, rot])))
            out.setdefault((control, m["type"]), []).append((np.hypot(*slope), theta))
    level = [slope / theta for slope, theta in out[(True, "rigid")] if theta > 1e-3]
    assert len(level) >= 2 and max(level) < 1e-5, out[(True, "rigid")]
    tilted = [slope / theta for slope, theta in out[(False, "unstable")]]
    assert len(tilted) == 2 and min(tilted) > 0.3, tilted


def test_the_download_round_trips_with_nan_for_missing_components():
    values = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    values[0, 1, 2] = np.nan
    blob = encode({"case": "c", "modes": [{"mode": 1}, {"mode": 2}]}, values)
    header, back = decode(blob)
    assert blob[:8] == b"FFSHAPE1" and (len(blob) - values.nbytes) % 8 == 0
    assert header["case"] == "c" and header["shape"] == [2, 3, 4] and header["dtype"] == "float32"
    np.testing.assert_array_equal(back, values)
    with pytest.raises(ValueError, match="not a freefree mode-shape file"):
        decode(b"PK" + blob)

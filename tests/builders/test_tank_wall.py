"""The prestress of a cylindrical tank wall at n g: membrane resultants of the free-free static solve against
the section cut (weight of the wall above, hoop p r), its pendulum term, and the ullage pressure's K^g + K^cor."""
import numpy as np
import pytest

from freefree.builders.shell_kg import quad_geometry, resultants_in_basic
from freefree.builders.tank_wall import cylinder_wall, hydrostatic_pressure, tank_wall_prestress
from freefree.erd import rigid_body_vectors
from freefree.errors import InputError

E, NU, RHO = 7.0e10, 0.3, 2700.0
R, H, T_WALL, NT = 1.5, 6.0, 0.004, 24
A = 4.5 * 9.81                       # n g
RHO_L, FILL, P0 = 1141.0, 4.8, 2.0e5
DZ = 0.24                            # 25 rows; the fill height is the level 20


@pytest.fixture(scope="module")
def tank():
    wall = cylinder_wall(R, np.linspace(0.0, H, 26), NT, E=E, nu=NU, t=T_WALL, rho=RHO)
    model = wall.model()
    wet = tank_wall_prestress(wall, acceleration=A, liquid_density=RHO_L, fill_height=FILL, ullage_pressure=P0,
                              model=model)
    dry = tank_wall_prestress(wall, acceleration=A, model=model)
    return wall, wet, dry


def test_axial_resultant_is_the_weight_of_the_wall_above_at_n_g(tank):
    """N_zz(z) = -n g rho t (H - z): the wall above z (mass rho t (H - z) per length of circumference) at n g,
    carried down to the thrust at the bottom ring; the liquid's pressure adds nothing to it."""
    wall, wet, dry = tank
    zc = wall.nodes[wall.quads, 2].mean(axis=1)
    exact = -A * RHO * T_WALL * (H - zc)
    for case in (wet, dry):
        Nzz = resultants_in_basic(wall, case.dead.resultants)[:, :, 2, 2].mean(axis=1)     # quads' centres
        np.testing.assert_allclose(Nzz, exact, rtol=1e-8)                                  # measured 5e-10
        np.testing.assert_allclose(case.dead.resultants.mean(axis=1)[:, 1], exact, rtol=1e-8)   # local N_yy


def test_hoop_resultant_is_p_r_of_the_hydrostatic_pressure(tank):
    """N_tt = p r with p = rho_l n g (h_fill - z) below the fill, r = R cos(pi / n) the facets' distance from
    the axis (exact for the polygon; R itself would be 0.86 % off). Within 1e-4 of p_max r away from the free
    edges and the fill line; the bending at the bottom edge and at the fill line's kink of p (faceted wall with
    drilling springs) leaves up to 0.5 % of p_max r in the rows next to them."""
    wall, wet, _ = tank
    zc = wall.nodes[wall.quads, 2].mean(axis=1)
    row = np.round(zc / DZ - 0.5).astype(int)
    r = R * np.cos(np.pi / NT)
    p = RHO_L * A * np.maximum(0.0, FILL - zc)
    np.testing.assert_allclose(hydrostatic_pressure(quad_geometry(wall.nodes, wall.quads), RHO_L, A, FILL).mean(1),
                               p, rtol=1e-12)
    err = (wet.dead.resultants.mean(axis=1)[:, 0] - p * r) / (RHO_L * A * FILL * r)
    assert np.abs(err[(row >= 2) & (row <= 17)]).max() < 2e-4                     # measured 8.5e-5
    assert np.abs(err[row >= 21]).max() < 1e-3                                    # dry, above: 3.3e-4
    assert np.abs(err).max() < 0.01                                               # bottom row: 0.51 %
    assert np.abs(wet.dead.resultants.mean(axis=1)[:, 2]).max() < 1e-6 * RHO_L * A * FILL * r   # no shear


def test_the_dead_load_pendulum_term_of_the_wall(tank):
    """X' K^g_dead X about a lateral axis (thrust ring at z = 0): the wall's weight gives -m a H / 2 = -m a h
    (h its c.g. height above the thrust, as the beam builders' alpha = -int N dz); the hydrostatic hoop tension
    adds + (perimeter / 2) r int p dz = + m_l a h_fill / 2 (m_l the liquid in the polygon; twice that about
    the axis, where the hoop tension works on the whole circumference): the work of the
    wall pressure in the rigid rotation, the term the liquid's ERD-form stiffness stands for
    (freefree.fluids.merge(..., erd_point=)), so the two are not to be added together."""
    wall, wet, dry = tank
    X = rigid_body_vectors(wet.model.dofs, (0.0, 0.0, 0.0)).toarray()
    m_wall = (X.T @ wet.model.mass @ X)[0, 0]
    area = NT / 2 * R ** 2 * np.sin(2 * np.pi / NT)
    m_liq = RHO_L * area * FILL
    for case, m_l in ((dry, 0.0), (wet, m_liq)):
        Krr = X.T @ case.model.geometric_stiffness["dead"] @ X
        assert Krr[3, 3] == pytest.approx(-m_wall * A * H / 2 + m_l * A * FILL / 2, rel=1e-10)   # measured 5e-14
        assert Krr[4, 4] == pytest.approx(Krr[3, 3], rel=1e-10)
        assert Krr[5, 5] == pytest.approx(m_l * A * FILL, rel=1e-10, abs=1e-9 * m_wall * A * H)  # about the axis
        assert np.abs(case.model.geometric_stiffness["dead"] @ X[:, :3]).max() < 1e-9 * abs(Krr[3, 3])


def test_ullage_pressure_follower_case_of_the_wall(tank):
    """K^g_follower from p0 (hoop p0 r) with K^cor: no residual in any rigid motion; K^cor of the open wall is
    not symmetric; the model carries both prestress cases."""
    wall, wet, dry = tank
    np.testing.assert_allclose(wet.follower.resultants[..., 0], P0 * R * np.cos(np.pi / NT), rtol=1e-8)
    KG, Kc = wet.model.geometric_stiffness["follower"], wet.model.follower_correction
    X = rigid_body_vectors(wet.model.dofs, (0.3, -0.2, 2.0)).toarray()
    assert np.abs((KG + Kc) @ X).max() < 1e-10 * np.abs(KG @ X).max()
    assert abs(Kc - Kc.T).max() > 0.5 * abs(Kc).max()
    assert sorted(wet.model.geometric_stiffness) == ["dead", "follower"]
    assert dry.model.geometric_stiffness["follower"].nnz == 0 and dry.model.follower_correction.nnz == 0


def test_bad_tank_inputs_are_named():
    wall = cylinder_wall(1.0, [0.0, 1.0], 8, E=E, nu=NU, t=0.002, rho=RHO)
    with pytest.raises(InputError, match="fill_height"):
        tank_wall_prestress(wall, acceleration=10.0, liquid_density=1000.0)
    with pytest.raises(InputError, match="acceleration"):
        tank_wall_prestress(wall, acceleration=-1.0)
    with pytest.raises(InputError, match="n_theta"):
        cylinder_wall(1.0, [0.0, 1.0], 2, E=E, nu=NU, t=0.002, rho=RHO)
    with pytest.raises(InputError, match="z_levels"):
        cylinder_wall(1.0, [1.0, 0.0], 8, E=E, nu=NU, t=0.002, rho=RHO)

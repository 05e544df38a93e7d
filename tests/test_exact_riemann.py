"""Exact Riemann solver against published values (validation.md; Toro 2009, Table 4.2 / 4.3)."""

import numpy as np
import pytest

from pesph.exact.riemann import solve_riemann


def test_sod_gamma_5_3_matches_validation_md():
    sol = solve_riemann(1.0, 0.0, 1.0, 0.125, 0.0, 0.1, gamma=5.0 / 3.0)
    assert sol.p_star == pytest.approx(0.29395, abs=1e-5)
    assert sol.v_star == pytest.approx(0.84119, abs=1e-5)
    assert sol.rho_star_l == pytest.approx(0.47969, abs=1e-5)
    assert sol.rho_star_r == pytest.approx(0.22981, abs=1e-5)
    assert sol.shock_speed_right == pytest.approx(1.8445, abs=1e-4)
    assert not sol.left_shock and sol.right_shock


def test_sod_gamma_1_4_matches_toro():
    # Toro (2009) Table 4.3, test 1 (Sod): p* = 0.30313, u* = 0.92745,
    # rho*L = 0.42632, rho*R = 0.26557.
    sol = solve_riemann(1.0, 0.0, 1.0, 0.125, 0.0, 0.1, gamma=1.4)
    assert sol.p_star == pytest.approx(0.30313, abs=1e-5)
    assert sol.v_star == pytest.approx(0.92745, abs=1e-5)
    assert sol.rho_star_l == pytest.approx(0.42632, abs=1e-5)
    assert sol.rho_star_r == pytest.approx(0.26557, abs=1e-5)


@pytest.mark.parametrize(
    "state, p_star, u_star, p_tol",
    [
        # Toro Table 4.3 tests 2-5 (gamma = 1.4): 123 problem, left/right blast, shock collision.
        # Tolerance: half a unit in the last published digit of p*.
        ((1.0, -2.0, 0.4, 1.0, 2.0, 0.4), 0.00189, 0.0, 5e-6),
        ((1.0, 0.0, 1000.0, 1.0, 0.0, 0.01), 460.894, 19.5975, 5e-4),
        ((1.0, 0.0, 0.01, 1.0, 0.0, 100.0), 46.0950, -6.19633, 5e-5),
        # (test 5: its input states are themselves rounded tests-3/4 star states, so allow 1e-2)
        ((5.99924, 19.5975, 460.894, 5.99242, -6.19633, 46.0950), 1691.64, 8.68975, 1e-2),
    ],
)
def test_toro_tests_2_to_5(state, p_star, u_star, p_tol):
    sol = solve_riemann(*state, gamma=1.4)
    assert sol.p_star == pytest.approx(p_star, abs=p_tol)
    assert sol.v_star == pytest.approx(u_star, abs=1e-4 * max(1.0, abs(u_star)))


def test_profile_structure_and_conservation():
    """Sampled Sod profile: far states untouched, plateaus equal the star states, and the
    integrals of mass, momentum and energy over a closed interval are conserved."""
    g = 5.0 / 3.0
    sol = solve_riemann(1.0, 0.0, 1.0, 0.125, 0.0, 0.1, gamma=g)
    x = np.linspace(-1.0, 1.0, 400001)
    t = 0.2
    prof = sol(x, t)
    assert prof["rho"][0] == 1.0 and prof["rho"][-1] == 0.125
    mid = (x > 0.0) & (x < sol.v_star * t - 1e-3)
    assert np.allclose(prof["rho"][mid], sol.rho_star_l)
    assert np.allclose(prof["P"][mid], sol.p_star)
    right = (x > sol.v_star * t + 1e-3) & (x < sol.shock_speed_right * t - 1e-3)
    assert np.allclose(prof["rho"][right], sol.rho_star_r)
    init = sol(x, 0.0)
    dx = x[1] - x[0]

    def totals(p):
        e = p["rho"] * (0.5 * p["v"] ** 2 + p["u"])
        return np.array([np.sum(p["rho"]), np.sum(p["rho"] * p["v"]), np.sum(e)]) * dx

    # Momentum grows by the pressure difference across the ends: (P_L - P_R) t.
    expected = totals(init) + np.array([0.0, (1.0 - 0.1) * t, 0.0])
    assert np.allclose(totals(prof), expected, atol=2e-5)


def test_rarefaction_fan_is_continuous_and_isentropic():
    g = 1.4
    sol = solve_riemann(1.0, 0.0, 1.0, 0.125, 0.0, 0.1, gamma=g)
    speeds = sol.wave_speeds()
    s = np.linspace(speeds["left_fan_head"], speeds["left_fan_tail"], 101)
    rho, v, p = sol.sample(s)
    assert rho[0] == pytest.approx(1.0) and rho[-1] == pytest.approx(sol.rho_star_l, rel=1e-10)
    assert np.allclose(p / rho**g, 1.0)  # entropy of the left state
    assert np.all(np.diff(v) > 0)


def test_vacuum_and_bad_input_raise():
    with pytest.raises(ValueError):
        solve_riemann(1.0, -10.0, 0.4, 1.0, 10.0, 0.4, gamma=1.4)
    with pytest.raises(ValueError):
        solve_riemann(-1.0, 0.0, 1.0, 1.0, 0.0, 1.0)


def test_mirror_symmetry():
    a = solve_riemann(1.0, 0.0, 1.0, 0.125, 0.0, 0.1)
    b = solve_riemann(0.125, 0.0, 0.1, 1.0, 0.0, 1.0)
    x = np.linspace(-0.5, 0.5, 101)
    pa, pb = a(x, 0.2), b(-x, 0.2)
    assert np.allclose(pa["rho"], pb["rho"]) and np.allclose(pa["v"], -pb["v"])

"""Implicit (backward Euler) thermal-energy update: bookkeeping, stability, floor, edges."""

import numpy as np
import pytest

from pesph.cooling import CoolingConfig, CoolingInputError, CoolingModel

Z = 0.3 * 0.0129


@pytest.fixture(scope="module")
def model():
    return CoolingModel(CoolingConfig(uvb="hm12", metals="photoionised", cooling_timestep=0.1))


@pytest.fixture(scope="module")
def particles():
    rng = np.random.default_rng(7)
    n = 20000
    rho = 10 ** rng.uniform(-30, -22, n)
    u = 10 ** rng.uniform(11, 15.5, n)
    return u, rho


@pytest.mark.parametrize("dt", [1e10, 3e13, 3e16])
def test_energy_bookkeeping(model, particles, dt):
    """Energy radiated (dt x net cooling at the end state) equals the drop in thermal energy."""
    u, rho = particles
    z = 2.0
    u_new, radiated = model.update_energy(u, rho, dt, z, Z, return_radiated=True)
    np.testing.assert_allclose(radiated, u - u_new, rtol=0, atol=0)
    lam = model.net_cooling_rate(u_new, rho, z, Z)
    floor = model.u_floor(rho, z)
    free = u_new > floor * (1 + 1e-9)
    resid = np.abs(u - u_new - dt * lam)[free] / u[free]
    # the residual is limited by conditioning, not by the solver: rounding u to the grid
    # coordinate (log10) perturbs g by ~ eps (1 + dt dLambda/du) u, which reaches 1e-8 for
    # near-equilibrium gas with dt >> t_cool
    assert resid.max() < 1e-7
    # total energy: sum of radiated energy equals the change of total thermal energy
    assert np.sum(u - u_new) == pytest.approx(np.sum(dt * lam[free]) + np.sum((u - u_new)[~free]))


def test_stable_for_steps_much_longer_than_cooling_time(model):
    """dt = 1e4 t_cool: no overshoot, the gas lands on the (stable) equilibrium temperature."""
    nH = np.array([1e-4, 1e-3, 1e-2, 1e-1])
    rho = model.rho_from_nH(nH)
    z = 2.0
    u0 = model.internal_energy(np.full(nH.shape, 1e6), rho, z)
    tc = model.cooling_time(u0, rho, z, Z)
    assert np.all(np.isfinite(tc))
    u1 = model.update_energy(u0, rho, 1e4 * tc, z, Z)
    T1 = model.temperature(u1, rho, z)
    T_eq = model.equilibrium_temperature(nH, z, Z)
    np.testing.assert_allclose(T1, T_eq, rtol=0.02)
    # backward Euler leaves u1 slightly above equilibrium (Lambda(u1) = (u0 - u1)/dt > 0); a
    # second huge step moves it monotonically closer, by little (no oscillation)
    u2 = model.update_energy(u1, rho, 1e4 * tc, z, Z)
    u_eq = model.internal_energy(T_eq, rho, z)
    assert np.all(np.abs(u2 - u_eq) <= np.abs(u1 - u_eq) * (1 + 1e-9) + 1e-6 * u_eq)
    assert np.all(u2 <= u1) and np.all(u2 >= u_eq * (1 - 0.01))
    np.testing.assert_allclose(u2, u1, rtol=1e-3)
    u = u0.copy()
    for _ in range(200):
        u = model.update_energy(u, rho, 0.2 * tc, z, Z)
    np.testing.assert_allclose(model.temperature(u, rho, z), T_eq, rtol=0.02)


def test_implicit_step_converges_to_exact_solution(model):
    """Backward Euler is first order: halving dt halves the error against a fine integration."""
    nH = 1e-3
    rho = model.rho_from_nH(nH)
    z = 1.0
    u0 = model.internal_energy(2e5, rho, z)
    tc = float(model.cooling_time(u0, rho, z, Z))
    t_end = 0.5 * tc

    def integrate(nsteps):
        u = np.array([u0])
        for _ in range(nsteps):
            u = model.update_energy(u, rho, t_end / nsteps, z, Z)
        return u[0]

    ref = integrate(4096)
    e1 = abs(integrate(16) - ref)
    e2 = abs(integrate(32) - ref)
    assert 1.6 < e1 / e2 < 2.4
    assert e2 / ref < 0.02


def test_temperature_floor_without_background():
    # dense gas: at n_H = 1 cm^-3 cooling from 1e6 K to the 1e4 K floor takes ~1e13 s (gas just
    # above 1e4 K cools exponentially slowly, so diffuse gas would stay a little above the floor)
    m = CoolingModel(CoolingConfig(uvb="none", temperature_floor=1e4))
    rho = m.rho_from_nH(np.array([1.0, 100.0, 1e4]))
    u0 = m.internal_energy(np.full(3, 1e6), rho, 0.0)
    u1 = m.update_energy(u0, rho, 1e18, 0.0)
    np.testing.assert_allclose(m.temperature(u1, rho, 0.0), 1e4, rtol=0.01)
    np.testing.assert_allclose(u1, m.u_floor(rho, 0.0), rtol=1e-12)
    # particles starting below the floor are raised to it
    np.testing.assert_allclose(m.update_energy(0.1 * u1, rho, 0.0, 0.0), u1, rtol=1e-12)


def test_zero_dt_and_hot_gas_above_table(model):
    rho = model.rho_from_nH(np.array([1e-3, 1e-3]))
    u = np.array([1e13, 1e18])  # the second is ~5e9 K, above the tables
    np.testing.assert_array_equal(model.update_energy(u, rho, 0.0, 0.0), u)
    lam = model.net_cooling_rate(u[1:], rho[1:], 0.0, Z)
    dt = 0.01 * u[1] / lam[0]
    u1 = model.update_energy(u[1:], rho[1:], dt, 0.0, Z)
    # free-free, du/dt = -k u^1/2 integrated exactly: sqrt(u1) = sqrt(u0) - k dt / 2
    k = lam[0] / np.sqrt(u[1])
    assert u1[0] == pytest.approx((np.sqrt(u[1]) - 0.5 * k * dt) ** 2, rel=1e-10)


def test_cooling_time_and_timestep(model):
    rho = model.rho_from_nH(np.array([1e-3, 1e-6]))
    z = 2.0
    u = model.internal_energy(np.array([1e6, 3e3]), rho, z)
    tc = model.cooling_time(u, rho, z, Z)
    assert np.isfinite(tc[0]) and tc[0] > 0
    assert np.isinf(tc[1])  # cold diffuse gas is photoheated
    np.testing.assert_allclose(model.cooling_timestep(u, rho, z, Z), 0.1 * tc)
    off = CoolingModel(CoolingConfig(uvb="hm12"))
    assert np.all(np.isinf(off.cooling_timestep(u, rho, z)))


def test_input_validation(model):
    with pytest.raises(CoolingInputError, match="rho_phys_cgs"):
        model.update_energy([1e13], [-1.0], 1e10, 0.0)
    with pytest.raises(CoolingInputError, match="dt_s"):
        model.update_energy([1e13], [1e-26], -1.0, 0.0)
    with pytest.raises(CoolingInputError, match="u:"):
        model.update_energy([np.nan], [1e-26], 1.0, 0.0)

"""The isolated disc galaxy: an exponential gas disc in a fixed Hernquist halo with cooling and
Springel & Hernquist (2003) star formation (pesph.ics.disc, examples/isolated_disc)."""

import io

import h5py
import numpy as np
import pytest

from frontend_helpers import params_file
from pesph.analysis.kennicutt import annuli, fit_slope, kennicutt_1998
from pesph.ics.disc import make_isolated_disc
from pesph.io import write_ic

N_GAS = 4000
T_END = 0.004  # ~4 Myr: the rates are set by the initial disc, which is close to equilibrium


def test_disc_ics_rotate_at_the_circular_speed_and_follow_the_exponential_profile():
    ic = make_isolated_disc(20000, seed=1)
    R = np.hypot(ic["pos"][:, 0], ic["pos"][:, 1])
    # Sigma R dR ~ x e^-x: the mean radius of the truncated Gamma(2) is ~2 R_d
    assert np.mean(R) / 3.0 == pytest.approx(2.0 - 0.15, abs=0.05)
    assert np.median(np.abs(ic["pos"][:, 2])) == pytest.approx(0.3 * np.arctanh(0.5), rel=0.05)
    # v_phi = v_c with the pressure correction, tangential
    vR = np.sum(ic["vel"][:, :2] * ic["pos"][:, :2], axis=1) / R
    assert np.max(np.abs(vR)) < 1e-9 * np.max(np.abs(ic["vel"]))
    near = np.abs(R - 6.0) < 0.1
    vphi = np.hypot(ic["vel"][near, 0], ic["vel"][near, 1])
    assert np.mean(vphi) == pytest.approx(ic["params"]["v_c_at_2rd"], rel=0.01)
    with pytest.raises(ValueError, match="n_gas"):
        make_isolated_disc(10)


def _run_disc(d, t_end, threads, **sections):
    """The 4000-particle disc with cooling and star formation (DESPH) to ``t_end``, with extra
    parameter ``sections``; returns the finished Simulation and the ICs."""
    from pesph.driver import Simulation

    ic = make_isolated_disc(N_GAS, seed=2)
    write_ic(d / "ic.hdf5", ic["pos"], ic["vel"], ic["mass"], ic["u"], ids=ic["ids"])
    params = params_file(d, "ic.hdf5", Hydro={"preset": "desph"},
                         TimeIntegration={"time_end": t_end, "courant": 0.2},
                         InitialConditions={"file": "ic.hdf5", "periodic": False},
                         Gravity={"enabled": True, "softening_gas": 0.1},
                         ExternalPotential=ic["params"]["external_potential"],
                         Cooling={"enabled": True, "uvb": "none"},
                         StarFormation={"enabled": True}, **sections)
    sim = Simulation(params, d / "out", progress_stream=io.StringIO(), threads=threads)
    assert sim.run()["status"] == "completed"
    return sim, ic


@pytest.fixture(scope="module")
def disc_run(tmp_path_factory):
    pytest.importorskip("pesph._engine")
    d = tmp_path_factory.mktemp("disc")
    _, ic = _run_disc(d, T_END, 2, Snapshots={"delta_time": T_END})
    return d, ic


def _last(d):
    path = sorted((d / "out").glob("snapshot_*.hdf5"))[-1]
    with h5py.File(path, "r") as f:
        gas = {k: f["PartType0"][k][()] for k in ("Coordinates", "Masses", "StarFormationRate",
                                                   "Velocities")}
        stars = {k: f["PartType4"][k][()] for k in ("Masses", "Coordinates")} if "PartType4" in f else None
    return gas, stars


def test_disc_forms_stars_on_the_kennicutt_1998_relation(disc_run):
    """SH03's t_0* is calibrated to Kennicutt (1998): inside the star-forming disc the annuli's
    Sigma_SFR follow it within 35 % (the disc's thickness, z_0 = 0.3 kpc, sets Sigma_SFR at a
    given Sigma_gas, through rho^1.5 integrated over z), with a slope near 1.5."""
    d, ic = disc_run
    gas, stars = _last(d)
    assert stars is not None and len(stars["Masses"]) > 0
    r, sg, ss = annuli(gas["Coordinates"], gas["Masses"] * 1e10, gas["StarFormationRate"],
                       np.linspace(0.0, 9.0, 7))
    inner = sg > 10.0
    assert inner.sum() >= 4
    np.testing.assert_allclose(ss[inner], kennicutt_1998(sg[inner]), rtol=0.35)
    n, _ = fit_slope(sg, ss)
    assert 1.3 < n < 1.7


def test_disc_conserves_mass_and_keeps_rotating(disc_run):
    d, ic = disc_run
    gas, stars = _last(d)
    m_total = gas["Masses"].sum() + (stars["Masses"].sum() if stars is not None else 0.0)
    # the stars formed keep (1 - recycled fraction) of the gas mass turned into them; the
    # recycled part goes back to the gas at once: total mass conserved to round-off
    assert m_total == pytest.approx(ic["mass"].sum(), rel=1e-12)
    x, v = gas["Coordinates"], gas["Velocities"]
    jz = x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0]
    jz0 = ic["pos"][:, 0] * ic["vel"][:, 1] - ic["pos"][:, 1] * ic["vel"][:, 0]
    assert np.mean(jz) == pytest.approx(np.mean(jz0), rel=0.02)
    R = np.hypot(x[:, 0], x[:, 1])
    assert np.median(R) == pytest.approx(np.median(np.hypot(ic["pos"][:, 0], ic["pos"][:, 1])), rel=0.03)


def test_stars_are_softened_like_the_gas_they_come_from_by_default():
    """Stars (type 4) take Gravity.softening_gas unless softening_stars is set: with the dark-matter
    softening (0 by default) two stars could meet unsoftened and stall the time-step."""
    from pesph.config import config_from_dict
    from pesph.config.engine_params import engine_param_values

    base = {"InitialConditions": {"file": "x"}, "TimeIntegration": {"time_end": 1.0}}
    v = engine_param_values(config_from_dict({**base, "Gravity": {
        "enabled": True, "softening_gas": 0.1, "max_physical_softening_gas": 0.05}}))
    assert v["Gravity"]["softening"] == [0.1, 0.0, 0.0, 0.0, 0.1, 0.0]
    assert v["Gravity"]["softening_max_physical"][4] == 0.05
    v = engine_param_values(config_from_dict({**base, "Gravity": {
        "enabled": True, "softening_gas": 0.1, "softening_stars": 0.02}}))
    assert v["Gravity"]["softening"][4] == 0.02


def test_star_fields_carry_their_units_in_snapshots(disc_run):
    """Module fields with unit exponents get the SWIFT/GADGET-4 conversion attributes (a mass
    in code units converts to grams like Masses)."""
    d, _ = disc_run
    path = sorted((d / "out").glob("snapshot_*.hdf5"))[-1]
    with h5py.File(path, "r") as f:
        stars = f["PartType4"]
        mass_cgs = stars["Masses"].attrs["Conversion factor to CGS (not including cosmological corrections)"]
        assert stars["InitialMass"].attrs[
            "Conversion factor to CGS (not including cosmological corrections)"] == mass_cgs
        rho_cgs = f["PartType0/Density"].attrs[
            "Conversion factor to CGS (not including cosmological corrections)"]
        assert stars["BirthDensity"].attrs[
            "Conversion factor to CGS (not including cosmological corrections)"] == rho_cgs


# ---------------------------------------------------------------------- the disc with winds
#: ~20 Myr; the decoupling time shortened from the paper's 1.95e10 yr km/s to 1e9 yr km/s
#: (5 Myr at 200 km/s) so that the winds recouple within the run
T_WIND, DECOUPLE_YR = 0.02, 1e9
#: linking length [kpc] of the on-the-fly FoF on the disc's own gas and stars: the halo is a
#: fixed potential, so the galaxy is the disc (the particle separation is ~0.2 kpc at the
#: centre, ~0.8 kpc at the star-formation threshold: 1 kpc links the whole star-forming disc)
LINK_KPC = 1.0


@pytest.fixture(scope="module", params=["ezw", "vzw"])
def wind_disc_run(request, tmp_path_factory):
    pytest.importorskip("pesph._engine")
    d = tmp_path_factory.mktemp(f"disc_{request.param}")
    sim, ic = _run_disc(d, T_WIND, 1,
                        Winds={"model": request.param, "linking_length": LINK_KPC,
                               "decouple_time_yr": DECOUPLE_YR},
                        Statistics={"every_n_steps": 1}, Snapshots={"delta_time": T_WIND / 2})
    return request.param, sim, ic, d


def _snap(path, part, names):
    with h5py.File(path, "r") as f:
        if part not in f:
            return None
        return {k: f[part][k][()] for k in names}


def test_disc_winds_launch_eta_times_the_stellar_mass_formed(wind_disc_run):
    """H19 eq. 24: the mass launched is eta(sigma) times the stellar mass formed, sigma from the
    on-the-fly FoF mass of the disc (H19 eq. 26); within 4 sigma of the two binomial
    processes."""
    from pesph.subgrid.winds import mass_loading, velocity_dispersion, wind_speed

    model, sim, ic, d = wind_disc_run
    sf = next(m for m in sim.modules if m.name == "star_formation")
    w = next(m for m in sim.modules if m.name == "winds")
    diag = sim.engine.module_diagnostics()["winds"]
    launched = diag["mass_launched"]
    assert diag["n_launched"] > 200 and sf.n_spawned + sf.n_converted > 50
    assert abs(launched - w.mass_expected) < 4 * np.sqrt(w.var_expected)
    # the galaxy mass of the star-forming gas in the snapshots (the initial one has no SFR yet):
    # the FoF links the disc
    m_gal = []
    for path in sorted((d / "out").glob("snapshot_*.hdf5")):
        g = _snap(path, "PartType0", ("GalaxyMass", "StarFormationRate"))
        m_gal.append(g["GalaxyMass"][g["StarFormationRate"] > 0])
    m_gal = np.concatenate(m_gal)
    assert np.min(m_gal) > 0.8 * ic["mass"].sum() and np.max(m_gal) <= ic["mass"].sum() * (1 + 1e-12)
    sigma = velocity_dispersion(np.array([np.min(m_gal), np.max(m_gal)]) * 1e10, 1.0)
    eta_hi, eta_lo = mass_loading(sigma, model)
    err = 4 * np.sqrt(w.var_expected + eta_hi**2 * sf.var_expected)
    assert eta_lo * sf.mass_formed - err < launched < eta_hi * sf.mass_formed + err
    # v_w (H19 eq. 25, OD06) at Z = 0: f_L = f_L,sun 10^0.417694, f_L,sun in [1.05, 2]; the kick is
    # perpendicular to v, so the kinetic energy per launched mass is v_w^2 / 2
    from pesph.subgrid.winds import luminosity_factor
    v_lo = wind_speed(sigma[0], luminosity_factor(0.0, 1.05), model)
    v_hi = wind_speed(sigma[1], luminosity_factor(0.0, 2.0), model)
    assert 0.5 * v_lo**2 < diag["energy_injected"] / launched < 0.5 * v_hi**2


def test_disc_winds_leave_the_disc_on_both_sides_and_recouple(wind_disc_run):
    model, sim, ic, d = wind_disc_run
    last = sorted((d / "out").glob("snapshot_*.hdf5"))[-1]
    g = _snap(last, "PartType0", ("Coordinates", "Velocities", "Masses", "WindFlag", "DelayTime",
                                  "WindLaunchTime", "WindRecoupleTime"))
    z, vz, m = g["Coordinates"][:, 2], g["Velocities"][:, 2], g["Masses"]
    wind = g["WindFlag"] > 0
    # the sech^2 disc (z_0 = 0.3 kpc) holds 0.25 % of its gas above 1 kpc at the start; the winds
    # carry gas out of the plane, on both sides, moving away from it
    m_out = m[np.abs(z) > 1.0].sum()
    assert ic["mass"][np.abs(ic["pos"][:, 2]) > 1.0].sum() < 0.003 * ic["mass"].sum()
    assert m_out > 0.03 * ic["mass"].sum()
    assert m[wind & (np.abs(z) > 1.0)].sum() > 0.9 * m_out
    up, down = m[wind & (z > 1.0)].sum(), m[wind & (z < -1.0)].sum()
    assert min(up, down) > 0.3 * (up + down)
    away = wind & (np.abs(z) > 1.0)
    assert m[away & (z * vz > 0)].sum() > 0.7 * m[away].sum()
    # recoupling: most launches of the first half of the run are recoupled; a recoupled
    # particle's last recoupling follows its last launch; every launch is either recoupled or
    # still decoupled (a particle relaunches only once recoupled)
    diag = sim.engine.module_diagnostics()["winds"]
    assert diag["n_recoupled"] > 0.3 * diag["n_launched"]
    coupled = wind & (g["DelayTime"] == 0)
    assert np.all(g["WindRecoupleTime"][coupled] >= g["WindLaunchTime"][coupled])
    early = wind & (g["WindLaunchTime"] < 0.5 * T_WIND)
    assert np.count_nonzero(early & (g["DelayTime"] == 0)) > 0.8 * np.count_nonzero(early)
    assert np.all(g["DelayTime"] >= 0)
    assert np.count_nonzero(g["DelayTime"] > 0) == diag["n_launched"] - diag["n_recoupled"]


def test_disc_winds_conserve_mass_and_add_no_angular_momentum(wind_disc_run):
    """Mass (gas + stars) is conserved to round-off; the kicks along +-(v x a) are vertical for
    circular orbits in the plane and add no L_z beyond the random walk of their small azimuthal
    parts (a kick along v would change L_z by ~30 %); the spherical halo exerts no torque. The
    random signs make the momentum the kicks add a random walk: |Delta p| stays within it."""
    model, sim, ic, d = wind_disc_run
    c = sim.engine.conserved()
    assert c["mass"] == pytest.approx(ic["mass"].sum(), rel=1e-12)
    lz0 = np.sum(ic["mass"] * (ic["pos"][:, 0] * ic["vel"][:, 1] - ic["pos"][:, 1] * ic["vel"][:, 0]))
    assert abs(c["angular_momentum"][2] - lz0) < 3e-3 * lz0
    diag = sim.engine.module_diagnostics()["winds"]
    p0 = np.sum(ic["mass"][:, None] * ic["vel"], axis=0)
    # sum of (m v_w)^2 over the launches <= m * 2 E_injected (every launch has the same mass m)
    walk = np.sqrt(ic["mass"][0] * 2 * diag["energy_injected"])
    assert np.linalg.norm(np.asarray(c["momentum"]) - p0) < 4 * walk

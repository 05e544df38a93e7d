"""Cooling coupled to the engine: a uniform periodic box of hot gas (pesph.cooling.coupling).

The box is static, so the only thing that changes the gas is cooling; its mean specific energy
is compared with an independent integration of du/dt = -Lambda_net(u, rho)/rho (scipy Radau on
the module's rates at the engine's kernel density).
"""

import csv
import io
import logging

import numpy as np
import pytest

from engine_helpers import engine, lattice, params
from pesph.config import config_from_dict
from pesph.cooling import CoolingConfig, CoolingModel, u_from_T
from pesph.cooling.coupling import CoolingHook
from pesph.cooling.validation import cooling_box, reference_u
from pesph.driver import Simulation
from pesph.errors import InputError
from pesph.io import write_ic
from pesph.units import UNIT_LENGTH_CM, UNIT_MASS_G, UNIT_VELOCITY_CM_PER_S

_engine = pytest.importorskip("pesph._engine")
pytest.importorskip("scipy")

UL, UM, UV = UNIT_LENGTH_CM, UNIT_MASS_G, UNIT_VELOCITY_CM_PER_S  # kpc, 1e10 Msun, km/s
DU, TU, EU = UM / UL**3, UL / UV, UV**2              # density [g/cm^3], time [s], u [erg/g]
NH, T0, L, N_SIDE = 0.1, 1.0e6, 2.7, 8                # n_H [cm^-3], T [K], box [kpc]
SCHEMES = [("density-entropy", "cubic"), ("pressure-entropy", "quintic")]


@pytest.fixture(autouse=True)
def one_thread():
    _engine.set_num_threads(1)


def _rho_code(model):
    return float(model.rho_from_nH(NH)) / DU


def run_box(formulation, kernel, cooling, Z=0.0, t_end=0.05, courant=0.2):
    """Step the static box; returns times, mean kernel-density u, model, rho, engine, hook."""
    model = CoolingModel(CoolingConfig(**cooling))
    t, u, rho, e, hook = cooling_box(model, formulation, kernel, nH=NH, T0=T0, box=L,
                                     n_side=N_SIDE, t_end=t_end, courant=courant, Z=Z)
    return t, u, model, rho, e, hook


def reference(model, rho_code, u0, t_end, Z=0.0):
    return reference_u(model, rho_code, u0, t_end, Z)


@pytest.mark.parametrize("formulation,kernel", SCHEMES)
def test_box_cools_like_the_independent_integration(formulation, kernel):
    t, u, model, rho, e, hook = run_box(formulation, kernel, {"uvb": "hm12"})
    ref = reference(model, rho, u[0], t[-1])
    dt = np.diff(t)
    # The kicks start applying the cooling of a step at its end (closing half-kick), so the
    # synchronised state lags the continuous solution by half a step.
    t_lag = np.concatenate([[0.0], t[1:] - 0.5 * dt])
    err = np.abs(u / ref(t_lag) - 1)
    # first order in dt: about 1 % while t_cool >> dt, growing as t_cool approaches dt
    assert (u > 0.5 * u[0]).sum() > 10
    assert err[u > 0.5 * u[0]].max() < 0.02
    assert err[u > 0.2 * u[0]].max() < 0.08
    # the catastrophic-cooling time (T < 2e4 K) to within two steps
    T = model.temperature(u * EU, rho * DU, 0.0)
    tt = np.linspace(0.0, t[-1], 20001)
    T_ref = model.temperature(ref(tt) * EU, rho * DU, 0.0)
    assert abs(t[np.argmax(T < 2e4)] - tt[np.argmax(T_ref < 2e4)]) <= 2 * dt.max()
    # then it settles on the photoionisation equilibrium, without overshooting below it
    T_eq = float(model.equilibrium_temperature(model.nH_from_rho(rho * DU), 0.0))
    assert T[-1] == pytest.approx(T_eq, rel=0.01)
    assert T.min() > 0.9 * T_eq
    assert np.abs(e.vel).max() < 1e-10   # the box stays static
    assert hook.radiated > 0.9 * np.sum(e.mass) * u[0]


def test_metals_cool_faster():
    kw = {"formulation": "density-entropy", "kernel": "cubic", "t_end": 0.01}
    t0, u0 = run_box(cooling={"uvb": "none", "metals": "none"}, **kw)[:2]
    t1, u1 = run_box(cooling={"uvb": "none", "metals": "cie"}, Z=0.02, **kw)[:2]
    assert t0[-1] == t1[-1]
    # SD93 metal cooling at Z = 0.02 (about solar) is ~25 times the primordial rate at 1e6 K
    assert u1[-1] < 0.5 * u0[-1]
    assert u0[-1] < u0[0]


def test_noop_hook_is_bitwise_neutral():
    p = params("pressure-entropy", "quintic", 32, box=1.0, time_end=0.1)
    pos = lattice(6, 1.0, jitter=0.2)
    u = 1.0 + np.random.default_rng(3).random(len(pos))
    a, b = engine(p, pos, u=u), engine(p, pos, u=u)
    for _ in range(15):
        a.step()
        b.step(lambda eng: None)
    for name in ("pos", "vel", "entropy", "u", "dAdt", "timebin", "ids"):
        assert np.array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name))), name


# ---------------------------------------------------------------------- through the driver
def _box_config(tmp_path, cooling=None, t_end=0.03, name="ic.hdf5"):
    model = CoolingModel(CoolingConfig(uvb="hm12"))
    rho = _rho_code(model)
    pos = lattice(6, L)
    n = len(pos)
    write_ic(tmp_path / name, pos, np.zeros_like(pos), rho * L**3 / n,
             np.full(n, float(u_from_T(T0, 0.59)) / EU), box_size=L, overwrite=True)
    cfg = {"Hydro": {"formulation": "density-entropy"}, "Kernel": {"name": "cubic", "n_ngb": 32},
           "TimeIntegration": {"time_end": t_end, "courant": 0.2},
           "InitialConditions": {"file": str(tmp_path / name), "periodic": True},
           "Statistics": {"every_n_steps": 1}, "Restarts": {"every_wall_minutes": 0},
           "Runtime": {"threads": 1}}
    if cooling is not None:
        cfg["Cooling"] = cooling
    return config_from_dict(cfg)


def _stats(out):
    with open(out / "statistics.csv") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_energy_bookkeeping_closes(tmp_path):
    cfg = _box_config(tmp_path, {"enabled": True, "uvb": "hm12", "redshift": 0.0})
    sim = Simulation(cfg, tmp_path / "out", progress_stream=io.StringIO())
    sim.run()
    s = _stats(tmp_path / "out")
    e0 = s["total"][0]
    assert s["radiated"][-1] > 0.9 * e0            # nearly all the heat is radiated
    np.testing.assert_allclose(s["total"] + s["radiated"], e0, rtol=1e-10)
    assert np.abs(s["rel_energy_error"]).max() < 1e-10


def test_disabled_cooling_leaves_the_run_unchanged(tmp_path):
    a = Simulation(_box_config(tmp_path), tmp_path / "a", progress_stream=io.StringIO())
    b = Simulation(_box_config(tmp_path, {"enabled": False, "metals": "cie", "metallicity": 0.02,
                                          "redshift": 2.0}),
                   tmp_path / "b", progress_stream=io.StringIO())
    a.run(max_steps=12)
    b.run(max_steps=12)
    assert b.cooling is None
    sa, sb = a.engine.get_state(), b.engine.get_state()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert np.array_equal(np.asarray(sa[k]), np.asarray(sb[k])), k
    assert (tmp_path / "a" / "statistics.csv").read_text() == \
        (tmp_path / "b" / "statistics.csv").read_text()


def test_restart_with_cooling_is_bit_for_bit(tmp_path):
    cool = {"enabled": True, "uvb": "hm12"}
    full = Simulation(_box_config(tmp_path, cool), tmp_path / "full",
                      progress_stream=io.StringIO())
    full.run()
    part = Simulation(_box_config(tmp_path, cool), tmp_path / "part",
                      progress_stream=io.StringIO())
    assert part.run(max_steps=9)["status"] == "interrupted"
    again = Simulation(None, tmp_path / "part", restart=True, progress_stream=io.StringIO())
    again.run()
    assert (tmp_path / "full" / "statistics.csv").read_text() == \
        (tmp_path / "part" / "statistics.csv").read_text()


def test_yaml_parameters_and_cooling_timestep_limits_the_steps(tmp_path):
    cfg = _box_config(tmp_path, {"enabled": True, "redshift": 3.0, "metallicity": 0.01,
                                 "metals": "cie", "cooling_timestep": 0.1})
    hook = CoolingHook.from_config(cfg)
    assert hook.redshift == 3.0 and hook.metallicity_of([1, 2]) == 0.01
    assert hook.time_to_s == pytest.approx(3.0857e16, rel=1e-4)
    assert hook.density_to_cgs == pytest.approx(6.77e-22, rel=1e-3)
    limited = Simulation(cfg, tmp_path / "lim", progress_stream=io.StringIO())
    limited.run(max_steps=3)
    free_cfg = _box_config(tmp_path, {"enabled": True, "redshift": 3.0, "metallicity": 0.01,
                                      "metals": "cie"}, name="free.hdf5")
    free = Simulation(free_cfg, tmp_path / "free", progress_stream=io.StringIO())
    free.run(max_steps=3)
    # The criterion caps each new step at 0.1 t_cool: shorter steps than the hydro criteria give.
    dt = np.exp2(np.asarray(limited.engine.timebin, float)) * limited.engine.dt_tick
    u = np.asarray(limited.engine.u) * 1e10
    rho = np.asarray(limited.engine.density) * hook.density_to_cgs
    t_cool = hook.model.cooling_time(u, rho, 3.0, 0.01) / hook.time_to_s
    assert np.all(dt <= 0.1 * t_cool * 1.05)
    assert np.max(limited.engine.timebin) < np.min(free.engine.timebin)


def test_per_particle_metallicity_by_id():
    model = CoolingModel(CoolingConfig(uvb="none"))
    hook = CoolingHook(model, UL, UM, UV, metallicity=[0.1, 0.2, 0.3], ids=[30, 10, 20])
    np.testing.assert_array_equal(hook.metallicity_of([10, 20, 30, 10]), [0.2, 0.3, 0.1, 0.2])
    with pytest.raises(ValueError, match="missing"):
        hook.metallicity_of([11])


def test_ic_metallicity_replaces_the_constant(tmp_path):
    import h5py

    cool = {"enabled": True, "uvb": "none", "metals": "cie"}
    const = Simulation(_box_config(tmp_path, dict(cool, metallicity=0.02), name="a.hdf5"),
                       tmp_path / "const", progress_stream=io.StringIO())
    const.run(max_steps=8)
    cfg = _box_config(tmp_path, dict(cool, metallicity=0.0), name="b.hdf5")
    with h5py.File(tmp_path / "b.hdf5", "a") as f:
        n = len(f["PartType0/InternalEnergy"])
        f["PartType0/Metallicity"] = np.full(n, 0.02)
    per = Simulation(cfg, tmp_path / "per", progress_stream=io.StringIO())
    per.run(max_steps=8)
    np.testing.assert_array_equal(per.cooling.metallicity_of(per.engine.ids), 0.02)
    assert per.cooling.radiated_now(per.engine) == const.cooling.radiated_now(const.engine)
    assert np.array_equal(per.engine.entropy, const.engine.entropy)
    with h5py.File(tmp_path / "b.hdf5", "a") as f:
        f["PartType0/Metallicity"][0] = 1.5
    with pytest.raises(InputError, match="Metallicity has values outside"):
        Simulation(cfg, tmp_path / "bad", progress_stream=io.StringIO()).run(max_steps=1)


def test_bookkeeping_with_several_time_bins(tmp_path):
    """A temperature wave (T = 1e6 K (1 + 0.6 sin 2 pi x/L)): flows, several time-bins, 90 %
    of the energy radiated. DESPH closes the bookkeeping to its adiabatic energy error
    (measured 8e-4 with cooling, 7e-4 without)."""
    cfg = _box_config(tmp_path, {"enabled": True, "uvb": "hm12"}, name="wave.hdf5")
    pos = lattice(8, L)
    u = float(u_from_T(T0, 0.59)) / EU * (1 + 0.6 * np.sin(2 * np.pi * pos[:, 0] / L))
    rho = _rho_code(CoolingModel(CoolingConfig()))
    write_ic(tmp_path / "wave.hdf5", pos, np.zeros_like(pos), rho * L**3 / len(pos), u,
             box_size=L, overwrite=True)
    sim = Simulation(cfg, tmp_path / "out", progress_stream=io.StringIO())
    sim.run()
    s = _stats(tmp_path / "out")
    with open(tmp_path / "out" / "timings.csv") as f:
        n_active = [int(r["n_active"]) for r in csv.DictReader(f)]
    assert min(n_active) < len(pos)                  # not all particles on one step
    assert s["radiated"][-1] > 0.8 * s["total"][0]
    assert np.abs(s["rel_energy_error"]).max() < 3e-3


def test_hook_cools_gas_and_leaves_collisionless_particles_alone():
    """Gas + dark matter with self-gravity: only gas particles are cooled (no errors from DM)."""
    model = CoolingModel(CoolingConfig(uvb="none"))
    pos = lattice(6, box=3.0)
    n = len(pos)
    dm = (pos + 0.25) % 3.0
    p = params("density-entropy", "cubic", 32, box=3.0, periodic=False, time_end=1e-3)
    p.gravity.enabled = True
    p.gravity.softening = [0.05] * 6
    allpos = np.concatenate([pos, dm])
    types = np.r_[np.zeros(n), np.ones(n)].astype(np.uint8)
    m = np.full(2 * n, 1e-3)
    u = np.full(2 * n, u_from_T(1e6, 0.6) / UV**2)
    e = _engine.Engine(p, allpos, np.zeros_like(allpos), m, u, np.zeros(2 * n),
                       np.arange(2 * n, dtype=np.uint64), types)
    hook = CoolingHook(model, UL, UM, UV)
    hook.start(e)
    u0 = np.array(e.u)[np.array(e.type) == 0].mean()
    for _ in range(3):
        e.step(hook)
        hook.after_step(e)
    t = np.array(e.type)
    assert np.all(np.array(e.u)[t == 1] == 0.0)
    assert np.array(e.u)[t == 0].mean() < u0  # the gas cooled


def test_ic_metallicity_of_the_gas_of_a_file_with_dark_matter(tmp_path):
    """A cosmological snapshot used as ICs holds dark matter (and stars) besides the gas whose
    PartType0/Metallicity it carries: the per-particle Z are the gas's, matched by gas ID
    (cooling without enrichment and the enrichment module both read them)."""
    import h5py

    from frontend_helpers import params_file

    rng = np.random.default_rng(3)
    n, box = 216, 1000.0   # 1e10 Msun in 1 Mpc^3: far below the star-formation threshold
    pos = lattice(6, box)
    write_ic(tmp_path / "ic.hdf5", pos, np.zeros_like(pos), 1.0 / n, 1e-3, box_size=box)
    Z = rng.uniform(0.0, 0.03, n)
    with h5py.File(tmp_path / "ic.hdf5", "a") as f:
        f["PartType0/Metallicity"] = Z
        dm = f.create_group("PartType1")
        dm["Coordinates"] = (pos + 0.5 * box / 6) % box
        dm["Velocities"] = np.zeros_like(pos)
        dm["Masses"] = np.full(n, 5.0 / n)
        dm["ParticleIDs"] = np.arange(n + 1, 2 * n + 1, dtype=np.uint64)
        counts = f["Header"].attrs["NumPart_ThisFile"].copy()
        counts[1] = n
        f["Header"].attrs["NumPart_ThisFile"] = counts
        f["Header"].attrs["NumPart_Total"] = counts
    for extra in ({}, {"StarFormation": {"enabled": True}, "Enrichment": {"enabled": True}}):
        cfg = params_file(tmp_path, "ic.hdf5", name="p.yml", Gravity={"enabled": True,
                          "softening_gas": 10.0, "softening_dm": 10.0},
                          Cooling={"enabled": True, "uvb": "none", "metals": "cie"}, **extra)
        out = tmp_path / ("enr" if extra else "cool")
        sim = Simulation(cfg, out, progress_stream=io.StringIO())
        sim.run(max_steps=1)
        gas = np.asarray(sim.engine.type) == 0
        ids = np.asarray(sim.engine.ids)[gas]
        np.testing.assert_array_equal(np.asarray(sim.engine.field("Metallicity"))[gas], Z[ids - 1])

"""yt and pynbody read pesph snapshots with correct physical (cgs) densities and temperatures."""

import warnings

import numpy as np
import pytest

from frontend_helpers import lattice
from pesph.config.sections import Units
from pesph.io import temperature, write_snapshot, yt_unit_base

yt = pytest.importorskip("yt")
pynbody = pytest.importorskip("pynbody")
yt.set_log_level(40)

PROTON_MASS = 1.67262192e-24
BOLTZMANN = 1.380649e-16
GAMMA = 5.0 / 3.0
MU = 0.588

DEFAULT = Units()
# A different system (Mpc, 1e8 Msun, 10 km/s) catches any reader that assumes the defaults.
OTHER = Units(UnitLength_in_cm=3.085678e24, UnitMass_in_g=1.98841e41,
              UnitVelocity_in_cm_per_s=1e6)


def snapshot(path, units):
    pos = lattice(6, 10.0)
    n = len(pos)
    rng = np.random.default_rng(0)
    rho = rng.uniform(1.0, 3.0, n)
    u = rng.uniform(50.0, 500.0, n)
    parts = {
        "Coordinates": pos, "Velocities": rng.normal(size=(n, 3)),
        "Masses": np.full(n, 1000.0 / n), "ParticleIDs": np.arange(1, n + 1, dtype=np.uint64),
        "InternalEnergy": u, "SmoothingLength": np.full(n, 3.0), "Density": rho,
        "Temperature": temperature(u, GAMMA, MU, units),
    }
    write_snapshot(path, parts, {"Time": 0.5, "BoxSize": 10.0}, None, units)
    rho_cgs = rho * units.UnitMass_in_g / units.UnitLength_in_cm**3
    t_kelvin = (GAMMA - 1) * u * units.UnitVelocity_in_cm_per_s**2 * MU * PROTON_MASS / BOLTZMANN
    return parts, rho_cgs, t_kelvin


def test_temperature_formula():
    u = np.array([100.0])  # (km/s)^2
    t = temperature(u, GAMMA, MU, DEFAULT)
    assert t[0] == pytest.approx(2 / 3 * 1e12 * MU * PROTON_MASS / BOLTZMANN, rel=1e-12)
    assert t[0] == pytest.approx(4749.0, rel=1e-3)


@pytest.mark.parametrize("units", [DEFAULT, OTHER], ids=["default-units", "other-units"])
def test_yt_reads_physical_density_and_temperature(tmp_path, units):
    path = tmp_path / "snapshot_0000.hdf5"
    parts, rho_cgs, t_kelvin = snapshot(path, units)
    # yt's GADGET frontend ignores units in files; pass them unless they are the defaults.
    extra = {} if units is DEFAULT else {"unit_base": yt_unit_base(path)}
    ds = yt.load(str(path), **extra)
    ad = ds.all_data()
    order = np.argsort(ad["PartType0", "ParticleIDs"].d)
    rho = ad["PartType0", "Density"].in_units("g/cm**3").d[order]
    np.testing.assert_allclose(rho, rho_cgs, rtol=1e-5)  # yt's kpc differs from ours by 2e-7
    np.testing.assert_allclose(ad["gas", "density"].in_units("g/cm**3").d[order], rho_cgs,
                               rtol=1e-5)
    np.testing.assert_allclose(ad["gas", "temperature"].in_units("K").d[order], t_kelvin,
                               rtol=1e-10)
    pos = ad["PartType0", "Coordinates"].in_units("cm").d[order]
    np.testing.assert_allclose(pos, parts["Coordinates"] * units.UnitLength_in_cm, rtol=1e-5)
    mass = ad["PartType0", "Masses"].in_units("g").d[order]
    np.testing.assert_allclose(mass, parts["Masses"] * units.UnitMass_in_g, rtol=1e-5)
    assert float(ds.current_time.in_units("s")) == pytest.approx(0.5 * units.UnitTime_in_s,
                                                                 rel=1e-5)


@pytest.mark.parametrize("units", [DEFAULT, OTHER], ids=["default-units", "other-units"])
def test_pynbody_reads_physical_density_and_temperature(tmp_path, units):
    path = tmp_path / "snapshot_0000.hdf5"
    parts, rho_cgs, t_kelvin = snapshot(path, units)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = pynbody.load(str(path))
        gas = s.gas
        order = np.argsort(np.asarray(gas["iord"]))
        rho = np.asarray(gas["rho"].in_units("g cm**-3"))[order]
        temp = np.asarray(gas["temp"].in_units("K"))[order]
        pos = np.asarray(gas["pos"].in_units("cm"))[order]
        u = np.asarray(gas["u"].in_units("cm**2 s**-2"))[order]
        time_s = float(s.properties["time"].in_units("s"))
    assert len(gas) == len(rho_cgs)
    np.testing.assert_allclose(rho, rho_cgs, rtol=1e-5)
    np.testing.assert_allclose(temp, t_kelvin, rtol=1e-10)
    np.testing.assert_allclose(pos, parts["Coordinates"] * units.UnitLength_in_cm, rtol=1e-5)
    np.testing.assert_allclose(u, parts["InternalEnergy"] * units.UnitVelocity_in_cm_per_s**2,
                               rtol=1e-10)
    assert time_s == pytest.approx(0.5 * units.UnitTime_in_s, rel=1e-3)


def test_readers_on_an_engine_snapshot(tmp_path):
    """A snapshot of a real engine state: yt's and pynbody's density equal the engine's."""
    engine_mod = pytest.importorskip("pesph._engine")
    from pesph.config import config_from_dict, to_engine_params
    from pesph.io import particles_from_engine

    pos = lattice(8, 1.0)
    n = len(pos)
    cfg = config_from_dict({"Hydro": {"preset": "desph"},
                            "TimeIntegration": {"time_end": 1.0},
                            "InitialConditions": {"file": "x", "periodic": True, "box_size": 1.0}})
    eng = engine_mod.Engine(to_engine_params(cfg), pos, np.zeros_like(pos), np.full(n, 2.0 / n),
                            np.full(n, 100.0), np.zeros(n), np.arange(1, n + 1, dtype=np.uint64))
    parts = particles_from_engine(eng, None, GAMMA, MU, DEFAULT)
    path = tmp_path / "snap.hdf5"
    write_snapshot(path, parts, {"Time": float(eng.time), "BoxSize": 1.0}, cfg)
    expect = parts["Density"] * DEFAULT.UnitDensity_in_cgs
    assert np.allclose(parts["Density"], 2.0, rtol=0.05)  # a uniform lattice has rho ~ M/V
    ds = yt.load(str(path))
    ad = ds.all_data()
    order = np.argsort(ad["PartType0", "ParticleIDs"].d)
    np.testing.assert_allclose(ad["gas", "density"].in_units("g/cm**3").d[order], expect,
                               rtol=1e-5)
    np.testing.assert_allclose(ad["gas", "temperature"].d[order], parts["Temperature"],
                               rtol=1e-10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = pynbody.load(str(path))
        rho = np.asarray(s.gas["rho"].in_units("g cm**-3"))[np.argsort(np.asarray(s.gas["iord"]))]
    np.testing.assert_allclose(rho, expect, rtol=1e-5)

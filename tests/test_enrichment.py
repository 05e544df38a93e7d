"""Chemical enrichment (pesph.subgrid.enrichment, pesph.subgrid.yields): the tables and IMF
integrals against direct quadrature, the configuration, a single star particle returning AGB and
SNIa mass to gas over 13 Gyr, and a box of star-forming gas through the driver (SNII rate,
conservation of mass, momentum and every element, snapshots read by yt and pynbody, restarts)."""

import io

import h5py
import numpy as np
import pytest
from scipy import integrate

from frontend_helpers import lattice, params_file
from pesph.config import config_from_dict
from pesph.cooling import CoolingModel
from pesph.errors import ConfigError
from pesph.io import write_ic
from pesph.subgrid import yields as Y
from pesph.subgrid.enrichment import ABUNDANCE_FIELDS, Enrichment, EnrichmentModule
from pesph.subgrid.star_formation import SH03Model, StarFormation

GYR_CODE = 3.15576e16 / (1.495978707e13 * 648000 / np.pi * 1e3 / 1e5)   # 1 Gyr in kpc/(km/s)


@pytest.fixture(scope="module")
def yset():
    return Y.YieldSet(Y.ChabrierIMF())


# ------------------------------------------------------------------------------ tables, IMF
def test_tables_reproduce_the_published_totals():
    # Iwamoto et al. 1999 W7: a Chandrasekhar-mass white dwarf, 1.37 Msun ejected, 0.75 Msun Fe
    ej = Y.snia_ejecta("iwamoto99-w7")
    assert ej[0] + ej[1] + ej[-1] == pytest.approx(1.3715, abs=2e-4)
    assert ej[5] == pytest.approx(0.749)
    # Karakas 2010 Z = 0.02: remnant masses 0.564, 0.574, 0.600 Msun of the 1, 1.25, 1.5 Msun
    # models (her Table 1): the number yields of the compilation turned back into masses
    m, ej = Y.agb_ejecta(0.02)
    assert m[:3] - (ej[0] + ej[1] + ej[-1])[:3] == pytest.approx([0.564, 0.574, 0.600], abs=1e-3)
    # every SNII model ejects less than its mass, metals and H/He positive
    for Z in Y.SNII_TABLES:
        m, ej = Y.massive_star_ejecta(Z)
        tot = ej[0] + ej[1] + ej[-1]
        assert np.all((tot > 0.4 * m) & (tot < m)) and np.all(ej > 0)
        assert np.all(ej[2:6].sum(axis=0) < ej[-1])
    with pytest.raises(ValueError, match="unknown SNIa yield table"):
        Y.snia_ejecta("nomoto84")


def test_chabrier_imf_and_raiteri_lifetimes():
    imf = Y.ChabrierIMF()
    mass, _ = integrate.quad(lambda m: m * imf.dn_dm(m), 0.1, 100.0, points=[1.0], limit=200)
    assert mass == pytest.approx(1.0, rel=1e-5)
    assert imf.xi(1.0 - 1e-9) == pytest.approx(imf.xi(1.0 + 1e-9), rel=1e-6)
    # Chabrier 2003 Table 1: the power-law slope above 1 Msun is x = 1.3 in dN/dlog m
    assert np.log10(imf.xi(10.0) / imf.xi(100.0)) == pytest.approx(1.3)
    for Z in (1e-4, 0.004, 0.02):
        m = np.geomspace(0.8, 60.0, 40)
        assert Y.dying_mass(Y.lifetime_yr(m, Z), Z) == pytest.approx(m, rel=1e-10)
        assert np.all(np.diff(Y.lifetime_yr(m, Z)) < 0)
    # Raiteri et al. 1996: the Sun lives ~10 Gyr, an 8 Msun star ~40 Myr
    assert 9e9 < Y.lifetime_yr(1.0, 0.02) < 1.1e10
    assert 3e7 < Y.lifetime_yr(8.0, 0.02) < 5e7


def _fraction(m, masses, ejecta, k):
    return np.interp(m, masses, ejecta[k] / masses)


def test_snii_and_star_particle_returns_match_direct_quadrature(yset):
    imf = yset.imf
    for iz, Z in enumerate(yset.snii_Z):
        masses, ej = Y.massive_star_ejecta(float(Z))
        per = [integrate.quad(lambda m: imf.dn_dm(m) * m * _fraction(m, masses, ej, k), 10.0,
                              100.0, points=list(masses), limit=200)[0] for k in range(7)]
        assert yset.snii_return[iz] == pytest.approx(per[0] + per[1] + per[6], rel=1e-5)
        assert yset.snii_composition[iz] * yset.snii_return[iz] == pytest.approx(per, rel=1e-4)
    # H19 §4.1: 0.18 of the stellar mass returns at once (stars above 10 Msun of a Chabrier IMF);
    # the tables give 0.136-0.174, the rest being their remnants
    assert np.all((yset.snii_return > 0.12) & (yset.snii_return < 0.2))
    # star particles: AGB stars dying after age t plus SB05's delayed SNIa, A t M_Ia
    A, snia = 4.4e-14, Y.snia_ejecta()
    for iz, Z in enumerate(yset.agb_Z):
        masses, ej = Y.agb_ejecta(float(Z))
        for t in (3e7, 1e8, 1e9, 1e10):
            md = Y.dying_mass(t, Z)
            ref = np.array([integrate.quad(lambda m: imf.dn_dm(m) * m * _fraction(m, masses, ej, k),
                                           md, 10.0, points=[x for x in masses if md < x < 10],
                                           limit=200)[0] for k in range(7)]) + A * t * snia
            got = yset.cumulative_at(np.array([t]), float(Z))[0]
            assert got == pytest.approx(ref, rel=3e-3, abs=1e-12), (Z, t)
    # a 13.7 Gyr old population has given back ~30 % of its mass from AGB stars
    assert 0.25 < yset.cumulative_at(np.array([1.37e10]), 0.02)[0][[0, 1, 6]].sum() < 0.35


def test_solar_pattern_sums_to_one():
    X = Y.solar_pattern(np.array([0.0, 0.0134, 0.03]))
    assert X[:, [0, 1, 6]].sum(axis=1) == pytest.approx(1.0, rel=1e-15)
    assert X[1, 3] / X[1, 6] == pytest.approx(0.43, abs=0.01)   # O is ~43 % of solar metals


# ------------------------------------------------------------------------------ configuration
@pytest.mark.parametrize("key, value, fragment", [
    ("snia_yields", "nomoto84", "snia_yields"),
    ("agb_yields", "marigo01", "agb_yields"),
    ("initial_metallicity", -0.01, "initial_metallicity"),
    ("snia_rate_A", -1e-14, "snia_rate_A"),
    ("snii_min_mass", 200.0, "snii_min_mass"),
    ("n_ngb", 0, "n_ngb"),
])
def test_bad_parameters_are_one_line_config_errors(key, value, fragment):
    with pytest.raises(ConfigError) as err:
        config_from_dict({"TimeIntegration": {"time_end": 1.0},
                          "InitialConditions": {"file": "ic.hdf5"},
                          "Enrichment": {"enabled": True, key: value}})
    assert fragment in str(err.value) and "\n" not in str(err.value)


def test_enrichment_needs_star_formation():
    with pytest.raises(ConfigError, match="Enrichment.enabled.*needs StarFormation.enabled") as err:
        config_from_dict({"TimeIntegration": {"time_end": 1.0},
                          "InitialConditions": {"file": "ic.hdf5"},
                          "Enrichment": {"enabled": True}})
    assert "\n" not in str(err.value)


# ------------------------------------------------------------------------------ one star particle
def _star_in_gas(v_star=(3.0, -1.0, 0.5)):
    from engine_helpers import lattice as elattice, params

    pytest.importorskip("pesph._engine")
    from pesph import _engine

    gas = elattice(6, 1.0)
    pos = np.vstack([gas, [[0.51, 0.49, 0.5]]])
    n = len(pos)
    vel = np.zeros((n, 3))
    vel[-1] = v_star
    types = np.r_[np.zeros(len(gas)), [4]].astype(np.uint8)
    mass = np.r_[np.full(len(gas), 1e-4), [5e-4]]
    # open box of cold gas without viscosity; gravity on (collisionless particles need it) but
    # negligible: the forces are ~0, so that the momentum test is one of the transfer (SPH with
    # individual time-steps conserves momentum only approximately)
    p = params("pressure-entropy", "quintic", 64, periodic=False, time_end=13.0 * GYR_CODE,
               dt_max=0.05 * GYR_CODE, Gravity={"enabled": True}, G=1e-20, softening=[0.01] * 6,
               scheme="constant", alpha=0.0)
    _engine.set_num_threads(1)
    e = _engine.Engine(p, pos, vel, mass, np.full(n, 1e-4), np.zeros(n),
                       np.arange(n, dtype=np.uint64), types)
    e.declare_field("StellarFormationTime", "star_formation", 1, True, [4], 0.0)
    e.declare_field("InitialMass", "star_formation", 1, True, [4], 0.0)
    e.field("InitialMass")[np.asarray(e.type) == 4] = 5e-4
    return e


def _totals(e):
    m = np.asarray(e.mass)
    X = np.stack([np.asarray(e.field(f)) for f in ABUNDANCE_FIELDS], axis=1)
    return m.sum(), (m[:, None] * X).sum(axis=0), (m[:, None] * np.asarray(e.vel)).sum(axis=0)


def test_single_star_returns_the_table_integral_and_conserves_everything():
    e = _star_in_gas()
    sec = Enrichment(enabled=True, snii=False, return_interval_Myr=20.0)
    mod = EnrichmentModule(sec, 0.18, 3.085677581e21, 1.98841e43, 1e5)
    mod.attach(e)
    star = int(np.flatnonzero(np.asarray(e.type) == 4)[0])
    M0, E0, P0 = _totals(e)
    m_star0 = float(np.asarray(e.mass)[star])
    while e.time < 13.0 * GYR_CODE * (1 - 1e-12):
        e.step(mod.after_forces)
    star = int(np.flatnonzero(np.asarray(e.type) == 4)[0])
    M1, E1, P1 = _totals(e)
    age = float(np.asarray(e.field("EnrichmentAge"))[star])
    assert 12.9e9 < age <= 13.0 * GYR_CODE * mod.time_to_yr * (1 + 1e-12)
    # the star gave exactly m_0 G(t_last), G the cumulative table return (telescoping)
    G = mod.yields.cumulative_at(np.array([age]), Y.solar_pattern(0.0)[0, -1])[0] * 5e-4
    given = m_star0 - float(np.asarray(e.mass)[star])
    assert given == pytest.approx(G[0] + G[1] + G[6], rel=1e-12)
    assert mod.returned == pytest.approx(G, rel=1e-12)
    # ~30 % of the mass of a 13 Gyr old population comes back
    assert 0.25 < given / 5e-4 < 0.35
    # mass, momentum and (with the nucleosynthesis source) every element conserved to round-off
    assert M1 == pytest.approx(M0, rel=1e-14)
    assert P1 == pytest.approx(P0, rel=1e-12, abs=1e-15 * abs(P0).max())
    assert E1 - E0 == pytest.approx(mod.source_stars, rel=1e-10, abs=1e-18)
    # the metal-free star enriched its neighbours: C, O, Fe and total metals appeared in the gas
    gas = np.asarray(e.type) == 0
    Xg = np.stack([np.asarray(e.field(f))[gas] for f in ABUNDANCE_FIELDS], axis=1)
    assert np.count_nonzero(Xg[:, 6]) >= sec.n_ngb and np.all(Xg[:, [2, 3, 5, 6]] >= 0)
    assert Xg[:, [0, 1, 6]].sum(axis=1) == pytest.approx(1.0, rel=1e-13)
    # SNIa iron: A M_Ia,Fe t dominates the Fe the AGB stars return
    assert (m_star0 * 4.4e-14 * age * 0.749) == pytest.approx(E1[5], rel=0.02)


# ------------------------------------------------------------------------------ ISM box (driver)
K_B, M_P, MSUN, YR = 1.380649e-16, 1.67262192369e-24, 1.3271244e26 / 6.67430e-8, 3.15576e7
KPC = 1.495978707e13 * 648000 / np.pi * 1e3
U_RHO = 1e10 * MSUN / KPC**3
N_SIDE, RHO_OVER_TH, Z0 = 8, 30.0, 0.01


@pytest.fixture(scope="module")
def sh03():
    return SH03Model(StarFormation(enabled=True), CoolingModel({"uvb": "none"}))


def _box(tmp_path, sh03):
    rho_cgs = RHO_OVER_TH * sh03.rho_th
    rho = rho_cgs / U_RHO
    pos = lattice(N_SIDE, 1.0)
    n = len(pos)
    u_eff = sh03.state(np.array([rho_cgs]), 0.0, Z0)["u_eff"][0] / 1e10
    write_ic(tmp_path / "ic.hdf5", pos, np.zeros_like(pos), rho / n, np.full(n, u_eff),
             box_size=1.0, overwrite=True)
    return params_file(tmp_path, "ic.hdf5",
                       TimeIntegration={"time_end": 0.05, "courant": 0.2},
                       Snapshots={"delta_time": 0.025},
                       Cooling={"enabled": True, "uvb": "none"},
                       StarFormation={"enabled": True},
                       Enrichment={"enabled": True, "initial_metallicity": Z0,
                                   "return_interval_Myr": 2.0}), rho_cgs


def _snapshots(directory):
    out = {}
    for path in sorted(directory.glob("snapshot_*.hdf5")):
        with h5py.File(path, "r") as f:
            d = {}
            f.visititems(lambda k, v: d.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset)
                         and k.startswith("PartType") else None)
            out[path.name] = d
    return out


@pytest.fixture(scope="module")
def box_run(tmp_path_factory, sh03):
    from pesph.driver import Simulation

    pytest.importorskip("pesph._engine")
    d = tmp_path_factory.mktemp("enrbox")
    params, rho_cgs = _box(d, sh03)
    sim = Simulation(params, d / "full", progress_stream=io.StringIO(), threads=1)
    assert sim.run()["status"] == "completed"
    return d, params, sim, rho_cgs


def _module(sim, name):
    return next(m for m in sim.modules if m.name == name)


def test_box_snii_enrichment_follows_the_sfr(box_run, sh03):
    d, params, sim, rho_cgs = box_run
    enr, sf = _module(sim, "enrichment"), _module(sim, "star_formation")
    R, B, ej = 0.18, 2.6e-3, enr.yields.snia

    def y_Z(Z):
        """metal yield per unit gross stellar mass at metallicity Z (SNII + prompt SNIa)"""
        comp, R_II = enr.yields.snii_at(np.array([Z]))
        return comp[0, 6] * R_II[0] - R_II[0] * Z + B * (ej[6] - (ej[0] + ej[1] + ej[6]) * Z)

    e = sim.engine
    gas = np.asarray(e.type) == 0
    m = np.asarray(e.mass)
    Zg = np.asarray(e.field("Metallicity"))
    Z_end = np.average(Zg[gas], weights=m[gas])
    # (1) the module's SNII metals against the star-formation module's expected mass formed,
    # the yield at the mean metallicity of the run (it falls by 1 % from Z0 to Z_end)
    assert enr.source_ism[6] == pytest.approx(y_Z(0.5 * (Z0 + Z_end)) * sf.mass_expected
                                              / (1 - R), rel=2e-3)
    # (2) the gas metallicity against the analytic rate dZ/dt = y_Z(Z) s / (1 - R) at the
    # initial density, s = (1 - R) x / t_* the SFR per unit gas mass of SH03
    s = sh03.state(np.array([rho_cgs]), 0.0, Z0)["sfr_per_mass"][0]
    t = sim.engine.time * KPC / 1e5
    dZ = y_Z(0.5 * (Z0 + Z_end)) / (1 - R) * s * t
    Z_all = np.sum(m * Zg) / m.sum()               # gas and stars: stars keep Z at birth
    assert Z_end - Z0 == pytest.approx(dZ, rel=0.1)
    assert Z_all > Z0
    # O/Fe of SNII-dominated gas is above the solar ratio
    X = {f: np.asarray(e.field(f))[gas] for f in ABUNDANCE_FIELDS}
    assert np.all(X["ElementAbundance/Oxygen"] / X["ElementAbundance/Iron"] > 4.4)


def test_box_conserves_mass_and_every_element(box_run):
    d, params, sim, rho_cgs = box_run
    e = sim.engine
    enr = _module(sim, "enrichment")
    with h5py.File(d / "ic.hdf5") as f:
        M0 = float(f["PartType0/Masses"][()].sum())
    m = np.asarray(e.mass)
    assert m.sum() == pytest.approx(M0, rel=1e-13)
    # (momentum: the transfer conserves it to round-off, test_single_star_...; spawning and
    # conversion too, test_subgrid_seam.py; this box drifts by 1.7e-4 of sum m|v| from its
    # individual time-steps)
    X = np.stack([np.asarray(e.field(f)) for f in ABUNDANCE_FIELDS], axis=1)
    now = (m[:, None] * X).sum(axis=0)
    start = M0 * Y.solar_pattern(Z0)[0]
    assert now - start == pytest.approx(enr.source_ism + enr.source_stars, rel=1e-11,
                                        abs=1e-15 * M0)
    # star particles gave AGB (8-10 Msun stars die after 25-38 Myr) and SNIa mass to the gas
    stars = np.asarray(e.type) == 4
    assert stars.sum() > 10 and enr.returned[[0, 1, 6]].sum() > 0
    assert np.asarray(e.field("EnrichmentAge"))[stars].max() > 2e6
    assert X[:, [0, 1, 6]].sum(axis=1) == pytest.approx(1.0, rel=1e-12)
    assert np.all(X >= 0)
    # stars carry the abundances of their parent gas at birth: between Z0 and today's gas
    Zs, Zg = X[stars, 6], X[~stars, 6]
    assert np.all((Zs > Z0) & (Zs <= Zg.max()))


def test_box_statistics_carry_metal_stellar_and_sfr_columns(box_run):
    import csv

    d, params, sim, rho_cgs = box_run
    e = sim.engine
    enr, sf = _module(sim, "enrichment"), _module(sim, "star_formation")
    with open(d / "full" / "statistics.csv") as f:
        rows = list(csv.DictReader(f))
    first, last = rows[0], rows[-1]
    assert int(last["step"]) == e.step_count
    col = lambda row, k: float(row[k])  # noqa: E731
    with h5py.File(d / "ic.hdf5") as f:
        M0 = float(f["PartType0/Masses"][()].sum())
    # the metal mass at the start is that of the ICs; at the end the engine's, split by type
    assert col(first, "metal_mass") == pytest.approx(M0 * Z0, rel=1e-12)
    assert col(first, "metal_mass_stars") == 0.0
    typ, m = np.asarray(e.type), np.asarray(e.mass)
    Z = np.asarray(e.field("Metallicity"))
    assert col(last, "metal_mass_gas") == pytest.approx(np.sum((m * Z)[typ == 0]), rel=1e-13)
    assert col(last, "metal_mass_stars") == pytest.approx(np.sum((m * Z)[typ == 4]), rel=1e-13)
    assert col(last, "metal_mass") == pytest.approx(
        col(last, "metal_mass_gas") + col(last, "metal_mass_stars"), rel=1e-15)
    # ... and it grew by exactly the metals the SNII, SNIa and AGB sources made
    assert col(last, "metal_mass") - col(first, "metal_mass") == pytest.approx(
        enr.source_ism[6] + enr.source_stars[6], rel=1e-10)
    metals = [col(r, "metal_mass") for r in rows]
    assert np.all(np.diff(metals) > 0)
    # stars: the mass formed, the stellar mass net of the returns, the SFR of all gas
    assert col(last, "stellar_mass_formed") == pytest.approx(sf.mass_formed, rel=1e-15)
    assert 0 < col(last, "stellar_mass") < col(last, "stellar_mass_formed")
    assert col(last, "stellar_mass") == pytest.approx(np.sum(m[typ == 4]), rel=1e-13)
    sfr = np.asarray(e.field("StarFormationRate"))[typ == 0]
    assert col(last, "sfr_total_msun_per_yr") == pytest.approx(np.sum(sfr), rel=1e-13)
    # (every particle is active in this box: both SFRs agree but for the gas that became stars
    # in the last step, which the active-gas column counts)
    assert col(last, "sfr_total_msun_per_yr") == pytest.approx(col(last, "sfr_msun_per_yr"),
                                                               rel=0.05)


def test_box_snapshots_carry_abundances_read_by_yt_and_pynbody(box_run):
    d, params, sim, rho_cgs = box_run
    last = sorted((d / "full").glob("snapshot_*.hdf5"))[-1]
    with h5py.File(last) as f:
        for pt in ("PartType0", "PartType4"):
            for el in ("Hydrogen", "Helium", "Carbon", "Oxygen", "Silicon", "Iron"):
                ds = f[f"{pt}/ElementAbundance/{el}"]
                assert ds.attrs["U_M exponent"][0] == 0 and np.all(ds[()] >= 0)
            assert f[f"{pt}/Metallicity"].attrs["Conversion factor to CGS (not including "
                                                "cosmological corrections)"][0] == 1.0
        fe = f["PartType0/ElementAbundance/Iron"][()]
        Z = f["PartType0/Metallicity"][()]
        ids = f["PartType0/ParticleIDs"][()]
        assert "EnrichmentPendingMass" not in f["PartType4"]
    pynbody = pytest.importorskip("pynbody")
    snap = pynbody.load(str(last))   # its SWIFT reader: the SWIFT-style hard links
    order = np.argsort(np.asarray(snap.gas["iord"]))
    assert np.array_equal(np.asarray(snap.gas["IronMassFractions"])[order], fe[np.argsort(ids)])
    assert np.array_equal(np.asarray(snap.gas["metals"])[order], Z[np.argsort(ids)])
    assert len(snap.star["metals"]) == len(snap.star)
    yt = pytest.importorskip("yt")
    ds = yt.load(str(last))
    ad = ds.all_data()
    o = np.argsort(ad["PartType0", "ParticleIDs"].d)
    assert np.allclose(ad["PartType0", "Iron"].d[o], fe[np.argsort(ids)], rtol=1e-6)


def test_box_restarts_bit_for_bit(box_run):
    from pesph.driver import Simulation

    d, params, sim, rho_cgs = box_run
    steps = sim.engine.step_count
    part = Simulation(params, d / "part", progress_stream=io.StringIO(), threads=1)
    assert part.run(max_steps=steps // 2)["status"] == "interrupted"
    cont = Simulation(params, d / "part", restart=True, progress_stream=io.StringIO(), threads=1)
    assert cont.run()["status"] == "completed"
    assert cont.engine.step_count == steps
    assert (d / "full" / "statistics.csv").read_text() == (d / "part" / "statistics.csv").read_text()
    a, b = _snapshots(d / "full"), _snapshots(d / "part")
    assert list(a) == list(b)
    for name in a:
        assert a[name].keys() == b[name].keys()
        for key in a[name]:
            assert np.array_equal(a[name][key], b[name][key]), (name, key)
    ea, eb = _module(sim, "enrichment"), _module(cont, "enrichment")
    assert np.array_equal(ea.source_ism, eb.source_ism)
    assert np.array_equal(ea.returned, eb.returned)


# ------------------------------------------------------------------------------ metal cooling
@pytest.mark.parametrize("metals", ["cie", "photoionised", "wiersma09"])
def test_metal_cooling_reads_the_evolving_abundances(tmp_path, metals):
    """The cooling module takes each particle's Metallicity (cie, photoionised) and C, O, Si, Fe
    (wiersma09, W09 eq. 3) from the enrichment fields, not Cooling.metallicity."""
    from engine_helpers import engine, lattice as elattice, params
    from pesph.cooling import CoolingConfig, u_from_T
    from pesph.cooling.coupling import CoolingHook

    _engine = pytest.importorskip("pesph._engine")
    _engine.set_num_threads(1)
    cfg = {"uvb": "hm12", "metals": metals}
    if metals == "wiersma09":
        from test_cooling_metals import _write_w09

        _write_w09(tmp_path / "z_0.000.hdf5", 0.0)
        _write_w09(tmp_path / "z_1.000.hdf5", 1.0)
        cfg["wiersma09_path"] = str(tmp_path)
    model = CoolingModel(CoolingConfig(**cfg))
    pos = elattice(6, 1.0)
    n = len(pos)
    rho_code = float(model.rho_from_nH(1e-3)) / U_RHO
    u = float(u_from_T(2e5, 0.6)) / 1e10
    e = engine(params("density-entropy", "cubic", 32), pos, mass=np.full(n, rho_code / n),
               u=np.full(n, u))
    Z = np.where(np.arange(n) % 2 == 0, 0.0, 0.02)
    for k, name in enumerate(ABUNDANCE_FIELDS):
        e.declare_field(name, "enrichment", 1, True, [0, 4], 0.0)
        e.field(name)[:] = Y.solar_pattern(Z)[:, k]
    e.field("ElementAbundance/Carbon")[:] *= 3.0      # carbon-rich: only wiersma09 notices
    hook = CoolingHook(model, KPC, 1e10 * MSUN, 1e5, metallicity=0.5)  # 0.5 must be ignored
    seen = {}
    original = model.update_energy

    def spy(u, rho, dt, z, Z=0.0, abundances=None, **kw):
        seen.setdefault("Z", Z)
        seen.setdefault("ab", abundances)
        return original(u, rho, dt, z, Z, abundances, **kw)

    model.update_energy = spy
    e.step(hook)
    active = np.flatnonzero(np.asarray(e.active) & (np.asarray(e.type) == 0))
    assert np.array_equal(seen["Z"], np.asarray(e.field("Metallicity"))[active])
    if metals == "wiersma09":
        for key, name in (("C", "Carbon"), ("O", "Oxygen"), ("Si", "Silicon"), ("Fe", "Iron")):
            assert np.array_equal(seen["ab"][key],
                                  np.asarray(e.field(f"ElementAbundance/{name}"))[active])
        rho_cgs = np.full(2, rho_code * U_RHO)
        solar = Y.solar_pattern(np.array([0.02, 0.02]))
        ab = {"C": solar[:, 2] * np.array([1.0, 3.0]), "O": solar[:, 3], "Si": solar[:, 4],
              "Fe": solar[:, 5]}
        Zc = 0.02 + np.array([0.0, 2.0]) * solar[0, 2]
        lam = model.net_cooling_rate(np.full(2, u * 1e10), rho_cgs, 0.0, Zc, ab)
        assert lam[1] > lam[0]                         # extra carbon cools more
    else:
        assert seen["ab"] is None
    # metal-rich particles cool faster than metal-free ones at 2e5 K
    rate = np.asarray(e.dAdt)
    Zf = np.asarray(e.field("Metallicity"))
    assert rate[Zf > 0].mean() < rate[Zf == 0].mean() < 0


# ------------------------------------------------------------------------------ ICs, comoving ages
def test_ic_metallicities_set_the_abundances_with_cooling_on(tmp_path):
    """PartType0/Metallicity of the ICs seeds every gas particle (solar element ratios); the
    cooling module then reads the enrichment fields instead of declaring its own."""
    from pesph.driver import Simulation

    pytest.importorskip("pesph._engine")
    pos = lattice(6, 1.0)
    n = len(pos)
    write_ic(tmp_path / "ic.hdf5", pos, np.zeros_like(pos), np.full(n, 1e-6), np.full(n, 100.0),
             box_size=1.0, overwrite=True)
    Z_ic = np.linspace(0.0, 0.03, n)
    with h5py.File(tmp_path / "ic.hdf5", "a") as f:
        ids = f["PartType0/ParticleIDs"][()]
        f["PartType0/Metallicity"] = Z_ic
    params = params_file(tmp_path, "ic.hdf5", TimeIntegration={"time_end": 0.001},
                         Cooling={"enabled": True, "uvb": "none", "metals": "cie"},
                         StarFormation={"enabled": True}, Enrichment={"enabled": True})
    sim = Simulation(params, tmp_path / "out", progress_stream=io.StringIO(), threads=1)
    assert sim.run(max_steps=1)["status"] in ("interrupted", "completed")
    e = sim.engine
    owners = {f["name"]: f["owner"] for f in e.field_specs}
    assert owners["Metallicity"] == "enrichment"
    order = np.argsort(np.asarray(e.ids))
    by_id = dict(zip(ids.tolist(), Z_ic.tolist()))
    Z_now = np.asarray(e.field("Metallicity"))[order]
    ref = np.array([by_id[i] for i in np.asarray(e.ids)[order].tolist()])
    assert Z_now == pytest.approx(ref, rel=1e-12, abs=1e-15)      # no SF at this low density
    fe = np.asarray(e.field("ElementAbundance/Iron"))[order]
    assert fe == pytest.approx(Y.solar_pattern(ref)[:, 5], rel=1e-12, abs=1e-18)


def test_comoving_star_ages_use_the_cosmic_time():
    from types import SimpleNamespace

    from pesph.cosmology import Cosmology
    from pesph.subgrid.enrichment import cosmic_time_table

    Om, OL, h = 0.3, 0.7, 0.7
    a, t = cosmic_time_table(Om, OL, h)
    ref = Cosmology(Omega_m=Om, Omega_L=OL, h=h, Omega_r=0.0).cosmic_time(np.array([0.25, 1.0]))
    ref_yr = ref * KPC / 1e5 / h / YR                  # (kpc/h)/(km/s) -> yr
    assert np.interp([0.25, 1.0], a, t) == pytest.approx(ref_yr, rel=1e-6)
    assert 13.0e9 < np.interp(1.0, a, t) < 14.0e9
    mod = EnrichmentModule(Enrichment(enabled=True), 0.18, KPC, 1e10 * MSUN, 1e5,
                           comoving=True, hubble_param=h, cosmology=(Om, OL, 0.0, h))
    fields = {"StellarFormationTime": np.array([0.25, 0.5, 1.0])}
    engine = SimpleNamespace(time=1.0, field=lambda name: fields[name])
    ages = mod.ages_yr(engine, np.arange(3))
    expect = np.interp(1.0, a, t) - np.interp([0.25, 0.5, 1.0], a, t)
    assert ages == pytest.approx(expect, rel=1e-6, abs=1e-3)
    assert ages[0] == pytest.approx(ref_yr[1] - ref_yr[0], rel=1e-6)


def test_comoving_box_forms_stars_that_enrich(tmp_path, sh03):
    """SH03 star formation and enrichment in a comoving run (h-scaled units, z = 4): ISM gas at
    30 rho_th forms stars whose ages follow the cosmic time; they return mass, and the gas is
    self-enriched."""
    from pesph.driver import Simulation
    from pesph.subgrid.enrichment import cosmic_time_table

    pytest.importorskip("pesph._engine")
    h, a0, a1 = 0.7, 0.2, 0.215
    rho_phys = RHO_OVER_TH * sh03.rho_th                       # g cm^-3
    rho_code = rho_phys * a0**3 / (U_RHO * h**2)               # comoving, h-scaled
    pos = lattice(8, 10.0)
    n = len(pos)
    u_eff = sh03.state(np.array([rho_phys]), 0.0)["u_eff"][0] / 1e10
    write_ic(tmp_path / "ic.hdf5", pos, np.zeros_like(pos), np.full(n, rho_code * 1000.0 / n),
             np.full(n, u_eff), box_size=10.0, overwrite=True)
    with h5py.File(tmp_path / "ic.hdf5", "r+") as f:
        f["Header"].attrs["Time"] = a0
        f["Header"].attrs["Redshift"] = 1 / a0 - 1
    params = params_file(tmp_path, "ic.hdf5",
                         TimeIntegration={"time_begin": 0.0, "time_end": a1, "courant": 0.2},
                         Snapshots={"delta_time": None, "redshifts": [1 / a1 - 1]},
                         Cosmology={"enabled": True, "h": h},
                         Cooling={"enabled": True, "uvb": "none"}, StarFormation={"enabled": True},
                         Enrichment={"enabled": True, "initial_metallicity": Z0,
                                     "return_interval_Myr": 2.0})
    sim = Simulation(params, tmp_path / "out", progress_stream=io.StringIO(), threads=1)
    assert sim.run()["status"] == "completed"
    e, enr = sim.engine, _module(sim, "enrichment")
    stars = np.flatnonzero(np.asarray(e.type) == 4)
    assert stars.size > 50
    a, t = cosmic_time_table(0.3, 0.7, h)
    span = np.interp(a1, a, t) - np.interp(a0, a, t)           # ~170 Myr
    ages = enr.ages_yr(e, stars)
    assert 0.9 * span < ages.max() <= span * (1 + 1e-9) and ages.min() >= 0
    assert enr.returned[[0, 1, 6]].sum() > 0 and enr.source_ism[6] > 0
    m = np.asarray(e.mass)
    with h5py.File(tmp_path / "ic.hdf5") as f:
        assert m.sum() == pytest.approx(f["PartType0/Masses"][()].sum(), rel=1e-13)
    X = np.stack([np.asarray(e.field(f_)) for f_ in ABUNDANCE_FIELDS], axis=1)
    assert X[:, [0, 1, 6]].sum(axis=1) == pytest.approx(1.0, rel=1e-12)
    assert np.sum(m * X[:, 6]) / m.sum() > Z0 + 1e-3


def test_box_sfr_history_integrates_to_the_stellar_mass_formed(box_run):
    """The star-formation history of ``statistics.csv`` (the box's SFR density times its volume,
    what Huang et al. 2019 Fig. C1 plots) integrated over the run equals the stellar mass formed
    net of recycling (SH03 eq. 1): the model's expected mass to the linearisation of
    1 - exp(-s dt), and the stochastic mass of the star particles within 4 sigma."""
    import csv

    d, params, sim, rho_cgs = box_run
    sf = _module(sim, "star_formation")
    with open(d / "full" / "statistics.csv") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["time"]) for r in rows])
    sfr = np.array([float(r["sfr_msun_per_yr"]) for r in rows]) / sf.sfr_to_msun_yr  # code
    # every gas particle is active at every step of this box, so row k's SFR (of the step that
    # ended at t_k) holds over (t_{k-1}, t_k]
    integral = float(np.sum(sfr[1:] * np.diff(t)))
    assert sf.mass_formed > 0 and integral > 0
    assert integral == pytest.approx(sf.mass_expected, rel=2e-3)   # measured 3.4e-4
    assert abs(integral - sf.mass_formed) < 4.0 * np.sqrt(sf.var_expected) + 2e-3 * integral
    assert float(rows[-1]["stellar_mass_formed"]) == pytest.approx(sf.mass_formed, rel=1e-15)

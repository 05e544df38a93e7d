"""Chemical enrichment: H, He, C, O, Si, Fe and total metals from SNII, SNIa and AGB stars.

Huang et al. (2019, MNRAS 484, 2021; "H19") §4.1 use an updated Oppenheimer & Davé (2008,
MNRAS 387, 577; "OD08") model: each star-forming (ISM) particle is self-enriched by SNII at a
rate proportional to its SFR with instantaneous recycling (stars above 10 Msun of a Chabrier
2003 IMF, recycled mass fraction 0.18), and SNIa and AGB stars return mass and metals from star
particles to their nearest gas particles on delayed time-scales. The yields, the IMF integrals
and the lifetimes are in :mod:`pesph.subgrid.yields`; docs/enrichment.md has the equations.

Per particle (gas and stars, GADGET/OWLS/EAGLE names that yt and pynbody read): the mass
fractions ``ElementAbundance/{Hydrogen,Helium,Carbon,Oxygen,Silicon,Iron}`` and the total metal
mass fraction ``Metallicity``. Stars keep the abundances of their parent gas at birth (a spawned
or converted particle copies its parent's fields).

**ISM self-enrichment** (this module, vectorised over the active ISM particles, every step).
Over a step the particle forms, in expectation, the net stellar mass
dm_* = m [1 - exp(-(1 - R) x dt / t_*)] of the star-formation module (SH03 eqs. 1, 8; R =
``StarFormation.recycled_fraction``), i.e. the gross mass dm_g = dm_* / (1 - R), of which R dm_g
returns at once (the star-formation module never removes it). The returned SNII gas carries the
IMF-integrated ejecta Y_el(Z) = int_{m_II}^{m_max} phi(m) m_ej,el(m, Z) dm (per unit mass formed)
in place of the gas it came from, so for each element

    m dX_el = dm_g [Y_el(Z) - R_II(Z) X_el] + dm_g B [M_Ia,el - M_Ia X_el],

R_II = sum_el Y_el the SNII mass return of the tables; the second term is the prompt SNIa
component of Scannapieco & Bildsten (2005, ApJ 629, L85; "SB05"), B SNe per unit mass formed,
each ejecting M_Ia,el (Iwamoto et al. 1999 W7), deposited with the SFR as OD08 do (its mass
counted within R). Both terms conserve the particle mass and keep sum X = 1.

**Star-particle return** (delayed SNIa, SB05's A M_* term with A per unit initial mass, and
AGB stars dying at age t, m_d(t) from the Raiteri et al. 1996 lifetimes). The cumulative return
per unit initial mass G_el(t, Z) = A t M_Ia,el + int_{m_d(t)}^{m_II} phi(m) m_ej,el(m, Z) dm is
tabulated once; a star particle of initial mass m_0 that is active and has aged by at least
``return_interval_Myr`` since its last return gives m_0 [G_el(t) - G_el(t_last)] (telescoping:
the total over any sequence of returns is exactly m_0 G_el(t)), written to pending fields that
the C++ module ``enrichment`` (cpp/src/subgrid/enrichment.cpp) moves to its ``n_ngb`` nearest
gas particles after the kicks of the same step, conserving mass, momentum and every element.
Why this split: the per-star work is a table lookup (a few interpolations per star, NumPy over
the due stars), the neighbour search, kernel weights and the mass-weighted mixing are the
O(N log N) part and run in C++ with the GIL released.

Metal cooling (pesph.cooling.coupling) reads ``Metallicity`` (``cie``, ``photoionised``) and the
C, O, Si, Fe fractions (``wiersma09``, W09 eq. 3) of each particle once this module runs; the
star-formation module evaluates its cooling function at the same metallicities.

Units: amounts are in code mass; ages in years (code time times UnitLength/UnitVelocity, /h in
h-scaled units; comoving runs: cosmic time from the scale factors); the fractions are
dimensionless and the same in comoving and physical coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pesph.config.fields import param
from pesph.config.sections import register_section
from pesph.subgrid import FieldSpec, RunSetup, SubgridModule, register
from pesph.subgrid import yields as Y
from pesph.units import MPC, MSUN, YEAR

#: snapshot/field names of the tracked mass fractions (ELEMENTS order of pesph.subgrid.yields)
ABUNDANCE_FIELDS = tuple(f"ElementAbundance/{el}" for el in Y.ELEMENTS[:-1]) + ("Metallicity",)
PENDING_MASS = "EnrichmentPendingMass"
#: pending element masses of star particles (hydrogen is the rest of the pending mass)
PENDING_FIELDS = tuple(f"EnrichmentPending/{el}" for el in Y.ELEMENTS[1:])
AGE_FIELD = "EnrichmentAge"
SFR_FIELD, STAR_FORMING_FIELD = "StarFormationRate", "StarForming"


@dataclass
class Enrichment:
    """Chemical enrichment by SNII, SNIa and AGB stars (Oppenheimer & Davé 2008, H19 §4.1)."""

    enabled: bool = param(False, "track H, He, C, O, Si, Fe and metals from SNII, SNIa and AGB "
                                 "stars (needs StarFormation)")
    snii: bool = param(True, "SNII self-enrichment of star-forming gas at its SFR")
    snia: bool = param(True, "SNIa: prompt (with the SFR) and delayed (from star particles), "
                             "Scannapieco & Bildsten 2005")
    agb: bool = param(True, "AGB mass and metal return from star particles")
    snii_yields: str = param("nomoto06", "SNII ejecta table (Nomoto et al. 2006)",
                             choices=Y.SNII_YIELDS)
    snia_yields: str = param("iwamoto99-w7", "SNIa ejecta table (Iwamoto et al. 1999 model)",
                             choices=Y.SNIA_YIELDS)
    agb_yields: str = param("karakas10", "AGB ejecta table (Karakas 2010)", choices=Y.AGB_YIELDS)
    snii_min_mass: float = param(10.0, "lowest initial mass ending as SNII [Msun] (H19 §4.1)",
                                 gt=0)
    imf_min_mass: float = param(0.1, "lower mass limit of the Chabrier (2003) IMF [Msun]", gt=0)
    imf_max_mass: float = param(100.0, "upper mass limit of the Chabrier (2003) IMF [Msun]", gt=0)
    snia_rate_A: float = param(4.4e-14, "delayed SNIa rate per unit initial stellar mass "
                                        "[SNe yr^-1 Msun^-1] (SB05 A)", ge=0)
    snia_prompt_B: float = param(2.6e-3, "prompt SNIa per unit stellar mass formed "
                                         "[SNe Msun^-1] (SB05 B)", ge=0)
    n_ngb: int = param(32, "gas neighbours that receive a star particle's return", ge=1)
    return_interval_Myr: float = param(5.0, "a star particle returns mass when active and aged "
                                            "by at least this since its last return [Myr]", ge=0)
    initial_metallicity: float = param(0.0, "metal mass fraction Z of gas without IC "
                                            "metallicities (solar element ratios)", ge=0, lt=1)

    def _check(self):
        if self.enabled and not (self.snii or self.snia or self.agb):
            yield "enabled", "with snii, snia and agb all false there is nothing to enrich: " \
                             "enable one source or set enabled: false"
        if not self.imf_min_mass < self.snii_min_mass < self.imf_max_mass:
            yield "snii_min_mass", (f"must lie between imf_min_mass ({self.imf_min_mass:g}) and "
                                    f"imf_max_mass ({self.imf_max_mass:g})")


register_section("Enrichment", Enrichment)


def cosmic_time_table(Omega_m: float, Omega_L: float, h: float, Omega_r: float = 0.0):
    """(a, t [yr]) of t(a) = int_0^a da' / (a' H(a')) on a fine ln a grid (trapezoid, relative
    error < 1e-7 for a >= 1e-4), H = 100 h km/s/Mpc E(a) with E^2 = Omega_r a^-4 + Omega_m a^-3
    + Omega_k a^-2 + Omega_L (Friedmann equation, physical time)."""
    lna = np.linspace(np.log(1e-8), np.log(4.0), 40001)
    a = np.exp(lna)
    Ok = 1.0 - Omega_m - Omega_L - Omega_r
    E = np.sqrt(Omega_r / a**4 + Omega_m / a**3 + Ok / a**2 + Omega_L)
    H0 = 100.0 * h * 1e5 / MPC                                  # s^-1
    f = 1.0 / E
    t = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(lna))])
    # the part below a = 1e-8 (radiation or matter era) is negligible for star ages
    return a, t / H0 / YEAR


class EnrichmentModule(SubgridModule):
    """See the module docstring. Runs after star formation in the step hook (order 35).

    Parameters
    ----------
    section : Enrichment
    recycled_fraction : float
        R of the star-formation module (StarFormation.recycled_fraction).
    unit_length_cm, unit_mass_g, unit_velocity_cms : float
        Code units in cgs.
    comoving, hubble_param : bool, float
        Comoving integration (time is the scale factor) and h of h-scaled units (1 otherwise).
    cosmology : (Omega_m, Omega_L, Omega_r, h), optional
        Background of comoving runs, for the cosmic ages of star particles.
    X_H : float
        Primordial hydrogen mass fraction (the cooling module's).
    metallicity, ids : array_like, optional
        Per-particle initial Z of the gas by particle ID (from the ICs).
    """

    name = "enrichment"
    extensive_state = ("source_ism", "source_stars", "returned")

    def __init__(self, section: Enrichment, recycled_fraction: float, unit_length_cm: float,
                 unit_mass_g: float, unit_velocity_cms: float, comoving: bool = False,
                 hubble_param: float = 1.0, cosmology=None, X_H: float = 0.76,
                 metallicity=None, ids=None):
        self.section = section
        self.R = float(recycled_fraction)
        self.comoving = bool(comoving)
        self.X_H = float(X_H)
        h = float(hubble_param)
        self.time_to_yr = unit_length_cm / unit_velocity_cms / h / YEAR
        # Msun/yr of the SFR field -> code mass per code time (h cancels, as in star formation)
        self.sfr_to_code = (unit_length_cm / unit_velocity_cms / YEAR) / (unit_mass_g / MSUN)
        imf = Y.ChabrierIMF(section.imf_min_mass, section.imf_max_mass)
        self.yields = Y.YieldSet(imf, section.snii_min_mass, section.snia_yields,
                                 section.snia_rate_A, agb=section.agb, snia=section.snia)
        self.prompt_B = float(section.snia_prompt_B) if section.snia else 0.0
        if self.prompt_B * self.yields.snia[[0, 1, 6]].sum() >= self.R > 0 or (
                self.R == 0 and self.prompt_B > 0):
            raise ValueError("Enrichment: the prompt SNIa mass per unit mass formed, "
                             "snia_prompt_B x M_Ia, must stay below StarFormation."
                             "recycled_fraction (it is returned within it)")
        if self.comoving:
            Om, OL, Or, h_true = cosmology
            self._a_tab, self._t_tab = cosmic_time_table(Om, OL, h_true, Or)
        Z0 = float(section.initial_metallicity)
        pattern = Y.solar_pattern(Z0, self.X_H)[0]
        self.fields = tuple(
            FieldSpec(n, output=True, types=(0, 4), initial=float(pattern[k]),
                      units="mass fraction") for k, n in enumerate(ABUNDANCE_FIELDS)) + (
            FieldSpec(PENDING_MASS, types=(4,), units="code mass to return"),) + tuple(
            FieldSpec(n, types=(4,), units="code mass to return") for n in PENDING_FIELDS) + (
            FieldSpec(AGE_FIELD, types=(4,), units="age [yr] of the last return"),)
        self._initial = None
        if metallicity is not None:
            ids = np.asarray(ids, dtype=np.uint64)
            order = np.argsort(ids, kind="stable")
            self._initial = (ids[order], np.asarray(metallicity, dtype=float)[order])
        # Element masses added to the gas by the ISM self-enrichment and brought by the star
        # returns beyond the stars' own abundances (nucleosynthesis), code mass units: with
        # them every element is conserved to round-off (tests/test_enrichment.py).
        self.source_ism = np.zeros(len(ABUNDANCE_FIELDS))
        self.source_stars = np.zeros(len(ABUNDANCE_FIELDS))
        self.returned = np.zeros(len(ABUNDANCE_FIELDS))

    # ------------------------------------------------------------------ set-up, state
    def attach(self, engine) -> None:
        super().attach(engine)
        if "enrichment" not in engine.modules:
            engine.add_module("enrichment", {"n_ngb": float(self.section.n_ngb)})

    def start(self, engine) -> None:
        if self._initial is None:
            return
        table_ids, Z = self._initial
        ids = np.asarray(engine.ids, dtype=np.uint64)
        gas = np.flatnonzero(np.asarray(engine.type) == 0)
        k = np.minimum(np.searchsorted(table_ids, ids[gas]), len(table_ids) - 1)
        if np.any(table_ids[k] != ids[gas]):
            raise ValueError("Enrichment: particle IDs missing from the IC metallicities")
        X = Y.solar_pattern(Z[k], self.X_H)
        for c, n in enumerate(ABUNDANCE_FIELDS):
            engine.field(n)[gas] = X[:, c]

    def get_state(self) -> dict:
        return {"source_ism": self.source_ism.copy(), "source_stars": self.source_stars.copy(),
                "returned": self.returned.copy()}

    def set_state(self, state: dict) -> None:
        for k in ("source_ism", "source_stars", "returned"):
            setattr(self, k, np.array(state[k], dtype=float))

    statistics_columns = ("metal_mass", "metal_mass_gas", "metal_mass_stars")

    def statistics(self, engine) -> list[float]:
        """Metal mass sum m Z of gas and stars together, of the gas and of the star particles
        (code units; ``Metallicity`` is the total metal mass fraction). Star returns move to
        the gas within the step they are computed in, so nothing is pending between steps."""
        typ = np.asarray(engine.type)
        mz = np.asarray(engine.mass) * np.asarray(engine.field("Metallicity"))
        gas, stars = float(np.sum(mz[typ == 0])), float(np.sum(mz[typ == 4]))
        return [gas + stars, gas, stars]

    # ------------------------------------------------------------------ the step
    def _abundances(self, engine, idx) -> np.ndarray:
        return np.stack([np.asarray(engine.field(n))[idx] for n in ABUNDANCE_FIELDS], axis=1)

    def after_forces(self, engine) -> None:
        active = np.asarray(engine.active) > 0
        types = np.asarray(engine.type)
        self._self_enrich(engine, np.flatnonzero(active & (types == 0)))
        self._star_returns(engine, np.flatnonzero(active & (types == 4)))

    def _self_enrich(self, engine, gas) -> None:
        """SNII and prompt SNIa enrichment of the active ISM particles (module docstring)."""
        if gas.size == 0 or not (self.section.snii or self.prompt_B > 0):
            return
        if not any(f["name"] == SFR_FIELD for f in engine.field_specs):
            return  # no star formation in this engine (e.g. a test of the star returns alone)
        from pesph.subgrid.star_formation import step_durations

        sfr = np.asarray(engine.field(SFR_FIELD))[gas]
        gas, sfr = gas[sfr > 0], sfr[sfr > 0]
        if gas.size == 0:
            return
        m = np.asarray(engine.mass)[gas]
        dt = step_durations(engine, gas, self.comoving)            # code time units, physical
        # expected net stellar mass formed over the step (as the star-formation module's)
        g = -np.expm1(-sfr * self.sfr_to_code / m * dt) / (1.0 - self.R)  # dm_gross / m
        X = self._abundances(engine, gas)
        dX = np.zeros_like(X)
        if self.section.snii:
            comp, R_II = self.yields.snii_at(X[:, -1])
            dX += g[:, None] * (comp * R_II[:, None] - R_II[:, None] * X)
        if self.prompt_B > 0:
            ej = self.yields.snia
            M_Ia = ej[0] + ej[1] + ej[-1]
            dX += (g * self.prompt_B)[:, None] * (ej[None, :] - M_Ia * X)
        X_new = X + dX
        for c, n in enumerate(ABUNDANCE_FIELDS):
            engine.field(n)[gas] = X_new[:, c]
        self.source_ism += np.sum(m[:, None] * (X_new - X), axis=0)

    def ages_yr(self, engine, idx) -> np.ndarray:
        """Ages [yr] of the star particles idx now (physical time since formation)."""
        t_form = np.asarray(engine.field("StellarFormationTime"))[idx]
        now = float(engine.time)
        if not self.comoving:
            return np.maximum(now - t_form, 0.0) * self.time_to_yr
        t = np.interp(np.log(np.r_[now, t_form]), np.log(self._a_tab), self._t_tab)
        return np.maximum(t[0] - t[1:], 0.0)

    def _star_returns(self, engine, stars) -> None:
        """Pending AGB and delayed SNIa returns of the due star particles (module docstring)."""
        if stars.size == 0 or not (self.section.agb or self.section.snia):
            return
        stars = stars[np.asarray(engine.field("StellarFormationTime"))[stars] >= 0]
        if stars.size == 0:
            return
        age = self.ages_yr(engine, stars)
        done = np.asarray(engine.field(AGE_FIELD))[stars]
        due = age - done >= max(self.section.return_interval_Myr * 1e6, 1e-300)
        stars, age, done = stars[due], age[due], done[due]
        if stars.size == 0:
            return
        X = self._abundances(engine, stars)
        m0 = np.asarray(engine.field("InitialMass"))[stars]
        d = m0[:, None] * (self.yields.cumulative_at(age, X[:, -1])
                           - self.yields.cumulative_at(done, X[:, -1]))
        dM = d[:, 0] + d[:, 1] + d[:, -1]
        mass = np.asarray(engine.mass)[stars]
        pending = np.asarray(engine.field(PENDING_MASS))
        # a star never gives more than it has (only reachable with unphysical IMF limits)
        scale = np.minimum(1.0, 0.99 * (mass - pending[stars]) / np.maximum(dM, 1e-300))
        d *= scale[:, None]
        dM *= scale
        pending[stars] += dM
        for c, n in enumerate(PENDING_FIELDS):
            engine.field(n)[stars] += d[:, c + 1]
        engine.field(AGE_FIELD)[stars] = age
        self.source_stars += np.sum(d - dM[:, None] * X, axis=0)
        self.returned += np.sum(d, axis=0)


@register("enrichment", order=35)
def _enrichment_module(config, setup: RunSetup) -> EnrichmentModule | None:
    """The module of runs with ``Enrichment.enabled`` (docs/enrichment.md)."""
    section = config.sections.get("Enrichment")
    if section is None or not section.enabled:
        return None
    from pesph.errors import ConfigError

    sf = config.sections.get("StarFormation")
    if sf is None or not sf.enabled:
        raise ConfigError(f"{config.source}: Enrichment.enabled needs StarFormation.enabled "
                          "(the SNII rate follows the star-formation rate)")
    cooling = config.sections.get("Cooling")
    X_H = 0.76
    if cooling is not None and cooling.enabled:
        from pesph.cooling import CoolingModel

        X_H = float(CoolingModel(cooling.to_model_config()).X_H)
    from pesph.cooling.coupling import ic_metallicity

    Z, ids = ic_metallicity(setup)
    units = config.Units
    cosmo = config.sections.get("Cosmology")
    comoving = cosmo is not None and cosmo.enabled
    h = cosmo.h if comoving and cosmo.h_scaled_units else 1.0
    background = (cosmo.Omega_m, cosmo.Omega_L, cosmo.Omega_r, cosmo.h) if comoving else None
    try:
        module = EnrichmentModule(section, sf.recycled_fraction, units.UnitLength_in_cm,
                                  units.UnitMass_in_g, units.UnitVelocity_in_cm_per_s,
                                  comoving=comoving, hubble_param=h, cosmology=background, X_H=X_H,
                                  metallicity=Z, ids=ids)
    except ValueError as exc:
        raise ConfigError(f"{config.source}: {exc}") from None
    return module

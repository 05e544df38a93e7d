"""Galactic winds: the ezw model of Huang et al. (2019, MNRAS 484, 2021; "H19") §4.1 and Davé et
al. (2013, MNRAS 434, 2645), its momentum-driven predecessor vzw (Oppenheimer & Davé 2006,
MNRAS 373, 1265, "OD06"; Oppenheimer & Davé 2008, MNRAS 387, 577, "OD08"), and the constant
winds of Springel & Hernquist (2003, MNRAS 339, 289, "SH03") §4.2.

Every ISM (star-forming) gas particle of the Springel & Hernquist (2003) model
(pesph.subgrid.star_formation) may be launched as a wind in a step, with the probability eta
times its probability of forming stars in that step (H19 §4.1), so that the mass launched is
eta times the stellar mass formed on average (H19 eq. 24, M_wind = eta SFR):

    p_wind = min(1, eta [1 - exp(-(1 - R) x dt / t_*)])

(the bracket is the SH03 model's expected stellar mass per unit gas mass over the step dt).

* ezw (H19 eqs. 25-26; Davé et al. 2013):
  sigma = 200 km/s [M_gal / (5e12 Msun) H(z)/H_0]^(1/3)                        (H19 eq. 26)
  eta   = (sigma_0 / sigma) (75 km/s / sigma)  for sigma <= 75 km/s,  sigma_0 / sigma above
  v_w   = 4.29 sigma sqrt(f_L - 1) + 2.9 sigma                                 (H19 eq. 25)
  with M_gal the mass of the particle's galaxy from an on-the-fly friends-of-friends over all
  particle types, linking length 0.04 of the mean dark-matter separation (H19 §4.1), and
  sigma_0 = 150 km/s (OD08).
* vzw (OD06 §2.2, OD08 §2.1): eta = sigma_0 / sigma at every sigma and v_w = 3 sigma
  sqrt(f_L - 1); a draw with f_L <= 1 (below the Eddington limit: metal-rich gas) launches
  nothing.
* constant (SH03 §4.2): fixed eta and v_w.
* none: no winds (the "nw" runs of H19 Table 1).

The luminosity factor (OD06 §2.2, from the metallicity dependence of the UV luminosity of a
stellar population): f_L = f_L,sun 10^(-0.0029 (9 + log10 Z)^2.5 + 0.417694), f_L,sun drawn
uniformly in [1.05, 2] per launch, Z the metal mass fraction (absolute; the fit gives f_L =
f_L,sun at Z = 0.02). The fit needs 9 + log10 Z >= 0: Z is floored at 1e-9. Z is the gas field
``Metallicity`` when a module provides it, otherwise ``Cooling.metallicity``.

A launched particle gets the kick v_w along +-(v x a) (v, a its velocity and acceleration
before the launch) and is hydrodynamically decoupled for 1.95e10 yr / (v_w / km s^-1) (physical
time; the time to cross 20 kpc) or until its physical density falls below 10 per cent of the
star-formation threshold (H19 §4.1). The kick, the decoupling, the recoupling and the wake-up
of the launched particle and its neighbours (time-step limiter, H19 §2.5) run in the engine's
C++ ``winds`` module (cpp/src/subgrid/winds.cpp); the SPH loops skip decoupled particles
symmetrically (cpp/include/pesph/subgrid/decoupling.hpp).

Units: M_gal in Msun (code mass times UnitMass_in_g / Msun, divided by h in h-scaled units),
velocities in km/s (physical) converted to code velocity, H(z) from the engine. Fields (gas
unless said): ``GalaxyMass`` (FoF group mass, code units), ``DelayTime`` (decoupling time
left, physical code time; > 0 while decoupled), ``WindFlag`` (launches so far; gas and stars),
``WindLaunchTime`` and ``WindRecoupleTime`` (scale factor, or code time outside cosmology, of
the last launch and of the last recoupling; -1: never; gas and stars), ``WindKick`` (internal:
the wind speed of a launch pending in the step).

YAML (docs/winds.md)::

    Winds: {model: ezw, sigma0_kms: 150, fof_interval: 0}
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pesph.config.fields import param
from pesph.config.sections import register_section
from pesph.units import MSUN as MSUN_IN_G, YEAR as YEAR_IN_S
from pesph.subgrid import FieldSpec, RunSetup, SubgridModule, register
from pesph.subgrid.star_formation import SFR_FIELD, STAR_FORMING_FIELD, uniform_draws

WIND_MODELS = ("none", "ezw", "vzw", "constant")
#: the fit of f_L (OD06) needs 9 + log10 Z >= 0
Z_FLOOR = 1e-9
#: sigma normalisation of H19 eq. 26: 200 km/s at M_gal = 5e12 Msun, z = 0
SIGMA_NORM_KMS, MGAL_NORM_MSUN = 200.0, 5e12
#: ezw wind speed coefficients (H19 eq. 25)
EZW_A, EZW_B = 4.29, 2.9
#: vzw wind speed coefficient (OD06 §2.2)
VZW_A = 3.0


@dataclass
class Winds:
    """Galactic winds (Huang et al. 2019 §4.1): ezw, vzw, constant or none."""

    model: str = param("none", "wind model: ezw (Huang et al. 2019 eqs. 24-26), vzw "
                               "(Oppenheimer & Dave 2006), constant (Springel & Hernquist 2003) "
                               "or none", choices=WIND_MODELS)
    sigma0_kms: float = param(150.0, "mass-loading normalisation sigma_0 [km/s]: eta = "
                                     "sigma_0/sigma (Oppenheimer & Dave 2008)", gt=0)
    sigma_break_kms: float = param(75.0, "ezw: below this sigma eta = (sigma_0/sigma)"
                                         "(sigma_break/sigma) (energy-driven) [km/s]", gt=0)
    fL_sun_min: float = param(1.05, "smallest luminosity factor f_L at solar metallicity "
                                    "(drawn uniformly per launch; Oppenheimer & Dave 2006)", gt=1)
    fL_sun_max: float = param(2.0, "largest luminosity factor f_L at solar metallicity", gt=1)
    eta: float = param(2.0, "constant model: mass-loading factor (Springel & Hernquist 2003)", gt=0)
    v_wind_kms: float = param(484.0, "constant model: wind speed [km/s] (Springel & Hernquist "
                                     "2003)", gt=0)
    decouple_time_yr: float = param(1.95e10, "maximal decoupling time times v_w/(km/s) [yr] "
                                             "(Huang et al. 2019: 1.95e10 yr, 20 kpc)", gt=0)
    recouple_density: float = param(0.1, "recouple below this fraction of the star-formation "
                                         "density threshold (Huang et al. 2019)", gt=0, lt=1)
    linking_b: float = param(0.04, "FoF linking length in units of the mean dark-matter "
                                   "separation (Huang et al. 2019 §4.1; >= 1 links a uniform "
                                   "box into one group)", gt=0, lt=1)
    linking_length: float = param(0.0, "FoF linking length in code length (comoving); 0 derives "
                                       "it from linking_b (needs dark matter in a periodic box)",
                                  ge=0)
    fof_interval: int = param(0, "steps between on-the-fly FoF galaxy finds; 0: every PM step "
                                 "(every step without a PM); the first step always", ge=0)
    seed: int = param(2, "seed of the hash that draws launches, f_L and kick signs", ge=0)

    def _check(self):
        if self.fL_sun_max < self.fL_sun_min:
            yield "fL_sun_max", f"must be >= fL_sun_min ({self.fL_sun_min})"


register_section("Winds", Winds)


# ---------------------------------------------------------------------- the model's closed forms
def velocity_dispersion(m_gal_msun, hubble_ratio):
    """sigma [km/s] from the galaxy mass [Msun] and H(z)/H_0 (H19 eq. 26)."""
    return SIGMA_NORM_KMS * (np.asarray(m_gal_msun, dtype=float) / MGAL_NORM_MSUN
                             * hubble_ratio) ** (1.0 / 3.0)


def mass_loading(sigma, model: str, sigma0: float = 150.0, sigma_break: float = 75.0):
    """eta(sigma) [sigma, sigma0, sigma_break in km/s]: ezw (H19 §4.1, the break at
    sigma_break) or vzw (OD06, eta = sigma0/sigma)."""
    sigma = np.asarray(sigma, dtype=float)
    eta = sigma0 / sigma
    if model == "ezw":
        eta = np.where(sigma <= sigma_break, eta * sigma_break / sigma, eta)
    return eta


def luminosity_factor(Z, fL_sun):
    """f_L = f_L,sun 10^(-0.0029 (9 + log10 Z)^2.5 + 0.417694) (OD06 §2.2); Z the metal mass
    fraction, floored at Z_FLOOR."""
    logZ = np.log10(np.maximum(np.asarray(Z, dtype=float), Z_FLOOR))
    return fL_sun * 10.0 ** (-0.0029 * (9.0 + logZ) ** 2.5 + 0.417694)


def wind_speed(sigma, fL, model: str):
    """v_w [km/s]: ezw 4.29 sigma sqrt(f_L - 1) + 2.9 sigma (H19 eq. 25), vzw 3 sigma
    sqrt(f_L - 1) (OD06)."""
    sigma = np.asarray(sigma, dtype=float)
    root = np.sqrt(np.maximum(np.asarray(fL, dtype=float) - 1.0, 0.0))
    if model == "ezw":
        return EZW_A * sigma * root + EZW_B * sigma
    return VZW_A * sigma * root


# ---------------------------------------------------------------------- the subgrid module
class WindsModule(SubgridModule):
    """Wind launching (see the module docstring); runs in the step hook after star formation.

    Parameters
    ----------
    section : Winds
    sf : pesph.subgrid.star_formation.StarFormationModule
        A star-formation module of the run's configuration (its threshold, unit conversions and
        step durations; the run's own instance forms the stars).
    linking_length : float
        FoF linking length (comoving code length).
    hubble0 : float
        H_0 in internal units (comoving runs), for H(z)/H_0.
    mass_to_msun : float
        Code mass -> Msun (h included).
    unit_velocity_cms : float
    metallicity : float
        Z of the gas without a ``Metallicity`` field.
    """

    name = "winds"
    extensive_state = ("mass_expected", "var_expected", "n_marked", "mass_marked", "n_unlaunched")
    fields = (
        FieldSpec("GalaxyMass", output=True, types=(0,),
                  units="code mass of the particle's on-the-fly FoF galaxy"),
        FieldSpec("DelayTime", output=True, types=(0,),
                  units="hydrodynamic decoupling time left, physical code time (> 0: decoupled)"),
        FieldSpec("WindRecoupleTime", output=True, types=(0, 4), initial=-1.0,
                  units="scale factor (code time outside cosmology) of the last recoupling, -1 never"),
        FieldSpec("WindLaunchTime", output=True, types=(0, 4), initial=-1.0,
                  units="scale factor (code time outside cosmology) of the last launch, -1 never"),
        FieldSpec("WindFlag", output=True, types=(0, 4), units="number of wind launches"),
        FieldSpec("WindKick", types=(0,), units="wind speed of a launch pending in the step"),
    )

    def __init__(self, section: Winds, sf, linking_length: float, hubble0: float,
                 mass_to_msun: float, unit_velocity_cms: float, metallicity: float = 0.0):
        self.section = section
        self.model = section.model
        self.sf = sf
        self.linking_length = float(linking_length)
        self.hubble0 = float(hubble0)
        self.mass_to_msun = float(mass_to_msun)
        self.kms_to_code = 1e5 / float(unit_velocity_cms)
        self.metallicity = float(metallicity)
        # physical decoupling time x speed, code units: t [code time] * v [code velocity]
        self.delay_per_speed = (section.decouple_time_yr * YEAR_IN_S / sf.time_to_s
                                * self.kms_to_code)
        self.rho_recouple = section.recouple_density * sf.rho_th_code
        self.n_fof = 0
        self.mass_expected = 0.0   # sum over steps of the expected launched mass
        self.var_expected = 0.0
        self.n_marked = 0
        self.mass_marked = 0.0
        self.n_unlaunched = 0      # vzw draws with f_L <= 1, not launched
        self.last_fof_groups = 0
        # the C++ module's cumulative launched mass when the current step's launches were
        # drawn (the kicks follow in its after_step), for the per-step column of statistics.csv
        self._launched_before_step = None

    def cpp_params(self) -> dict[str, float]:
        return {"rho_recouple": float(self.rho_recouple),
                "delay_per_speed": float(self.delay_per_speed),
                "seed": float(self.section.seed)}

    def attach(self, engine) -> None:
        if self.name not in engine.modules:
            engine.add_module(self.name, self.cpp_params())
        super().attach(engine)

    #: scalar restart state: attribute -> type
    _STATE = {"n_fof": int, "mass_expected": float, "var_expected": float, "n_marked": int,
              "mass_marked": float, "n_unlaunched": int}

    def get_state(self) -> dict:
        return {k: (np.int64 if t is int else np.float64)(getattr(self, k))
                for k, t in self._STATE.items()}

    def set_state(self, state: dict) -> None:
        for k, t in self._STATE.items():
            if k in state:           # (n_unlaunched is absent from older restart files)
                setattr(self, k, t(state[k]))

    def energy_removed(self, engine) -> float:
        """Minus the kinetic energy the wind kicks added (code units; statistics.csv)."""
        return -float(engine.module_diagnostics()["winds"]["energy_injected"])

    statistics_columns = ("wind_mass_launched", "wind_launches", "wind_mass_launched_step")

    def statistics(self, engine) -> list[float]:
        """Gas mass launched so far (code units), the number of launches, and the gas mass
        launched in the step that ended last (code units; 0 before the first step)."""
        d = engine.module_diagnostics()["winds"]
        launched = float(d["mass_launched"])
        step = 0.0 if self._launched_before_step is None else launched - self._launched_before_step
        return [launched, d["n_launched"], step]

    # ------------------------------------------------------------------ the step
    def fof_due(self, engine) -> bool:
        """The first step, then every ``fof_interval`` steps, or every PM step (every step
        without a PM) when it is 0 (``Engine.fof_due``, the cadence the tracking module's
        accretion shares)."""
        return bool(engine.fof_due(self.section.fof_interval))

    #: in a run across domains, a callable(engine) -> (own rows, the FoF group mass of each
    #: over all ranks, ...): the step's shared galaxy find (set by pesph.parallel.run)
    across_domains = None

    def find_galaxies(self, engine) -> None:
        """On-the-fly FoF over all particles (C++, cpp/src/subgrid/fof.cpp) -> GalaxyMass: the
        step's shared find, which the tracking module's accretion may have run already."""
        if self.across_domains is not None and engine.distributed:
            # over all ranks (pesph.parallel.fof.group_masses); ghosts do not launch winds
            own, group_mass = self.across_domains(engine)[:2]
            engine.field("GalaxyMass")[own] = group_mass
        else:
            _, group_mass = engine.friends_of_friends(self.linking_length, shared=True)
            engine.field("GalaxyMass")[:] = group_mass
        self.n_fof += 1

    def after_forces(self, engine) -> None:
        self._launched_before_step = float(engine.module_diagnostics()["winds"]["mass_launched"])
        if self.model != "constant" and self.fof_due(engine):
            self.find_galaxies(engine)
        typ = np.asarray(engine.type)
        cand = np.flatnonzero(np.asarray(engine.active) & (typ == 0))
        if cand.size == 0:
            return
        cand = cand[(np.asarray(engine.field(STAR_FORMING_FIELD))[cand] > 0)
                    & (np.asarray(engine.field("DelayTime"))[cand] <= 0)]
        sfr = np.asarray(engine.field(SFR_FIELD))[cand]
        cand, sfr = cand[sfr > 0], sfr[sfr > 0]
        if cand.size == 0:
            return
        mass = np.asarray(engine.mass)[cand]
        # the SH03 expected stellar mass fraction of the step, from the SFR the star-formation
        # module set for this step (Msun/yr -> code mass per code time)
        dt = self.sf._step_seconds(engine, cand)
        f_form = -np.expm1(-sfr / self.sf.sfr_to_msun_yr / mass * dt)
        if self.model == "constant":
            eta = np.full(cand.size, self.section.eta)
            sigma = None
        else:
            hub = float(engine.hubble) / self.hubble0 if self.sf.comoving else 1.0
            m_gal = np.asarray(engine.field("GalaxyMass"))[cand] * self.mass_to_msun
            sigma = velocity_dispersion(m_gal, hub)
            eta = mass_loading(sigma, self.model, self.section.sigma0_kms,
                               self.section.sigma_break_kms)
        p = np.minimum(eta * f_form, 1.0)
        self.mass_expected += float(np.sum(p * mass))
        self.var_expected += float(np.sum(p * (1.0 - p) * mass**2))
        ids = np.asarray(engine.ids)[cand]
        step = int(engine.step_count)
        hit = uniform_draws(self.section.seed, ids, step) < p
        if not np.any(hit):
            return
        idx = cand[hit]
        if self.model == "constant":
            v_w = np.full(idx.size, self.section.v_wind_kms)
        else:
            names = {f["name"] for f in engine.field_specs}
            Z = (np.asarray(engine.field("Metallicity"))[idx] if "Metallicity" in names
                 else np.full(idx.size, self.metallicity))
            # f_L,sun per launch from a second stream of the hash
            u = uniform_draws(self.section.seed + 0x5bd1e995, ids[hit], step)
            fL_sun = self.section.fL_sun_min + (self.section.fL_sun_max
                                                - self.section.fL_sun_min) * u
            fL = luminosity_factor(Z, fL_sun)
            v_w = wind_speed(sigma[hit], fL, self.model)
            if self.model == "vzw":
                # a momentum-driven wind needs L > L_Edd (f_L > 1; OD06 §2.2): metal-rich gas
                # (Z >~ 0.03 for f_L,sun near 1.05) with f_L <= 1 is not launched
                drive = fL > 1.0
                self.n_unlaunched += int(np.count_nonzero(~drive))
                idx, v_w = idx[drive], v_w[drive]
                hit = np.flatnonzero(hit)[drive]
                if idx.size == 0:
                    return
        if not np.all(np.isfinite(v_w) & (v_w > 0)):
            bad = int(np.flatnonzero(~(np.isfinite(v_w) & (v_w > 0)))[0])
            raise FloatingPointError(f"Winds: wind speed {v_w[bad]!r} km/s for particle ID "
                                     f"{int(ids[hit][bad])}")
        engine.field("WindKick")[idx] = v_w * self.kms_to_code
        self.n_marked += int(idx.size)
        self.mass_marked += float(np.sum(mass[hit]))


def mean_dm_separation(setup: RunSetup) -> float | None:
    """(V / N_DM)^(1/3) of a periodic box with dark matter (comoving code length), else None."""
    n_dm = setup.type_counts[1] if len(setup.type_counts) > 1 else 0
    if setup.box_size is None or n_dm == 0:
        return None
    volume = float(np.prod(np.broadcast_to(np.asarray(setup.box_size, dtype=float), (3,))))
    return (volume / n_dm) ** (1.0 / 3.0)


def fof_linking_length(section: Winds, setup: RunSetup, where: str) -> float:
    """The on-the-fly FoF linking length (comoving code length): ``linking_length``, or
    ``linking_b`` times the mean dark-matter separation (H19 §4.1); ``where`` names the key of
    the one-line error when neither is known."""
    if section.linking_length > 0:
        return float(section.linking_length)
    sep = mean_dm_separation(setup)
    if sep is None:
        from pesph.errors import ConfigError

        raise ConfigError(f"{where}: the initial conditions have no dark matter in a periodic "
                          f"box to derive the FoF linking length from Winds.linking_b; give "
                          f"Winds.linking_length (code length)")
    return float(section.linking_b * sep)


@register("winds", order=35)
def _winds_module(config, setup: RunSetup) -> WindsModule | None:
    """The module of runs with ``Winds.model`` other than none (docs/winds.md)."""
    section = config.sections.get("Winds")
    if section is None or section.model == "none":
        return None
    from pesph.errors import ConfigError
    from pesph.subgrid.star_formation import _star_formation_module

    sf_section = config.sections.get("StarFormation")
    if sf_section is None or not sf_section.enabled:
        raise ConfigError(f"{config.source}: Winds.model: {section.model} launches winds from "
                          f"star-forming gas: set StarFormation.enabled: true (or model: none)")
    link = section.linking_length
    if section.model != "constant":
        link = fof_linking_length(section, setup, f"{config.source}: Winds.linking_length")
    sf = _star_formation_module(config, setup)
    units = config.Units
    cosmo = config.sections.get("Cosmology")
    comoving = cosmo is not None and cosmo.enabled
    h = cosmo.h if comoving and cosmo.h_scaled_units else 1.0
    hubble0 = cosmo.hubble0_internal(units) if comoving else 1.0
    cooling = config.sections.get("Cooling")
    Z = cooling.metallicity if cooling is not None else 0.0
    return WindsModule(section, sf, link if link > 0 else 1.0, hubble0,
                       units.UnitMass_in_g / MSUN_IN_G / h, units.UnitVelocity_in_cm_per_s,
                       metallicity=Z)

"""Star formation in a two-phase ISM: Springel & Hernquist (2003, MNRAS 339, 289; "SH03").

Huang et al. (2019, MNRAS 484, 2021; "H19") §4.1 use this model: a gas particle above a density
threshold is an interstellar-medium (ISM) particle made of cold clouds in pressure equilibrium
with a hot ambient phase (McKee & Ostriker 1977). Its cold clouds form stars, supernovae of the
massive stars heat the hot phase and evaporate clouds, and the hot phase cools and condenses
onto the clouds. In the self-regulated steady state (SH03 §2.2-2.4) every quantity follows from
the density alone:

* evaporation efficiency      A(rho)  = A_0 (rho / rho_th)^(-4/5)                (SH03 eq. 18)
* star-formation time-scale   t_*(rho) = t_0* (rho / rho_th)^(-1/2)              (SH03 eq. 21)
* hot-phase specific energy   u_h = u_SN / (1 + A) + u_c                        (SH03 eq. 11)
* cold mass fraction          x = 1 + 1/(2y) - sqrt(1/y + 1/(4 y^2)),
                              y = t_* Lambda_net(rho, u_h) / (rho [beta u_SN - (1 - beta) u_c])
                                                                                (SH03 eqs. 16-17)
* effective energy            u_eff = (1 - x) u_h + x u_c, P_eff = (gamma - 1) rho u_eff
                                                                                (SH03 eq. 13)
* star-formation rate         dm_*/dt = (1 - R) x m / t_*                       (SH03 eqs. 1, 8)
* threshold (continuity of the effective EOS with gas at 10^4 K at rho_th)
                              x_th = 1 + (A_0 + 1) (u_c - u_4) / u_SN           (SH03 eq. 22)
                              rho_th = x_th / (1 - x_th)^2
                                       (beta u_SN - (1 - beta) u_c) / (t_0* Lambda_net(rho_th, u_h) / rho_th^2)
                                                                                (SH03 eq. 23)

with u_SN, u_c and u_4 the specific energies of gas at T_SN (fully ionised), T_c (neutral) and
10^4 K (fully ionised) and Lambda_net [erg cm^-3 s^-1] the run's net cooling function
(pesph.cooling, evaluated at the total density rho as SH03 do in eq. 23; its photoheating makes
Lambda_net / rho^2 weakly density dependent, so eq. 23 is solved by fixed-point iteration). The
equation numbers follow the published paper.

Numerics (SH03 §3; GADGET-2 practice, Springel 2005):

* The ISM test (physical kernel density >= rho_th, and in comoving runs comoving density >=
  ``overdensity_min`` times the mean baryon density) runs in the engine's C++
  ``star_formation`` module (cpp/src/subgrid/star_formation.cpp) before every Python module, and
  sets the gas field ``StarForming``; the cooling module leaves those particles alone (their
  cooling is part of the two-phase model) and this module acts on them.
* Always the kernel mass density rho = sum_j m_j W_ij (H19 §4.2), never PESPH's entropy-weighted
  density; u at the kernel density is A rho^(gamma-1)/(gamma-1) (H19 eq. 6).
* The particle's thermal energy relaxes towards u_eff on the time-scale
  t_relax = t_* (1 - x) / (x beta (1 + A)) (SH03 eq. 12 linearised about the steady state):
  u_new = u_eff + (u - u_eff) exp(-dt / t_relax) over the step dt that just ended, from u of the
  entropy predicted to the current time (``engine.entropy``). It is applied as the entropy
  rate (A_new - A)/dt at fixed density, which the kicks integrate from the middle of the step
  that ended to the middle of the next (operator splitting as for cooling), and it replaces the
  hydrodynamic rate of the particle (the two-phase model governs the thermal state of ISM gas;
  GADGET-2 does the same).
* Stochastic star particles (SH03 §3.2): with m_* = m_gas,0 / N_gen (N_gen ``generations``,
  m_gas,0 the mean initial gas particle mass), a particle of mass m forms, over a step dt, a
  star of mass m_s with probability p = (m / m_s) [1 - exp(-(1 - R) x dt / t_*)], where
  m_s = m_* (a spawned star; the gas keeps m - m_*) or, when m < 1.5 m_*, m_s = m (the whole
  particle becomes a star). The expected stellar mass per step is m [1 - exp(...)] either way,
  the exact integral of the SFR at fixed density. The draw is a counter-based hash of (seed,
  particle ID, step), so restarts reproduce the run bit for bit.
* Instantaneous recycling: the mass fraction R of the stars formed (massive stars that explode
  as SNII at once) never leaves the gas: the SFR and the stellar mass formed are net of it. SH03
  use one number for R and for the SN fraction beta of the energy budget (0.1, Salpeter IMF).
  H19 give R = 0.18 for their Chabrier (2003) IMF (§4.1) and the threshold n_H = 0.13 cm^-3
  (§5), which eq. 23 yields with the SH03 energetics (beta = 0.1, T_SN = 1e8 K, A_0 = 1000,
  t_0* = 2.1 Gyr); so the defaults are beta = 0.1 for the two-phase thermodynamics and
  R = ``recycled_fraction`` = 0.18 for the mass budget (set both to 0.1 for pure SH03). The SN
  energy goes into the hot phase through u_SN (T_SN). Metal enrichment is the separate module
  pesph.subgrid.enrichment; winds and on-the-fly galaxy finding are not implemented yet.

Units: the model works in cgs and physical quantities; code density times
``UnitMass_in_g / UnitLength_in_cm^3`` (times h^2 in h-scaled cosmological units) is g cm^-3,
code time times ``UnitLength_in_cm / UnitVelocity_in_cm_per_s`` (divided by h) is s, code u
times ``UnitVelocity_in_cm_per_s^2`` is erg g^-1. The ``StarFormationRate`` field is in
Msun / yr (the factors of h cancel). Stars carry ``StellarFormationTime`` (scale factor in
comoving runs, code time otherwise), ``InitialMass`` (code units) and ``BirthDensity`` (physical
density in code units, comoving runs: rho_c / a^3 in h-scaled code units).

YAML (docs/star-formation.md)::

    StarFormation: {enabled: true, t0_star_Gyr: 2.1, beta: 0.1, recycled_fraction: 0.18,
                    A0: 1000, T_SN: 1.0e8, T_c: 1000, generations: 2}
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pesph.config.fields import param
from pesph.config.sections import register_section
from pesph.units import GYR as GYR_IN_S, MSUN as MSUN_IN_G, YEAR as YEAR_IN_S
from pesph.subgrid import FieldSpec, RunSetup, SubgridModule, register

#: temperature at which the effective EOS joins ordinary gas at the threshold (SH03 eq. 22)
T_4 = 1e4
#: a particle lighter than CONVERT_BELOW * m_* becomes a star as a whole (SH03 §3.2)
CONVERT_BELOW = 1.5
#: gas field set by the C++ module for two-phase ISM particles (read by pesph.cooling.coupling)
STAR_FORMING_FIELD = "StarForming"
SFR_FIELD = "StarFormationRate"


@dataclass
class StarFormation:
    """Springel & Hernquist (2003) two-phase ISM and stochastic star formation."""

    enabled: bool = param(False, "form stars in a two-phase ISM (Springel & Hernquist 2003)")
    density_threshold_nH: float = param(0.0, "physical hydrogen number density threshold "
                                             "[cm^-3]; 0 derives it from the model parameters "
                                             "(SH03 eq. 23, ~0.13)", ge=0)
    t0_star_Gyr: float = param(2.1, "star-formation time-scale t_0* at the threshold [Gyr] "
                                    "(SH03 §5, Kennicutt 1998 normalisation)", gt=0)
    beta: float = param(0.1, "mass fraction of massive stars (SNII) in the energy budget of "
                             "the two-phase model, SH03 beta (0.1 gives n_H,th = 0.13)",
                        gt=0, lt=1)
    recycled_fraction: float = param(0.18, "mass fraction of the stars formed returned at once "
                                           "to the gas (Huang et al. 2019 §4.1, Chabrier IMF)",
                                     ge=0, lt=1)
    A0: float = param(1000.0, "cloud evaporation efficiency A_0 at the threshold (SH03)", gt=0)
    T_SN: float = param(1e8, "supernova temperature T_SN [K]: energy per unit mass given to "
                             "the hot phase (SH03)", gt=0)
    T_c: float = param(1000.0, "temperature of the cold clouds T_c [K] (SH03)", gt=0)
    generations: int = param(2, "star particles each gas particle can form, N_gen (SH03 §3.2)",
                             ge=1)
    overdensity_min: float = param(57.7, "comoving runs: minimum density in units of the mean "
                                         "baryon density for star formation", ge=0)
    seed: int = param(1, "seed of the hash that draws the star-formation events", ge=0)

    def _check(self):
        if self.T_c >= T_4:
            yield "T_c", f"must be below {T_4:g} K (the threshold joins gas at 10^4 K)"
        if self.T_SN <= T_4:
            yield "T_SN", f"must exceed {T_4:g} K"
        if not 0.0 < x_threshold(self, 0.76) < 1.0:
            yield "A0", ("the cold fraction at the threshold, 1 + (A0 + 1)(u_c - u_4)/u_SN "
                         "(SH03 eq. 22), must lie in (0, 1): lower A0 or raise T_SN")


register_section("StarFormation", StarFormation)


# ---------------------------------------------------------------------- the SH03 closed forms
def mu_neutral(X_H: float) -> float:
    """Mean molecular weight of neutral primordial gas, 4 / (1 + 3 X_H) [m_p]."""
    return 4.0 / (1.0 + 3.0 * X_H)


def mu_ionised(X_H: float) -> float:
    """Mean molecular weight of fully ionised primordial gas, 4 / (3 + 5 X_H) [m_p]."""
    return 4.0 / (3.0 + 5.0 * X_H)


def specific_energies(section: StarFormation, X_H: float) -> tuple[float, float, float]:
    """(u_SN, u_c, u_4) [erg g^-1]: u = 3 k T / (2 mu m_p) at T_SN and 10^4 K (ionised) and
    T_c (neutral) (SH03 §2.1 and eq. 22)."""
    from pesph.cooling.model import u_from_T

    u_SN = float(u_from_T(section.T_SN, mu_ionised(X_H)))
    u_c = float(u_from_T(section.T_c, mu_neutral(X_H)))
    u_4 = float(u_from_T(T_4, mu_ionised(X_H)))
    return u_SN, u_c, u_4


def x_threshold(section: StarFormation, X_H: float) -> float:
    """Cold fraction at the threshold, x_th = 1 + (A_0 + 1)(u_c - u_4) / u_SN (SH03 eq. 22)."""
    u_SN, u_c, u_4 = specific_energies(section, X_H)
    return 1.0 + (section.A0 + 1.0) * (u_c - u_4) / u_SN


def cold_fraction(y):
    """x(y) of SH03 eq. 16, 1 + 1/(2y) - sqrt(1/y + 1/(4 y^2)), in the cancellation-free form
    1 / (1 + 1/(2y) + sqrt(1/y + 1/(4 y^2))) (the two roots of x^2 - (2 + 1/y) x + 1 = 0 have
    product 1); 0 where y <= 0 (net heating: no clouds)."""
    y = np.asarray(y, dtype=float)
    pos = y > 0
    yy = np.where(pos, y, 1.0)
    x = 1.0 / (1.0 + 0.5 / yy + np.sqrt(1.0 / yy + 0.25 / yy**2))
    return np.where(pos, x, 0.0)


class SH03Model:
    """The self-regulated two-phase ISM of SH03 for given parameters and cooling function.

    Parameters
    ----------
    section : StarFormation
        Model parameters.
    cooling : pesph.cooling.CoolingModel
        Net cooling function Lambda_net / rho [erg g^-1 s^-1] (``net_cooling_rate``) and X_H.
    redshift : float
        Redshift of the UV background used to derive the threshold (SH03 eq. 23).
    metallicity : float
        Metal mass fraction used to derive the threshold.
    """

    def __init__(self, section: StarFormation, cooling, redshift: float = 0.0,
                 metallicity: float = 0.0):
        self.section = section
        self.cooling = cooling
        self.X_H = float(cooling.X_H)
        self.beta = float(section.beta)
        self.recycled = float(section.recycled_fraction)
        self.A0 = float(section.A0)
        self.t0_s = float(section.t0_star_Gyr) * GYR_IN_S
        self.u_SN, self.u_c, self.u_4 = specific_energies(section, self.X_H)
        self.x_th = x_threshold(section, self.X_H)
        if not 0.0 < self.x_th < 1.0:
            raise ValueError(f"StarFormation: the cold fraction at the threshold (SH03 eq. 22) "
                             f"is {self.x_th:g}, outside (0, 1)")
        self.e_net = self.beta * self.u_SN - (1.0 - self.beta) * self.u_c  # SH03 eq. 17
        if not self.e_net > 0:
            raise ValueError("StarFormation: beta u_SN <= (1 - beta) u_c: supernovae cannot "
                             "sustain the hot phase (raise beta or T_SN)")
        self.u_h_th = self.u_SN / (1.0 + self.A0) + self.u_c
        if section.density_threshold_nH > 0:
            self.rho_th = float(cooling.rho_from_nH(section.density_threshold_nH))
        else:
            self.rho_th = self.derived_threshold(redshift, metallicity)

    def derived_threshold(self, z: float, Z: float) -> float:
        """rho_th [g cm^-3] of SH03 eq. 23, by fixed-point iteration on the density at which
        Lambda_net / rho^2 is evaluated (exact in one step for purely collisional cooling)."""
        k = self.x_th / (1.0 - self.x_th) ** 2 * self.e_net / self.t0_s
        rho = float(self.cooling.rho_from_nH(0.1))
        for _ in range(200):
            lam = float(self.cooling.net_cooling_rate(self.u_h_th, rho, z, Z))  # Lambda_net/rho
            if not lam > 0:
                raise ValueError("StarFormation: the cooling function is not net cooling at the "
                                 "hot-phase temperature of the threshold; SH03 eq. 23 has no "
                                 "solution (set density_threshold_nH)")
            new = k * rho / lam
            if abs(new - rho) <= 1e-12 * rho:
                return new
            rho = new
        raise ValueError("StarFormation: SH03 eq. 23 did not converge")

    @property
    def nH_th(self) -> float:
        """Threshold as a physical hydrogen number density [cm^-3]."""
        return float(self.cooling.nH_from_rho(self.rho_th))

    def state(self, rho, z: float, Z=0.0, engine: bool = True) -> dict:
        """The steady two-phase state at physical densities rho [g cm^-3] (arrays): A, t_* [s],
        u_h, u_eff [erg g^-1], y, x, t_relax [s] and the SFR per unit gas mass [s^-1].

        Lambda_net comes from the engine's evaluation of the cooling tables (per particle,
        C++), or with ``engine=False`` from the NumPy reference (equal to round-off).
        """
        rho = np.asarray(rho, dtype=float)
        r = rho / self.rho_th
        A = self.A0 * r ** (-0.8)                                       # SH03 eq. 18
        t_star = self.t0_s * r ** (-0.5)                                # SH03 eq. 21
        u_h = self.u_SN / (1.0 + A) + self.u_c                          # SH03 eq. 11
        lam = self.cooling.net_cooling_rate(u_h, rho, z, Z, engine=engine)  # Lambda_net/rho
        y = t_star * lam / self.e_net                                   # SH03 eq. 17
        x = cold_fraction(y)                                            # SH03 eq. 16
        u_eff = (1.0 - x) * u_h + x * self.u_c                          # SH03 eq. 13
        with np.errstate(divide="ignore"):
            t_relax = np.where(x > 0, t_star * (1.0 - x) / (np.where(x > 0, x, 1.0) * self.beta
                                                            * (1.0 + A)), np.inf)
        return {"A": A, "t_star": t_star, "u_h": u_h, "u_eff": u_eff, "y": y, "x": x,
                "t_relax": t_relax, "sfr_per_mass": (1.0 - self.recycled) * x / t_star}


# ---------------------------------------------------------------------- restart-safe draws
_M1, _M2, _G = np.uint64(0xbf58476d1ce4e5b9), np.uint64(0x94d049bb133111eb), np.uint64(0x9e3779b97f4a7c15)


def _mix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser (Steele, Lea & Flood 2014) on uint64 arrays (wrapping arithmetic)."""
    x = x + _G
    x = (x ^ (x >> np.uint64(30))) * _M1
    x = (x ^ (x >> np.uint64(27))) * _M2
    return x ^ (x >> np.uint64(31))


def uniform_draws(seed: int, ids, step: int) -> np.ndarray:
    """Uniform numbers in [0, 1) from a hash of (seed, particle ID, step): the same numbers on
    a restart, independent of particle order and thread count."""
    ids = np.asarray(ids, dtype=np.uint64)
    with np.errstate(over="ignore"):
        s = _mix64(np.full(1, step, dtype=np.uint64))
        h = _mix64(np.uint64(seed) ^ _mix64(ids ^ s))
    return (h >> np.uint64(11)).astype(np.float64) * 2.0**-53


def step_durations(engine, idx, comoving: bool) -> np.ndarray:
    """Physical duration of each particle's step that just ended, in code time units (exact
    on the ln a timeline of comoving runs, ``Engine.factor("time", ...)``)."""
    bins = np.asarray(engine.timebin)[idx].astype(int)
    if not comoving:
        return np.exp2(bins.astype(float)) * float(engine.dt_tick)
    ti = float(engine.ti_current)
    dt = np.empty(len(idx))
    for b in np.unique(bins):
        dt[bins == b] = engine.factor("time", ti - 2.0**b, ti)
    return dt


# ---------------------------------------------------------------------- the subgrid module
class StarFormationModule(SubgridModule):
    """SH03 star formation (see the module docstring); runs in the step hook after cooling.

    Parameters
    ----------
    section : StarFormation
    cooling : pesph.cooling.CoolingModel
        The run's cooling function (the two-phase model needs Lambda_net of the hot phase).
    unit_length_cm, unit_mass_g, unit_velocity_cms : float
        Code units in cgs.
    comoving : bool
        Comoving integration (time is the scale factor a).
    hubble_param : float
        h of h-scaled cosmological units (1 otherwise).
    redshift : float
        UVB redshift of non-cosmological runs.
    metallicity : float
        Metal mass fraction Z of the gas (when the engine has no ``Metallicity`` field).
    rho_min_comoving : float
        Comoving density floor in code units (comoving runs), 0 for none.
    """

    name = "star_formation"
    extensive_state = ("n_spawned", "n_converted", "mass_formed", "mass_expected", "var_expected")
    fields = (
        FieldSpec(SFR_FIELD, output=True, types=(0,), units="Msun/yr"),
        FieldSpec("ColdFraction", output=True, types=(0,), units="cold-cloud mass fraction x "
                                                                 "of ISM particles (SH03)"),
        FieldSpec("StellarFormationTime", output=True, types=(4,), initial=-1.0,
                  units="scale factor (comoving runs) or code time of formation"),
        FieldSpec("InitialMass", output=True, types=(4,), units="stellar mass at formation",
                  dims=(("M", 1),)),
        FieldSpec("BirthDensity", output=True, types=(4,),
                  units="physical kernel density of the parent gas at formation",
                  dims=(("M", 1), ("L", -3))),
    )

    def __init__(self, section: StarFormation, cooling, unit_length_cm: float,
                 unit_mass_g: float, unit_velocity_cms: float, comoving: bool = False,
                 hubble_param: float = 1.0, redshift: float = 0.0, metallicity: float = 0.0,
                 rho_min_comoving: float = 0.0):
        self.section = section
        self.comoving = bool(comoving)
        self.redshift = float(redshift)
        self.metallicity = float(metallicity)
        self.model = SH03Model(section, cooling, 0.0 if comoving else redshift, metallicity)
        h = float(hubble_param)
        self.density_to_cgs = unit_mass_g / unit_length_cm**3 * h**2
        self.time_to_s = unit_length_cm / unit_velocity_cms / h
        self.u_to_cgs = unit_velocity_cms**2
        # (code mass / code time) -> Msun / yr; the factors of h cancel
        self.sfr_to_msun_yr = (unit_mass_g / MSUN_IN_G) / (unit_length_cm / unit_velocity_cms
                                                           / YEAR_IN_S)
        self.rho_th_code = self.model.rho_th / self.density_to_cgs
        self.rho_min_comoving = float(rho_min_comoving)
        self.m_star = 0.0            # star particle mass m_* (code units), set by start()
        self.n_spawned = 0
        self.n_converted = 0
        self.mass_formed = 0.0       # stellar mass formed (code units)
        self.mass_expected = 0.0     # sum over steps of the model's expected stellar mass
        self.var_expected = 0.0      # its variance (binomial), for tests and diagnostics
        self.last_sfr = 0.0          # total SFR of the active ISM particles last step [Msun/yr]

    def cpp_params(self) -> dict[str, float]:
        return {"rho_threshold": float(self.rho_th_code),
                "rho_min_comoving": float(self.rho_min_comoving) if self.comoving else 0.0}

    def attach(self, engine) -> None:
        # After a restart the engine has re-created its C++ modules from the restart state.
        if self.name not in engine.modules:
            engine.add_module(self.name, self.cpp_params())
        super().attach(engine)

    def start(self, engine) -> None:
        gas = np.asarray(engine.type) == 0
        if not np.any(gas):
            raise ValueError("StarFormation: the initial conditions have no gas")
        self.m_star = float(np.mean(np.asarray(engine.mass)[gas])) / self.section.generations

    statistics_columns = ("stellar_mass", "sfr_msun_per_yr", "sfr_total_msun_per_yr",
                          "stellar_mass_formed")

    def statistics(self, engine) -> list[float]:
        """Mass of the star particles now (code units, net of what they returned to the gas),
        the SFR of the last step's active gas and of all gas (each particle's
        ``StarFormationRate`` of its last active step) [Msun/yr], and the stellar mass formed so
        far (code units; the sum of the star particles' masses at birth, net of the recycled
        fraction R, SH03 eq. 1)."""
        typ = np.asarray(engine.type)
        mass = np.asarray(engine.mass)
        sfr = np.asarray(engine.field(SFR_FIELD))
        return [float(np.sum(mass[typ == 4])), self.last_sfr, float(np.sum(sfr[typ == 0])),
                self.mass_formed]

    def get_state(self) -> dict:
        return {"m_star": np.float64(self.m_star), "n_spawned": np.int64(self.n_spawned),
                "n_converted": np.int64(self.n_converted),
                "mass_formed": np.float64(self.mass_formed),
                "mass_expected": np.float64(self.mass_expected),
                "var_expected": np.float64(self.var_expected)}

    def set_state(self, state: dict) -> None:
        self.m_star = float(state["m_star"])
        self.n_spawned = int(state["n_spawned"])
        self.n_converted = int(state["n_converted"])
        self.mass_formed = float(state["mass_formed"])
        self.mass_expected = float(state["mass_expected"])
        self.var_expected = float(state["var_expected"])

    # ------------------------------------------------------------------ the step
    def _step_seconds(self, engine, idx) -> np.ndarray:
        """Physical duration of each particle's step that just ended, in code time units."""
        return step_durations(engine, idx, self.comoving)

    def after_forces(self, engine) -> None:
        gas_active = np.flatnonzero(np.asarray(engine.active) & (np.asarray(engine.type) == 0))
        if gas_active.size == 0:
            return
        sfr_f, cold_f = engine.field(SFR_FIELD), engine.field("ColdFraction")
        sfr_f[gas_active] = 0.0
        cold_f[gas_active] = 0.0
        self.last_sfr = 0.0
        ism = gas_active[np.asarray(engine.field(STAR_FORMING_FIELD))[gas_active] > 0]
        if ism.size == 0:
            return
        gamma = float(engine.params.hydro.gamma)
        gm1 = gamma - 1.0
        a = float(engine.time) if self.comoving else 1.0
        z = 1.0 / a - 1.0 if self.comoving else self.redshift
        rho = np.asarray(engine.density)[ism] / a**3          # physical kernel density, code
        mass = np.asarray(engine.mass)[ism]
        names = {f["name"] for f in engine.field_specs}
        Z = (np.asarray(engine.field("Metallicity"))[ism] if "Metallicity" in names
             else self.metallicity)
        st = self.model.state(rho * self.density_to_cgs, z, Z)
        dt = self._step_seconds(engine, ism)                   # code time units, physical
        dt_s = dt * self.time_to_s
        # Relaxation to the effective EOS (SH03 eq. 12) as an entropy rate at fixed density,
        # replacing the hydrodynamic rate (per physical time; the engine's dA/dt is per
        # d(int a^-(3(gamma-1)/2+1) dt) in comoving runs, engine.add_entropy_rate).
        e_per_A = rho**gm1 / gm1                               # u = A rho^(gamma-1)/(gamma-1)
        A_now = np.asarray(engine.entropy)[ism]
        u_now = A_now * e_per_A
        u_eff = st["u_eff"] / self.u_to_cgs
        with np.errstate(divide="ignore", invalid="ignore"):
            decay = np.where(np.isfinite(st["t_relax"]), np.exp(-dt_s / st["t_relax"]), 1.0)
        u_new = u_eff + (u_now - u_eff) * decay
        conv = a ** (1.0 + 1.5 * gm1) if self.comoving else 1.0
        hydro = np.asarray(engine.dAdt)[ism] / conv
        rate = (u_new - u_now) / e_per_A / dt - hydro
        engine.add_entropy_rate(ism.astype(np.uint32), rate)
        # Star-formation rate (SH03 eqs. 1, 8), net of the recycled fraction R.
        sfr_code = st["sfr_per_mass"] * self.time_to_s * mass  # code mass per code time
        sfr_f[ism] = sfr_code * self.sfr_to_msun_yr
        cold_f[ism] = st["x"]
        self.last_sfr = float(np.sum(sfr_f[ism]))
        # Stochastic star particles (SH03 §3.2).
        f_form = -np.expm1(-st["sfr_per_mass"] * dt_s)         # 1 - exp(-(1-R) x dt / t_*)
        whole = mass < CONVERT_BELOW * self.m_star
        m_s = np.where(whole, mass, self.m_star)
        p = np.minimum(mass / m_s * f_form, 1.0)
        self.mass_expected += float(np.sum(p * m_s))
        self.var_expected += float(np.sum(p * (1.0 - p) * m_s**2))
        ids = np.asarray(engine.ids)[ism]
        hit = uniform_draws(self.section.seed, ids, int(engine.step_count)) < p
        t_form = float(engine.time)
        for k in np.flatnonzero(hit):
            i = int(ism[k])
            values = {"StellarFormationTime": t_form, "InitialMass": float(m_s[k]),
                      "BirthDensity": float(rho[k]), SFR_FIELD: 0.0, "ColdFraction": 0.0}
            if whole[k]:
                engine.request_convert(i, 4, values)
                self.n_converted += 1
            else:
                engine.request_spawn(i, float(m_s[k]), 4, values)
                self.n_spawned += 1
            self.mass_formed += float(m_s[k])


def _cooling_model(config):
    from pesph.cooling.model import shared_model

    cooling = config.sections.get("Cooling")
    if cooling is None:
        from pesph.cooling.config import cooling_section_class

        cooling = cooling_section_class()()
    return cooling, shared_model(cooling.to_model_config())


@register("star_formation", order=30)
def _star_formation_module(config, setup: RunSetup) -> StarFormationModule | None:
    """The module of runs with ``StarFormation.enabled`` (docs/star-formation.md)."""
    section = config.sections.get("StarFormation")
    if section is None or not section.enabled:
        return None
    from pesph.errors import ConfigError

    cooling, model = _cooling_model(config)
    units = config.Units
    cosmo = config.sections.get("Cosmology")
    comoving = cosmo is not None and cosmo.enabled
    h = cosmo.h if comoving and cosmo.h_scaled_units else 1.0
    rho_min = 0.0
    if comoving:
        # mean comoving baryon density Omega_b 3 H0^2 / (8 pi G), code units
        from pesph.config.engine_params import gravitational_constant

        grav = config.Gravity
        G = grav.G if grav.G is not None else gravitational_constant(units)
        H0 = cosmo.hubble0_internal(units)
        rho_min = section.overdensity_min * cosmo.Omega_b * 3.0 * H0**2 / (8.0 * np.pi * G)
    try:
        return StarFormationModule(section, model, units.UnitLength_in_cm, units.UnitMass_in_g,
                                   units.UnitVelocity_in_cm_per_s, comoving=comoving,
                                   hubble_param=h, redshift=cooling.redshift,
                                   metallicity=cooling.metallicity, rho_min_comoving=rho_min)
    except ValueError as exc:
        raise ConfigError(f"{config.source}: {exc}") from None


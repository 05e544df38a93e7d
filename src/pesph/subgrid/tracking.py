"""The ``tracking`` module: each gas particle's maximum past temperature and when it was reached.

Huang et al. (2019, "H19") §5.3 classify the gas a galaxy accretes by the largest temperature
the particle reached before (Kereš et al. 2005 §3, 2009a): cold mode below a threshold, hot
mode above. The analysis (:mod:`pesph.analysis.accretion`) needs that history, which no snapshot
holds, so the engine records it as two module fields of the subgrid seam:

* ``MaximumTemperature`` [K]: the largest temperature at the kernel density (H19 §4.2),
  T = (gamma - 1) mu m_p u / k_B with u = A rho_phys^(gamma-1)/(gamma-1), over every step at
  which the particle was active (the same definition as the snapshots' ``KernelTemperature``,
  with ``Snapshots.mean_molecular_weight``; at the classification thresholds, 2.5e5 K in H19
  and 10^5.5 K in Kereš et al. 2005, the gas is fully ionised and the default mu = 0.588 is the
  right one);
* ``MaximumTemperatureTime``: the scale factor (comoving runs) or code time when it was reached.

Both are written to snapshots for gas (PartType0) and stars (PartType4; a star keeps its parent
gas particle's values), restarted with the other module fields, and updated by the engine's
C++ ``tracking`` module (``cpp/src/subgrid/tracking.cpp``) for the active gas inside the step,
after the star-formation flag is known. As in H19 §5.3 the maximum does not change while a
particle is star-forming (``skip_star_forming``; the effective equation of state of the
two-phase ISM, Springel & Hernquist 2003, is not a temperature the gas reaches).

**Accretion** (``Tracking.accretion``; on by default in comoving runs with star formation and
dark matter). H19 §5.3 count an accretion event when a gas particle enters a resolved galaxy
(M_gal > 64 m_gas) it was not in before, classify it by the T_max reached before it, and "once
a particle accretes we reset its T_max to zero and only allow T_max to change if the particle
leaves the star-forming region". The C++ module does this at each on-the-fly galaxy find
(the first step, then every PM step, or the winds' ``fof_interval``; when winds run their
find in the same step the two share one friends-of-friends, ``Engine.shared_fof``): a gas
particle is a galaxy member when its FoF group (all particle types, linking length
``Winds.linking_b`` = 0.04 of the mean dark-matter separation, H19 §4.1, as the winds derive
it) holds more than ``min_galaxy_gas_masses`` initial mean gas particle masses of gas and stars,
and the particle is star-forming or cold and dense (n_H > 0.13 cm^-3 physical, T < 3e4 K at the
kernel density: the galaxy gas of the SKID groups of :mod:`pesph.analysis.galaxies`,
:data:`pesph.analysis.phases.NH_GALAXY`, :data:`~pesph.analysis.phases.T_GALAXY`). Fields, gas
and stars (stars keep their parent's values), restarted:

* ``MaximumTemperatureSinceAccretion`` [K]: T_max since the last accretion (or the start),
  updated as ``MaximumTemperature`` (frozen while star-forming), 0 after each accretion;
* ``AccretionTime``: scale factor (comoving runs) or code time of the last accretion, -1 never;
* ``AccretionCount``: accretion events so far;
* ``AccretionMaximumTemperature`` [K]: ``MaximumTemperatureSinceAccretion`` just before the last
  accretion (H19's T_max of that event);
* ``InGalaxy``: 1 if a galaxy member at the last find.

An event is a member that was not one at the previous find; the first find of a run has no
previous one and only sets ``InGalaxy``. ``MaximumTemperature`` itself is never reset.
:mod:`pesph.analysis.accretion` classifies the events from these fields (docs/analysis.md).

YAML::

    Tracking: {enabled: null, skip_star_forming: true, accretion: null, min_galaxy_gas_masses: 64}
    # enabled null: on when Cooling is enabled; accretion null: on in comoving runs with
    # StarFormation and dark matter
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pesph.config.fields import param
from pesph.config.sections import register_section
from pesph.subgrid import FieldSpec, RunSetup, SubgridModule, register
from pesph.units import K_BOLTZMANN, M_PROTON

TMAX_FIELD = "MaximumTemperature"
TMAX_TIME_FIELD = "MaximumTemperatureTime"
TMAX_SINCE_FIELD = "MaximumTemperatureSinceAccretion"
ACCRETION_TIME_FIELD = "AccretionTime"
ACCRETION_COUNT_FIELD = "AccretionCount"
ACCRETION_TMAX_FIELD = "AccretionMaximumTemperature"
IN_GALAXY_FIELD = "InGalaxy"


@dataclass
class Tracking:
    """Thermal-history fields for the accretion analysis (Huang et al. 2019 §5.3)."""

    enabled: bool | None = param(None, "record each gas particle's maximum past temperature "
                                       "and when it was reached (MaximumTemperature, "
                                       "MaximumTemperatureTime); null: on when Cooling is "
                                       "enabled")
    skip_star_forming: bool = param(True, "keep the maximum unchanged while a particle is "
                                          "star-forming (Huang et al. 2019 §5.3)")
    accretion: bool | None = param(None, "on-the-fly galaxy membership and accretion events "
                                         "(AccretionTime, AccretionCount, "
                                         "AccretionMaximumTemperature, InGalaxy; Huang et al. "
                                         "2019 §5.3) at every FoF galaxy find; null: on in "
                                         "comoving runs with StarFormation and dark matter")
    min_galaxy_gas_masses: float = param(64.0, "an accreting FoF galaxy holds more than this gas "
                                               "+ stellar mass, in initial mean gas particle "
                                               "masses (Huang et al. 2019 §5.3: M_gal > 64 m_gas)",
                                         ge=0)

    def _check(self):
        if self.enabled is False and self.accretion:
            yield "accretion", "needs the tracking module: set enabled: true (or null)"


register_section("Tracking", Tracking)


def temperature_factor(mu: float, unit_velocity_cm_s: float) -> float:
    """K per unit of A rho_phys^(gamma-1) in code units: mu m_p U_v^2 / k_B.

    T = (gamma - 1) mu m_p u / k_B and u = A rho^(gamma-1) / (gamma - 1), so the factors of
    gamma - 1 cancel; code u is (code velocity)^2, U_v in cm/s.
    """
    return mu * M_PROTON * unit_velocity_cm_s**2 / K_BOLTZMANN


class TrackingModule(SubgridModule):
    """Adds the C++ ``tracking`` module; all per-particle work runs in C++.

    ``accretion``: None, or the galaxy-find parameters ``{"link": comoving code length,
    "fof_interval": steps (0: every PM step), "min_gas_masses": M_gal threshold in initial mean
    gas particle masses, "nh_factor": cm^-3 per code density (physical)}``.
    """

    name = "tracking"
    _TMAX_FIELDS = (
        FieldSpec(TMAX_FIELD, output=True, types=(0, 4), units="K"),
        FieldSpec(TMAX_TIME_FIELD, output=True, types=(0, 4), initial=-1.0,
                  units="scale factor (comoving runs) or code time of the maximum"),
    )
    _ACCRETION_FIELDS = (
        FieldSpec(TMAX_SINCE_FIELD, output=True, types=(0, 4),
                  units="K (maximum temperature since the last accretion)"),
        FieldSpec(ACCRETION_TIME_FIELD, output=True, types=(0, 4), initial=-1.0,
                  units="scale factor (comoving runs) or code time of the last accretion, -1 never"),
        FieldSpec(ACCRETION_COUNT_FIELD, output=True, types=(0, 4), units="accretion events"),
        FieldSpec(ACCRETION_TMAX_FIELD, output=True, types=(0, 4),
                  units="K (maximum temperature before the last accretion)"),
        FieldSpec(IN_GALAXY_FIELD, output=True, types=(0, 4),
                  units="1: a galaxy member at the last on-the-fly find"),
    )

    def __init__(self, mu: float, unit_velocity_cm_s: float, gamma: float,
                 skip_star_forming: bool = True, accretion: dict | None = None):
        self.params = {"temperature_factor": float(temperature_factor(mu, unit_velocity_cm_s)),
                       "gamma": float(gamma), "skip_star_forming": float(bool(skip_star_forming))}
        self.accretion = dict(accretion) if accretion else None
        self.fields = self._TMAX_FIELDS + (self._ACCRETION_FIELDS if self.accretion else ())

    def cpp_params(self, engine) -> dict[str, float]:
        """The C++ module's parameters; the galaxy mass threshold from the gas of ``engine``
        (a new run: its initial conditions)."""
        out = dict(self.params)
        if self.accretion:
            from pesph.analysis.phases import NH_GALAXY, T_GALAXY

            gas = np.asarray(engine.type) == 0
            m_gas = float(np.mean(np.asarray(engine.mass)[gas])) if np.any(gas) else 0.0
            out.update(accretion=1.0, link=float(self.accretion["link"]),
                       fof_interval=float(self.accretion["fof_interval"]),
                       min_mass=float(self.accretion["min_gas_masses"]) * m_gas,
                       nh_factor=float(self.accretion["nh_factor"]), galaxy_nh=float(NH_GALAXY),
                       galaxy_temperature=float(T_GALAXY))
        return out

    def attach(self, engine) -> None:
        # After a restart the engine has re-created its C++ modules from the restart state,
        # with their parameters: whether the run tracks accretion is the restart file's choice.
        if self.name not in engine.modules:
            engine.add_module(self.name, self.cpp_params(engine))
        else:
            # (a restart file of a version before accretion tracking, whose stored parameters
            # leave Tracking.accretion null, continues without it)
            restored = "finds" in engine.module_diagnostics()[self.name]
            if bool(self.accretion) != restored:
                self.accretion = {"restored": True} if restored else None
                self.fields = self._TMAX_FIELDS + (self._ACCRETION_FIELDS if restored else ())
        super().attach(engine)


def tracking_enabled(config) -> bool:
    """Whether ``config`` switches tracking on (``Tracking.enabled``; null follows Cooling)."""
    section = config.sections.get("Tracking")
    enabled = None if section is None else section.enabled
    if enabled is None and section is not None and section.accretion:
        return True
    if enabled is None:
        cooling = config.sections.get("Cooling")
        return bool(cooling is not None and getattr(cooling, "enabled", False))
    return bool(enabled)


def accretion_enabled(config, setup: RunSetup) -> bool:
    """Whether ``config`` tracks accretion (``Tracking.accretion``; null: a comoving run with
    star formation and dark matter in a periodic box)."""
    section = config.sections.get("Tracking")
    wanted = None if section is None else section.accretion
    if wanted is not None:
        return bool(wanted)
    cosmo = config.sections.get("Cosmology")
    sf = config.sections.get("StarFormation")
    from pesph.subgrid.winds import mean_dm_separation

    return bool(cosmo is not None and cosmo.enabled and sf is not None and sf.enabled
                and mean_dm_separation(setup) is not None)


def _accretion_params(config, setup: RunSetup, section: Tracking) -> dict:
    """The galaxy find of the accretion tracking: the winds' linking length and cadence (one
    shared FoF when the winds run theirs), the mass threshold and the n_H conversion."""
    from pesph.analysis.snapshot_data import X_HYDROGEN
    from pesph.subgrid.winds import Winds, fof_linking_length

    winds = config.sections.get("Winds") or Winds()
    link = fof_linking_length(winds, setup, f"{config.source}: Tracking.accretion")
    units = config.Units
    cosmo = config.sections.get("Cosmology")
    h = cosmo.h if cosmo is not None and cosmo.enabled and cosmo.h_scaled_units else 1.0
    density_to_cgs = units.UnitMass_in_g / units.UnitLength_in_cm**3 * h**2
    interval = winds.fof_interval if winds.model in ("ezw", "vzw") else 0
    return {"link": link, "fof_interval": interval,
            "min_gas_masses": section.min_galaxy_gas_masses,
            "nh_factor": X_HYDROGEN * density_to_cgs / M_PROTON}


# After star formation (order 30), so that the C++ module runs after the ISM flag of the step.
@register("tracking", order=95)
def _tracking_module(config, setup: RunSetup) -> TrackingModule | None:
    if not tracking_enabled(config):
        return None
    section = config.sections.get("Tracking") or Tracking()
    accretion = _accretion_params(config, setup, section) if accretion_enabled(config, setup) \
        else None
    return TrackingModule(config.Snapshots.mean_molecular_weight,
                          config.Units.UnitVelocity_in_cm_per_s, config.Hydro.gamma,
                          section.skip_star_forming, accretion)

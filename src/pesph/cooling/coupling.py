"""Coupling of :class:`~pesph.cooling.CoolingModel` to the engine's time-step loop.

:class:`CoolingHook` is the subgrid hook that the driver passes to ``engine.step(hook)``
(docs/engine-api.md). The engine calls it once per step, after the densities and forces of the
step have been computed and before the kicks and the new time-step assignment. For every
*active* particle the hook

1. takes the particle's entropy at the middle of the step that just ended, A (recorded by
   :meth:`CoolingHook.after_step`, because the kicks apply a rate set now from that mid-point to
   the middle of the next step), and the specific energy at the **kernel (mass) density**,
   ``u_k = A rho^(gamma-1) / (gamma-1)`` (Huang et al. 2019, hereafter H19, §4.2: PESPH uses the
   traditional volume-derived density for subgrid models such as cooling; H19 eq. 6 defines
   P = A rho^gamma for the entropy formulation);
2. integrates the cooling over the length of the step that just ended,
   ``dt = 2**timebin * dt_tick``, with the module's implicit (backward-Euler) update
   ``u_new = model.update_energy(u_k, rho, dt, z, Z)`` (docs/cooling.md §2.5; also over 1.5 dt,
   and keeps the smaller rate, so that a step that grows cannot overshoot the solution);
3. converts the result to an entropy rate at fixed density, ``A_new = A u_new / u_k`` and
   ``dA/dt = (A_new - A) / dt``, which ``engine.add_entropy_rate`` adds to the hydrodynamic
   dA/dt. The kicks then apply it over the closing half of the step that just ended and the
   opening half of the next one (operator splitting in the manner of GADGET-2, Springel 2005).

Star-forming ISM particles (the gas field ``StarForming`` that the star-formation module's C++
part sets before the Python hooks run, docs/star-formation.md) get no cooling rate and no
cooling time-step limit: their cooling is part of the Springel & Hernquist (2003) two-phase
model, which sets their entropy rate. They stay in the bookkeeping below with a zero rate.

The hook is the ``cooling`` subgrid module (:mod:`pesph.subgrid`): the driver attaches it to the
engine, which then owns its per-particle state as module fields (permuted, restarted and grown
with the particles), calls :meth:`CoolingHook.start` once, the hook inside every step and
:meth:`CoolingHook.after_step` after it; :meth:`CoolingHook.radiated_now` is the energy removed
so far, for the energy bookkeeping (docs/cooling.md §8).

Units: the engine works in the code units of the run's ``Units`` section; the cooling module
is cgs and physical. Code density times ``UnitMass_in_g / UnitLength_in_cm^3`` is g cm^-3, code u
times ``UnitVelocity_in_cm_per_s^2`` is erg g^-1, code time times
``UnitLength_in_cm / UnitVelocity_in_cm_per_s`` is s. Comoving runs use
:class:`ComovingCoolingHook`: the physical density is ``rho_comoving / a^3`` and
``u = A rho_phys^(gamma-1) / (gamma-1)`` (the GADGET-2 convention for the comoving entropic
function), and steps on the ln a timeline are converted to physical seconds exactly.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from pesph.subgrid import FieldSpec, RunSetup, SubgridModule, register

from .model import CoolingModel, shared_model

#: IC dataset holding per-particle total metal mass fractions (GADGET/SWIFT name)
IC_METALLICITY = "PartType0/Metallicity"


def read_ic_metallicity(path, n: int) -> np.ndarray | None:
    """Per-particle metal mass fractions from an IC file, or None if it has none.

    Parameters
    ----------
    path : path-like
        HDF5 IC file (GADGET/SWIFT layout).
    n : int
        Number of gas particles (the dataset must have this length).

    Returns
    -------
    ndarray or None
        ``PartType0/Metallicity`` (1-D, total metal mass fraction Z in [0, 1)) in file order,
        i.e. matching ``PartType0/ParticleIDs``.

    Raises
    ------
    pesph.errors.InputError
        If the dataset is not 1-D of length n or holds values outside [0, 1).
    """
    import h5py

    from pesph.errors import InputError

    with h5py.File(path, "r") as f:
        if IC_METALLICITY not in f:
            return None
        data = np.asarray(f[IC_METALLICITY][()])
    if data.ndim != 1 or len(data) != n or not np.issubdtype(data.dtype, np.number):
        raise InputError(f"{path}: {IC_METALLICITY} has shape {data.shape} ({data.dtype}), "
                         f"expected ({n},) total metal mass fractions")
    data = data.astype(float)
    if not np.all((data >= 0) & (data < 1)):
        raise InputError(f"{path}: {IC_METALLICITY} has values outside [0, 1) (it must be the "
                         "metal mass fraction Z, not Z/Z_sun)")
    return data



def ic_metallicity(setup) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``(Z, ids)`` of the gas of a new run's initial conditions (``PartType0/Metallicity``, see
    :func:`read_ic_metallicity`), or ``(None, None)`` without that dataset or on a restart.
    ``setup`` is the run's :class:`pesph.subgrid.RunSetup`: its ``extras["ids"]`` are the IDs of
    every particle as read, gas first in file order, so the gas IDs are the first
    ``type_counts[0]`` (a snapshot of a cosmological run as ICs also holds dark matter and stars,
    whose IDs the gas's Metallicity does not cover)."""
    if setup.restart_state is not None or setup.ic_file is None:
        return None, None
    n_gas = int(setup.type_counts[0]) if sum(setup.type_counts) else len(setup.extras["ids"])
    Z = read_ic_metallicity(setup.ic_file, n_gas)
    if Z is None:
        return None, None
    return Z, np.asarray(setup.extras["ids"])[:n_gas]

#: Per-particle state of the uniform-time hook, as engine-owned module fields (gas only)
_MID_A, _RATE_C, _RATE_D, _MID_T, _E_MID = ("CoolingMidStepEntropy", "CoolingEntropyRate",
                                           "CoolingHydroEntropyRate", "CoolingMidStepTime",
                                           "CoolingRadiatedEnergy")
#: Per-particle total metal mass fraction Z (module field, when not one value for all)
METALLICITY_FIELD = "Metallicity"
#: The enrichment module's element mass fractions (pesph.subgrid.enrichment), read by the
#: element-by-element ``wiersma09`` metal cooling (W09 eq. 3)
ENRICHMENT_OWNER = "enrichment"
ELEMENT_FIELDS = {"C": "ElementAbundance/Carbon", "O": "ElementAbundance/Oxygen",
                  "Si": "ElementAbundance/Silicon", "Fe": "ElementAbundance/Iron"}


class CoolingHook(SubgridModule):
    """Subgrid module applying radiative cooling and photoheating to the active particles.

    Parameters
    ----------
    model : CoolingModel
        The run's cooling model (one per run; its tables are cached between steps).
    unit_length_cm, unit_mass_g, unit_velocity_cms : float
        The run's code units in cgs (GADGET names ``UnitLength_in_cm`` etc.).
    redshift : float
        Redshift used for the UV background and the CMB (fixed in non-cosmological runs: the
        ``Cooling.redshift`` parameter).
    metallicity : float or array_like
        Total metal mass fraction Z: one value for every particle, or one per particle given
        together with ``ids`` (stored in the engine's ``Metallicity`` field when the hook
        starts, after which it moves with the particles).
    ids : array_like of int, optional
        Particle IDs of a per-particle ``metallicity`` array.
    scale_factor : float
        Cosmological scale factor a (1 for non-cosmological runs): physical density is
        rho_code / a^3.
    dt_to_seconds : callable, optional
        ``f(dt_code) -> dt_s`` converting the step length on the engine's timeline to physical
        seconds; default: multiply by the code time unit (non-cosmological runs).
    reference : bool, optional
        Evaluate the rates and the implicit update with the NumPy reference implementation
        (:meth:`CoolingModel.update_energy`) instead of the engine's C++ evaluation of the same
        tables (``update_energy(..., engine=True)``, the default; equal to round-off,
        docs/cooling.md §2.6). Comoving runs then also cool in this Python hook instead of the
        engine's ``cooling`` module. Default: the class attribute ``reference`` (False).

    Attributes
    ----------
    radiated : float
        Energy removed from the gas by net cooling [code energy units, UnitMass
        UnitVelocity^2] in the entropy changes the kicks have applied up to the particles'
        current mid-steps (negative where photoheating dominates); see :meth:`radiated_now`.
    last_radiated : float
        sum of m (u_k - u_new) over the active particles of the most recent call (what the
        cooling model removed over that step).
    calls : int
        Number of calls (steps) so far.
    """

    name = "cooling"
    extensive_state = ("radiated",)
    #: use the NumPy reference instead of the engine's evaluation (see ``reference`` above)
    reference = False
    fields = tuple(FieldSpec(n, units=u) for n, u in (
        (_MID_A, "entropic function A at the particle's mid-step"),
        (_RATE_C, "cooling entropy rate dA/dt set at the last step"),
        (_RATE_D, "total entropy rate dA/dt after the last step"),
        (_MID_T, "time of the particle's mid-step"),
        (_E_MID, "energy removed by cooling up to the mid-step")))

    def __init__(self, model: CoolingModel, unit_length_cm: float, unit_mass_g: float,
                 unit_velocity_cms: float, redshift: float = 0.0, metallicity=0.0, ids=None,
                 scale_factor: float = 1.0, dt_to_seconds: Callable[[np.ndarray], np.ndarray]
                 | None = None, reference: bool | None = None):
        self.model = model
        if reference is not None:
            self.reference = bool(reference)
        self.density_to_cgs = float(unit_mass_g) / float(unit_length_cm) ** 3
        self.u_to_cgs = float(unit_velocity_cms) ** 2
        self.time_to_s = float(unit_length_cm) / float(unit_velocity_cms)
        self.redshift = float(redshift)
        self.scale_factor = float(scale_factor)
        self.dt_to_seconds = dt_to_seconds
        Z = np.asarray(metallicity, dtype=float)
        if Z.ndim == 0:
            self._Z_initial = None
            self._Z = float(Z)
        else:
            if ids is None:
                raise ValueError("metallicity: a per-particle array needs the particle ids")
            ids = np.asarray(ids, dtype=np.uint64)
            if ids.shape != Z.shape:
                raise ValueError("metallicity and ids differ in length")
            order = np.argsort(ids, kind="stable")
            self._Z_initial = (ids[order], Z[order])
            self._Z = None
            self.fields = self.fields + (FieldSpec(METALLICITY_FIELD, units="metal mass fraction"),)
        self.radiated = 0.0
        self.last_radiated = 0.0
        self.calls = 0
        self._engine = None
        self._pending = None
        self._last = None

    @classmethod
    def from_config(cls, config, model: CoolingModel | None = None, metallicity=None,
                    ids=None) -> "CoolingHook":
        """Build the hook of a run from its resolved configuration.

        Parameters
        ----------
        config : pesph.config.Config
            Must have the ``Cooling`` and ``Units`` sections.
        model : CoolingModel, optional
            Reuse an existing model; default: built from ``config.Cooling``.
        metallicity, ids : array_like, optional
            Per-particle metallicities (by particle ID) replacing ``Cooling.metallicity``.
        """
        cooling, units = config.Cooling, config.Units
        if model is None:
            model = CoolingModel(cooling.to_model_config())
        Z = cooling.metallicity if metallicity is None else metallicity
        cosmo = config.sections.get("Cosmology")
        if cosmo is not None and cosmo.enabled and cls is CoolingHook:
            return ComovingCoolingHook(model, units.UnitLength_in_cm, units.UnitMass_in_g,
                                       units.UnitVelocity_in_cm_per_s, metallicity=Z, ids=ids,
                                       hubble_param=cosmo.h if cosmo.h_scaled_units else 1.0)
        return cls(model, units.UnitLength_in_cm, units.UnitMass_in_g,
                   units.UnitVelocity_in_cm_per_s, redshift=cooling.redshift, metallicity=Z,
                   ids=ids, scale_factor=1.0)

    def metallicity_of(self, ids) -> np.ndarray | float:
        """Metal mass fraction of the particles with these IDs (a scalar if it is constant)."""
        if self._Z is not None:
            return self._Z
        if self._engine is None:
            table_ids, Z = self._Z_initial
        else:
            eng_ids = np.asarray(self._engine.ids, dtype=np.uint64)
            order = np.argsort(eng_ids, kind="stable")
            table_ids, Z = eng_ids[order], np.asarray(self._engine.field(METALLICITY_FIELD))[order]
        ids = np.asarray(ids, dtype=np.uint64)
        k = np.minimum(np.searchsorted(table_ids, ids), len(table_ids) - 1)
        if np.any(table_ids[k] != ids):
            raise ValueError("metallicity: particle IDs missing from the metallicity table")
        return Z[k]

    def _evolving(self) -> bool:
        """Whether the enrichment module owns the metallicities (then they evolve and replace
        Cooling.metallicity: ``cie`` and ``photoionised`` scale with Z, ``wiersma09`` takes C,
        O, Si, Fe of each particle)."""
        key = (id(self._engine), self._engine.generation)
        if getattr(self, "_evolving_key", None) != key:
            self._evolving_key = key
            self._evolving_now = any(f["name"] == METALLICITY_FIELD
                                     and f["owner"] == ENRICHMENT_OWNER
                                     for f in self._engine.field_specs)
        return self._evolving_now

    def _metallicity_active(self, active) -> np.ndarray | float:
        if self._Z is not None and not self._evolving():
            return self._Z
        return np.asarray(self._engine.field(METALLICITY_FIELD))[active]

    def _abundances_active(self, active) -> dict | None:
        """C, O, Si, Fe mass fractions of the active particles for element-by-element cooling."""
        source = self.model.metal_source
        if source is None or source.name != "wiersma09" or not self._evolving():
            return None
        return {k: np.asarray(self._engine.field(n))[active] for k, n in ELEMENT_FIELDS.items()}

    # ------------------------------------------------------------------ per-particle state
    def attach(self, engine) -> None:
        super().attach(engine)
        self._engine = engine

    def _field(self, name) -> np.ndarray:
        return self._engine.field(name)

    def start(self, engine) -> None:
        """Record the initial state (call once, after the engine is built, before stepping).

        The engine's constructor has already applied the opening half-kick of the first step
        (without cooling), so the mid-step entropy is A + dt/2 dA/dt.
        """
        self.attach(engine)
        if self._Z_initial is not None:
            table_ids, Z = self._Z_initial
            ids = np.asarray(engine.ids, dtype=np.uint64)
            k = np.minimum(np.searchsorted(table_ids, ids), len(table_ids) - 1)
            gas = np.asarray(engine.type) == 0
            if np.any(table_ids[k][gas] != ids[gas]):
                raise ValueError("metallicity: particle IDs missing from the metallicity table")
            self._field(METALLICITY_FIELD)[:] = np.where(gas, Z[k], 0.0)
        self._start_state(engine)

    def _start_state(self, engine) -> None:
        A = np.asarray(engine.entropy, dtype=float)
        D = np.asarray(engine.dAdt, dtype=float)
        dt = np.exp2(np.asarray(engine.timebin).astype(float)) * float(engine.dt_tick)
        self._field(_MID_A)[:] = np.maximum(A + 0.5 * dt * D, 0.5 * A)
        self._field(_RATE_C)[:] = 0.0
        self._field(_RATE_D)[:] = D
        self._field(_MID_T)[:] = float(engine.time) + 0.5 * dt
        self._field(_E_MID)[:] = 0.0
        self._last = None

    def get_state(self) -> dict:
        """Scalars needed to continue bit for bit from a restart file (the per-particle state
        is in the engine's module fields, which the engine's own state carries)."""
        return {"radiated": np.float64(self.radiated), "calls": np.int64(self.calls),
                "per_particle_Z": self._Z is None}

    def set_state(self, state: dict) -> None:
        """Restore what :meth:`get_state` returned (after :meth:`attach`)."""
        self.radiated = float(state["radiated"])
        self.calls = int(state["calls"])
        self._last = None
        self._pending = None

    def energy_removed(self, engine) -> float:
        return self.radiated_now(engine)

    # ------------------------------------------------------------------ the hook
    def after_forces(self, engine) -> None:
        self(engine)

    def __call__(self, engine) -> None:
        """Cool the engine's active particles (see the module docstring).

        The kicks integrate an entropy rate set here over the closing half of the step that
        just ended and the opening half of the next one, i.e. from the middle of the last step
        to the middle of the next. The cooling is therefore integrated from the particle's
        mid-step entropy (recorded by :meth:`after_step`) over ``dt`` = the step that just ended
        (equal to that interval when the step length does not change), and the rate is the one
        that reaches the implicit solution over it. So that a step that grows (by at most a
        factor 2, i.e. an interval of 1.5 dt) does not carry the gas past the solution, the rate
        is also limited to the one that reaches the implicit solution over 1.5 dt.
        """
        if self._engine is not engine:
            self.start(engine)
        self.calls += 1
        active = _active_gas(engine)
        self.last_radiated = 0.0
        if active.size == 0:
            return
        gm1 = float(engine.params.hydro.gamma) - 1.0
        rho = np.asarray(engine.density)[active]              # kernel density, code units
        mass = np.asarray(engine.mass)[active]
        dt = np.exp2(np.asarray(engine.timebin)[active].astype(float)) * float(engine.dt_tick)
        A = self._field(_MID_A)[active]
        rho_phys = rho / self.scale_factor ** 3
        e_per_A = rho_phys ** gm1 / gm1                       # u = A rho^(gamma-1)/(gamma-1)
        u_k = A * e_per_A                                     # H19 eq. 6 at the kernel density
        to_s = (self.dt_to_seconds if self.dt_to_seconds is not None
                else (lambda d: d * self.time_to_s))
        Z = self._metallicity_active(active)
        ab = self._abundances_active(active)
        rho_cgs = rho_phys * self.density_to_cgs
        cxx = not self.reference
        u1 = self.model.update_energy(u_k * self.u_to_cgs, rho_cgs, to_s(dt), self.redshift,
                                      Z, ab, engine=cxx) / self.u_to_cgs
        u2 = self.model.update_energy(u_k * self.u_to_cgs, rho_cgs, to_s(1.5 * dt),
                                      self.redshift, Z, ab, engine=cxx) / self.u_to_cgs
        r1 = (u1 - u_k) / dt
        r2 = (u2 - u_k) / (1.5 * dt)
        rate_u = np.where(np.abs(r2) < np.abs(r1), r2, r1)    # du/dt, code units
        sf = _star_forming(engine, active)
        if sf is not None:  # two-phase ISM particles: no rate (kept in the bookkeeping)
            rate_u = np.where(sf, 0.0, rate_u)
            u1 = np.where(sf, u_k, u1)
        C_new = rate_u / e_per_A                              # dA/dt at fixed density
        engine.add_entropy_rate(active.astype(np.uint32), C_new)
        if self.model.config.cooling_timestep is not None:
            # Optional criterion: the next step <= cooling_timestep x t_cool (code time units).
            dt_cool_s = self.model.cooling_timestep(u1 * self.u_to_cgs, rho_cgs, self.redshift,
                                                    Z, ab, engine=cxx)
            finite = np.isfinite(dt_cool_s) & (dt_cool_s > 0)
            if sf is not None:
                finite &= ~sf
            if np.any(finite):
                s_per_code = to_s(1.0)
                engine.limit_timestep(active[finite].astype(np.uint32),
                                      dt_cool_s[finite] / s_per_code)
        self.last_radiated = float(np.sum(mass * (u_k - u1)))
        # Kept by particle ID, not row: between this hook and after_step a run across domains
        # removes its ghosts and so moves the rows (pesph.parallel.step).
        ids = np.asarray(engine.ids, dtype=np.uint64)[active]
        order = np.argsort(ids, kind="stable")
        self._pending = (ids[order], C_new[order], (mass * e_per_A)[order], dt[order])

    def after_step(self, engine) -> None:
        """Record the mid-step entropies of the particles whose step just ended.

        Call after every ``engine.step(hook)``; ``engine.active`` still marks them, their
        ``timebin`` is the new step's and ``entropy``/``dAdt`` are the synchronised values.
        Particles a module converted in the step (no longer gas) drop out; spawned particles are
        appended, so the indices of the others hold.
        """
        pending, self._pending = self._pending, None
        if pending is None:
            self._last = None
            return
        cooled_ids, C_all, m_e_all, dt_all = pending
        # The active gas now: the particles the hook cooled, less those a module converted
        # (gas -> star) or removed in the step, which drop out of the bookkeeping.
        act = _active_gas(engine)
        ids = np.asarray(engine.ids, dtype=np.uint64)[act]
        k = np.minimum(np.searchsorted(cooled_ids, ids), max(len(cooled_ids) - 1, 0))
        if len(ids) and (len(cooled_ids) == 0 or np.any(cooled_ids[k] != ids)):
            raise RuntimeError("CoolingHook.after_step: the active particles differ from those "
                               "the hook cooled (call it right after engine.step(hook))")
        C_new, m_e, dt_old = C_all[k], m_e_all[k], dt_all[k]
        A = np.asarray(engine.entropy)[act]
        D = np.asarray(engine.dAdt)[act]
        dt_new = np.exp2(np.asarray(engine.timebin)[act].astype(float)) * float(engine.dt_tick)
        t = float(engine.time)
        A_mid_f, E_mid_f = self._field(_MID_A), self._field(_E_MID)
        # What conserved() shows for these particles until they are drifted: the prediction of
        # the step that just ended (the engine does not refresh u after the kicks).
        # (with the IDs of those rows: a repartition between steps moves them)
        self._last = (act, ids, E_mid_f[act] + m_e * self._predicted(act, t))
        A_mid = np.maximum(A + 0.5 * dt_new * D, 0.5 * A)     # the engine's opening kick
        # Entropy change given to cooling from the last mid-step to this one: C times the
        # interval, less what the kicks' floor (A >= A/2 per half-kick) withheld.
        interval = 0.5 * (dt_old + dt_new)
        applied = C_new * interval + ((A_mid - A_mid_f[act]) - D * interval)
        E_mid_f[act] += m_e * applied
        self.radiated -= float(np.sum(m_e * applied))
        A_mid_f[act] = A_mid
        self._field(_RATE_C)[act] = C_new
        self._field(_RATE_D)[act] = D
        self._field(_MID_T)[act] = t + 0.5 * dt_new

    def _predicted(self, idx, t):
        """Cooling part of the entropy change the engine's prediction adds after mid-step."""
        tau = t - self._field(_MID_T)[idx]
        A, D = self._field(_MID_A)[idx], self._field(_RATE_D)[idx]
        return (np.maximum(A + D * tau, 0.5 * A) - A) - (D - self._field(_RATE_C)[idx]) * tau

    def radiated_now(self, engine) -> float:
        """Energy removed by cooling in the engine's current (predicted) state [code units].

        Per particle: the cooling energy in its mid-step entropy plus the part of its current
        rate that the prediction applies from the middle of its step to now,
        m rho^(gamma-1)/(gamma-1) C (t - t_mid), so that ``total + radiated_now`` stays equal
        to the initial energy up to the time-integration error.
        """
        if self._engine is not engine:
            return self.radiated
        gm1 = float(engine.params.hydro.gamma) - 1.0
        gas = np.asarray(engine.type) == 0
        rho = np.asarray(engine.density) / self.scale_factor ** 3
        m_e = np.where(gas, np.asarray(engine.mass) * rho ** gm1 / gm1, 0.0)
        E = np.where(gas, self._field(_E_MID) + m_e * self._predicted(slice(None), float(engine.time)), 0.0)
        if self._last is not None and len(self._last[0]) and self._last[0].max() < len(E):
            rows, ids, values = self._last
            if np.array_equal(np.asarray(engine.ids, dtype=np.uint64)[rows], ids):
                E[rows] = values
        return -float(np.sum(E))


def _active_gas(engine) -> np.ndarray:
    """Indices of the engine's active gas particles (collisionless particles are never cooled)."""
    return np.flatnonzero(np.asarray(engine.active) & (np.asarray(engine.type) == 0))


#: Gas field the star-formation module's C++ part sets, before the Python hooks of the step, for
#: the two-phase ISM particles of Springel & Hernquist (2003): their cooling is part of that
#: model (pesph.subgrid.star_formation), so the cooling module gives them no rate of its own.
STAR_FORMING_FIELD = "StarForming"


def _star_forming(engine, active) -> np.ndarray | None:
    """Mask of the active particles that are star-forming ISM gas (None without star formation)."""
    if not any(f["name"] == STAR_FORMING_FIELD for f in engine.field_specs):
        return None
    return np.asarray(engine.field(STAR_FORMING_FIELD))[active] > 0


class ComovingCoolingHook(CoolingHook):
    """Cooling in comoving runs.

    Differences from :class:`CoolingHook` (which it otherwise follows):

    * the redshift of the UV background and the CMB, and the scale factor converting comoving
      to physical density (rho_phys = rho_c / a^3), follow the engine's scale factor
      (``engine.time`` is a);
    * the step that just ended is converted to physical seconds with the engine's exact
      ``factor("time", ...)`` (int dt over the particle's step on the ln a timeline);
    * the implicit update starts from the particle's synchronised entropy at the end of its step
      (``engine.entropy``), not a mid-step value; ``radiated`` sums m (u_k - u_new) per call,
      a diagnostic only (energy is not conserved in an expanding box anyway);
    * h-scaled units: code density is h^2 (1e10 Msun/kpc^3) and the code time unit is
      (kpc/(km/s))/h, so density_to_cgs and time_to_s take the factors of h.
    """

    def __init__(self, *args, hubble_param: float = 1.0, **kwargs):
        super().__init__(*args, **kwargs)
        # No mid-step bookkeeping: the only per-particle field is a per-particle metallicity.
        self.fields = tuple(f for f in self.fields if f.name == METALLICITY_FIELD)
        self.density_to_cgs *= hubble_param**2
        self.time_to_s /= hubble_param

    def cpp_params(self) -> dict[str, float]:
        """Parameters of the engine's ``cooling`` module (cpp/src/subgrid/cooling.cpp)."""
        f = self.model.config.cooling_timestep
        return {"density_to_cgs": float(self.density_to_cgs), "u_to_cgs": float(self.u_to_cgs),
                "time_to_s": float(self.time_to_s),
                "metallicity": float(self._Z) if self._Z is not None else 0.0,
                "cooling_timestep": 0.0 if f is None else float(f)}

    def attach(self, engine) -> None:
        """Declare the fields; unless in reference mode, add the engine's ``cooling`` module
        (an older restart file has none; a newer one re-creates it) and hand it the tables of
        the coming step's redshift."""
        super().attach(engine)
        if self.reference:
            if self.name in engine.modules:
                raise ValueError("cooling: this engine (restart file) cools in its C++ module; "
                                 "the reference hook cannot continue it")
            return
        if self.name not in engine.modules:
            engine.add_module(self.name, self.cpp_params())
        engine.set_cooling_tables(self._prepare_tables(engine))

    def _prepare_tables(self, engine):
        """The model's engine tables holding the UV-background nodes of the current redshift and
        of the end of the next step (the engine's next synchronisation point)."""
        z_now = 1.0 / float(engine.time) - 1.0
        z_next = 1.0 / float(engine.time_of_tick(float(engine.next_sync_tick))) - 1.0
        zs = [z_now, z_next]
        uvb = self.model.uvb
        if uvb.table is not None:  # every node in between (a step shortened by a wake-up)
            x0, x1 = np.log10(1.0 + max(z_next, 0.0)), np.log10(1.0 + max(z_now, 0.0))
            zs += [10.0**x - 1.0 for x in uvb._x if x0 < x < x1]
        return self.model.engine_tables(zs)

    def _start_state(self, engine) -> None:
        self._last = None

    def __call__(self, engine) -> None:
        if self._engine is not engine:
            self.start(engine)
        self.calls += 1
        self.last_radiated = 0.0
        if not self.reference:
            # the engine's cooling module has cooled the active gas inside this step
            self.last_radiated = float(engine.module_diagnostics()[self.name]["last_radiated"])
            self.radiated += self.last_radiated
            return
        active = _active_gas(engine)
        if active.size == 0:
            return
        a = float(engine.time)
        self.scale_factor = a
        self.redshift = 1.0 / a - 1.0
        gm1 = float(engine.params.hydro.gamma) - 1.0
        ti_now = float(engine.ti_current)
        bins = np.asarray(engine.timebin)[active].astype(int)
        dt = np.empty(active.size)  # physical duration of each particle's step, code units
        for b in np.unique(bins):
            dt[bins == b] = engine.factor("time", ti_now - 2.0**b, ti_now)
        A = np.asarray(engine.entropy)[active]
        rho_phys = np.asarray(engine.density)[active] / a**3
        mass = np.asarray(engine.mass)[active]
        e_per_A = rho_phys**gm1 / gm1
        u_k = A * e_per_A
        Z = self._metallicity_active(active)
        ab = self._abundances_active(active)
        rho_cgs = rho_phys * self.density_to_cgs
        u1 = self.model.update_energy(u_k * self.u_to_cgs, rho_cgs, dt * self.time_to_s,
                                      self.redshift, Z, ab) / self.u_to_cgs
        u2 = self.model.update_energy(u_k * self.u_to_cgs, rho_cgs, 1.5 * dt * self.time_to_s,
                                      self.redshift, Z, ab) / self.u_to_cgs
        r1 = (u1 - u_k) / dt
        r2 = (u2 - u_k) / (1.5 * dt)
        rate_u = np.where(np.abs(r2) < np.abs(r1), r2, r1)
        sf = _star_forming(engine, active)
        if sf is not None:  # two-phase ISM particles (pesph.subgrid.star_formation)
            rate_u = np.where(sf, 0.0, rate_u)
            u1 = np.where(sf, u_k, u1)
        engine.add_entropy_rate(active.astype(np.uint32), rate_u / e_per_A)  # per physical time
        if self.model.config.cooling_timestep is not None:
            dt_cool_s = self.model.cooling_timestep(u1 * self.u_to_cgs, rho_cgs, self.redshift,
                                                    Z, ab)
            finite = np.isfinite(dt_cool_s) & (dt_cool_s > 0)
            if sf is not None:
                finite &= ~sf
            if np.any(finite):
                engine.limit_timestep(active[finite].astype(np.uint32),
                                      dt_cool_s[finite] / self.time_to_s)
        self.last_radiated = float(np.sum(mass * (u_k - u1)))
        self.radiated += self.last_radiated

    def after_step(self, engine) -> None:
        if not self.reference:  # the nodes of the next step, once per node change
            self._prepare_tables(engine)

    def radiated_now(self, engine) -> float:
        return self.radiated


@register("cooling", order=20)
def _cooling_module(config, setup: RunSetup) -> CoolingHook | None:
    """The cooling module of runs with ``Cooling.enabled`` (docs/cooling.md, "Using cooling")."""
    cooling = config.sections.get("Cooling")
    if cooling is None or not cooling.enabled:
        return None
    model = shared_model(cooling.to_model_config())  # star formation uses the same tables
    Z, ids = None, None
    enrichment = config.sections.get("Enrichment")
    if enrichment is not None and enrichment.enabled:
        pass  # the enrichment module owns the per-particle metallicities (also from the ICs)
    elif setup.restart_state is None and setup.ic_file is not None:
        Z, ids = ic_metallicity(setup)
        if Z is not None:
            import logging

            logging.getLogger("pesph").info(
                "cooling: per-particle metallicities from %s:%s (replacing Cooling.metallicity)",
                setup.ic_file, IC_METALLICITY)
    elif setup.restart_state is not None and setup.restart_state.get("per_particle_Z", False):
        # The values live in the engine's Metallicity field (restored with the engine state).
        Z, ids = np.zeros(1), np.zeros(1, dtype=np.uint64)
    hook = CoolingHook.from_config(config, model=model, metallicity=Z, ids=ids)
    return hook

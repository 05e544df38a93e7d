"""The parameter-file sections, one validated dataclass each.

These dataclasses own the names, defaults, bounds and documentation of every parameter; the
reference example and the table of ``docs/engine-api.md`` are generated from them
(:mod:`pesph.config.reference`), and the C++ ``EngineParams`` defaults are tested to equal them.
The defaults are the PESPH choices of Huang et al. (2019): pressure-entropy, quintic kernel with
128 neighbours, Morris & Monaghan viscosity, limiter on.
Each class may define ``_check()``, returning ``(key, problem)`` pairs for constraints that
involve several fields of the section; constraints across sections live in
:mod:`pesph.config.loader`.
"""

from __future__ import annotations

from dataclasses import dataclass

from pesph import units
from pesph.config.fields import REQUIRED, param


@dataclass
class Units:
    """Internal unit system, as cgs values (GADGET names). Defaults: kpc, 1e10 Msun, km/s."""

    UnitLength_in_cm: float = param(units.UNIT_LENGTH_CM, "length unit in cm (default 1 kpc)",
                                    gt=0)
    UnitMass_in_g: float = param(units.UNIT_MASS_G, "mass unit in g (default 1e10 Msun)", gt=0)
    UnitVelocity_in_cm_per_s: float = param(units.UNIT_VELOCITY_CM_PER_S, "velocity unit in "
                                            "cm/s (default 1 km/s); the time unit is length / "
                                            "velocity (0.9778 Gyr)", gt=0)

    def system(self) -> units.UnitSystem:
        """These units as a :class:`pesph.units.UnitSystem`."""
        return units.UnitSystem(self.UnitLength_in_cm, self.UnitMass_in_g,
                                self.UnitVelocity_in_cm_per_s)

    @property
    def UnitTime_in_s(self) -> float:
        """Time unit implied by length and velocity (0.9778 Gyr for the defaults)."""
        return self.system().time_s

    @property
    def UnitDensity_in_cgs(self) -> float:
        """Density unit in g/cm^3."""
        return self.system().density_g_per_cm3

    @property
    def UnitEnergy_in_cgs(self) -> float:
        """Energy unit in erg."""
        return self.system().energy_erg


#: Largest step in ln a of cosmological runs when TimeIntegration.dt_max is null (GADGET's
#: MaxSizeTimestep; also the PM step).
COSMOLOGICAL_DT_MAX = 0.025

FORMULATIONS = ("density-entropy", "pressure-entropy")
KERNELS = ("cubic", "quintic", "wendland-c2", "wendland-c4")
VISCOSITIES = ("constant", "mm97", "cd10")


@dataclass
class Run:
    """A whole run of Huang et al. (2019) Table 1 (pesph.config.presets.RUN_PRESETS)."""

    preset: str | None = param(None, "Table 1 row applied before the explicit values: numerics, "
                                     "cooling, UV background, star formation and winds "
                                     "(desph-nw, pesph-nw, desph, pesph, pesph-hm12, "
                                     "pesph-hm12-ac); null for none")


@dataclass
class Hydro:
    """SPH formulation (Huang et al. 2019, section 2.1)."""

    preset: str | None = param(None, "named scheme applied before the explicit values "
                                     "(desph, pesph, pesph-cd10-ac: the numerics of rows of "
                                     "Huang et al. 2019 Table 1; Run.preset for whole rows); "
                                     "null for none")
    formulation: str = param("pressure-entropy", "density-entropy (DESPH) or pressure-entropy "
                                                 "(PESPH, Hopkins 2013)", choices=FORMULATIONS)
    gamma: float = param(5.0 / 3.0, "adiabatic index", gt=1.0)
    density_contrast_limit: float | None = param(
        None, "optional PESPH clamp of x_i/x_j in the grad-h factors; null (default): off. A "
              "finite value breaks the exact-gradient form of the force and energy conservation "
              "(docs/validation.md)", ge=1.0)


@dataclass
class Kernel:
    """Smoothing kernel and neighbour number."""

    name: str = param("quintic", "kernel: cubic, quintic, wendland-c2 or wendland-c4",
                      choices=KERNELS)
    n_ngb: float = param(128.0, "effective neighbour number N = (4 pi/3) H^3 sum_j W_ij", ge=8)
    n_ngb_tolerance: float = param(0.5, "allowed |N - n_ngb| in the smoothing-length iteration",
                                   gt=0)
    h_min: float = param(0.0, "lower bound on the kernel support radius H", ge=0)
    h_max: float | None = param(None, "upper bound on H; null for none", gt=0)

    def _check(self):
        if self.h_max is not None and self.h_max <= self.h_min:
            yield "h_max", f"must be > h_min ({self.h_min}), got {self.h_max}"


@dataclass
class Viscosity:
    """Artificial viscosity (Huang et al. 2019, section 2.3)."""

    scheme: str = param("mm97", "constant, mm97 (Morris & Monaghan 1997) or cd10 "
                                "(Cullen & Dehnen 2010)", choices=VISCOSITIES)
    alpha: float = param(1.0, "alpha of the constant scheme", ge=0)
    balsara: bool = param(True, "multiply the viscosity by the mean Balsara (1995) factor")
    alpha_min: float = param(0.1, "minimum (and initial) alpha of mm97/cd10", ge=0)
    alpha_max: float = param(2.0, "maximum alpha of mm97/cd10 (the cd10 runs of Huang et al. "
                                  "2019 use 1.5)", gt=0)
    decay_length: float = param(3.73, "l of the decay time: mm97 gadget3 1/tau = "
                                      "sqrt((gamma-1)/(2 gamma)) v_sig/(2 l H), mm97 literal tau = "
                                      "H/(2 l c) (Huang et al. 2019 eq. 14), cd10 tau = H/(l v_sig) "
                                      "(Huang et al. 2019 eq. 21)", gt=0)
    source: float = param(2.0, "S_0 of the mm97 source term (Huang et al. 2019 eq. 15)", ge=0)
    mm97_form: str = param("gadget3", "reading of the mm97 decay time and source: gadget3 "
                                      "(GADGET-3 time-dependent viscosity: Balsara-weighted source "
                                      "S_0/ln((gamma+1)/(gamma-1)), decay on v_sig/H) or literal "
                                      "(eqs. 14-15 as printed)", choices=("gadget3", "literal"))
    cd10_convergent_only: bool = param(False, "cd10: alpha grows only where div v < 0 "
                                              "(Huang et al. 2019 section 2.3, used in "
                                              "cosmological runs)")

    def _check(self):
        if self.alpha_min > self.alpha_max:
            yield "alpha_min", f"must be <= alpha_max ({self.alpha_max}), got {self.alpha_min}"
        if self.cd10_convergent_only and self.scheme != "cd10":
            yield "cd10_convergent_only", f"only applies to scheme cd10, not {self.scheme}"


@dataclass
class Conduction:
    """Artificial conduction (Huang et al. 2019 eq. 22; Read & Hayfield 2012)."""

    enabled: bool = param(False, "switch artificial conduction on")
    alpha_cond: float = param(0.25, "conduction coefficient alpha_cond", ge=0)


@dataclass
class TimeIntegration:
    """Time interval and time-step criteria (Huang et al. 2019, section 2.5)."""

    time_begin: float = param(0.0, "start time (internal units; a scale factor in cosmological "
                                   "runs)")
    time_end: float = param(REQUIRED, "end time (internal units; a scale factor in cosmological "
                                      "runs), > time_begin", example=0.01)
    courant: float = param(0.15, "Courant factor C: dt = 2 C H / v_sig", gt=0, le=1)
    eta_acc: float = param(0.025, "acceleration criterion dt = sqrt(2 eta H / |a|)", gt=0)
    eta_thermal: float | None = param(0.1, "thermal criterion dt = eta_thermal A / |dA/dt| on the "
                                           "hydrodynamic entropy rate (viscous heating and "
                                           "conduction); null: off", gt=0)
    dt_max: float | None = param(None, "largest step (in ln a in cosmological runs); null: "
                                        "time_end - time_begin, or "
                                        f"{COSMOLOGICAL_DT_MAX} with Cosmology.enabled", gt=0)
    dt_min: float = param(0.0, "floor on the step: shorter steps are raised to it", ge=0)
    limiter: bool = param(True, "Durier & Dalla Vecchia (2012) time-step limiter")
    limiter_bins: int = param(2, "max time-bin difference to a neighbour (2: f_step = 4)", ge=1,
                              le=10)

    def _check(self):
        if self.time_end is not None and not self.time_end > self.time_begin:
            yield "time_end", f"must be > time_begin ({self.time_begin}), got {self.time_end}"
        if self.dt_max is not None and self.dt_max < self.dt_min:
            yield "dt_max", f"must be >= dt_min ({self.dt_min}), got {self.dt_max}"


@dataclass
class InitialConditions:
    """Initial-condition file and the box it lives in."""

    file: str = param(REQUIRED, "HDF5 IC file (GADGET/SWIFT layout); relative paths are "
                                "relative to the parameter file", example="ics.hdf5")
    periodic: bool = param(False, "periodic box spanning [0, box_size)")
    box_size: list[float] | None = param(None, "box edge lengths (one number for a cube, or "
                                               "three); null: the file's Header/BoxSize", gt=0,
                                         length=3)
    h_guess: float | None = param(None, "initial guess of H for every particle; null: the "
                                        "file's SmoothingLength, else a tree estimate", gt=0)


@dataclass
class Snapshots:
    """Snapshot schedule and content."""

    basename: str = param("snapshot", "file name prefix: <basename>_NNNN.hdf5")
    subdir: str = param("", "directory for snapshots, relative to the output directory")
    delta_time: float | None = param(None, "interval between snapshots from time_first; null "
                                            "(with no times or redshifts): only the final "
                                            "snapshot", gt=0)
    time_first: float | None = param(None, "time of the first snapshot; null: time_begin")
    times: list[float] | None = param(None, "explicit list of output times, e.g. [0.001, "
                                            "0.005] (instead of delta_time); scale factors in "
                                            "cosmological runs")
    redshifts: list[float] | None = param(None, "cosmological runs: output redshifts (instead "
                                                "of times; any order)", ge=0)
    fields: list[str] | None = param(None, "PartType0 datasets to write; null for all")
    mean_molecular_weight: float = param(0.588, "mu used for the Temperature field (0.588: "
                                                "fully ionised primordial gas, X = 0.76)", gt=0)

    def _check(self):
        if sum(x is not None for x in (self.delta_time, self.times, self.redshifts)) > 1:
            yield "times", "give only one of delta_time, times and redshifts"
        if self.times is not None and sorted(self.times) != self.times:
            yield "times", "must be in increasing order"


@dataclass
class Statistics:
    """Conservation diagnostics written to statistics.csv."""

    every_n_steps: int = param(10, "write a statistics.csv row every N steps", ge=1)


@dataclass
class Restarts:
    """Restart files (restart/restart.hdf5 in the output directory)."""

    enabled: bool = param(True, "write restart files (on Ctrl-C, periodically and at the end)")
    every_wall_minutes: float = param(60.0, "wall-clock minutes between periodic restart "
                                            "dumps; 0 for none", ge=0)
    keep_good_state: bool = param(True, "keep the last checked state on disk "
                                        "(restart/last_good.hdf5, deleted at the end of the run), "
                                        "made the restart file if a non-finite state appears "
                                        "(costs the disk space of one restart file, no memory); "
                                        "false: the restart files on disk are left as they were")


@dataclass
class Tree:
    """Neighbour tree."""

    leaf_size: int = param(32, "particles per tree leaf: the granularity at which a particle skips "
                               "parts of its group's candidate list, and the gravity walk's "
                               "direct-summation unit (docs/performance.md)", ge=1, le=256)
    group_size: int = param(256, "particles per SPH group: the topmost tree nodes with at most this "
                                 "many particles share one candidate-neighbour list "
                                 "(docs/performance.md)", ge=1, le=4096)
    rebuild_fraction: float = param(0.1, "full tree rebuild (Morton sort) once the particle "
                                         "updates since the last exceed this fraction of N; "
                                         "refresh the bounds in between (GADGET's "
                                         "TreeDomainUpdateFrequency); 0: rebuild every step", ge=0)


@dataclass
class Gravity:
    """Self-gravity: tree (isolated boxes) or TreePM (periodic boxes); docs/gravity.md."""

    enabled: bool = param(False, "switch self-gravity on (needed for dark matter particles); "
                                 "TreePM in periodic boxes, the tree alone otherwise")
    G: float | None = param(None, "gravitational constant in internal units; null: from Units "
                                  "(43009.17 for kpc, 1e10 Msun, km/s)", gt=0)
    softening_gas: float = param(0.0, "Plummer-equivalent softening of gas (comoving in "
                                      "cosmological runs; spline support 2.8x)", ge=0)
    softening_dm: float = param(0.0, "Plummer-equivalent softening of dark matter (type 1) and "
                                     "other collisionless types", ge=0)
    softening_stars: float | None = param(None, "Plummer-equivalent softening of star particles "
                                                "(type 4); null: the gas softening they are "
                                                "born with", ge=0)
    max_physical_softening_gas: float | None = param(None, "cap on the physical gas softening "
                                                           "(GADGET SofteningMaxPhys); null: none",
                                                     gt=0)
    max_physical_softening_dm: float | None = param(None, "cap on the physical dark-matter "
                                                          "softening; null: none", gt=0)
    opening_angle: float = param(0.5, "Barnes-Hut opening angle of the first force evaluation",
                                 gt=0, lt=2)
    err_tol_force_acc: float = param(0.005, "GADGET relative opening criterion: open a node "
                                             "if G M l^2/r^4 > tol |a_old|", gt=0)
    tree_walk: str = param("auto", "tree walk: grouped (one per leaf, vectorised interaction "
                                   "lists), per-particle, or auto (docs/gravity.md)",
                           choices=("auto", "grouped", "per-particle"))
    pm_mesh: int | None = param(None, "PM mesh cells per side (periodic boxes); null: the power "
                                      "of two >= 2 N^(1/3) of the most numerous type", ge=8)
    r_split_cells: float = param(1.25, "TreePM split scale r_s in mesh cells (Springel 2005)",
                                 gt=0)
    r_cut_factor: float = param(4.5, "tree force cut at r_cut_factor * r_s", gt=0)
    output_accelerations: bool = param(False, "write GravAcceleration and Potential to "
                                              "snapshots")


@dataclass
class ExternalPotential:
    """A fixed analytic potential added to self-gravity, e.g. the dark halo of an isolated galaxy
    (Hernquist 1990; Navarro, Frenk & White 1997); isolated, non-comoving runs with Gravity
    enabled. Internal units; docs/gravity.md."""

    model: str = param("none", "none, hernquist (Phi = -G M/(r + a)) or nfw "
                               "(Navarro, Frenk & White 1997)", choices=("none", "hernquist", "nfw"))
    mass: float = param(0.0, "Hernquist total mass or NFW M_200 (internal mass units)", ge=0)
    scale_radius: float = param(0.0, "Hernquist a or NFW r_s (internal length units)", ge=0)
    concentration: float = param(10.0, "NFW concentration c = r_200 / r_s", gt=0)
    centre: list[float] = param([0.0, 0.0, 0.0], "centre of the potential (internal length)",
                                length=3)

    def _check(self):
        if self.model != "none" and not (self.mass > 0 and self.scale_radius > 0):
            yield "mass", f"model {self.model} needs mass > 0 and scale_radius > 0"


@dataclass
class Cosmology:
    """Comoving integration (GADGET conventions; docs/cosmology.md).

    With ``enabled`` the times of TimeIntegration and Snapshots are scale factors, dt_max is a
    step in ln a, lengths and masses are h-scaled (kpc/h, 1e10 Msun/h) unless h_scaled_units is
    false, and IC/snapshot velocities follow GADGET's u = v_pec / sqrt(a).
    """

    enabled: bool = param(False, "integrate in comoving coordinates with the scale factor as "
                                 "time")
    Omega_m: float = param(0.30, "matter density parameter today", ge=0)
    Omega_L: float = param(0.70, "cosmological-constant density parameter today")
    Omega_b: float = param(0.045, "baryon density parameter (headers, cooling)", ge=0)
    Omega_r: float = param(0.0, "radiation density parameter (0 as in GADGET-3)", ge=0)
    h: float = param(0.7, "H0 / (100 km/s/Mpc)", gt=0)
    h_scaled_units: bool = param(True, "lengths and masses in units / h (H0 = 0.1 internal)")

    def hubble0_internal(self, units: "Units") -> float:
        """H0 in internal time units (0.1 for kpc/h and km/s)."""
        h_factor = 1.0 if self.h_scaled_units else self.h
        return h_factor * units.system().hubble_100()


@dataclass
class Parallel:
    """Runs on several MPI ranks (``mpiexec -n N pesph run``; docs/mpi.md). Ignored on one rank."""

    imbalance_threshold: float = param(1.25, "repartition the domains when the measured load "
                                             "imbalance (max / mean over ranks of the busy "
                                             "seconds since the last decomposition) exceeds this",
                                       ge=1)
    check_every_n_steps: int = param(16, "steps between imbalance checks (each check is one "
                                         "allgather of a few numbers)", ge=1)
    memory_cap: float = param(1.5, "no domain holds more than this many times the mean particle "
                                   "number, whatever the work balance", ge=1)
    halo_margin: float = param(1.5, "ghosts are imported within this many times the largest "
                                    "predicted kernel support H of a domain's active gas", ge=1)
    num_files_per_snapshot: int | None = param(None, "files per snapshot (GADGET's "
                                                     "NumFilesPerSnapshot, snapshot_NNNN.K.hdf5); "
                                                     "null: one per rank; 1: a single file", ge=1)
    pm_mesh: str = param("auto", "the TreePM mesh across ranks: slabs (each rank holds 1/N of "
                                 "it, pesph.parallel.pm_slabs), whole (every rank holds the "
                                 "whole mesh, summed over the ranks: faster for small meshes) "
                                 "or auto (slabs once the whole mesh would take more than 2 GiB "
                                 "per rank, n > 340); slabs need at least 2 mesh planes per "
                                 "rank, else the whole mesh is used",
                         choices=("auto", "slabs", "whole"))


@dataclass
class Runtime:
    """Execution settings."""

    threads: int = param(0, "OpenMP threads; 0 for the OpenMP default (the CLI --threads "
                               "overrides it)", ge=0)


SECTIONS: dict[str, type] = {
    "Units": Units,
    "Run": Run,
    "Hydro": Hydro,
    "Kernel": Kernel,
    "Viscosity": Viscosity,
    "Conduction": Conduction,
    "TimeIntegration": TimeIntegration,
    "InitialConditions": InitialConditions,
    "Snapshots": Snapshots,
    "Statistics": Statistics,
    "Restarts": Restarts,
    "Tree": Tree,
    "Gravity": Gravity,
    "ExternalPotential": ExternalPotential,
    "Cosmology": Cosmology,
    "Parallel": Parallel,
    "Runtime": Runtime,
}
"""Registered sections by YAML name; other modules add theirs with ``register_section``."""


def register_section(name: str, cls: type) -> None:
    """Register a section dataclass (e.g. ``Cooling``) so parameter files may use it.

    Parameters
    ----------
    name
        YAML section name.
    cls
        Dataclass whose fields are built with :func:`pesph.config.fields.param`.
    """
    existing = SECTIONS.get(name)
    if existing is not None and existing is not cls:
        raise ValueError(f"section {name!r} is already registered by {existing.__module__}")
    SECTIONS[name] = cls

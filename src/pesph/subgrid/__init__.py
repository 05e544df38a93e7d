"""Subgrid modules: the one seam through which physics beyond the SPH and gravity loops plugs
into a run (docs/architecture.md, "The subgrid seam").

A module is a :class:`SubgridModule` registered under a name with :func:`register`. The driver
asks every registered factory whether the run's configuration enables
its module (``factory(config, setup) -> module | None``), then for each module it builds:

Modules are called in increasing registration ``order``.

1. ``engine_params()`` — values the module needs in the engine's parameters, as ``{section:
   {field: value}}`` (e.g. ``{"Gravity": {"r_split": ...}}``, the TreePM split scale of the
   long-range force), before the engine exists;
2. ``attach(engine)`` — declare the per-particle fields it owns (:class:`FieldSpec`; the engine
   stores, permutes, grows and restarts them with its own arrays, so a module never matches
   particles by ID) and add the C++ modules that run its hot loops with the GIL released;
3. ``start(engine)`` on a new run, or ``set_state(state)`` after a restart;
4. every step: ``after_forces(engine)`` between the force computation and the kicks (entropy
   rates, time-step caps, particle conversions and spawns), then ``after_step(engine)``.

``get_state()`` returns the module's scalar state for restart files (arrays are module fields).
``statistics_columns`` / ``statistics(engine)`` add columns to ``statistics.csv``.
``energy_removed(engine)`` is the energy the module took out of the gas so far, for the energy
bookkeeping of ``statistics.csv``.

The C++ side has the same shape (``cpp/include/pesph/subgrid/module.hpp``): a C++ module runs
inside the engine's step; a Python module runs in the step hook and keeps its per-particle work
vectorised (NumPy over the active particles) or delegates it to a C++ module.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

__all__ = ["EXTENSIVE_STATE", "FieldSpec", "RunSetup", "SubgridModule", "build_modules",
           "merge_module_states", "register", "registered"]


@dataclass(frozen=True)
class FieldSpec:
    """A per-particle field a module owns.

    Attributes
    ----------
    name
        Unique name; snapshots write output fields under it (``PartTypeN/<name>``).
    dim
        Values per particle.
    output
        Written to snapshots for the particle ``types``.
    types
        GADGET particle types the field describes.
    initial
        Value of the particles that exist when the field is declared (and of restarts from
        files that predate the field).
    units
        What the values are, for the docs and snapshot attributes (e.g. "dimensionless").
    """

    name: str
    dim: int = 1
    output: bool = False
    types: tuple[int, ...] = (0,)
    initial: float = 0.0
    units: str = ""
    dims: tuple[tuple[str, Any], ...] = ()
    """Unit exponents of the stored values for the snapshot attributes, as pairs of
    :class:`pesph.io.fields.FieldSpec` keywords (``(("M", 1),)`` for a mass in code units,
    ``(("M", 1), ("L", -3), ("a", -3))`` for a comoving density); empty: dimensionless or not in
    code units (``units`` then says what they are)."""


@dataclass
class RunSetup:
    """What a module factory may use besides the configuration."""

    box_size: Any = None
    """Box edge lengths (code units), None for open boundaries."""
    type_counts: tuple[int, ...] = (0, 0, 0, 0, 0, 0)
    """Particles per GADGET type in the initial conditions."""
    ic_file: str | None = None
    threads: int = 1
    restart_state: dict | None = None
    """The module's own state from the restart file (None on a new run)."""
    extras: dict = field(default_factory=dict)
    """Per-particle IC data a module may read (e.g. metallicities), by IC dataset name."""


#: module name -> its extensive_state keys (filled by the module classes)
EXTENSIVE_STATE: dict[str, tuple[str, ...]] = {}


class SubgridModule:
    """Base class of Python subgrid modules; every hook defaults to doing nothing."""

    #: keys of get_state() that are sums over this engine's particles or events (energies,
    #: masses, counts): a restart set read on another number of ranks sums them over the files
    #: each rank reads (zero on a rank that reads none), so the totals over the ranks are kept
    extensive_state: tuple[str, ...] = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.extensive_state and getattr(cls, "name", None):
            EXTENSIVE_STATE[cls.name] = tuple(cls.extensive_state)

    #: registry name, also the key of the module's restart state
    name: str = ""
    #: per-particle fields the module owns
    fields: tuple[FieldSpec, ...] = ()

    def engine_params(self) -> dict[str, dict[str, Any]]:
        """Engine parameter values the module sets, ``{section: {field: value}}`` (fields of
        the engine structs, :mod:`pesph.config.engine_params`; applied before the engine is
        built)."""
        return {}

    def attach(self, engine) -> None:
        """Declare the module's fields in ``engine`` (idempotent: also called after restarts)."""
        from pesph.io.fields import register_module_field

        for f in self.fields:
            engine.declare_field(f.name, self.name, f.dim, f.output, list(f.types), f.initial)
            if f.output:
                register_module_field(f.name, dict(f.dims), f.units)

    def start(self, engine) -> None:
        """First call on a new run, after :meth:`attach`."""

    def after_forces(self, engine) -> None:
        """Inside the step: forces known, kicks not yet applied."""

    def after_step(self, engine) -> None:
        """After the kicks, the new time-steps and the limiter."""

    def get_state(self) -> dict[str, Any]:
        return {}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`get_state` returned (after :meth:`attach`)."""

    #: columns the module adds to statistics.csv (after the engine's), one value each
    statistics_columns: tuple[str, ...] = ()

    def statistics(self, engine) -> list[float]:
        """Values of :attr:`statistics_columns` now: extensive quantities of this engine's
        particles (masses, rates, counts), which a run across domains sums over the ranks."""
        return []

    def energy_removed(self, engine) -> float:
        """Energy this module removed from this engine's gas so far (code units; negative if
        added); a run across domains sums it over the ranks."""
        return 0.0


Factory = Callable[[Any, RunSetup], "SubgridModule | None"]
_REGISTRY: dict[str, tuple[int, Factory]] = {}


def register(name: str, order: int = 100) -> Callable[[Factory], Factory]:
    """Register ``factory`` under ``name`` (decorator).

    Modules are called in increasing ``order`` (ties: by name), whatever the import order:
    long-range gravity (10) must set the PM force before anything reads accelerations, cooling
    (20) acts on the final rates of the step, star formation and feedback come later.
    """

    def deco(factory: Factory) -> Factory:
        if name in _REGISTRY and _REGISTRY[name][1] is not factory:
            raise ValueError(f"subgrid module {name!r} is registered twice")
        _REGISTRY[name] = (order, factory)
        return factory

    return deco


def registered() -> list[str]:
    """Names of the registered modules, in call order."""
    _load_builtin()
    return sorted(_REGISTRY, key=lambda n: (_REGISTRY[n][0], n))


def build_modules(config, setup: RunSetup, states: dict | None = None) -> list[SubgridModule]:
    """The modules ``config`` enables, in call order (``states``: restart state by name)."""
    out = []
    for name in registered():
        setup.restart_state = None if states is None else states.get(name)
        module = _REGISTRY[name][1](config, setup)
        if module is not None:
            if module.name != name:
                raise ValueError(f"subgrid module registered as {name!r} calls itself {module.name!r}")
            out.append(module)
    return out


def _load_builtin() -> None:
    # The built-in modules register themselves on import (their `order` sets the call order).
    from pesph.cosmology import pm_coupling  # noqa: F401
    from pesph.cooling import coupling  # noqa: F401
    from pesph.subgrid import lifecycle_test  # noqa: F401
    from pesph.subgrid import star_formation  # noqa: F401
    from pesph.subgrid import winds  # noqa: F401
    from pesph.subgrid import tracking  # noqa: F401
    from pesph.subgrid import enrichment  # noqa: F401



def merge_module_states(states: list[dict], template: dict | None = None) -> dict:
    """The modules' restart states of one rank that reads several files of a restart set (or
    none): each module's state of the first file (``template`` with none), its
    ``extensive_state`` keys summed over the files (zero with none), so that the sums over the
    ranks equal those of the set."""
    _load_builtin()
    base = states[0] if states else (template or {})
    out = {}
    for name, state in base.items():
        merged = dict(state)
        for key in EXTENSIVE_STATE.get(name, ()):
            if key in merged:
                values = [s[name][key] for s in states if name in s and key in s[name]]
                zero = np.zeros_like(np.asarray(merged[key]))
                merged[key] = sum(values, zero) if values else zero
        out[name] = merged
    return out

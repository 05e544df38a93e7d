"""The run loop: ICs -> engine -> snapshots, statistics, timings and restarts.

Outputs in the output directory::

    used_parameters.yml      fully resolved configuration
    <subdir>/<basename>_NNNN.hdf5  snapshots at the scheduled times
    statistics.csv           conserved quantities every Statistics.every_n_steps steps
    timings.csv              wall seconds per step and phase (engine phases, PM, other, I/O)
    timings_summary.json     end-of-run totals (also printed as a table)
    restart/restart.hdf5     restart file (on Ctrl-C, periodically, at the end)
    restart/last_good.hdf5   the last checked state, while the run goes (Restarts.keep_good_state)

Ctrl-C stops at the next step boundary, writes a restart file and returns; ``restart=True``
continues from it bit for bit.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import logging
import math
import operator
import os
import re
import shutil
import signal
import sys
import time as _time
from pathlib import Path
from typing import Any

import numpy as np

from pesph.config import Config, config_from_dict, load_config, to_engine_params, to_yaml
from pesph.errors import (ConfigError, InputError, NumericalError, OutputError, OutputExistsError,
                          PesphError)
from pesph.subgrid import RunSetup, build_modules
from pesph.io import (collisionless_from_engine, latest_restart, particles_from_engine, read_ic,
                      read_restart, write_restart, write_snapshot)
from pesph.io.restart import install_restart
from pesph.io.atomic import remove_stale_temporaries

log = logging.getLogger("pesph")

STAT_COLUMNS = ["time", "step", "mass", "px", "py", "pz", "Lx", "Ly", "Lz", "kinetic",
                "thermal", "total", "rel_energy_error", "radiated"]
RESTART_NAME = "restart.hdf5"
#: The last state that passed a full scan (Restarts.keep_good_state), in the restart directory.
GOOD_STATE_NAME = "last_good.hdf5"
_TYPE_NAMES = ["gas", "dark matter", "type-2", "type-3", "star", "type-5"]
_OUR_OUTPUTS = ("used_parameters.yml", "statistics.csv", "timings.csv", "timings_summary.json",
                "restart")


def output_times(config: Config) -> list[float]:
    """Scheduled snapshot times.

    ``Snapshots.times`` if given; else ``time_first + k delta_time`` up to ``time_end``; else
    none (only the final snapshot, which every run writes).
    """
    snaps, ti = config.Snapshots, config.TimeIntegration
    if snaps.redshifts is not None:
        if not config.Cosmology.enabled:
            raise ConfigError(f"{config.source}: Snapshots.redshifts needs Cosmology.enabled")
        return sorted(1.0 / (1.0 + z) for z in snaps.redshifts)
    if snaps.times is not None:
        return list(snaps.times)
    if snaps.delta_time is None:
        return []
    first = ti.time_begin if snaps.time_first is None else snaps.time_first
    count = int(math.floor((ti.time_end - first) / snaps.delta_time * (1 + 1e-12))) + 1
    # Clamp: first + k dt may exceed time_end by rounding, and then never come due.
    return [min(first + k * snaps.delta_time, ti.time_end) for k in range(count)]


class _Progress:
    """Live status line: updated in place (``\\r``) on a terminal, periodic log lines otherwise.

    Progress and ETA are measured in the run's timeline variable: t, or ln a in cosmological runs
    (where the steps per unit ln a change by orders of magnitude over a run, so a step count says
    little about the time left). The rate is taken over the last ``window_s`` seconds of wall
    time (from the first step on, so the start-up does not count), which follows the slowing of
    a cosmological run as structure forms.
    """

    def __init__(self, t_begin: float, t_end: float, stream=None, every_s: float = 5.0,
                 scale_factor: bool = False, clock=None, window_s: float = 60.0):
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", None) and self.stream.isatty())
        # Cosmological runs: progress and ETA in ln a (the engine's timeline variable); also z.
        self.scale_factor = scale_factor
        self._f = math.log if scale_factor else (lambda t: t)
        self.t_begin, self.t_end = self._f(t_begin), self._f(t_end)
        self.every_s = 0.2 if self.tty else every_s
        self.clock = clock or _time.perf_counter
        self.wall0 = self.clock()
        self.window_s = float(window_s)
        self.samples: list[tuple[float, float]] = []  # (wall, timeline variable)
        self.last = -math.inf
        self.live = False  # a \r line is on the terminal (log records must start a new line)
        self._handler = None
        if self.tty:
            self._install_log_guard()

    @property
    def sim0(self):
        return self.samples[0][1] if self.samples else None

    def eta(self) -> float:
        """Seconds to the end at the recent rate of the timeline variable (inf if unknown)."""
        if len(self.samples) < 2:
            return math.inf
        w1, x1 = self.samples[-1]
        w0, x0 = self.samples[0]
        for w, x in self.samples:  # the latest sample at least window_s before the newest
            if w > w1 - self.window_s:
                break
            w0, x0 = w, x
        if w1 - w0 <= 0 or x1 <= x0:
            return math.inf
        return (self.t_end - x1) / ((x1 - x0) / (w1 - w0))

    def update(self, sim_time: float, step: int, n_active: int, force: bool = False) -> None:
        now = self.clock()
        x = self._f(sim_time)
        if not self.samples or now > self.samples[-1][0]:
            self.samples.append((now, x))
        else:
            self.samples[-1] = (now, x)
        while len(self.samples) > 2 and self.samples[1][0] < now - 2 * self.window_s:
            self.samples.pop(0)
        if not force and now - self.last < self.every_s:
            return
        self.last = now
        wall = now - self.wall0
        span = self.t_end - self.t_begin
        frac = (x - self.t_begin) / span if span > 0 else 1.0
        eta = 0.0 if x >= self.t_end else self.eta()
        eta_text = "?" if not math.isfinite(eta) else _format_seconds(eta)
        when = (f"a = {sim_time:.6g} (z = {1.0 / sim_time - 1.0:.4g})" if self.scale_factor
                else f"t = {sim_time:.6g}")
        line = (f"{when} ({100 * frac:5.1f} %)  step {step}  active {n_active}  "
                f"wall {wall:.1f} s  ETA {eta_text}")
        if self.tty:
            self._write("\r" + line + "\033[K")
            self.live = True
        else:
            log.info(line)

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):
            self.tty = False  # the terminal went away (closed pipe, hang-up): stop drawing

    def close(self) -> None:
        if self.tty and self.live:
            self._write("\n")
        self.live = False
        if self._handler is not None:
            logging.getLogger().removeFilter(self._handler)
            for h in logging.getLogger().handlers:
                h.removeFilter(self._handler)
            self._handler = None

    def _install_log_guard(self) -> None:
        """End the live line before any log record, so messages do not overwrite it."""
        progress = self

        class _Guard(logging.Filter):
            def filter(self, record):
                if progress.live:
                    progress._write("\n")
                    progress.live = False
                return True

        self._handler = _Guard()
        for h in logging.getLogger().handlers:
            h.addFilter(self._handler)


def _format_seconds(s: float) -> str:
    """ETA text: 42 s, 12 min 5 s, 3 h 20 min."""
    s = max(0.0, s)
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{int(s // 60)} min {int(s % 60)} s"
    return f"{int(s // 3600)} h {int(s % 3600 // 60)} min"



def _release_freed_memory() -> None:
    """Hand back to the system the heap pages an output phase (snapshot, restart file, good
    state) freed: glibc keeps them resident in its arenas, and the next phase's transient
    buffers, allocated on other threads or in other sizes, would add to them (docs/performance.md
    "Memory"). Milliseconds, once per output."""
    from pesph import _engine

    _engine.release_free_memory()

class Simulation:
    """One run of the engine driven by a parameter file.

    Parameters
    ----------
    config
        Resolved :class:`~pesph.config.Config` or a parameter file path.
    output_dir
        Where outputs go. An existing non-empty directory is refused unless ``overwrite``
        (pesph's own outputs there are removed first) or ``restart``.
    threads
        OpenMP threads (overrides ``Runtime.threads``); None/0 for the configured value.
    overwrite
        Replace earlier results in ``output_dir``.
    restart
        Continue from the latest restart file in ``output_dir/restart``. The run then uses the
        configuration stored in the restart file (a continuation must use the same timeline).
    progress_stream
        Stream for the progress line (default stderr).
    """

    def __init__(self, config: Config | str | os.PathLike, output_dir: str | os.PathLike,
                 threads: int | None = None, overwrite: bool = False, restart: bool = False,
                 progress_stream=None):
        self.output_dir = Path(output_dir)
        self.restart = restart
        self._restart_data = None
        if threads is not None:
            try:
                count = None if isinstance(threads, bool) else operator.index(threads)
            except TypeError:
                count = None
            if count is None or count < 1:
                raise ConfigError(f"--threads must be a positive integer, got {threads!r} "
                                  "(leave it out for Runtime.threads, else all cores)")
            threads = count
        if restart:
            self.config = self._load_restart(config)
        else:
            self.config = config if isinstance(config, Config) else load_config(config)
            self._prepare_output_dir(overwrite)
        self.threads = threads if threads is not None else self.config.Runtime.threads
        self.progress_stream = progress_stream
        self.engine = None
        self.stop_requested = False
        self.snapshots_written: list[Path] = []
        self._next_output = 0
        self._e0: float | None = None
        self._wall_before = 0.0
        self._io_seconds = 0.0
        self._box = None
        self._status = "running"
        self._t_begin: float | None = None  # set when the engine is built
        self._good = None  # meta of the last checked state kept on disk (Restarts.keep_good_state)
        self._checked = False
        self._wall0: float | None = None
        #: the subgrid modules of the run, in call order (pesph.subgrid)
        self.modules: list = []
        #: the cooling module (pesph.cooling.coupling.CoolingHook) when Cooling.enabled, else None
        self.cooling = None
        #: the PM module (pesph.cosmology.pm_coupling.LongRangeGravity) of TreePM runs, else None
        self.long_range = None

    # ------------------------------------------------------------------ setup
    def _load_restart(self, config):
        """Find and read the latest restart file; returns the configuration stored in it."""
        path = latest_restart(self.output_dir / "restart", RESTART_NAME)
        if path is None:
            if self.output_dir.is_dir() and any(self.output_dir.iterdir()):
                # E.g. killed before its first restart file was complete.
                raise InputError(f"{self.output_dir}: no readable restart file in "
                                 f"{self.output_dir / 'restart'} (the run stopped before "
                                 "writing one); start it again with --overwrite instead of "
                                 "--restart")
            raise InputError(f"{self.output_dir}: no readable restart file in "
                             f"{self.output_dir / 'restart'}; run without --restart first")
        self._restart_data = read_restart(path)
        # A run killed outright (SIGKILL, a lost node, a session's end) leaves its kept last good
        # state (Restarts.keep_good_state), a complete restart file, possibly newer than the
        # restart file: continue from the newer one, since starting would overwrite it.
        good = self.output_dir / "restart" / GOOD_STATE_NAME
        if good.exists():
            try:
                kept = read_restart(good)
            except InputError as exc:
                log.warning("%s; continuing from %s", exc, path)
            else:
                if int(kept.meta.get("step", -1)) > int(self._restart_data.meta.get("step", -1)):
                    log.info("%s (step %d) is newer than %s (step %d): continuing from it",
                             good, int(kept.meta["step"]), path,
                             int(self._restart_data.meta.get("step", -1)))
                    self._restart_data, path = kept, good
                del kept
        self.restart_path = path
        import yaml

        stored = config_from_dict(yaml.safe_load(self._restart_data.config_yaml),
                                  source=str(path))
        given = config if isinstance(config, Config) else (
            load_config(config) if config is not None else None)
        if given is not None and given.to_dict() != stored.to_dict():
            log.warning("%s: the parameters differ from those stored in the restart file; "
                        "continuing with the stored ones", getattr(given, "source", config))
        return stored

    def _prepare_output_dir(self, overwrite: bool) -> None:
        out = self.output_dir
        if out.exists() and not out.is_dir():
            raise OutputExistsError(f"{out}: exists and is not a directory")
        for parent in out.parents:
            if parent.exists():
                if not parent.is_dir():
                    raise OutputError(f"{out}: cannot create the output directory: {parent} is "
                                      "a file, not a directory")
                break
        try:
            nonempty = out.exists() and any(out.iterdir())
        except OSError as exc:
            raise OutputError(f"{out}: cannot read the output directory: {_reason(exc)}") from None
        if nonempty:
            if not overwrite:
                raise OutputExistsError(
                    f"{out}: output directory is not empty; use --overwrite to replace its "
                    "results or --restart to continue the run")
            with _writing(out, "old results (removing them for --overwrite)"):
                self._remove_old_outputs()
        with _writing(out, "output directory"):
            out.mkdir(parents=True, exist_ok=True)
        with _writing(out / "used_parameters.yml", "parameter record"):
            (out / "used_parameters.yml").write_text(to_yaml(self.config))

    def _remove_old_outputs(self) -> None:
        """Delete what an earlier pesph run wrote here (and nothing else)."""
        snaps = self.config.Snapshots
        for name in _OUR_OUTPUTS:
            path = self.output_dir / name
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
        for path in (self.output_dir / snaps.subdir).glob(f"{snaps.basename}_*.hdf5"):
            path.unlink()

    def _set_threads(self, engine_module) -> None:
        if self.threads and self.threads > 0:
            engine_module.set_num_threads(int(self.threads))

    def _build_modules(self, setup: RunSetup, states: dict | None) -> None:
        """The subgrid modules the configuration enables (pesph.subgrid), in call order."""
        self.modules = build_modules(self.config, setup, states)
        by_name = {m.name: m for m in self.modules}
        self.cooling = by_name.get("cooling")
        self.long_range = by_name.get("long_range_gravity")

    def _attach_modules(self, engine, states: dict | None) -> None:
        for m in self.modules:
            m.attach(engine)
            if states is None:
                m.start(engine)
            else:
                m.set_state(states.get(m.name, {}))

    def _build_engine(self):
        from pesph import _engine

        self._set_threads(_engine)
        cfg = self.config
        ic = cfg.InitialConditions
        if self._restart_data is not None:
            meta = self._restart_data.meta
            self._box = meta.get("box_size")
            state = dict(self._restart_data.state)
            if "cooling" in state:
                raise InputError(f"{self.restart_path}: restart file of an older pesph (cooling "
                                 "state outside the engine); restart from a snapshot instead")
            states = dict(state.pop("subgrid", {}))
            if meta.get("long_range") is not None:  # files that kept the PM set-up in meta
                states.setdefault("long_range_gravity", dict(meta["long_range"]))
            self._t_begin = meta.get("time_begin", cfg.TimeIntegration.time_begin)
            # The particle counts by type now (dark matter never changes type, so e.g. the
            # winds' FoF linking length from the mean dark-matter separation is the ICs' one).
            types = state.get("type")
            counts = (tuple(int(c) for c in np.bincount(np.asarray(types), minlength=6)[:6])
                      if types is not None else (0,) * 6)
            self._build_modules(RunSetup(box_size=self._box, type_counts=counts,
                                         threads=self.threads or 1), states)
            params = self._engine_params(self._box, meta.get("time_begin"))
            try:
                engine = _engine.Engine.from_state(params, state)
            except (ValueError, KeyError, TypeError) as exc:
                raise InputError(f"{self.restart_path}: the engine cannot restore this restart "
                                 f"file: {exc}") from None
            self._next_output = int(meta.get("next_output", 0))
            self._e0 = meta.get("e0")
            self._wall_before = float(meta.get("wall_seconds", 0.0))
            self._trim_csv("statistics.csv", engine.step_count)
            self._trim_csv("timings.csv", engine.step_count)
            self._attach_modules(engine, states)
            log.info("restarted from %s at t = %g, step %d", self.restart_path, engine.time,
                     engine.step_count)
            return engine
        grav, cosmo = cfg.Gravity, cfg.Cosmology
        data = read_ic(ic.file, ic.periodic, ic.box_size, collisionless=grav.enabled)
        n_gas = int(data["n_gas"])
        if n_gas and cfg.Kernel.n_ngb > n_gas:
            raise ConfigError(f"{cfg.source}: Kernel.n_ngb = {cfg.Kernel.n_ngb:g} exceeds the "
                              f"number of gas particles in {ic.file} ({n_gas}); a kernel cannot "
                              "hold more neighbours than there are particles")
        self._box = data["box_size"]
        self._t_begin = cfg.TimeIntegration.time_begin
        vel = data["vel"]
        if cosmo.enabled:
            if self._t_begin == 0.0:
                self._t_begin = data["time"]
                log.info("cosmology: starting at the IC file's scale factor a = %g (z = %g)",
                         self._t_begin, 1.0 / self._t_begin - 1.0 if self._t_begin > 0 else math.inf)
            if not 0.0 < self._t_begin < cfg.TimeIntegration.time_end:
                raise ConfigError(f"{cfg.source}: TimeIntegration: need 0 < a_begin < time_end in a "
                                  f"cosmological run (a_begin = {self._t_begin}; set time_begin or "
                                  f"Header/Time of {ic.file})")
            # GADGET file velocities are v_pec / sqrt(a); the engine integrates w = a^2 dx/dt.
            vel *= self._t_begin**1.5  # read_ic's own array
        if grav.enabled:
            # A zero softening makes the acceleration criterion's step zero: refuse it up front.
            present = np.bincount(data["types"], minlength=6)
            for key, has in (("softening_gas", present[0] > 0), ("softening_dm", present[1:].sum() > 0)):
                if has and not getattr(grav, key) > 0:
                    raise ConfigError(f"{cfg.source}: Gravity.{key} must be > 0: {ic.file} has "
                                      f"{'gas' if key == 'softening_gas' else 'collisionless'} particles "
                                      "and gravity is enabled")
        counts = np.bincount(data["types"], minlength=6)
        setup = RunSetup(box_size=self._box, type_counts=tuple(int(c) for c in counts),
                         ic_file=str(ic.file), threads=self.threads or 1,
                         extras={"ids": data["ids"]})
        self._build_modules(setup, None)
        params = self._engine_params(self._box)
        h = data["h"]  # read_ic's own array
        if ic.h_guess is not None:
            h[data["types"] == 0] = ic.h_guess
        log.info("read %s from %s", ", ".join(f"{c} {_TYPE_NAMES[t]}" for t, c in enumerate(counts) if c),
                 ic.file)
        try:
            # The engine copies the initial conditions, which are freed before it allocates the
            # rest of its arrays (finish_setup): the two never coexist (peak memory).
            engine = _engine.Engine(params, data["pos"], vel, data["mass"], data["u"], h,
                                    data["ids"], data["types"], setup=False)
            del data, vel, h, setup
            engine.finish_setup()
        except ValueError as exc:
            raise InputError(f"{ic.file}: the engine rejected the initial conditions: "
                             f"{exc}") from None
        self._attach_modules(engine, None)
        return engine

    def _engine_params(self, box, time_begin=None):
        if time_begin is None:
            time_begin = self._t_begin
        extra: dict[str, dict[str, Any]] = {}
        for m in self.modules:
            for section, values in m.engine_params().items():
                extra.setdefault(section, {}).update(values)
        params = to_engine_params(self.config, box, time_begin, extra)
        try:
            params.validate()
        except ValueError as exc:
            raise ConfigError(f"{self.config.source}: engine rejected the parameters: "
                              f"{exc}") from None
        return params

    # ------------------------------------------------------------------ outputs
    def _snapshot_path(self, index: int) -> Path:
        snaps = self.config.Snapshots
        return self.output_dir / snaps.subdir / f"{snaps.basename}_{index:04d}.hdf5"

    def write_snapshot(self, index: int, requested_time: float | None = None) -> Path:
        """Write snapshot ``index`` of the current engine state; returns its path."""
        t0 = _time.perf_counter()
        cfg = self.config
        parts, others, header = self._snapshot_content(requested_time)
        path = self._snapshot_path(index)
        with _writing(path, "snapshot"):
            write_snapshot(path, parts, header, cfg, overwrite=self.restart, collisionless=others,
                           h_scaled=cfg.Cosmology.enabled and cfg.Cosmology.h_scaled_units)
        del parts, others
        _release_freed_memory()
        self.snapshots_written.append(path)
        self._io_seconds += _time.perf_counter() - t0
        log.debug("wrote %s at t = %g", path, self.engine.time)
        return path

    def _snapshot_content(self, requested_time: float | None):
        """This engine's gas datasets, collisionless datasets and the header of a snapshot now."""
        cfg, eng = self.config, self.engine
        cosmo, grav = cfg.Cosmology, cfg.Gravity
        vfac = float(eng.time) ** -1.5 if cosmo.enabled else 1.0  # w -> GADGET v_pec/sqrt(a)
        parts = particles_from_engine(eng, cfg.Snapshots.fields, cfg.Hydro.gamma,
                                      cfg.Snapshots.mean_molecular_weight, cfg.Units,
                                      velocity_factor=vfac, gravity=grav.output_accelerations,
                                      deferred=True)
        others = collisionless_from_engine(eng, vfac, grav.output_accelerations, deferred=True)
        header = {"Time": float(eng.time), "BoxSize": self._box if cfg.InitialConditions.periodic
                  else None, "Scheme": _scheme_name(cfg), "StepCount": int(eng.step_count)}
        if cosmo.enabled:
            header.update({"Redshift": 1.0 / float(eng.time) - 1.0, "Omega0": cosmo.Omega_m,
                           "OmegaLambda": cosmo.Omega_L, "OmegaBaryon": cosmo.Omega_b,
                           "HubbleParam": cosmo.h if cosmo.h_scaled_units else 1.0,
                           "ComovingIntegrationOn": 1})
        if requested_time is not None:
            header["RequestedTime"] = float(requested_time)
        return parts, others, header

    def _capture(self, reason: str) -> tuple[dict, dict]:
        """The engine state and driver bookkeeping a restart file holds, as of now (the engine's
        arrays as views of its storage where it offers them: write them before it steps)."""
        meta = {"next_output": self._next_output, "e0": self._e0, "reason": reason,
                "time": float(self.engine.time), "step": int(self.engine.step_count),
                "box_size": self._box, "wall_seconds": self._wall_before + self._elapsed(),
                "time_begin": self._t_begin,
                "status": self._status}
        eng = self.engine
        state = dict(eng.state_views() if hasattr(eng, "state_views") else eng.get_state(),
                     subgrid={m.name: m.get_state() for m in self.modules})
        return state, meta

    def write_restart(self, reason: str) -> Path:
        """Write the restart file for the current state; returns its path."""
        t0 = _time.perf_counter()
        path = self.output_dir / "restart" / RESTART_NAME
        state, meta = self._capture(reason)
        with _writing(path, "restart file"):
            write_restart(path, state, self.config, meta)
        del state
        _release_freed_memory()
        self._io_seconds += _time.perf_counter() - t0
        return path

    def _trim_csv(self, name: str, last_step: int) -> None:
        """Drop rows after ``last_step`` (written after the restart dump by the interrupted run)."""
        path = self.output_dir / name
        if not path.exists():
            return
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        if not rows:
            return
        col = rows[0].index("step")
        # A row cut short (a write that failed, e.g. on a full disk) is dropped too.
        kept = [rows[0]] + [r for r in rows[1:] if len(r) == len(rows[0]) and r[col].isdigit()
                            and int(r[col]) <= last_step]
        with _writing(path, "statistics/timings file (trimming it for the restart)"):
            with open(path, "w", newline="") as f:
                csv.writer(f).writerows(kept)

    def _conserved(self) -> dict:
        """The engine's conserved sums (over every rank in a distributed run)."""
        return self.engine.conserved()

    def _stat_row(self) -> list:
        c = self._conserved()
        total = float(c["total"])
        # Module energies and statistics columns are extensive: summed over the ranks of a run
        # across domains (the seam below).
        radiated = self._sum_values([sum(m.energy_removed(self.engine) for m in self.modules)])[0]
        columns = self._sum_values([v for m in self.modules for v in m.statistics(self.engine)])
        if self._e0 is None:
            self._e0 = total
        # Energy bookkeeping: what cooling radiated (net of photoheating) counts as kept.
        rel = (total + radiated - self._e0) / abs(self._e0) if self._e0 else 0.0
        p = np.asarray(c["momentum"], dtype=float)
        L = np.asarray(c["angular_momentum"], dtype=float)
        return [repr(float(self.engine.time)), int(self.engine.step_count), repr(float(c["mass"])),
                *map(repr, p.tolist()), *map(repr, L.tolist()), repr(float(c["kinetic"])),
                repr(float(c["thermal"])), repr(total), repr(rel), repr(float(radiated)),
                *(repr(float(v)) for v in columns)]

    # ------------------------------------------------------------------ loop
    def request_stop(self) -> None:
        """Ask the loop to stop at the next step boundary (what Ctrl-C does)."""
        self.stop_requested = True

    def _elapsed(self) -> float:
        return _time.perf_counter() - self._wall0 if self._wall0 is not None else 0.0

    def _install_sigint(self):
        if not _is_main_thread():
            return None  # signal handlers can only be set from the main thread

        def handler(signum, frame):
            if self.stop_requested:
                raise KeyboardInterrupt  # second Ctrl-C: give up at once
            self.stop_requested = True
            log.warning("interrupt: stopping at the next step boundary (Ctrl-C again to abort)")

        return signal.signal(signal.SIGINT, handler)

    def run(self, max_steps: int | None = None) -> dict[str, Any]:
        """Run to ``time_end`` (or until stopped / ``max_steps`` steps in this call).

        Returns
        -------
        dict
            ``status`` ('completed' or 'interrupted'), ``time``, ``steps``, ``restart`` (path
            of the restart file written at the stop, if any), ``snapshots`` (paths).
        """
        self._wall0 = _time.perf_counter()
        previous = self._install_sigint()
        try:
            return self._run(max_steps)
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)

    def _run(self, max_steps: int | None) -> dict[str, Any]:
        cfg = self.config
        ti = cfg.TimeIntegration
        self._remove_stale_temporaries()
        self.engine = eng = self._build_engine()
        times = output_times(cfg)
        if self._restart_data is not None and self._restart_data.meta.get("status") == "completed":
            log.info("%s: the run is already complete (t = %g)", self.restart_path, eng.time)
            return {"status": "completed", "time": float(eng.time), "steps": 0,
                    "restart": self.restart_path, "snapshots": [], "summary": None}
        # Times within half a tick (or rounding) of an output time count as reaching it.
        t_begin = self._t_begin
        tol = max(0.5 * float(eng.dt_tick) * (ti.time_end if cfg.Cosmology.enabled else 1.0),
                  1e-12 * (ti.time_end - t_begin))
        stats_file, stats = self._open_csv(
            "statistics.csv", STAT_COLUMNS + [c for m in self.modules for c in m.statistics_columns])
        # Engine phases, then the PM of TreePM runs (a Python module, pesph.cosmology), which the
        # engine's timers do not see: its own column instead of a part of "other".
        # One column per subgrid module: its C++ callbacks (the engine's timer of that name) plus
        # its Python hooks less the engine phases they trigger (self._module_seconds), so that
        # the columns add up; the PM module's column is "pm".
        self._module_seconds = {self._timing_column(m): 0.0 for m in self.modules}
        engine_phases = self._phase_names(eng)
        phases = [k for k in engine_phases if k not in self._module_seconds]
        phases += list(self._module_seconds)
        if self.restart and (self.output_dir / "timings.csv").exists():
            # Continue the existing file's columns (one written by an older version may lack some).
            with open(self.output_dir / "timings.csv", newline="") as f:
                header = next(csv.reader(f), [])
            phases = [k for k in phases if k in header]

        def clock():
            now = eng.timings()
            for k, v in self._module_seconds.items():
                now[k] = now.get(k, 0.0) + v
            return now
        timing_file = None
        progress = None
        totals = {k: 0.0 for k in phases + ["other", "io", "wall"]}
        restart_every = cfg.Restarts.every_wall_minutes * 60.0
        last_restart = _time.perf_counter()
        steps_done, particle_updates, status, restart_path = 0, 0, "completed", None
        failing = True
        self._good = None
        self._checked = False  # a full scan of the run's state has passed
        try:
            timing_file, timings = self._open_csv(
                "timings.csv", ["step", "time", "dt", "n_active", "wall"] + phases + ["other", "io"]
                + self.TIMING_EXTRA_COLUMNS)
            progress = _Progress(t_begin, ti.time_end, self.progress_stream,
                                 scale_factor=cfg.Cosmology.enabled)
            try:
                self._keep_good_state()
                if not self.restart:
                    self._write_stat_row(stats)
                self._write_due_outputs(times, tol)
                prev = clock()
                while eng.time < ti.time_end - tol:
                    if self._decide(self.stop_requested, any_rank=True) or \
                            (max_steps is not None and steps_done >= max_steps):
                        status = "interrupted"
                        break
                    self._io_seconds = 0.0
                    w0 = _time.perf_counter()
                    self._drift_to_due_output(times)
                    ti_before = eng.ti_current
                    if not self.modules:
                        info = eng.step()
                    else:
                        info = eng.step(self._hook)
                        for m in self.modules:
                            self._timed(m, m.after_step, eng)
                    if eng.ti_current == ti_before:
                        # Guard against a silent endless loop if the timeline cannot advance.
                        raise RuntimeError(f"the engine made no progress at t = {eng.time!r} "
                                           f"(step {eng.step_count})")
                    self._check_health(_time.perf_counter() - w0)
                    steps_done += 1
                    info = self._global_info(info)
                    particle_updates += int(info["n_active"])
                    if eng.step_count % cfg.Statistics.every_n_steps == 0:
                        self._write_stat_row(stats)
                    self._write_due_outputs(times, tol)
                    if cfg.Restarts.enabled and restart_every > 0 and \
                            self._decide(_time.perf_counter() - last_restart >= restart_every):
                        self.write_restart("periodic")
                        last_restart = _time.perf_counter()
                    now = clock()
                    wall = _time.perf_counter() - w0
                    row = {k: now[k] - prev.get(k, 0.0) for k in phases}
                    row["io"] = self._io_seconds
                    row["other"] = max(wall - sum(row.values()), 0.0)
                    row["wall"] = wall
                    prev = now
                    for k in totals:
                        totals[k] += row[k]
                    self._write_csv_row(
                        timings, "timings.csv", "timings file",
                        [eng.step_count, repr(float(eng.time)), repr(float(info["dt"])),
                         int(info["n_active"]), f"{wall:.6e}"]
                        + [f"{row[k]:.6e}" for k in phases + ["other", "io"]]
                        + self._timing_extra(row))
                    self._after_step(row)
                    progress.update(eng.time, eng.step_count, int(info["n_active"]))
                if status == "completed":
                    if eng.step_count % cfg.Statistics.every_n_steps != 0:
                        self._write_stat_row(stats)
                    if not self._final_written(times, tol):
                        self.write_snapshot(self._next_output)
                        self._next_output += 1
                self._status = status
                if cfg.Restarts.enabled or status == "interrupted":
                    restart_path = self.write_restart("stop" if status == "interrupted" else "end")
                for f, name in ((stats_file, "statistics.csv"), (timing_file, "timings.csv")):
                    with _writing(self.output_dir / name, name):
                        f.close()
                self._drop_good_state()
                failing = False
            except _WriteFailed as exc:
                raise self._write_failure(exc) from None
        finally:
            if progress is not None:
                progress.update(eng.time, eng.step_count, 0, force=True)
                progress.close()
            if failing:
                for f in (stats_file, timing_file):
                    with contextlib.suppress(OSError):
                        if f is not None:
                            f.close()
        try:
            summary = self._summary(totals, steps_done, particle_updates, status)
        except _WriteFailed as exc:
            raise OutputError(f"{exc.path}: could not write the {exc.what}: {exc.reason}; the "
                              "run itself is complete") from None
        return {"status": status, "time": float(eng.time), "steps": steps_done,
                "restart": restart_path, "snapshots": list(self.snapshots_written),
                "summary": summary}

    # ------------------------------------------------------------------ faults
    #: The kept last good state (restart/last_good.hdf5) is refreshed once the wall time spent
    #: stepping since it was last written exceeds this many times what writing it took (<= 1 %
    #: overhead).
    KEEP_COST_RATIO = 100.0

    def _scan(self, all_particles: bool) -> None:
        """Stop on NaN/inf in pos, vel, acc, u, entropy or h (the engine's threaded scan of the
        last step's active particles, or of all)."""
        eng = self.engine
        if not hasattr(eng, "find_non_finite"):
            return
        bad = eng.find_non_finite(all_particles)
        if bad is not None:
            raise self._non_finite(bad)

    def _keep_good_state(self) -> None:
        """Keep the current state, checked in full, as ``restart/last_good.hdf5``: a non-finite
        state later is reported with this one made the restart file. On disk rather than in
        memory (a second copy of the state would double the run's memory); written from views of
        the engine's arrays, so keeping it costs no memory either."""
        self._scan(True)
        self._checked = True
        if not self.config.Restarts.keep_good_state:
            self._good_cost = math.inf  # nothing kept: no refresh either
            self._stepping_since_good = 0.0
            return
        t0 = _time.perf_counter()
        state, meta = self._capture("non-finite state")
        path = self._good_state_path()
        try:
            write_restart(path, state, self.config, meta, keep_previous=False)
            self._good = meta
        except OSError as exc:
            # Not fatal: the previous good state (if any) is still complete on disk.
            kept = (f"the one of step {self._good['step']} is kept" if self._good is not None
                    else "there is none yet")
            log.warning("%s: could not keep the last good state: %s; %s", path, _reason(exc),
                        kept)
        del state
        _release_freed_memory()
        self._good_cost = _time.perf_counter() - t0
        self._stepping_since_good = 0.0

    def _good_state_path(self) -> Path:
        return self.output_dir / "restart" / GOOD_STATE_NAME

    def _drop_good_state(self) -> None:
        """Delete the kept good state (the run ended without a non-finite state)."""
        with contextlib.suppress(OSError):
            self._good_state_path().unlink(missing_ok=True)

    def _check_health(self, step_seconds: float) -> None:
        """After each step: scan the active particles (only they were kicked; the drift of the
        others uses their checked velocities); keep a good state now and then."""
        self._scan(False)
        self._stepping_since_good += step_seconds
        if self._decide(self._stepping_since_good >= self.KEEP_COST_RATIO * self._good_cost):
            self._keep_good_state()

    def _non_finite(self, bad: dict) -> NumericalError:
        eng = self.engine
        kind = _TYPE_NAMES[int(bad["type"])] if int(bad["type"]) < len(_TYPE_NAMES) else "type-?"
        where = (f"after step {eng.step_count}" if self._checked
                 else f"in the state the run starts from (step {eng.step_count})")
        what = (f"non-finite {bad['field']} ({bad['value']!r}) of {kind} particle ID {bad['id']} "
                f"{where} (t = {float(eng.time):.6g})")
        if self._good is None and self._checked and not self.config.Restarts.keep_good_state:
            return NumericalError(f"{what}; no restart file written (Restarts.keep_good_state is "
                                  "false): the restart files in restart/ are as they were")
        if self._good is None and self._checked:
            return NumericalError(f"{what}; no restart file written (the last good state could "
                                  "not be kept, see the warning above): the restart files in "
                                  "restart/ are as they were")
        if self._good is None:
            return NumericalError(f"{what}; no restart file written (there is no good state to "
                                  "keep; check the initial conditions)")
        meta = self._good
        path = self.output_dir / "restart" / RESTART_NAME
        try:
            with _writing(path, "restart file"):
                install_restart(path, self._good_state_path())
            self._good = None
            kept = (f"the last good state kept, step {meta['step']} (t = {meta['time']:.6g}), is "
                    f"in the restart file {path}")
        except _WriteFailed as exc:
            kept = (f"the restart file could not be made from {self._good_state_path()} "
                    f"({exc.reason})")
        return NumericalError(f"{what}; {kept}")

    def _write_failure(self, exc: "_WriteFailed") -> OutputError:
        """One line for a failed write: what, why, the last complete snapshot, the restart."""
        head = f"{exc.path}: could not write the {exc.what}: {exc.reason}"
        snap = (f"last complete snapshot {self.snapshots_written[-1]}" if self.snapshots_written
                else "no snapshot written")
        restart_dir = self.output_dir / "restart"
        if exc.what != "restart file":
            try:
                path = self.write_restart("write error")
                return OutputError(f"{head}; {snap}; restart file written to {path} (continue "
                                   "with --restart once the path is writable)")
            except _WriteFailed as again:
                head += f", nor the restart file ({again.reason})"
        with contextlib.suppress(OSError, PesphError):
            prev = latest_restart(restart_dir, RESTART_NAME)
            if prev is not None:
                return OutputError(f"{head}; {snap}; the previous restart file {prev} is kept")
        return OutputError(f"{head}; {snap}; no restart file to continue from (make the path "
                           "writable or free space, then start again with --overwrite)")

    def _remove_stale_temporaries(self) -> None:
        """Delete temporary files of writes that a killed earlier run left behind."""
        snaps = self.config.Snapshots
        for directory in {self.output_dir, self.output_dir / snaps.subdir,
                          self.output_dir / "restart"}:
            with contextlib.suppress(OSError):
                for path in remove_stale_temporaries(directory):
                    log.info("removed %s (left by an interrupted write)", path)

    def _check_h_cap(self) -> None:
        """Warn once when the kernel support H of some gas particle sits at its cap."""
        if getattr(self, "_warned_h_cap", False):
            return
        eng, cfg = self.engine, self.config
        cap = math.inf if cfg.Kernel.h_max is None else float(cfg.Kernel.h_max)
        why = f"Kernel.h_max = {cap:g}"
        if cfg.InitialConditions.periodic and self._box is not None:
            # The engine keeps H below half the periodic box (minimum-image neighbours).
            half = 0.4999 * min(self._box)
            if half < cap:
                cap, why = half, f"half the periodic box ({half:g})"
        if not math.isfinite(cap) or float(np.max(eng.h, initial=0.0)) < cap * (1.0 - 1e-9):
            return  # (one reduction: the usual case, in every statistics row)
        gas = np.asarray(eng.type) == 0
        h = np.asarray(eng.h)[gas]
        at_cap = h >= cap * (1.0 - 1e-9)
        count = int(np.count_nonzero(at_cap))
        if count:
            self._warned_h_cap = True
            n_eff = np.asarray(eng.n_eff)[gas][at_cap]
            log.warning("%s: the kernel support H of %d of %d gas particles is at its cap, %s, "
                        "at step %d: they have %.0f-%.0f neighbours instead of Kernel.n_ngb = %g "
                        "(warned once)", cfg.source, count, int(gas.sum()), why, eng.step_count,
                        float(n_eff.min()), float(n_eff.max()), cfg.Kernel.n_ngb)

    def _write_stat_row(self, stats) -> None:
        row = self._stat_row()
        if self._checked and not np.all(np.isfinite(np.asarray(row, dtype=float))):
            # a non-finite sum: name the particle (a scan of every particle; each step's own
            # scan already checked the particles it kicked, so the sums are finite otherwise,
            # and a full scan per row would cost more than the row in deep time-step hierarchies)
            self._scan(True)
        self._write_csv_row(stats, "statistics.csv", "statistics file", row)
        self._check_h_cap()

    def _write_csv_row(self, writer, name: str, what: str, row: list) -> None:
        with _writing(self.output_dir / name, what):
            writer.writerow(row)

    # ------------------------------------------------------------------ seams of a distributed run
    # (pesph.parallel.run.DistributedSimulation overrides these; on one rank they are trivial)
    #: columns a distributed run adds to timings.csv (communication, load imbalance)
    TIMING_EXTRA_COLUMNS: list[str] = []

    def _decide(self, flag: bool, any_rank: bool = False) -> bool:
        """A decision every rank must take alike (rank 0's, or any rank's with ``any_rank``)."""
        return bool(flag)

    def _next_sync_tick(self) -> int:
        return int(self.engine.next_sync_tick)

    def _sum_values(self, values: list[float]) -> list[float]:
        """Element-wise sums over the ranks (one rank: the values)."""
        return [float(v) for v in values]

    def _global_info(self, info: dict) -> dict:
        """The step's information over all ranks (the active particles summed)."""
        return info

    def _phase_names(self, eng) -> list[str]:
        return list(eng.timings())

    def _timing_extra(self, row: dict) -> list[str]:
        return []

    def _after_step(self, row: dict) -> None:
        """After each step's outputs and timing row (repartitioning in a distributed run)."""

    def _hook(self, engine) -> None:
        """The step hook: every module's after_forces, in call order (pesph.subgrid)."""
        for m in self.modules:
            self._timed(m, m.after_forces, engine)

    @staticmethod
    def _timing_column(module) -> str:
        return "pm" if module.name == "long_range_gravity" else module.name

    def _timed(self, module, hook, engine) -> None:
        """Run one module hook, charging its column the wall time less the engine phases it ran."""
        e0 = sum(engine.timings().values())
        t0 = _time.perf_counter()
        hook(engine)
        own = _time.perf_counter() - t0 - (sum(engine.timings().values()) - e0)
        col = self._timing_column(module)
        self._module_seconds[col] = self._module_seconds.get(col, 0.0) + max(own, 0.0)

    def _final_written(self, times: list[float], tol: float) -> bool:
        end = self.config.TimeIntegration.time_end
        return bool(times) and self._next_output >= len(times) and times[-1] >= end - tol

    def _drift_to_due_output(self, times: list[float]) -> None:
        """If the next output time falls before the end of the next step, drift every particle to
        it (no kicks) and write the snapshot there, so outputs are at the requested times exactly
        (to the timeline's resolution) rather than at the next step boundary."""
        eng = self.engine
        while self._next_output < len(times):
            ti_out = eng.tick_of_time(times[self._next_output])
            if not eng.ti_current <= ti_out < self._next_sync_tick():
                return
            eng.drift_to_tick(ti_out)
            self.write_snapshot(self._next_output, times[self._next_output])
            self._next_output += 1

    def _write_due_outputs(self, times: list[float], tol: float) -> None:
        while self._next_output < len(times) and self.engine.time >= times[self._next_output] - tol:
            self.write_snapshot(self._next_output, times[self._next_output])
            self._next_output += 1

    def _open_csv(self, name: str, columns: list[str]):
        """Open a per-step CSV file; rows are then written as lists in the order of ``columns``.

        On a restart the existing file is continued with its own header: a value goes into the
        column of its name, a column the file lacks is dropped and one this run lacks is left
        empty, so a run restarted by a version with other columns keeps a readable file.
        """
        path = self.output_dir / name
        append = self.restart and path.exists()
        header = columns
        if append:
            with open(path, newline="") as f:
                header = next(csv.reader(f), None) or columns
        with _writing(path, f"{name} file"):
            f = open(path, "a" if append else "w", newline="", buffering=1)
            writer = csv.writer(f)
            if not append:
                writer.writerow(columns)
        return f, (writer if header == columns else _ColumnWriter(writer, header, columns))

    def _summary(self, totals: dict[str, float], steps: int, updates: int, status: str) -> dict:
        summary = self._summary_data(totals, steps, updates, status)
        path = self.output_dir / "timings_summary.json"
        with _writing(path, "timing summary"):
            path.write_text(json.dumps(summary, indent=2))
        return summary

    def _summary_data(self, totals: dict[str, float], steps: int, updates: int,
                      status: str) -> dict:
        wall = totals["wall"]
        summary = {
            "status": status,
            "steps": steps,
            "particle_updates": updates,
            "wall_seconds": wall,
            "updates_per_second": updates / wall if wall > 0 else 0.0,
            "phases": {k: {"seconds": v, "fraction": v / wall if wall > 0 else 0.0}
                       for k, v in totals.items() if k != "wall"},
            "threads": self.threads,
            "n_particles": int(self.engine.n),
            # Memory: the process's peak resident set (what a batch system sees) and what the
            # engine holds now, by owner (particle arrays, module fields, tree, scratch).
            "peak_rss_bytes": _peak_rss_bytes(),
            "engine_bytes_by_owner": {k: int(v) for k, v in self.engine.memory_breakdown().items()},
            # on-the-fly FoF finds (the winds' and the accretion tracking's, shared per step)
            "galaxy_finds": self._galaxy_finds(),
        }
        return summary

    def _galaxy_finds(self) -> int:
        return int(self.engine.fof_finds)


def format_summary(summary: dict) -> str:
    """The end-of-run timing table as text."""
    lines = [f"{'phase':<12}{'seconds':>12}{'fraction':>10}"]
    for name, v in summary["phases"].items():
        lines.append(f"{name:<12}{v['seconds']:>12.3f}{100 * v['fraction']:>9.1f}%")
    lines.append(f"{'total':<12}{summary['wall_seconds']:>12.3f}{100.0:>9.1f}%")
    lines.append(f"{summary['steps']} steps, {summary['particle_updates']} particle updates "
                 f"({summary['updates_per_second']:.3g} per second), "
                 f"{summary['n_particles']} particles")
    n = max(summary["n_particles"], 1)
    engine_bytes = sum(summary["engine_bytes_by_owner"].values())
    lines.append(f"memory: peak {summary['peak_rss_bytes'] / 2**20:.0f} MiB resident "
                 f"({summary['peak_rss_bytes'] / n:.0f} B/particle), engine "
                 f"{engine_bytes / n:.0f} B/particle")
    return "\n".join(lines)


def _peak_rss_bytes() -> int:
    """Peak resident set size of this process (Linux reports ru_maxrss in KiB, macOS in bytes)."""
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)


def _scheme_name(cfg: Config) -> str:
    return (f"{cfg.Hydro.formulation}/{cfg.Kernel.name}-{cfg.Kernel.n_ngb:g}/"
            f"{cfg.Viscosity.scheme}/conduction-{'on' if cfg.Conduction.enabled else 'off'}")


class _ColumnWriter:
    """A csv writer that maps rows given in ``columns`` order onto a file's ``header``."""

    def __init__(self, writer, header: list[str], columns: list[str]):
        self.writer = writer
        where = {c: k for k, c in enumerate(columns)}
        self.take = [where.get(h) for h in header]

    def writerow(self, row) -> None:
        self.writer.writerow(["" if k is None else row[k] for k in self.take])


class _WriteFailed(OutputError):
    """An OSError while writing ``path`` (converted to a one-line OutputError by the run)."""

    def __init__(self, path, what: str, reason: str):
        super().__init__(f"{path}: could not write the {what}: {reason}")
        self.path, self.what, self.reason = path, what, reason

    def __reduce__(self):  # pickled between MPI ranks (pesph.parallel.comm.collective)
        return (type(self), (self.path, self.what, self.reason), dict(self.__dict__))


def _reason(exc: OSError) -> str:
    """The cause of an OSError in a few words ('No space left on device', ...)."""
    if exc.errno:
        return os.strerror(exc.errno)
    text = " ".join(str(exc).split())
    # h5py/HDF5 wrap the system error: '... errno = 28, error message = 'No space left on device''
    m = re.search(r"errno = (\d+)", text)
    if m and int(m.group(1)) in errno.errorcode:
        return os.strerror(int(m.group(1)))
    return text[:200]


@contextlib.contextmanager
def _writing(path, what: str):
    """Turn an OSError while writing ``path`` into :class:`_WriteFailed` (a broken stdout pipe
    is left alone: the command line handles it)."""
    try:
        yield
    except BrokenPipeError:
        raise
    except OSError as exc:
        raise _WriteFailed(path, what, _reason(exc)) from None


def _is_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()

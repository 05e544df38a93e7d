"""``mpiexec -n N pesph run PARAMS.yml``: the run driver (:class:`pesph.driver.Simulation`) with one
domain per rank and the distributed step (:mod:`pesph.parallel.step`) every step.

What differs from a run on one rank (docs/mpi.md, "The run driver"):

- **start**: every rank reads the initial conditions (a single file or a multi-file set) and
  computes the initial state on all of them, exactly as the serial run does, then keeps its
  domain (:func:`pesph.parallel.step.distribute`: Morton-curve domains of equal particle number);
- **every step** runs across domains (``Engine.set_exchange``); the decisions that depend on one
  rank's clock or signals (periodic restarts, Ctrl-C, snapshot times inside a step) are taken by
  all ranks alike (:meth:`DistributedSimulation._decide`);
- **repartitioning**: every ``Parallel.check_every_n_steps`` steps the busy seconds of each rank
  since the last decomposition (step wall time minus the time in exchanges) are compared; if
  max / mean exceeds ``Parallel.imbalance_threshold`` the domains are cut again by measured work
  (:func:`pesph.parallel.decomposition.activity_work`) and the particles migrate. The physics does
  not depend on the domains: the neighbour sums run in Morton order over own particles and ghosts
  alike, so a repartitioned run is bit-identical to one that is not;
- **outputs**: rank 0 writes ``statistics.csv`` (sums over all ranks), ``timings.csv`` (rank 0's
  phases plus ``comm`` / ``comm_max``: the mean and largest seconds per rank in the exchanges,
  waiting included; ``comm_bytes``: bytes sent between ranks in the step; ``imbalance``: max / mean
  of the ranks' busy seconds) and the log; snapshots are GADGET multi-file sets
  (``Parallel.num_files_per_snapshot``); restarts are sets of one file per rank plus an index
  (:mod:`pesph.parallel.restart`), and a run restarts on any number of ranks;
- **faults**: a user error on any rank is raised on every rank (one line from rank 0); any other
  failure on one rank prints ``pesph: error: rank R of N failed: ...`` and aborts every rank
  (``MPI_Abort``), leaving the last complete restart set in place.

Gravity crosses domains as TreePM in a periodic box (ghosts within the tree's cut-off r_cut, the
PM mesh summed over the ranks). Not yet across domains (refused with one line): gravity with open
boundaries, and the subgrid modules other than the PM.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import math
import os
import shutil
import sys
import time as _time
from pathlib import Path

import numpy as np

from pesph.config import config_from_dict, load_config
from pesph.driver import RESTART_NAME, Simulation, _writing, _WriteFailed
from pesph.errors import ConfigError, InputError, NumericalError, PesphError
from pesph.io import latest_restart, read_restart, write_restart
from pesph.parallel import restart as rset
from pesph.parallel.comm import collective, is_serial, world
from pesph.parallel.decomposition import activity_work, decompose, load_imbalance
from pesph.parallel.exchange import TRAFFIC, migrate
from pesph.parallel.snapshots import snapshot_files, write_parallel_snapshot
from pesph.parallel.step import DomainStep, distribute

log = logging.getLogger("pesph")


def restart_set_exists(output_dir) -> bool:
    """True when ``output_dir`` holds a restart set of a run on several ranks (then ``pesph run
    --restart`` continues it with this driver, on any number of ranks, one included)."""
    return rset.latest_restart_set(Path(output_dir) / "restart") is not None


class DistributedSimulation(Simulation):
    """:class:`~pesph.driver.Simulation` on the ranks of ``comm`` (default: COMM_WORLD), one
    domain each. Same arguments; collective (every rank constructs and runs it)."""

    TIMING_EXTRA_COLUMNS = ["comm", "comm_max", "comm_bytes", "imbalance"]

    def __init__(self, config, output_dir, threads=None, overwrite=False, restart=False,
                 progress_stream=None, comm=None):
        self.comm = world() if comm is None else comm
        self.rank = 0 if is_serial(self.comm) else self.comm.Get_rank()
        self.size = 1 if is_serial(self.comm) else self.comm.Get_size()
        self.step_exchange: DomainStep | None = None
        self._set = None  # (directory, index) of the restart set this run continues
        if self.rank != 0:
            progress_stream = io.StringIO()  # never a terminal: ranks > 0 draw no progress line
        self._n_repartitions = 0
        self._window_busy = 0.0
        self._window_steps = 0
        self._traffic_before = 0
        self._comm_before = 0.0
        collective(self.comm, super().__init__, config, output_dir, threads=threads,
                   overwrite=overwrite, restart=restart, progress_stream=progress_stream)

    # ------------------------------------------------------------------ collectives
    def _decide(self, flag: bool, any_rank: bool = False) -> bool:
        if self.size == 1:
            return bool(flag)
        if any_rank:
            return any(self.comm.allgather(bool(flag)))
        return bool(self.comm.bcast(bool(flag), root=0))

    def _min(self, value):
        return value if self.size == 1 else min(self.comm.allgather(value))

    def _sum_values(self, values: list[float]) -> list[float]:
        """Element-wise sums over the ranks, exactly rounded (math.fsum of the ranks' values,
        so the result does not depend on the order in which ranks report)."""
        if self.size == 1:
            return [float(v) for v in values]
        rows = self.comm.allgather([float(v) for v in values])
        return [math.fsum(col) for col in zip(*rows)]

    def _next_sync_tick(self) -> int:
        return int(self._min(int(self.engine.next_sync_tick)))

    def _global_info(self, info) -> dict:
        info = dict(info)
        info["n_active"] = int(self._sum_values([int(info["n_active"])])[0])
        return info

    # ------------------------------------------------------------------ output directory
    def _prepare_output_dir(self, overwrite: bool) -> None:
        if self.rank == 0:
            super()._prepare_output_dir(overwrite)

    def _remove_stale_temporaries(self) -> None:
        if self.rank == 0:
            super()._remove_stale_temporaries()
        collective(self.comm, lambda: None)  # the others wait for the clean-up

    def _open_csv(self, name: str, columns: list[str]):
        def open_it():
            if self.rank == 0:
                return super(DistributedSimulation, self)._open_csv(name, columns)
            f = open(os.devnull, "w", newline="")
            return f, csv.writer(f)

        return collective(self.comm, open_it)

    def _write_csv_row(self, writer, name: str, what: str, row: list) -> None:
        def write():
            if self.rank == 0:
                super(DistributedSimulation, self)._write_csv_row(writer, name, what, row)

        collective(self.comm, write)

    def _trim_csv(self, name: str, last_step: int) -> None:
        if self.rank == 0:
            super()._trim_csv(name, last_step)

    # ------------------------------------------------------------------ restart: reading
    def _load_restart(self, config):
        import yaml

        restart_dir = self.output_dir / "restart"

        def find():
            if self.rank != 0:
                return None
            found = rset.latest_restart_set(restart_dir)
            if found is not None:
                return str(found[0]), found[1]
            path = latest_restart(restart_dir, RESTART_NAME)  # a one-rank run's restart file
            if path is None:
                super(DistributedSimulation, self)._load_restart(config)  # its one-line error
            data = read_restart(path)
            return str(path), {"ranks": 1, "meta": data.meta, "config_yaml": data.config_yaml,
                               "decomposition": None, "single_file": True}

        where, index = self.comm.bcast(collective(self.comm, find), root=0) if self.size > 1 \
            else find()
        self._set = (Path(where), index)
        self.restart_path = Path(where)
        stored = config_from_dict(yaml.safe_load(index["config_yaml"]), source=str(where))
        given = config if hasattr(config, "to_dict") else (
            load_config(config) if config is not None else None)
        if given is not None and given.to_dict() != stored.to_dict() and self.rank == 0:
            log.warning("%s: the parameters differ from those stored in the restart set; "
                        "continuing with the stored ones", getattr(given, "source", config))

        class _Meta:  # what Simulation._run reads of a restart (the status of the stored run)
            meta = index["meta"]

        self._restart_data = _Meta()
        return stored

    def _read_my_state(self) -> tuple[dict, bool]:
        """This rank's engine state from the restart set, and whether it is the domain of the same
        rank of a run on as many ranks (else the particles must be decomposed again)."""
        where, index = self._set
        n_files = int(index["ranks"])
        if index.get("single_file"):
            paths = [where]
        else:
            paths = [rset.rank_file(where, k) for k in range(n_files)]
        same = n_files == self.size and index.get("decomposition") is not None
        mine = [self.rank] if same else rset.files_of_rank(n_files, self.rank, self.size)
        states = [read_restart(paths[k]).state for k in mine]
        if same:
            return states[0], True
        template = None
        if not states:  # more ranks than files: this rank starts empty
            template = read_restart(paths[0]).state
        return rset.merge_states(states, template), False

    # ------------------------------------------------------------------ the engine
    @staticmethod
    def _why_not_across_domains(module) -> str | None:
        """None if the subgrid module runs across domains, else what keeps it on one rank.

        Across domains: the PM half of TreePM (its mesh in x-slabs, or summed), cooling
        (comoving: the engine's C++ module, per particle on each rank's active gas; otherwise
        the Python hook, whose state is in module fields; the radiated energy summed in the
        statistics), Springel & Hernquist (2003) star formation
        (per particle; stochastic draws keyed by particle ID, spawned IDs from per-rank streams)
        the maximum-temperature tracking (per particle), enrichment (the star-to-gas returns
        moved over all ranks where the serial module moves them, pesph.parallel.enrichment) and
        the winds (galaxy masses from a FoF over all ranks, the launched particles woken
        collectively) and the accretion tracking (its galaxy find over all ranks). A module
        without a rule here (one a user registers) is refused."""
        if module.name == "long_range_gravity":
            return None
        if module.name == "cooling":
            # comoving: per particle (C++ module, or the Python reference); otherwise the
            # mid-step energy bookkeeping is in module fields (they migrate) and the step's
            # pending rates are kept by particle ID across the removal of the ghosts
            return None
        if module.name in ("enrichment", "star_formation", "winds"):
            # star formation: per particle on each rank's active gas; the draws hash (seed, ID,
            # step), so they do not depend on the domains; spawned IDs come from per-rank
            # streams (_spawn_ids_across_ranks). Enrichment: self-enrichment per particle, the
            # star returns over all ranks in its after_step (DomainStep.enrichment). Winds: the
            # launch draws hash (seed, ID, step), the galaxy masses are a FoF over all ranks
            # (pesph.parallel.fof.group_masses), the wake of the launched particles is
            # collective (Engine.wake across domains)
            return None
        if module.name == "tracking":
            # per particle; the accretion's galaxy find over all ranks (DomainStep.galaxy_link)
            return None
        return f"{module.name} keeps per-rank state that does not migrate or reduce yet"

    def _build_modules(self, setup, states) -> None:
        super()._build_modules(setup, states)
        why = [(m.name, self._why_not_across_domains(m)) for m in self.modules]
        why = [(name, w) for name, w in why if w is not None]
        if why:
            names = ", ".join(name for name, _ in why)
            raise ConfigError(f"{self.config.source}: the subgrid modules ({names}) do not run "
                              f"across domains yet ({'; '.join(w for _, w in why)}; "
                              f"docs/mpi.md); run on one rank (started on {self.size} MPI ranks)")

    def _modules_across_domains(self, engine, keep_id_streams: bool = False) -> None:
        """Once the engine holds only this rank's domain (not before: the initial state is
        computed on every particle, on every rank, as the serial run does), the PM works on
        x-slabs of its mesh, the enrichment returns and the galaxy finds go over all ranks,
        and spawned particles take IDs from per-rank streams."""
        for m in self.modules:
            if m.name == "long_range_gravity" and self.size > 1:
                self._pm_across_domains(m)
            if m.name == "enrichment":
                # the star-to-gas returns over all ranks, at the exchange stage the C++ module
                # calls in its after_step (on the current domains: they change with repartitions)
                self.step_exchange.enrichment = (int(m.section.n_ngb), self.config.Kernel.name)
            if m.name == "winds":
                # the step's shared galaxy find (with the accretion tracking's)
                link = float(m.linking_length)
                m.across_domains = lambda e, link=link: self.step_exchange.galaxy_masses(e, link)
            if m.name == "tracking" and m.accretion:
                # the C++ module's own linking length (a restarted run keeps the file's)
                diag = engine.module_diagnostics()["tracking"]
                self.step_exchange.galaxy_link = float(diag["link"])
        self._spawn_ids_across_ranks(engine, keep_id_streams)

    def _pm_across_domains(self, module) -> None:
        """The PM on x-slabs of the mesh (Parallel.pm_mesh: slabs, or auto for a large mesh, when
        every rank gets the two planes the gradient needs), else the whole mesh on every rank,
        summed over the ranks (faster for small meshes: its assignment and interpolation are the
        threaded C++ ones)."""
        from pesph.parallel.pm_slabs import SlabPM, slabs_possible, slabs_wanted

        n = module.solver.n
        if slabs_wanted(self.config.Parallel.pm_mesh, n) and module.solver.gradient == "fd4":
            if slabs_possible(n, self.size):
                module.across_domains = SlabPM(self.comm, module.solver).accelerations
                log.info("TreePM mesh: %d^3 in x-slabs of %d-%d planes over %d ranks", n,
                         n // self.size, -(-n // self.size), self.size)
                return
            log.warning("%s: a %d^3 PM mesh has fewer than 2 planes per rank on %d ranks; every "
                        "rank holds the whole mesh (Parallel.pm_mesh: whole)", self.config.source,
                        n, self.size)
        module.across_domains = lambda pos, mass: module.solver.accelerations(
            pos, mass, mesh_sum=self._mesh_sum)

    def _spawn_ids_across_ranks(self, e, keep: bool) -> None:
        """Rank r of P gives spawned particles the IDs base + r + k P (k = 0, 1, ...): unique over
        the ranks without communication. base = the largest next ID of any rank. ``keep``: a
        restart on as many ranks continues each rank's own stream (bit for bit)."""
        if keep:
            e.id_stride = self.size
            return
        top = max(self.comm.allgather(int(e.next_id))) if self.size > 1 else int(e.next_id)
        e.next_id = top + self.rank
        e.id_stride = self.size

    def _mesh_sum(self, mesh: np.ndarray) -> None:
        """Replace this rank's PM density mesh by the sum over the ranks, in place."""
        from mpi4py import MPI

        t0 = _time.perf_counter()
        self.comm.Allreduce(MPI.IN_PLACE, mesh, op=MPI.SUM)
        if self.step_exchange is not None:
            dt = _time.perf_counter() - t0
            self.step_exchange.seconds += dt
            by = self.step_exchange.stage_seconds
            by["pm_mesh_sum"] = by.get("pm_mesh_sum", 0.0) + dt
            TRAFFIC["pm_mesh"] += mesh.nbytes  # about what an Allreduce sends per rank

    def _check_supported(self) -> None:
        cfg = self.config
        if cfg.Gravity.enabled and not cfg.InitialConditions.periodic:
            raise ConfigError(f"{cfg.source}: Gravity.enabled with open boundaries: gravity crosses "
                              f"domains only as TreePM in a periodic box (docs/mpi.md); run it on "
                              f"one rank with OpenMP threads (started on {self.size} MPI ranks)")
        if cfg.InitialConditions.periodic and self._box is not None and \
                len({float(b) for b in self._box}) != 1:
            raise ConfigError(f"{cfg.source}: InitialConditions.box_size {self._box}: runs on "
                              "several ranks need a cubic periodic box (the Morton domains)")

    def _check_rank_count(self) -> None:
        """Refuse more ranks than the problem can use: each domain must be able to hold a full
        kernel's neighbours of its own (Kernel.n_ngb gas particles)."""
        import h5py

        cfg = self.config
        try:
            files = snapshot_files(cfg.InitialConditions.file)
        except InputError:
            return  # the IC reader reports it, in its words

        with h5py.File(files[0], "r") as f:
            a = f["Header"].attrs
            total = (np.asarray(a["NumPart_Total"], dtype=np.int64)
                     + (np.asarray(a.get("NumPart_Total_HighWord", np.zeros(6)), dtype=np.int64) << 32))
        self._refuse_too_many_ranks(int(total[0]), cfg.InitialConditions.file)

    def _refuse_too_many_ranks(self, n_gas: int, where) -> None:
        cfg = self.config
        usable = max(int(n_gas // cfg.Kernel.n_ngb), 1)
        if self.size > usable:
            raise ConfigError(f"{where}: {n_gas} gas particles cannot be "
                              f"split over {self.size} MPI ranks: each rank needs at least "
                              f"Kernel.n_ngb = {cfg.Kernel.n_ngb:g} of them (use at most "
                              f"{usable} ranks)")

    def _build_engine(self):
        import socket

        # Which process is which rank: an MPI launcher that sees a rank die names its process ID
        # and host (MPICH: "BAD TERMINATION ... PID 1234 RUNNING AT host"), this line the rank.
        me = (os.getpid(), socket.gethostname())
        who = self.comm.allgather(me) if self.size > 1 else [me]
        if self.rank == 0:
            log.info("%d MPI ranks x %s OpenMP threads: %s", self.size, self.threads or "default",
                     ", ".join(f"rank {r} pid {pid} on {host}" for r, (pid, host) in enumerate(who)))
        return collective(self.comm, self._build_distributed_engine)

    def _build_distributed_engine(self):
        cfg = self.config
        par = cfg.Parallel
        if self._set is not None:
            return self._engine_from_restart_set()
        if self.config.Gravity.enabled:
            self._check_supported()
        self._check_rank_count()
        engine = super()._build_engine()  # every rank: the serial initial state of every particle
        self._check_supported()
        self.step_exchange = self._distribute(
            lambda: distribute(self.comm, engine, self._cubic_box(), par.halo_margin, par.memory_cap))
        self._modules_across_domains(engine)
        if self.rank == 0:
            counts = self.step_exchange.dec.count_per_domain()
            log.info("%d domains on the Morton curve: %d-%d particles each", self.size,
                     int(counts.min()), int(counts.max()))
        return engine

    def _distribute(self, fn):
        try:
            return fn()
        except ValueError as exc:  # set_exchange's refusals (gravity in the engine parameters)
            raise ConfigError(f"{self.config.source}: cannot run across domains: {exc}") from None

    def _cubic_box(self) -> float | None:
        if not self.config.InitialConditions.periodic or self._box is None:
            return None
        return float(self._box[0])

    def _engine_from_restart_set(self):
        from pesph import _engine
        from pesph.subgrid import RunSetup

        self._set_threads(_engine)
        cfg = self.config
        where, index = self._set
        meta = index["meta"]
        self._box = meta.get("box_size")
        self._t_begin = meta.get("time_begin", cfg.TimeIntegration.time_begin)
        self._check_supported()
        if index.get("counts"):  # a set (a one-rank restart file: the engine's count below)
            self._refuse_too_many_ranks(sum(int(c) for c in index["counts"]), where)
        state, same = self._read_my_state()
        states = dict(state.pop("subgrid", {}) or {})
        self._build_modules(RunSetup(box_size=self._box, threads=self.threads or 1), states)
        params = self._engine_params(self._box, meta.get("time_begin"))
        try:
            engine = _engine.Engine.from_state(params, state)
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"{where}: the engine cannot restore this restart set: {exc}") from None
        del state
        self._attach_modules(engine, states)
        self._next_output = int(meta.get("next_output", 0))
        self._e0 = meta.get("e0")
        self._wall_before = float(meta.get("wall_seconds", 0.0))
        self._trim_csv("statistics.csv", engine.step_count)
        self._trim_csv("timings.csv", engine.step_count)
        par = cfg.Parallel
        if same:
            dec = rset.decomposition_from_json(index["decomposition"])
        else:
            lower, size = self._domain_cube(engine)
            dec = decompose(self.comm, self._wrapped(engine), lower, size, memory_cap=par.memory_cap)
            migrate(self.comm, engine, dec.domain_of_positions(self._wrapped(engine)))
        step = DomainStep(self.comm, dec, self._cubic_box(), par.halo_margin)
        self._distribute(lambda: engine.set_exchange(step))
        self.step_exchange = step
        self._modules_across_domains(engine, keep_id_streams=same)
        if self.rank == 0:
            how = "the same domains" if same else f"domains cut again for {self.size} ranks"
            log.info("restarted from %s (%d rank%s) at t = %g, step %d, %s", where,
                     int(index["ranks"]), "" if int(index["ranks"]) == 1 else "s", engine.time,
                     engine.step_count, how)
        return engine

    def _wrapped(self, engine) -> np.ndarray:
        pos = np.asarray(engine.pos)
        box = self._cubic_box()
        return np.mod(pos, box) if box is not None else pos

    def _domain_cube(self, engine) -> tuple[np.ndarray, float]:
        """The cube the Morton keys refer to: the periodic box, else a cube with room around
        every rank's particles (as :func:`pesph.parallel.step.distribute` makes it)."""
        box = self._cubic_box()
        if box is not None:
            return np.zeros(3), box
        pos = np.asarray(engine.pos)
        lo = pos.min(axis=0) if len(pos) else np.full(3, np.inf)
        hi = pos.max(axis=0) if len(pos) else np.full(3, -np.inf)
        rows = self.comm.allgather((lo.tolist(), hi.tolist())) if self.size > 1 else [(lo, hi)]
        lo = np.min([r[0] for r in rows], axis=0)
        hi = np.max([r[1] for r in rows], axis=0)
        extent = float((hi - lo).max()) or 1.0
        return 0.5 * (lo + hi) - extent, 2.0 * extent

    # ------------------------------------------------------------------ health
    def _scan(self, all_particles: bool) -> None:
        eng = self.engine
        bad = eng.find_non_finite(all_particles) if hasattr(eng, "find_non_finite") else None
        found = self.comm.allgather(bad) if self.size > 1 else [bad]
        for rank, b in enumerate(found):
            if b is not None:
                exc = self._non_finite_on(b, rank)
                exc.on_every_rank = True
                raise exc

    def _non_finite_on(self, bad: dict, rank: int) -> NumericalError:
        from pesph.driver import _TYPE_NAMES

        eng = self.engine
        kind = _TYPE_NAMES[int(bad["type"])] if int(bad["type"]) < len(_TYPE_NAMES) else "type-?"
        return NumericalError(
            f"non-finite {bad['field']} ({bad['value']!r}) of {kind} particle ID {bad['id']} on "
            f"rank {rank} of {self.size} after step {eng.step_count} (t = {float(eng.time):.6g}); "
            f"the restart set in {self.output_dir / 'restart'} is as it was (runs on several "
            "ranks keep no last good state)")

    def _keep_good_state(self) -> None:
        """A full scan only: runs on several ranks keep no last good state on disk."""
        self._scan(True)
        self._checked = True
        self._good_cost = math.inf
        self._stepping_since_good = 0.0

    def _drop_good_state(self) -> None:
        pass

    def _check_health(self, step_seconds: float) -> None:
        self._scan(False)  # no good state to refresh: one collective per step, not two

    def _write_failure(self, exc: _WriteFailed):
        err = super()._write_failure(exc)
        err.on_every_rank = True  # exc reached every rank through `collective`
        return err

    # ------------------------------------------------------------------ statistics
    def _conserved(self) -> dict:
        c = self.engine.conserved()
        values = [c["mass"], *c["momentum"], *c["angular_momentum"], c["kinetic"], c["thermal"],
                  c["total"]]
        s = self._sum_values(values)
        return {"mass": s[0], "momentum": s[1:4], "angular_momentum": s[4:7], "kinetic": s[7],
                "thermal": s[8], "total": s[9]}

    # ------------------------------------------------------------------ snapshots
    def write_snapshot(self, index: int, requested_time: float | None = None) -> Path:
        t0 = _time.perf_counter()
        cfg = self.config
        parts, others, header = self._snapshot_content(requested_time)
        path = self._snapshot_path(index)
        nf = cfg.Parallel.num_files_per_snapshot
        nf = self.size if nf is None else min(int(nf), self.size)
        write_parallel_snapshot(self.comm, path, parts, header, collisionless=others,
                                num_files=nf, guard=lambda p: _writing(p, "snapshot"),
                                config=cfg, overwrite=self.restart,
                                h_scaled=cfg.Cosmology.enabled and cfg.Cosmology.h_scaled_units)
        self.snapshots_written.append(path)
        self._io_seconds += _time.perf_counter() - t0
        return path

    # ------------------------------------------------------------------ restart: writing
    def write_restart(self, reason: str) -> Path:
        t0 = _time.perf_counter()
        state, meta = self._capture(reason)
        restart_dir = self.output_dir / "restart"
        new = restart_dir / (rset.SET_NAME + ".new")
        final = restart_dir / rset.SET_NAME
        bak = restart_dir / (rset.SET_NAME + ".bak")

        def prepare():
            if self.rank == 0:
                with _writing(new, "restart set"):
                    if new.exists():
                        shutil.rmtree(new)
                    new.mkdir(parents=True)

        def write_mine():
            path = rset.rank_file(new, self.rank)
            with _writing(path, "restart file"):
                write_restart(path, state, self.config, dict(meta, rank=self.rank),
                              keep_previous=False)
            return int(self.engine.n)

        def install(counts):
            if self.rank != 0:
                return
            with _writing(final, "restart file"):
                from pesph.config import to_yaml

                rset.write_index(new, self.size, meta, to_yaml(self.config), counts,
                                 self.step_exchange.dec)
                if final.exists():
                    if bak.exists():
                        shutil.rmtree(bak)
                    os.replace(final, bak)
                os.replace(new, final)

        collective(self.comm, prepare)
        n = collective(self.comm, write_mine)
        counts = self.comm.allgather(n) if self.size > 1 else [n]
        collective(self.comm, install, counts)
        self._io_seconds += _time.perf_counter() - t0
        return final

    # ------------------------------------------------------------------ timings, repartitioning
    def _phase_names(self, eng) -> list[str]:
        names = list(eng.timings())
        return names if "exchange" in names else names + ["exchange"]

    def _timing_extra(self, row: dict) -> list[str]:
        step = self.step_exchange
        comm_s = step.seconds - self._comm_before
        self._comm_before = step.seconds
        sent = sum(TRAFFIC.values())
        bytes_step = sent - self._traffic_before
        self._traffic_before = sent
        busy = max(float(row["wall"]) - comm_s, 0.0)
        self._window_busy += busy
        self._window_steps += 1
        rows = self.comm.allgather((comm_s, bytes_step, busy)) if self.size > 1 else \
            [(comm_s, bytes_step, busy)]
        comm_all = [r[0] for r in rows]
        return [f"{sum(comm_all) / len(comm_all):.6e}", f"{max(comm_all):.6e}",
                str(int(sum(r[1] for r in rows))), f"{load_imbalance([r[2] for r in rows]):.4f}"]

    def _after_step(self, row: dict) -> None:
        par = self.config.Parallel
        if self._window_steps < par.check_every_n_steps:
            return
        busy = self.comm.allgather(self._window_busy) if self.size > 1 else [self._window_busy]
        imbalance = load_imbalance(busy)
        steps = self._window_steps
        repartition = self.size > 1 and imbalance > par.imbalance_threshold
        if self.rank == 0:
            log.info("load imbalance %.3f over the last %d steps (max / mean busy seconds of %d "
                     "ranks)%s", imbalance, steps, self.size,
                     f" > {par.imbalance_threshold:g}: repartitioning" if repartition else "")
        if repartition:
            self._repartition(self._window_busy)
        self._window_busy, self._window_steps = 0.0, 0

    def _repartition(self, busy_seconds: float) -> None:
        """Cut the domains again by the measured work and migrate (between steps)."""
        eng, step = self.engine, self.step_exchange
        work = activity_work(np.asarray(eng.timebin), np.asarray(eng.type), busy_seconds, 0.0)
        dec = decompose(self.comm, self._wrapped(eng), step.dec.lower, step.dec.size, work,
                        memory_cap=self.config.Parallel.memory_cap)
        moved = migrate(self.comm, eng, dec.domain_of_positions(self._wrapped(eng)))["sent"]
        step.dec = dec
        self._n_repartitions += 1
        moved = int(self._sum_values([moved])[0])
        if self.rank == 0:
            counts = dec.count_per_domain()
            log.info("repartitioned: %d particles migrated; %d-%d particles per domain", moved,
                     int(counts.min()), int(counts.max()))

    # ------------------------------------------------------------------ end of run
    def _galaxy_finds(self) -> int:
        """Galaxy finds of the run: those over all ranks (one per due step, shared by the
        winds and the tracking) plus any the engine ran before the domains were made."""
        shared = self.step_exchange.galaxy_finds if self.step_exchange else 0
        return int(self.engine.fof_finds) + int(shared)

    def _summary(self, totals, steps, updates, status) -> dict:
        summary = self._summary_data(totals, steps, updates, status)
        mine = {"rank": self.rank, "n_particles": summary["n_particles"],
                "peak_rss_bytes": summary["peak_rss_bytes"],
                "exchange_seconds": self.step_exchange.seconds if self.step_exchange else 0.0,
                "exchange_seconds_by_stage": dict(self.step_exchange.stage_seconds)
                if self.step_exchange else {},
                "bytes_sent": int(sum(TRAFFIC.values())),
                "migrated_in_steps": int(self.step_exchange.n_migrated) if self.step_exchange else 0,
                "galaxy_finds": self._galaxy_finds()}
        per_rank = self.comm.allgather(mine) if self.size > 1 else [mine]
        summary["ranks"] = self.size
        summary["per_rank"] = per_rank
        summary["repartitions"] = self._n_repartitions
        summary["n_particles"] = int(sum(r["n_particles"] for r in per_rank))
        summary["particle_updates"] = updates

        def write():
            if self.rank == 0:
                path = self.output_dir / "timings_summary.json"
                with _writing(path, "timing summary"):
                    path.write_text(json.dumps(summary, indent=2))

        collective(self.comm, write)
        return summary

    def run(self, max_steps: int | None = None):
        try:
            return super().run(max_steps)
        except PesphError as exc:
            if getattr(exc, "on_every_rank", False) or self.size == 1:
                raise
            self._abort(exc)
        except KeyboardInterrupt:
            raise
        except Exception as exc:
            if self.size == 1:
                raise
            self._abort(exc)

    def _abort(self, exc: BaseException) -> None:
        """A failure on this rank alone: say which rank and why, then stop every rank (the others
        would wait for it forever in the next collective call)."""
        what = str(exc) if isinstance(exc, PesphError) else f"{type(exc).__name__}: {exc}"
        print(f"pesph: error: rank {self.rank} of {self.size} failed: {what}; stopping every "
              f"rank (the last complete restart set is in {self.output_dir / 'restart'})",
              file=sys.stderr, flush=True)
        with contextlib.suppress(Exception):
            sys.stdout.flush()
        self.comm.Abort(1)
        raise SystemExit(1)


__all__ = ["DistributedSimulation", "restart_set_exists"]

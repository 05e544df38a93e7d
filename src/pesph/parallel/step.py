"""The distributed step: the exchange callback of ``Engine.set_exchange`` (cpp/src/parallel/
ghosts.cpp), one per rank. Inside every step the engine calls it at four points:

``sync_tick``
    the smallest next sync tick over all ranks (every domain steps to the same tick);
``import_ghosts`` (after the drift and the active flags, before the tree)
    particles that drifted out of their domain's cubes migrate to their new domain; each domain
    d publishes its reach R_d = margin x the largest predicted kernel support H of its active gas;
    every rank sends copies (every array, module fields included) of its gas particles j within
    max(max_d R_d, margin H_j) of the cubes of each domain d that has active gas; they join the
    engine as ghosts (never active there);
``check_ghosts`` (after the density loop)
    nonzero if an active particle's new H exceeds its domain's reach (the halo then missed
    neighbours: the run stops with a message instead of going on wrong);
``update_ghosts`` (before the force loop)
    owners send the new density-loop values (H, rho, Y, P, c, alpha, ...) of their particles that
    are active and ghosts elsewhere; the ghosts are overwritten in place.

The time-step limiter (Durier & Dalla Vecchia 2012; cpp/src/integration/timestep.cpp) runs its
rounds on own particles and ghosts with four more exchange points: ``limiter_begin`` (ghosts take
their owners' new bins, step starts, largest neighbour bins and active flags, so that ghosts of
active particles are sources), ``limiter_sum`` (the number of sources over all ranks),
``limiter_limits`` (the bin limits a round found for ghosts go to their owners, which apply the
smallest), ``limiter_round`` (ghosts of particles woken in the round take their new bins and are
the next round's sources; the number woken over all ranks decides whether to go on). Each round
thus finds what the serial round finds.

The force loop gathers into the active particle only (cpp/src/hydro/force.cpp), so nothing is
sent back; the engine removes the ghosts at the end of the step. Why the reach suffices: an active
particle i of domain d lies inside d's cubes and needs every j with r_ij < max(H_i, H_j); the
check guarantees H_i <= R_d, and j was exported if its distance to d's cubes is below
max(max R, margin H_j) >= max(H_i, H_j) (for an active j, H_j <= R_owner(j) <= max R).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from pesph.parallel.comm import SerialComm, is_serial
from pesph.parallel.decomposition import decompose
from pesph.parallel.exchange import TRAFFIC, alltoallv, migrate
from pesph.parallel.ghosts import _keys, export_targets

SYNC_TICK, IMPORT_GHOSTS, CHECK_GHOSTS, UPDATE_GHOSTS = 0, 1, 2, 3
LIMITER_BEGIN, LIMITER_SUM, LIMITER_LIMITS, LIMITER_ROUND = 4, 5, 6, 7
WAKE_SUM, WAKE_NEAR, ENRICHMENT_RETURNS, GALAXY_BARYONS = 8, 9, 10, 11
_NO_LIMIT = 127
STAGE_NAMES = {SYNC_TICK: "sync_tick", IMPORT_GHOSTS: "import_ghosts", CHECK_GHOSTS: "check_ghosts",
               UPDATE_GHOSTS: "update_ghosts", LIMITER_BEGIN: "limiter_begin",
               LIMITER_SUM: "limiter_sum", LIMITER_LIMITS: "limiter_limits",
               LIMITER_ROUND: "limiter_round", WAKE_SUM: "wake_sum", WAKE_NEAR: "wake_near",
               ENRICHMENT_RETURNS: "enrichment_returns", GALAXY_BARYONS: "galaxy_baryons"}
#: the arrays of a ghost that is not gas: what the tree walk reads (the softening follows the type)
LIGHT_GHOST_ARRAYS = ("ids", "pos", "mass", "type")


class DomainStep:
    """Exchange callback for one rank's engine (``engine.set_exchange(DomainStep(...))``; the
    engine passes itself at each call, so the callback holds no reference to it).

    ``decomposition``: the domains (:func:`pesph.parallel.decomposition.decompose`), the same on
    every rank; ``box_size``: the periodic box side (cubic), or None; ``margin`` (>= 1): the reach
    is this many times the largest predicted H of a domain's active gas.
    """

    def __init__(self, comm, decomposition, box_size: float | None, margin: float = 1.5):
        if margin < 1.0:
            raise ValueError(f"margin must be >= 1, got {margin}")
        self.comm, self.dec = comm, decomposition
        self.engine = None  # the engine of the current call
        self.box, self.margin = box_size, float(margin)
        self.rank = 0 if is_serial(comm) else comm.Get_rank()
        self.size = 1 if is_serial(comm) else comm.Get_size()
        self.reach = np.zeros(self.size)
        self.sent_ids = np.zeros(0, dtype=np.uint64)
        self.sent_dest = np.zeros(0, dtype=np.int64)
        self.sent_gas = np.zeros(0, dtype=bool)
        self.n_migrated = 0
        self.n_ghosts = 0
        self.ghost_ids = np.zeros(0, dtype=np.uint64)   # sorted IDs of this step's ghosts
        self.ghost_owner = np.zeros(0, dtype=np.int64)  # and the rank that owns each
        #: wall seconds spent in the exchanges (communication, waiting for the other ranks and
        #: the bookkeeping around them), over every stage
        self.seconds = 0.0
        #: the same by stage name (import_ghosts, update_ghosts, ...): where the exchange time goes
        self.stage_seconds: dict[str, float] = {}
        #: (n_ngb, kernel name) of the enrichment module's stage: its star-to-gas returns over all
        #: ranks (pesph.parallel.enrichment.return_to_gas; set by pesph.parallel.run). No
        #: callable held here: the engine holds this object, which must not hold the engine.
        self.enrichment = None
        #: comoving FoF linking length of the tracking module's galaxy find (its stage
        #: galaxy_baryons; set by pesph.parallel.run)
        self.galaxy_link = None
        #: the step's galaxy find (galaxy_masses): its key, own rows and the two group masses
        self._galaxy_find = None
        self.galaxy_finds = 0

    # -- collective helpers
    def _min(self, value: int) -> int:
        if is_serial(self.comm):
            return int(value)
        from mpi4py import MPI

        return int(self.comm.allreduce(int(value), op=MPI.MIN))

    def _sum(self, value: int) -> int:
        return int(value) if is_serial(self.comm) else int(self.comm.allreduce(int(value)))

    def __call__(self, engine, stage: int, value: int) -> int:
        self.engine = engine
        t0 = time.perf_counter()
        try:
            if stage == SYNC_TICK:
                return self._min(value)
            if stage == IMPORT_GHOSTS:
                return self._import(wake=value == 1)
            if stage == CHECK_GHOSTS:
                return self._check()
            if stage == UPDATE_GHOSTS:
                return self._update()
            if stage == LIMITER_BEGIN:
                return self._refresh_ghosts(None, ("bin", "ti_begin", "max_ngb_bin", "active"))
            if stage in (LIMITER_SUM, WAKE_SUM):
                return self._sum(value)
            if stage == WAKE_NEAR:
                return self._wake_near()
            if stage == ENRICHMENT_RETURNS:
                if self.enrichment is None:
                    raise RuntimeError("the enrichment module asked for its returns across "
                                       "domains, but none are set up (DomainStep.enrichment)")
                from pesph.parallel.enrichment import return_to_gas

                return_to_gas(self.comm, engine, self.dec, self.box, *self.enrichment)
                return 0
            if stage == GALAXY_BARYONS:
                return self._galaxy_baryons()
            if stage == LIMITER_LIMITS:
                return self._limits()
            if stage == LIMITER_ROUND:
                self._refresh_ghosts(np.asarray(engine.limiter_source) != 0, ("bin", "ti_begin"),
                                     mark_sources=True)
                return self._sum(value)
            raise ValueError(f"unknown exchange stage {stage}")
        except Exception as exc:  # a rank that fails mid-exchange would leave the others waiting
            if is_serial(self.comm):
                raise
            print(f"pesph: error: rank {self.rank} of {self.size} failed in a step exchange: "
                  f"{type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
            self.comm.Abort(1)
            raise
        finally:
            self.engine = None
            dt = time.perf_counter() - t0
            self.seconds += dt
            name = STAGE_NAMES.get(stage, str(stage))
            self.stage_seconds[name] = self.stage_seconds.get(name, 0.0) + dt

    def _positions(self) -> np.ndarray:
        pos = np.asarray(self.engine.pos)
        if self.box is not None:
            return np.mod(pos, self.box)
        out = (pos < self.dec.lower) | (pos >= self.dec.lower + self.dec.size)
        if out.any():
            i = int(np.flatnonzero(out.any(axis=1))[0])
            raise RuntimeError(f"particle ID {int(np.asarray(self.engine.ids)[i])} at "
                               f"{pos[i].tolist()} left the cube of the domain decomposition "
                               f"(lower corner {self.dec.lower.tolist()}, side {self.dec.size:g})")
        return pos

    def _import(self, wake: bool = False) -> int:
        """``wake``: the halo of Engine.wake's active set after a step (nothing moved since the
        step's import: no migration; feedback leaves gravity unchanged: no gravity ghosts)."""
        e = self.engine
        leaf = self.dec.leaf_of(_keys(self.dec, self._positions()))
        dest = self.dec.domain[leaf]
        migrated = not wake and self._sum(np.count_nonzero(dest != self.rank)) > 0
        if migrated:
            self.n_migrated += migrate(self.comm, e, dest)["sent"]
        gas = np.asarray(e.type) == 0
        h = np.asarray(e.h)
        active = np.asarray(e.active) != 0
        act = gas & active
        local = self.margin * float(h[act].max()) if act.any() else 0.0
        g_par = e.params.gravity
        r_cut = g_par.r_cut_factor * g_par.r_split if g_par.enabled and g_par.long_range else 0.0
        if wake:
            r_cut = 0.0
        if migrated:  # the rows changed
            leaf = self.dec.leaf_of(_keys(self.dec, self._positions()))
        self.reach = np.asarray(self.comm.allgather(local), dtype=np.float64)
        reach_max = float(self.reach.max())
        pos = self._positions()
        n = len(pos)
        codes = []  # dom * n + particle index of every (particle, domain) export
        if reach_max > 0.0:  # some active gas: the SPH loops' neighbours (else no SPH loop runs)
            g = np.flatnonzero(gas)
            radius = np.maximum(reach_max, self.margin * h[g])
            k, dom = export_targets(pos[g], radius, self.dec, self.rank, self.box)
            # Domains without active gas need no ghosts for the SPH loops; with the limiter they
            # do: a particle the cascade wakes there must see its neighbours on other domains.
            keep = (self.reach[dom] > 0) | bool(e.params.time_integration.limiter)
            codes.append(dom[keep] * n + g[k[keep]])
        if r_cut > 0.0:
            # TreePM: the short-range tree force of an active particle vanishes beyond r_cut
            # (Springel 2005 eq. 21 with GADGET's cut), so every particle, of every type, within
            # r_cut of a cube that holds active particles completes the tree walks of its
            # domain (the limiter's wake-ups leave gravity unchanged: no cascade to cover).
            stepping = np.zeros(len(self.dec.domain), dtype=bool)
            stepping[leaf[active]] = True
            if not is_serial(self.comm):
                from mpi4py import MPI

                self.comm.Allreduce(MPI.IN_PLACE, stepping, op=MPI.LOR)
            if stepping.any():
                k, dom = export_targets(pos, r_cut, self.dec, self.rank, self.box, leaves=stepping)
                codes.append(dom * n + k)
        code = np.unique(np.concatenate(codes)) if codes else np.zeros(0, dtype=np.int64)
        idx, dom = (code % max(n, 1)).astype(np.uint32), code // max(n, 1)
        gas_rows = np.asarray(e.type)[idx] == 0
        ids, owners = [], []
        # Gas ghosts carry every array (the SPH loops and the limiter read them); the others
        # only what the tree walk reads (positions, masses, types: 40 of ~400 bytes a row).
        for sel, names in ((gas_rows, None), (~gas_rows, LIGHT_GHOST_ARRAYS)):
            rows = e.export_particles(idx[sel], names)
            rows["_owner"] = np.full(int(sel.sum()), self.rank, dtype=np.int64)
            got = alltoallv(self.comm, rows, dom[sel], purpose="ghosts")
            owners.append(got.pop("_owner"))
            ids.append(got["ids"])
            e.import_particles(got, ghost=True, partial=names is not None)
        ids, owners = np.concatenate(ids), np.concatenate(owners)
        o = np.argsort(ids)
        self.ghost_ids, self.ghost_owner = ids[o], owners[o]
        self.sent_ids, self.sent_dest = np.asarray(e.ids)[idx].copy(), dom
        self.sent_gas = gas_rows
        self.n_ghosts = len(ids)
        return 0

    def _check(self) -> int:
        e = self.engine
        act = (np.asarray(e.type) == 0) & (np.asarray(e.active) != 0)
        h = np.asarray(e.h)[act]
        bad = int(np.count_nonzero(h > self.reach[self.rank] * (1 + 1e-12))) if act.any() else 0
        return self._sum(bad)

    def _rows_by_id(self, ids_wanted, ghosts: bool) -> np.ndarray:
        """Current row of each ID among this engine's own particles (or ghosts); -1 if absent
        (a particle removed by a subgrid module since the import)."""
        e = self.engine
        ids = np.asarray(e.ids)
        rows = np.flatnonzero((np.asarray(e.ghost) != 0) == ghosts)
        order = rows[np.argsort(ids[rows])]
        if len(ids_wanted) == 0 or len(order) == 0:
            return np.full(len(ids_wanted), -1, dtype=np.int64)
        at = np.minimum(np.searchsorted(ids[order], ids_wanted), len(order) - 1)
        found = order[at]
        return np.where(ids[found] == ids_wanted, found, -1)

    def _refresh_ghosts(self, which, names, mark_sources: bool = False) -> int:
        """Owners send the arrays ``names`` (None: every array) of their exported particles that
        are active (``which`` None) or flagged in ``which``; the ghosts are overwritten."""
        e = self.engine
        # Only gas ghosts change inside a step (the SPH loops and the limiter); ghosts of other
        # types serve the tree walk with the positions and masses they were imported with.
        gas = self.sent_gas
        at = np.full(len(self.sent_ids), -1, dtype=np.int64)
        at[gas] = self._rows_by_id(self.sent_ids[gas], ghosts=False)
        ok = at >= 0
        # only active particles changed since the import (or since the last limiter round: those
        # flagged in `which`)
        flag = np.asarray(e.active) if which is None else which
        sel = ok.copy()
        sel[ok] = flag[at[ok]] != 0
        rows = e.export_particles(at[sel].astype(np.uint32))
        if names is not None:
            rows = {k: rows[k] for k in ("ids",) + tuple(names)}
        got = alltoallv(self.comm, rows, self.sent_dest[sel], purpose="ghosts")
        where = self._rows_by_id(got["ids"], ghosts=True).astype(np.uint32)
        if names is None:
            e.update_ghosts(where, got)
        else:
            e.update_ghosts(where, {k: got[k] for k in names}, partial=True)
        if mark_sources:
            src = np.asarray(e.limiter_source)
            src[np.asarray(e.ghost) != 0] = 0
            src[where] = 1
        return 0

    def galaxy_masses(self, e, link: float):
        """The step's galaxy find over all ranks for one linking length (comoving), shared by
        the winds and the accretion tracking as ``Engine::shared_fof`` is on one rank: the own
        rows, and per own row the total mass and the gas + star mass of its friends-of-friends
        group (every type linked; pesph.parallel.fof.group_masses, one find for both)."""
        from pesph.parallel.fof import group_masses

        key = (int(e.step_count), int(e.ti_current), float(link), int(e.n))
        if self._galaxy_find is None or self._galaxy_find[0] != key:
            own = np.flatnonzero(np.asarray(e.ghost) == 0)
            typ = np.asarray(e.type)[own]
            m = np.asarray(e.mass)[own]
            both = np.stack([m, np.where((typ == 0) | (typ == 4), m, 0.0)], axis=1)
            g = group_masses(self.comm, np.asarray(e.pos)[own], np.asarray(e.ids)[own], both,
                             self.box, float(link))
            self._galaxy_find = (key, own, g[:, 0], g[:, 1])
            self.galaxy_finds += 1
        return self._galaxy_find[1:]

    def _galaxy_baryons(self) -> int:
        """The accretion tracking's galaxy find: each own particle's GalaxyBaryonMass = the gas +
        star mass of its friends-of-friends group over all ranks (the step's shared find)."""
        if self.galaxy_link is None:
            raise RuntimeError("the tracking module asked for galaxy masses across domains, but "
                               "no linking length is set (DomainStep.galaxy_link)")
        own, _, baryons = self.galaxy_masses(self.engine, self.galaxy_link)
        self.engine.field("GalaxyBaryonMass")[own] = baryons
        return 0

    def _owners_of_ghosts(self, ids) -> np.ndarray:
        """The rank owning each of these ghost IDs (imported in this step)."""
        if not len(ids):
            return np.zeros(0, dtype=np.int64)
        return self.ghost_owner[np.searchsorted(self.ghost_ids, ids)]

    def _wake_near(self) -> int:
        """Ghosts marked 2 by Engine.wake (PESPH: gas whose pressure sum holds a woken particle)
        are marked active at their owners."""
        e = self.engine
        act = np.asarray(e.active_flags)
        ghost = np.flatnonzero((np.asarray(e.ghost) != 0) & (act == 2))
        ids = np.asarray(e.ids)[ghost]
        owner = self._owners_of_ghosts(ids)
        got = alltoallv(self.comm, {"ids": ids}, owner, purpose="wake")
        at = self._rows_by_id(got["ids"], ghosts=False)
        act[at[at >= 0]] = 1
        return 0

    def _update(self) -> int:
        return self._refresh_ghosts(None, None)

    def _limits(self) -> int:
        """The limits found for ghosts go to their owners, which keep the smallest."""
        e = self.engine
        limit = np.asarray(e.limiter_limit)
        ghost = np.flatnonzero((np.asarray(e.ghost) != 0) & (limit < _NO_LIMIT))
        ids = np.asarray(e.ids)[ghost]
        owner = self._owners_of_ghosts(ids)
        got = alltoallv(self.comm, {"ids": ids, "limit": limit[ghost].copy()}, owner,
                        purpose="limiter")
        limit[np.asarray(e.ghost) != 0] = _NO_LIMIT  # owners apply them
        at = self._rows_by_id(got["ids"], ghosts=False)
        ok = at >= 0
        np.minimum.at(limit, at[ok], got["limit"][ok])
        return 0


def distribute(comm, engine, box_size: float | None, margin: float = 1.5,
               memory_cap: float = 1.5, lower=None, size: float | None = None) -> DomainStep:
    """Turn an engine that holds *every* particle on every rank (built from the same ICs, so the
    initial densities and forces are those of the serial run) into this rank's domain: the
    domains split the particles evenly along the Morton curve; the others are removed; the
    following steps run across domains. Returns the exchange callback (statistics, traffic)."""
    pos = np.asarray(engine.pos)
    if box_size is not None:
        lower, size = np.zeros(3), float(box_size)
        pos = np.mod(pos, box_size)
    elif lower is None or size is None:
        # open boundaries: a cube with room around the particles (a particle must stay inside it,
        # DomainStep checks), since the halo test measures distances to the domains' cubes
        lo, hi = pos.min(axis=0), pos.max(axis=0)
        extent = float((hi - lo).max()) or 1.0
        lower, size = 0.5 * (lo + hi) - extent, 2.0 * extent
    n_domains = 1 if is_serial(comm) else comm.Get_size()
    # the same particles on every rank: decompose locally (identical everywhere)
    dec = decompose(SerialComm(), pos, lower, size, n_domains=n_domains, memory_cap=memory_cap)
    rank = 0 if is_serial(comm) else comm.Get_rank()
    others = np.flatnonzero(dec.domain_of_positions(pos) != rank).astype(np.uint32)
    engine.remove_particles(others)
    engine.after_migration()
    step = DomainStep(comm, dec, box_size, margin)
    engine.set_exchange(step)
    return step


__all__ = ["DomainStep", "distribute", "TRAFFIC"]

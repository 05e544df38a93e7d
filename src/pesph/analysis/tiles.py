"""Spatial tiles with a buffer: the halo and galaxy finders on snapshots larger than memory.

The periodic box is cut into n^3 cubic tiles of edge L / n. A tile's *extended region* is the
tile grown by a buffer b on every side; a particle belongs to the one tile holding it (it is
*own* there) and to every extended region it lies in (a *buffer* particle there; *overlap*
particles lie in more than one). One streamed pass over the snapshot (row chunks,
:mod:`pesph.analysis.stream`) appends each particle's record to the file of every extended
region it lies in (a per-tile binary file in a temporary directory, removed afterwards); each
tile is then processed alone, with its own and buffer particles, so memory is one tile, not the
box.

n comes from the memory bound: a first pass counts the particles on a 64^3 histogram, which
gives (conservatively, rounded out to histogram cells) the number of particles of every
extended region for each n; the smallest n whose fullest region fits the bound is taken
(:func:`choose_tiles`). A bound that no n up to ``MAX_TILES`` meets is a one-line
:class:`~pesph.errors.InputError` naming ``--max-memory`` and the smallest bound that works.

Friends-of-friends on tiles (:func:`tiled_fof`; Davis et al. 1985): with b >= the linking
length every link has both particles in the extended region of the tile owning one of them, so
each local FoF of own + buffer particles finds every link of its own particles (the engine's
O(N) union-find, friends closer than l; the whole-box FoF's cKDTree pairs take <= l, so the two
differ only for a pair at exactly one linking length). A local
component is labelled by its smallest particle row; components that hold overlap particles are
merged across tiles by a union-find over those particles (a particle seen in two tiles joins
their two components; scipy's connected components over the labels), as
:func:`pesph.parallel.fof.distributed_fof` merges domains, whose label-propagation rounds exist
only to communicate between ranks. Group sums (count, mass, mass-weighted offsets from the
smallest-row member, momentum) are summed over own particles only, so every particle counts
once; groups are ordered by decreasing mass, ties by smallest member, as the whole-box
:func:`pesph.analysis.fof.friends_of_friends` orders them. The members are the same sets; the
centres and masses equal the whole-box ones to round-off (sums in another order).
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from pesph.analysis.fof import GroupCatalogue
from pesph.analysis.stream import DEFAULT_MAX_MEMORY_MB, Progress
from pesph.errors import InputError

#: cells per side of the count histogram that sizes the tiles
HIST_CELLS = 64
#: most tiles per side
MAX_TILES = 16
#: bytes per particle of one FoF tile (record, wrapped copy, tree, friend pairs, labels)
FOF_TILE_BYTES = 260
#: flags of a tile record
OWN, OVERLAP = 1, 2


def wrap(pos, box):
    """Positions wrapped into [0, box) (cKDTree needs coordinates strictly below the box)."""
    x = np.mod(pos, box)
    x[x >= box] = 0.0
    return x


def record_dtype(fields) -> np.dtype:
    """A tile record: ``row`` (int64, the particle's row over the kinds of the pass), ``pos``
    (3 float64), ``flags`` (OWN | OVERLAP) and the given (name, dtype[, shape]) fields."""
    return np.dtype([("row", np.int64), ("pos", np.float64, 3), ("flags", np.uint8)] + list(fields))


@dataclass
class TileGrid:
    """n^3 tiles of a periodic box with a buffer of ``buffer`` around each."""

    box: float
    n: int
    buffer: float

    @property
    def edge(self) -> float:
        return self.box / self.n

    @property
    def count(self) -> int:
        return self.n ** 3

    def own(self, x) -> np.ndarray:
        """(N, 3) tile index of wrapped positions ``x``."""
        return np.clip(np.floor(x / self.edge).astype(np.int64), 0, self.n - 1)

    def flat(self, t3) -> np.ndarray:
        return (t3[:, 0] * self.n + t3[:, 1]) * self.n + t3[:, 2]

    def lower(self, tile: int) -> np.ndarray:
        return np.array(np.unravel_index(int(tile), (self.n,) * 3), dtype=float) * self.edge

    def memberships(self, x):
        """(index, tile, flags) of every (particle, extended region) pair of wrapped positions
        ``x``, sorted by tile and, within a tile, by index."""
        n, edge, buf = self.n, self.edge, self.buffer
        t = self.own(x)
        K = min(int(math.ceil(buf / edge)) if buf > 0 else 0, n)
        offs = range(-K, K + 1)
        within = []
        for d in range(3):
            per = {}
            for k in offs:
                if k == 0:
                    per[k] = np.ones(len(x), dtype=bool)
                elif k > 0:
                    per[k] = (t[:, d] + k) * edge - x[:, d] <= buf
                else:
                    per[k] = x[:, d] - (t[:, d] + k + 1) * edge <= buf
            within.append(per)
        idx, tile = [], []
        for kx in offs:
            for ky in offs:
                for kz in offs:
                    sel = np.flatnonzero(within[0][kx] & within[1][ky] & within[2][kz])
                    if not len(sel):
                        continue
                    tt = (t[sel] + np.array([kx, ky, kz])) % n
                    idx.append(sel)
                    tile.append(self.flat(tt))
        idx, tile = np.concatenate(idx), np.concatenate(tile)
        key = np.unique(tile * len(x) + idx)           # distinct pairs, by tile then index
        tile, idx = key // len(x), key % len(x)
        flags = np.where(tile == self.flat(t)[idx], OWN, 0).astype(np.uint8)
        flags[np.bincount(idx, minlength=len(x))[idx] > 1] |= OVERLAP
        return idx, tile, flags

    def depth(self, x, tile: int) -> np.ndarray:
        """Distance of wrapped positions ``x`` (inside ``tile``) to the tile's faces; a ball of
        radius r around x lies in the extended region when r <= depth + buffer (any r when
        the region wraps around the whole box)."""
        if self.edge + 2 * self.buffer >= self.box:
            return np.full(len(x), np.inf)
        lo = self.lower(tile)
        return np.min(np.minimum(x - lo, lo + self.edge - x), axis=1)

    def contains(self, x, r, tile: int) -> np.ndarray:
        """Whether balls of radius ``r`` around ``x`` (own points of ``tile``) lie in its
        extended region (with a round-off margin)."""
        return np.asarray(r) <= (self.depth(x, tile) + self.buffer) * (1.0 - 1e-12)


class Spill:
    """Records appended per key to binary files in a directory, read back per key."""

    def __init__(self, directory: str, dtype: np.dtype, name: str = "tile"):
        self.directory, self.dtype, self.name = directory, np.dtype(dtype), name
        self.sizes: dict[int, int] = {}

    def path(self, key: int) -> str:
        return os.path.join(self.directory, f"{self.name}_{int(key):06d}.bin")

    def append(self, keys, records) -> None:
        """Append ``records`` (of ``self.dtype``) to the files of their ``keys`` (sorted)."""
        if not len(keys):
            return
        cut = np.flatnonzero(np.diff(keys)) + 1
        for a, b in zip(np.r_[0, cut], np.r_[cut, len(keys)]):
            k = int(keys[a])
            with open(self.path(k), "ab") as fh:
                np.ascontiguousarray(records[a:b]).tofile(fh)
            self.sizes[k] = self.sizes.get(k, 0) + int(b - a)

    def read(self, key: int) -> np.ndarray:
        if int(key) not in self.sizes:
            return np.zeros(0, dtype=self.dtype)
        return np.fromfile(self.path(key), dtype=self.dtype)


@contextmanager
def scratch(directory: str | None = None):
    """A temporary directory (in ``directory``, default the system's) removed afterwards."""
    if directory is not None:
        os.makedirs(directory, exist_ok=True)
    d = tempfile.mkdtemp(prefix=".pesph-tiles-", dir=directory)
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def histogram(x, box: float, cells: int = HIST_CELLS, out=None) -> np.ndarray:
    """Particle counts of wrapped positions ``x`` on a cells^3 grid (added to ``out``)."""
    out = np.zeros((cells,) * 3, dtype=np.int64) if out is None else out
    c = np.clip(np.floor(x / (box / cells)).astype(np.int64), 0, cells - 1)
    out += np.bincount((c[:, 0] * cells + c[:, 1]) * cells + c[:, 2],
                       minlength=cells**3).reshape((cells,) * 3)
    return out


def region_counts(hist, box: float, n: int, buffer: float) -> np.ndarray:
    """(n, n, n) upper bounds of the particle counts of the extended regions: the histogram
    cells each region touches, summed."""
    G = hist.shape[0]
    cell, edge = box / G, box / n
    h = hist
    for axis in range(3):
        parts = []
        for j in range(n):
            lo = int(np.floor((j * edge - buffer) / cell))
            hi = int(np.floor(((j + 1) * edge + buffer) / cell))
            ids = np.arange(G) if hi - lo + 1 >= G else np.arange(lo, hi + 1) % G
            parts.append(np.take(h, ids, axis=axis).sum(axis=axis, keepdims=True))
        h = np.concatenate(parts, axis=axis)
    return h


def default_memory_mb() -> float:
    """The finders' bound when ``--max-memory`` is not given: half of the memory the machine has
    available now (``MemAvailable`` of /proc/meminfo, else the free physical pages), at least
    the read buffers' default. A box that fits is analysed in memory, as users of the other
    codes' finders expect (no temporary files, no tiling overhead); ``--max-memory`` bounds it
    explicitly on a shared node."""
    avail = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = float(line.split()[1]) * 1024.0
                    break
    except OSError:
        pass
    if avail is None:
        try:
            avail = float(os.sysconf("SC_AVPHYS_PAGES")) * float(os.sysconf("SC_PAGE_SIZE"))
        except (AttributeError, ValueError, OSError):
            avail = 0.0
    return max(DEFAULT_MAX_MEMORY_MB, 0.5 * avail / 2**20)


def memory_bytes(max_memory_mb: float | None) -> float:
    mb = default_memory_mb() if max_memory_mb is None else float(max_memory_mb)
    if not mb > 0:
        raise InputError(f"--max-memory must be > 0 MiB, got {max_memory_mb!r}")
    return mb * 2**20


def choose_tiles(hist, box: float, buffer: float, bytes_per_particle: float,
                 max_memory_mb: float | None, what: str, n_min: int = 2) -> TileGrid:
    """The coarsest grid (n >= ``n_min``) whose fullest extended region, at
    ``bytes_per_particle``, fits the bound; a one-line InputError naming ``--max-memory`` and
    the least bound that works when none does."""
    budget = memory_bytes(max_memory_mb)
    least = None
    for n in range(max(1, n_min), MAX_TILES + 1):
        if box / n < 0.25 * buffer and least is not None:
            break                         # the buffers dominate: finer tiles only cost more
        need = float(region_counts(hist, box, n, buffer).max()) * bytes_per_particle
        if need <= budget:
            return TileGrid(box, n, buffer)
        least = need if least is None else min(least, need)
    mb = default_memory_mb() if max_memory_mb is None else float(max_memory_mb)
    need = math.ceil(least / 2**20 * 10) / 10
    raise InputError(f"--max-memory {mb:g} MiB cannot hold one tile of {what} (the fullest "
                     f"tile with its {buffer:.4g} kpc buffer needs {need:g} MiB); "
                     f"give --max-memory {need:g} or more")


def bin_records(grid: TileGrid, spill: Spill, chunks, progress: Progress | None = None,
                max_memory_mb: float | None = None) -> None:
    """Append the records of every chunk (structured arrays of ``spill.dtype`` with ``row`` and
    ``pos`` set) to the tiles whose extended regions hold them, in pieces whose copies (one
    per extended region a record lies in) and index temporaries stay within a quarter of the
    bound."""
    copies = (1.0 + 2.0 * min(grid.buffer, grid.box) / grid.edge) ** 3 if grid.n > 1 else 1.0
    rows = max(1024, int(memory_bytes(max_memory_mb) / 4 / (copies * (spill.dtype.itemsize + 64)
                                                             + 200)))
    done = 0
    for rec in chunks:
        for a in range(0, len(rec), rows):
            part = rec[a:a + rows]
            idx, tile, flags = grid.memberships(wrap(part["pos"], grid.box))
            out = part[idx]
            out["flags"] = flags
            del idx
            spill.append(tile, out)
            del out, tile, flags
        done += len(rec)
        del rec
        if progress is not None:
            progress.update(done)
    release_memory()
    if progress is not None:
        progress.close()


def release_memory() -> None:
    """Give freed heap memory back to the system (glibc ``malloc_trim``; no-op elsewhere), so
    that the resident size after one tile does not stay at that tile's peak."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


# ----------------------------------------------------------------------------------- FoF
@dataclass
class TiledGroups:
    """Group summaries of :func:`tiled_fof` (arrays over groups, by decreasing mass)."""

    catalogue: GroupCatalogue
    label: np.ndarray          #: smallest member row
    centre_row: np.ndarray     #: row of the member of highest score (-1 without a score)
    centre_pos: np.ndarray     #: its position
    grid: TileGrid


def _summaries(comp, lab, rows, pos, mass, vel, own, score, box):
    """Per-component sums over the own particles: count, mass, mass-weighted offsets from the
    smallest-row member (ref), momentum, and the best (highest score, then smallest row) own
    member. Returns a dict of arrays over the components."""
    nc = len(lab)
    ref = np.zeros((nc, 3))
    is_min = rows == lab[comp]
    ref[comp[is_min]] = pos[is_min]
    c, m = comp[own], mass[own]
    d = pos[own] - ref[c]
    d = (d + 0.5 * box) % box - 0.5 * box
    out = {"label": lab, "ref": ref, "count": np.bincount(c, minlength=nc),
           "mass": np.bincount(c, weights=m, minlength=nc),
           "md": np.stack([np.bincount(c, weights=m * d[:, k], minlength=nc) for k in range(3)], 1),
           "mv": np.stack([np.bincount(c, weights=m * vel[own][:, k], minlength=nc)
                           for k in range(3)], 1) if vel is not None else np.zeros((nc, 3)),
           "score": np.full(nc, -np.inf), "best_row": np.full(nc, -1, dtype=np.int64),
           "best_pos": np.zeros((nc, 3))}
    if score is not None:
        _reduce_best(out, c, score, rows[own], pos[own])
    return out


def _reduce_best(out, comp, score, rows, pos) -> None:
    """Lower ``out``'s best (score, row, pos) per component by candidates (highest score,
    smallest row)."""
    if not len(comp):
        return
    o = np.lexsort((rows, -score, comp))
    c = comp[o]
    first = np.r_[True, c[1:] != c[:-1]]
    c, s, r, p = c[first], score[o][first], rows[o][first], pos[o][first]
    better = (s > out["score"][c]) | ((s == out["score"][c]) & (r < out["best_row"][c])
                                      & (out["best_row"][c] >= 0)) | (out["best_row"][c] < 0)
    c, s, r, p = c[better], s[better], r[better], p[better]
    out["score"][c], out["best_row"][c], out["best_pos"][c] = s, r, p


def _take(d: dict, sel) -> dict:
    return {k: v[sel] for k, v in d.items()}


def _cat(parts: list) -> dict:
    keys = parts[0].keys()
    return {k: np.concatenate([p[k] for p in parts]) for k in keys}


def tiled_fof(grid: TileGrid, spill: Spill, linking_length: float, min_members: int = 20,
              velocities: bool = False, score=None, members: bool = False,
              scratch_dir: str | None = None, what: str = "FoF") -> TiledGroups:
    """FoF over the records of ``spill`` binned on ``grid`` (buffer >= the linking length; see
    the module docstring). ``score(tile, rec, cand)``, optional: a value per candidate own
    record (indices ``cand`` into ``rec``) to pick each group's centre by (highest; ties the
    smallest row), returning (values, resolved) where unresolved candidates are handed back
    by ``score.finish(rows, pos) -> values`` after the tiles. ``members``: also the member rows
    of every group (a second pass over the tiles)."""
    if grid.buffer < linking_length:
        raise ValueError("the tile buffer must be at least the linking length")
    box = grid.box
    finals, bounds, links, pending = [], [], [], []
    label_spill = Spill(scratch_dir or spill.directory, np.dtype([("row", np.int64),
                                                                  ("label", np.int64)]), "labels")
    bar = Progress(f"{what} tiles", grid.count)
    for t in range(grid.count):
        rec = spill.read(t)
        bar.update(t)
        if not len(rec):
            continue
        rows, pos, own = rec["row"], rec["pos"], (rec["flags"] & OWN) > 0
        over = (rec["flags"] & OVERLAP) > 0
        comp = _local_fof(pos, grid, t, linking_length)
        nc = int(comp.max()) + 1
        lab = np.full(nc, np.iinfo(np.int64).max, dtype=np.int64)
        np.minimum.at(lab, comp, rows)
        boundary = np.zeros(nc, dtype=bool)
        boundary[comp[over]] = True
        sizes = np.bincount(comp, minlength=nc)
        wanted = boundary | (sizes >= min_members)
        s = _summaries(comp, lab, rows, pos, rec["mass"], rec["vel"] if velocities else None,
                       own, None, box)
        if score is not None:
            cand = np.flatnonzero(own & wanted[comp])
            values, resolved = score(t, rec, cand)
            _reduce_best(s, comp[cand[resolved]], values[resolved], rows[cand[resolved]],
                         pos[cand[resolved]])
            if (~resolved).any():
                un = cand[~resolved]
                pending.append({"label": lab[comp[un]], "row": rows[un], "pos": pos[un]})
        finals.append(_take(s, ~boundary & (sizes >= min_members)))
        bounds.append(_take(s, boundary))
        links.append(np.stack([rows[over], lab[comp[over]]], 1))
        if members:
            label_spill.append(np.full(int(own.sum()), t), np.rec.fromarrays(
                [rows[own], lab[comp[own]]], dtype=label_spill.dtype))
        del rec, rows, pos, own, over, comp, s
        release_memory()
    bar.close()
    empty = _summaries(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64),
                       np.zeros((0, 3)), np.zeros(0), None, np.zeros(0, bool), None, box)
    finals = _cat(finals or [empty])
    bounds = _cat(bounds or [empty])
    root_of = _union(np.concatenate(links) if links else np.zeros((0, 2), np.int64))
    merged = _merge(bounds, root_of, box)
    groups = _cat([finals, _take(merged, merged["count"] >= min_members)])
    if pending and score is not None:
        p = _cat(pending)
        lab = root_of(p["label"])
        order = np.argsort(groups["label"])
        if len(order):
            at = np.minimum(np.searchsorted(groups["label"], lab, sorter=order), len(order) - 1)
            hit = groups["label"][order[at]] == lab          # members of kept groups only
            values = score.finish(p["row"][hit], p["pos"][hit])
            _reduce_best(groups, order[at[hit]], values, p["row"][hit], p["pos"][hit])
    o = np.lexsort((groups["label"], -groups["mass"]))
    groups = _take(groups, o)
    mass = groups["mass"]
    com = np.mod(groups["ref"] + groups["md"] / mass[:, None], box).reshape(-1, 3)
    vel = (groups["mv"] / mass[:, None]).reshape(-1, 3) if velocities else None
    member_rows = _member_rows(grid, label_spill, root_of, groups["label"]) if members else None
    cat = GroupCatalogue(mass, groups["count"].astype(np.int64), com, vel, member_rows, None,
                         float(linking_length))
    return TiledGroups(cat, groups["label"], groups["best_row"], groups["best_pos"], grid)


def _local_fof(pos, grid: TileGrid, tile: int, link: float) -> np.ndarray:
    """Component labels 0..n-1 of the FoF of one tile's records, from the engine's union-find
    on a cell grid (``_engine.fof_labels``, O(N) memory; a pair list would hold tens of pairs
    per clustered particle). The positions are shifted into the frame of the extended region,
    inside a fake periodic box one linking length larger than the region (no link across its
    faces), so that the grid's cells follow the tile, not the whole box."""
    from pesph import _engine

    box = grid.box
    x = wrap(pos, box)
    if grid.edge + 2 * grid.buffer + 2 * link < box:
        x = np.mod(x - (grid.lower(tile) - grid.buffer), box)
        frame = float(x.max()) + 1.01 * link
    else:
        frame = box
    roots = _engine.fof_labels(np.ascontiguousarray(x), frame, float(link))
    return np.unique(roots, return_inverse=True)[1].reshape(-1)


def _union(links):
    """The root (smallest label) of every label joined through shared overlap particles:
    ``links`` holds (particle row, local component label) pairs from every tile. Returns a
    function mapping labels to roots (labels never seen map to themselves)."""
    if not len(links):
        return lambda lab: np.asarray(lab)
    labels, inv = np.unique(links[:, 1], return_inverse=True)
    o = np.argsort(links[:, 0], kind="stable")
    r, li = links[o, 0], inv[o]
    same = np.flatnonzero(r[1:] == r[:-1])
    graph = coo_matrix((np.ones(len(same), dtype=np.int8), (li[same], li[same + 1])),
                       shape=(len(labels), len(labels)))
    _, comp = connected_components(graph, directed=False)
    root = np.full(int(comp.max()) + 1, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(root, comp, labels)
    lab_root = root[comp]

    def root_of(lab):
        lab = np.asarray(lab)
        at = np.clip(np.searchsorted(labels, lab), 0, len(labels) - 1)
        return np.where(labels[at] == lab, lab_root[at], lab)

    return root_of


def _merge(parts: dict, root_of, box) -> dict:
    """Combine component summaries with the same root: sums added, the offsets moved to the
    root's reference particle, the best member the best of all."""
    root = root_of(parts["label"])
    keys, inv = np.unique(root, return_inverse=True)
    k = len(keys)
    ref = np.zeros((k, 3))
    is_root = parts["label"] == root
    ref[inv[is_root]] = parts["ref"][is_root]
    shift = parts["ref"] - ref[inv]
    shift = (shift + 0.5 * box) % box - 0.5 * box
    md = parts["md"] + parts["mass"][:, None] * shift
    out = {"label": keys, "ref": ref,
           "count": np.bincount(inv, weights=parts["count"], minlength=k).astype(np.int64),
           "mass": np.bincount(inv, weights=parts["mass"], minlength=k),
           "md": np.stack([np.bincount(inv, weights=md[:, c], minlength=k) for c in range(3)], 1),
           "mv": np.stack([np.bincount(inv, weights=parts["mv"][:, c], minlength=k)
                           for c in range(3)], 1),
           "score": np.full(k, -np.inf), "best_row": np.full(k, -1, dtype=np.int64),
           "best_pos": np.zeros((k, 3))}
    have = parts["best_row"] >= 0
    _reduce_best(out, inv[have], parts["score"][have], parts["best_row"][have],
                 parts["best_pos"][have])
    return out


def _member_rows(grid, label_spill, root_of, group_labels) -> list:
    """The sorted member rows of every group (a pass over the label files of the tiles)."""
    order = np.argsort(group_labels)
    rows, gid = [], []
    for t in range(grid.count):
        rec = label_spill.read(t)
        if not len(rec) or not len(order):
            continue
        lab = root_of(rec["label"])
        at = np.minimum(np.searchsorted(group_labels, lab, sorter=order), len(order) - 1)
        hit = group_labels[order[at]] == lab
        rows.append(rec["row"][hit])
        gid.append(order[at[hit]])
    if not rows:
        return [np.zeros(0, np.int64) for _ in group_labels]
    rows, gid = np.concatenate(rows), np.concatenate(gid)
    o = np.lexsort((rows, gid))
    rows, gid = rows[o], gid[o]
    cut = np.searchsorted(gid, np.arange(len(group_labels) + 1))
    return [rows[cut[g]:cut[g + 1]] for g in range(len(group_labels))]


class DensestScore:
    """Centre score of the halo finder's ``densest`` rule: the mass density of a dark-matter
    particle from its k nearest dark-matter neighbours (k = ``k``), computed in the tile;
    particles whose k-th neighbour could lie outside the extended region are finished by a
    pass over all tiles (:meth:`finish`)."""

    BLOCK = 4096

    def __init__(self, grid: TileGrid, spill: Spill, k: int):
        self.grid, self.spill, self.k = grid, spill, int(k)

    def __call__(self, tile, rec, cand):
        box = self.grid.box
        if not len(cand):
            return np.zeros(0), np.zeros(0, bool)
        if len(rec) < self.k:
            return np.zeros(len(cand)), np.zeros(len(cand), bool)
        x = wrap(rec["pos"], box)
        tree = cKDTree(x, boxsize=box)
        rho, rk = np.zeros(len(cand)), np.zeros(len(cand))
        for a in range(0, len(cand), self.BLOCK):     # bounded (block, k) temporaries
            c = cand[a:a + self.BLOCK]
            d, idx = tree.query(x[c], k=self.k)
            r = np.maximum(d[:, -1], 1e-30)
            rho[a:a + len(c)] = rec["mass"][idx].sum(axis=1) / (4.0 / 3.0 * np.pi * r**3)
            rk[a:a + len(c)] = d[:, -1]
        return rho, self.grid.contains(x[cand], rk, tile)

    def finish(self, rows, pos):
        """Densities of the points ``pos`` from the k nearest own records of all tiles."""
        box, k = self.grid.box, self.k
        q = wrap(pos, box)
        best_d = np.full((len(q), k), np.inf)
        best_m = np.zeros((len(q), k))
        for t in range(self.grid.count):
            rec = self.spill.read(t)
            rec = rec[(rec["flags"] & OWN) > 0]
            if not len(rec):
                continue
            kk = min(k, len(rec))
            tree = cKDTree(wrap(rec["pos"], box), boxsize=box)
            for a in range(0, len(q), self.BLOCK):         # bounded (block, 2k) temporaries
                b = min(a + self.BLOCK, len(q))
                d, idx = tree.query(q[a:b], k=kk)
                d, idx = d.reshape(b - a, kk), idx.reshape(b - a, kk)
                dd = np.concatenate([best_d[a:b], d], axis=1)
                mm = np.concatenate([best_m[a:b], rec["mass"][idx]], axis=1)
                o = np.argsort(dd, axis=1, kind="stable")[:, :k]
                best_d[a:b] = np.take_along_axis(dd, o, 1)
                best_m[a:b] = np.take_along_axis(mm, o, 1)
            del tree, rec
        r = np.maximum(best_d[:, -1], 1e-30)
        return best_m.sum(axis=1) / (4.0 / 3.0 * np.pi * r**3)


def array_chunks(dtype, rows: int, row0: int = 0, **fields):
    """Records of ``dtype`` from in-memory arrays (``pos`` and the other fields by name), in
    chunks of ``rows``; ``row`` counts from ``row0``."""
    n = len(fields["pos"])
    for a in range(0, n, max(int(rows), 1)):
        b = min(a + int(rows), n)
        rec = np.zeros(b - a, dtype=dtype)
        rec["row"] = np.arange(row0 + a, row0 + b)
        for k, v in fields.items():
            rec[k] = v[a:b]
        yield rec


def fof_in_tiles(pos, box: float, linking_length: float, n: int, mass=None, vel=None,
                 min_members: int = 20, members: bool = True, buffer: float | None = None,
                 scratch_dir: str | None = None, rows: int = 1 << 16) -> TiledGroups:
    """:func:`tiled_fof` of in-memory arrays on n^3 tiles (the tests' entry point)."""
    pos = np.asarray(pos, dtype=float)
    m = np.ones(len(pos)) if mass is None else np.asarray(mass, dtype=float)
    fields = [("mass", np.float64)] + ([("vel", np.float64, 3)] if vel is not None else [])
    dtype = record_dtype(fields)
    grid = TileGrid(box, n, linking_length if buffer is None else buffer)
    with scratch(scratch_dir) as d:
        spill = Spill(d, dtype)
        extra = {"vel": np.asarray(vel, float)} if vel is not None else {}
        bin_records(grid, spill, array_chunks(dtype, rows, pos=pos, mass=m, **extra))
        return tiled_fof(grid, spill, linking_length, min_members, velocities=vel is not None,
                         members=members)


def position_histograms(path, header, kinds, max_memory_mb=None, progress: str | None = None):
    """{kind: counts on the HIST_CELLS^3 grid} of the positions of ``kinds`` of snapshot
    ``path`` (one streamed pass over its Coordinates)."""
    from pesph.analysis.snapshot_data import open_hdf5
    from pesph.analysis.stream import chunk_rows, iter_rows

    out = {}
    rows = chunk_rows(160, max_memory_mb)     # raw, float64, wrapped and cell-index copies
    total = sum(header.counts[k] for k in kinds)
    bar = Progress(progress, total) if progress else None
    done = 0
    group = {"gas": "PartType0", "dm": "PartType1", "stars": "PartType4"}
    with open_hdf5(path, "snapshot") as f:
        for kind in kinds:
            h = np.zeros((HIST_CELLS,) * 3, dtype=np.int64)
            n = header.counts[kind]
            for a, b in iter_rows(n, rows):
                x = np.asarray(f[group[kind]]["Coordinates"][a:b], dtype=np.float64)
                x *= header.length
                histogram(wrap(x, header.box), header.box, out=h)
                done += b - a
                if bar is not None:
                    bar.update(done)
            out[kind] = h
    if bar is not None:
        bar.close()
    return out


def kind_records(path, hd, kinds, dtype, max_memory_mb=None, fill=None):
    """Records of ``dtype`` for every particle of ``kinds`` (chunk by chunk, as
    :func:`snapshot_chunks` reads them): ``row`` (the particle's row over the kinds gas, dm,
    stars of the snapshot, in that order), ``pos`` and ``mass`` set, then ``fill(rec, kind,
    snapshot_chunk, kind_data)`` for the fields of the caller."""
    offset = {"gas": 0, "dm": hd.counts["gas"], "stars": hd.counts["gas"] + hd.counts["dm"]}
    for kind in kinds:
        for a0, s in snapshot_chunks(path, kind, hd.counts[kind], max_memory_mb):
            k = getattr(s, kind)
            rec = np.zeros(len(k), dtype=dtype)
            rec["row"] = offset[kind] + np.arange(a0, a0 + len(k))
            rec["pos"], rec["mass"] = k.pos, k.mass
            if fill is not None:
                fill(rec, kind, s, k)
            yield rec


def snapshot_chunks(path, kind: str, n: int, max_memory_mb=None, progress: Progress | None = None):
    """(first row, Snapshot holding rows [a, b) of ``kind``) over the whole kind, in chunks
    that :func:`pesph.analysis.snapshot_data.iter_chunks` would use."""
    from pesph.analysis.snapshot_data import CHUNK_BYTES_PER_PARTICLE, load_snapshot
    from pesph.analysis.stream import chunk_rows, iter_rows

    # half the bound: the records built from a chunk come on top
    rows = chunk_rows(2 * CHUNK_BYTES_PER_PARTICLE[kind], max_memory_mb)
    for a, b in iter_rows(n, rows):
        yield a, load_snapshot(path, kinds=(kind,), select={kind: (a, b)},
                               max_memory_mb=max_memory_mb)

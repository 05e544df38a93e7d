"""Which of a rank's particles other domains need: those within a search radius of another
domain's top-level cubes (:class:`pesph.parallel.decomposition.Decomposition`).

This is the export list of every halo exchange: FoF's boundary particles (radius: the linking
length) and, in the distributed step (docs/mpi.md), the SPH neighbours of remote active particles
(radius: the largest kernel support of the remote domain's active gas) and gravity's near-field.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def _box_distance(pos, corner, side, box):
    """Distance from points to axis-aligned cubes (0 inside), minimum image if ``box``."""
    d = np.abs(pos - (corner + 0.5 * side[:, None]))
    if box is not None:
        d = np.minimum(d, box - d)
    d = np.maximum(d - 0.5 * side[:, None], 0.0)
    return np.sqrt((d * d).sum(axis=1))


def export_targets(pos, radius, decomposition, rank: int, box_size: float | None = None,
                   leaves=None):
    """(particle index, domain) pairs: particle i of this rank lies within ``radius`` (scalar or
    per particle) of a cube of domain d != rank. Sorted by domain, then index; each pair once.

    ``box_size``: periodic box side (the decomposition's cube must then be [0, box_size)^3).
    ``leaves``: optional boolean mask over the decomposition's cubes; only the flagged cubes of
    other domains are targets (e.g. those that hold active particles).
    """
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 3)
    n = len(pos)
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
    dec = decomposition
    corner, side = dec.leaf_boxes()
    own = dec.leaf_of(_keys(dec, pos))
    # A particle deeper inside its own cube than the radius touches no other cube (the cubes tile
    # the box): only the rest are searched.
    rel = pos - corner[own]
    inner = np.minimum(rel, side[own, None] - rel).min(axis=1)
    cand = np.flatnonzero(inner < radius)
    remote = np.flatnonzero((dec.domain != rank) if leaves is None
                            else (dec.domain != rank) & np.asarray(leaves, dtype=bool))
    if len(cand) == 0 or len(remote) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # One ball query per remote leaf over a tree of the candidates (few leaves, many particles
    # each: a handful of long index lists), then the exact distance to the cube per particle.
    if box_size is not None:
        qpos = np.mod(pos[cand], box_size)
        qpos[qpos >= box_size] = 0.0
        tree = cKDTree(qpos, boxsize=box_size)
    else:
        tree = cKDTree(pos[cand])
    centres = corner[remote] + 0.5 * side[remote, None]
    if box_size is not None:
        centres = np.mod(centres, box_size)
    reach = radius[cand].max() + 0.5 * np.sqrt(3.0) * side[remote]
    hits = tree.query_ball_point(centres, reach, return_sorted=False)
    lens = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
    pairs_i, pairs_d = [], []
    if lens.sum():
        pi = cand[np.concatenate([np.asarray(h, dtype=np.int64) for h in hits if len(h)])]
        li = np.repeat(remote, lens)
        dist = _box_distance(pos[pi], corner[li], side[li], box_size)
        ok = dist < radius[pi]
        pairs_i.append(pi[ok])
        pairs_d.append(dec.domain[li[ok]])
    if not pairs_i:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    pi, pd = np.concatenate(pairs_i), np.concatenate(pairs_d).astype(np.int64)
    code = np.unique(pd * n + pi)  # sorted by domain, then index; duplicates gone
    return code % n, code // n


def _keys(dec, pos):
    from pesph.parallel.decomposition import morton_keys

    return morton_keys(pos, dec.lower, dec.size)

"""Which of a rank's particles other domains need: those within a search radius of another
domain's top-level cubes (:class:`pesph.parallel.decomposition.Decomposition`).

This is the export list of every halo exchange: FoF's boundary particles (radius: the linking
length) and, in the distributed step (docs/mpi.md), the SPH neighbours of remote active particles
(radius: the largest kernel support of the remote domain's active gas) and gravity's near-field.
"""

from __future__ import annotations

import numpy as np


def export_targets(pos, radius, decomposition, rank: int, box_size: float | None = None,
                   leaves=None):
    """(particle index, domain) pairs: particle i of this rank lies within ``radius`` (scalar or
    per particle) of a cube of domain d != rank. Sorted by domain, then index; each pair once.

    ``box_size``: periodic box side (the decomposition's cube must then be [0, box_size)^3).
    ``leaves``: optional boolean mask over the decomposition's cubes; only the flagged cubes of
    other domains are targets (e.g. those that hold active particles).
    """
    from pesph import _engine

    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 3)
    radius = np.ascontiguousarray(np.atleast_1d(np.asarray(radius, dtype=np.float64)))
    dec = decomposition
    corner, side = dec.leaf_boxes()
    own = np.ascontiguousarray(dec.leaf_of(_keys(dec, pos)), dtype=np.int64)
    mask = None if leaves is None else np.ascontiguousarray(leaves, dtype=bool)
    # C++ (cpp/src/parallel/halo.cpp): per own cube the remote cubes within the largest radius,
    # then the exact point-to-cube distance of each particle to those.
    return _engine.halo_targets(pos, radius, own, np.ascontiguousarray(corner, dtype=np.float64),
                                np.ascontiguousarray(side, dtype=np.float64),
                                np.ascontiguousarray(dec.domain, dtype=np.int64), int(rank),
                                float(box_size) if box_size is not None else 0.0, mask)


def _keys(dec, pos):
    from pesph.parallel.decomposition import morton_keys

    return morton_keys(pos, dec.lower, dec.size)

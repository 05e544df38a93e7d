"""Friends-of-friends (FoF) groups in a periodic box (Davis, Efstathiou, Frenk & White 1985).

Two particles are friends if their (minimum-image) separation is below the linking length
l = b * (V / N)^(1/3), b = 0.2 for halos (DEFW85); groups are the connected components of the
friendship graph. Pairs come from ``scipy.spatial.cKDTree(boxsize=L).query_pairs`` and components
from ``scipy.sparse.csgraph.connected_components``. Memory is O(number of pairs), which grows
with clustering; adequate for the 2x32^3 - 2x64^3 CI boxes (for 288^3 at z = 0, expect ~1e8
pairs, i.e. a few GB). :mod:`pesph.analysis.tiles` finds the same groups on spatial tiles within
a memory bound.

Positions are comoving (any length unit); masses and velocities are passed through.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


@dataclass
class GroupCatalogue:
    """FoF groups with at least ``min_members`` particles, sorted by decreasing mass.

    Attributes: ``mass``, ``count``, ``centre_of_mass`` (periodic-safe, wrapped into [0, L)),
    ``velocity`` (mass-weighted mean), ``members`` (list of index arrays into the input),
    ``group_id`` per particle (-1 for particles not in a kept group), ``linking_length``.
    """

    mass: np.ndarray
    count: np.ndarray
    centre_of_mass: np.ndarray
    velocity: np.ndarray | None
    members: list
    group_id: np.ndarray
    linking_length: float

    def __len__(self):
        return len(self.mass)


def fof_labels(pos, box_size: float | None, linking_length: float):
    """Component label for every particle (isolated particles get their own label)."""
    pos = np.asarray(pos, dtype=float)
    if box_size is not None:
        pos = np.mod(pos, box_size)
        # cKDTree requires coordinates strictly below boxsize
        pos[pos >= box_size] = 0.0
    tree = cKDTree(pos, boxsize=box_size)
    pairs = tree.query_pairs(linking_length, output_type="ndarray")
    n = len(pos)
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels


def friends_of_friends(pos, box_size: float | None, b: float = 0.2, mass=None, vel=None,
                       min_members: int = 20, linking_length: float | None = None) -> GroupCatalogue:
    """Friends-of-friends group catalogue.

    Parameters
    ----------
    pos : (N, 3) array
        Comoving positions.
    box_size : float or None
        Periodic box side (None: open boundaries).
    b : float
        Linking parameter in units of the mean interparticle separation (V/N)^(1/3).
    mass, vel : optional arrays
        Particle masses (default 1) and velocities.
    min_members : int
        Smallest group kept.
    linking_length : float, optional
        Absolute linking length, overriding b.
    """
    pos = np.asarray(pos, dtype=float)
    n = len(pos)
    if linking_length is None:
        if box_size is None:
            raise ValueError("give linking_length for a non-periodic set")
        linking_length = b * (box_size**3 / n) ** (1.0 / 3.0)
    labels = fof_labels(pos, box_size, linking_length)
    m = np.ones(n) if mass is None else np.broadcast_to(np.asarray(mass, dtype=float), (n,))
    counts = np.bincount(labels)
    keep = np.flatnonzero(counts >= min_members)
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)])
    members = [order[starts[g]:starts[g + 1]] for g in keep]
    masses = np.array([m[idx].sum() for idx in members])
    srt = np.argsort(-masses, kind="stable")
    members = [members[i] for i in srt]
    masses = masses[srt]
    com = np.array([_periodic_centre(pos[idx], m[idx], box_size) for idx in members]).reshape(-1, 3)
    v = None
    if vel is not None:
        vel = np.asarray(vel, dtype=float)
        v = np.array([np.average(vel[idx], axis=0, weights=m[idx]) for idx in members]).reshape(-1, 3)
    gid = np.full(n, -1, dtype=np.int64)
    for i, idx in enumerate(members):
        gid[idx] = i
    return GroupCatalogue(masses, np.array([len(x) for x in members], dtype=np.int64), com, v,
                          members, gid, float(linking_length))


def _periodic_centre(x, m, box_size):
    """Mass-weighted centre of a group, unwrapped relative to one member (minimum image).

    Exact for groups smaller than half the box (the minimum image of every member relative to the
    reference particle is then the member's image in the group).
    """
    if box_size is None:
        return np.average(x, axis=0, weights=m)
    ref = x[0]
    d = (x - ref + 0.5 * box_size) % box_size - 0.5 * box_size
    return np.mod(ref + np.average(d, axis=0, weights=m), box_size)

"""Tests of the friends-of-friends group finder."""

import numpy as np
import pytest

from pesph.analysis.fof import fof_labels, friends_of_friends


def _brute_force_labels(pos, box, ll):
    """O(N^2) reference: minimum-image distance matrix and a union-find over all close pairs."""
    d = pos[:, None, :] - pos[None, :, :]
    if box is not None:
        d -= box * np.round(d / box)
    close = np.sum(d**2, axis=-1) < ll**2
    parent = np.arange(len(pos))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in zip(*np.nonzero(np.triu(close, 1))):
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[ri] = rj
    return np.array([find(i) for i in range(len(pos))])


def _same_partition(a, b):
    # two labelings are the same partition iff the pair (a, b) maps one-to-one
    pairs = set(zip(a.tolist(), b.tolist()))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("box", [1.0, None])
def test_matches_brute_force(seed, box):
    rng = np.random.default_rng(seed)
    pos = rng.random((400, 3))
    ll = 0.06
    assert _same_partition(fof_labels(pos, box, ll), _brute_force_labels(pos, box, ll))


def test_planted_clusters_across_the_periodic_boundary():
    rng = np.random.default_rng(5)
    L = 100.0
    centres = np.array([[0.5, 50.0, 50.0], [30.0, 99.8, 70.0], [70.0, 20.0, 20.0]])
    sizes = [300, 150, 60]
    clusters = [np.mod(c + rng.normal(scale=0.5, size=(s, 3)), L) for c, s in zip(centres, sizes)]
    background = rng.random((3000, 3)) * L
    # keep the field clear of the clusters so that the planted memberships are exact
    for c in centres:
        d = (background - c + L / 2) % L - L / 2
        background = background[np.linalg.norm(d, axis=1) > 8.0]
    n_bg = len(background)
    pos = np.vstack(clusters + [background])
    vel = np.vstack([np.tile([100.0 * i, 0, 0], (s, 1)) for i, s in enumerate(sizes)] + [np.zeros((n_bg, 3))])
    cat = friends_of_friends(pos, L, b=0.2, vel=vel, min_members=20, mass=2.0)
    assert len(cat) == 3
    assert np.all(cat.count == np.array(sizes))
    assert np.allclose(cat.mass, 2.0 * np.array(sizes))
    for i, c in enumerate(centres):
        d = (cat.centre_of_mass[i] - c + L / 2) % L - L / 2
        assert np.linalg.norm(d) < 0.2  # the scatter of 300/150/60 points of sigma 0.5
        assert np.allclose(cat.velocity[i], [100.0 * i, 0, 0])
        assert np.array_equal(np.sort(cat.members[i]), np.arange(sum(sizes[:i]), sum(sizes[:i + 1])))
    assert np.all(cat.group_id[sum(sizes):] == -1)
    assert cat.linking_length == pytest.approx(0.2 * L / len(pos) ** (1 / 3))

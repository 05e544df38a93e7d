"""Neighbour search, smoothing lengths and densities against brute force (scipy cKDTree)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pesph import _engine
from engine_helpers import SCHEMES, engine, params


def clustered_cloud(n, box, seed):
    """Uniform background plus dense Gaussian clumps: smoothing lengths span > 10x."""
    rng = np.random.default_rng(seed)
    parts = [rng.uniform(0, box, (n // 2, 3))]
    for c in rng.uniform(0.2 * box, 0.8 * box, (4, 3)):
        parts.append(c + rng.normal(0, 0.02 * box, (n // 8, 3)))
    pos = np.concatenate(parts)
    return pos % box


def brute_density(pos, mass, h, kernel, box=None):
    tree = cKDTree(pos, boxsize=box)
    rho = np.empty(len(pos))
    count = np.empty(len(pos), dtype=int)
    for i in range(len(pos)):
        nb = tree.query_ball_point(pos[i], h[i] * (1 - 1e-12))
        d = pos[nb] - pos[i]
        if box is not None:
            d -= box * np.round(d / box)
        q = np.linalg.norm(d, axis=1) / h[i]
        rho[i] = np.sum(mass[nb] * _engine.kernel_w(kernel, q)) / h[i] ** 3
        count[i] = len(nb)
    return rho, count


@pytest.mark.parametrize("periodic", [True, False])
@pytest.mark.parametrize("formulation,kernel,n_ngb", SCHEMES[:2])
def test_density_and_neighbours_match_brute_force(periodic, formulation, kernel, n_ngb):
    box = 1.0
    pos = clustered_cloud(2000, box, seed=3)
    mass = np.random.default_rng(4).uniform(0.5, 1.5, len(pos)) / len(pos)
    e = engine(params(formulation, kernel, n_ngb, box=box, periodic=periodic), pos, mass=mass)
    P, h, m = np.array(e.pos), np.array(e.h), np.array(e.mass)
    assert h.max() / h.min() > 5.0  # the test really spans a wide range of H
    rho, count = brute_density(P, m, h, kernel, box if periodic else None)
    np.testing.assert_allclose(np.array(e.density), rho, rtol=1e-12)
    sample = np.arange(0, len(P), 37)
    got = np.array([e.neighbour_count(int(i)) for i in sample])
    np.testing.assert_array_equal(got, count[sample])
    # Every particle converged to the neighbour-number constraint (or sits at an H bound).
    assert np.all(np.abs(np.array(e.n_eff) - n_ngb) <= 0.5 + 1e-9)


def test_particle_order_is_a_permutation_of_the_input():
    pos = clustered_cloud(1000, 1.0, seed=1)
    e = engine(params(), pos)
    ids = np.array(e.ids)
    np.testing.assert_array_equal(np.sort(ids), np.arange(len(pos)))
    np.testing.assert_allclose(np.array(e.pos), pos[ids], rtol=0, atol=0)

"""Relaxed ("glass") particle distributions in the periodic unit cube, cached on disk.

A glass is a disordered particle arrangement with a very uniform density and no preferred
directions (White 1996, in *Cosmology and Large Scale Structure*, Les Houches; used for SPH initial
conditions since Springel 2005). Ours is made by a simple, documented relaxation rather than by
evolving with reversed gravity:

1. Start from N uniform random points in [0, 1)^3 (NumPy ``default_rng(seed)``).
2. Each iteration, every pair closer than r_c = ``cutoff`` x d (d = N^(-1/3) the mean spacing)
   repels with a short-range force along the separation, F = (1 - r / r_c)^2, using the minimum
   image (periodic box) and ``scipy.spatial.cKDTree`` with ``boxsize = 1``. Each point moves by
   ``step`` x d x F_i / max(1, max_j |F_j| / f_ref) -- the motion is overdamped (no inertia), so the
   system slides downhill in the pair potential and settles where the forces balance.
3. Convergence: every ``check_every`` iterations we measure the density scatter, the standard
   deviation of rho_i / <rho> with rho_i an SPH (cubic-spline, support H = 2 d, ~33 neighbours)
   estimate. The relaxation stops when the scatter is below ``tol`` (default 1 %; a Poisson
   distribution gives ~25 %, a cubic lattice 0), or when it stops improving by more than 2 % per
   check, or after ``max_iter`` iterations. The final scatter is returned and stored with the cache.
   With the defaults (r_c = 2 d, step 0.3 d) 1e3-3e4 points reach 0.6-0.8 % in ~100 iterations;
   a shorter range (r_c = 1.3 d) stalls near 3 %, which is why r_c = 2 d was chosen.

Results are cached as ``glass_N{N}_seed{seed}.npz`` under ``$PESPH_CACHE_DIR`` or
``$XDG_CACHE_HOME/pesph/glass`` (default ``~/.cache/pesph/glass``), keyed by (N, seed) and the
relaxation settings, so a glass is built once per machine.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

#: Version of the relaxation algorithm, part of the cache key: bump when the recipe changes.
GLASS_VERSION = 1


def cache_dir() -> Path:
    """Directory for cached glasses: $PESPH_CACHE_DIR, else $XDG_CACHE_HOME/pesph/glass."""
    env = os.environ.get("PESPH_CACHE_DIR")
    if env:
        return Path(env) / "glass"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pesph" / "glass"


def _cubic_w(q):
    """Cubic M4 spline w(q), q = r/H, normalised with sigma = 8/pi in 3D (H = support radius)."""
    w = np.where(q < 0.5, 1 - 6 * q**2 + 6 * q**3, 2 * (1 - q) ** 3)
    return np.where(q < 1.0, w, 0.0) * 8.0 / np.pi


def density_scatter(pos: np.ndarray, box: float = 1.0, eta: float = 2.0) -> float:
    """Relative rms scatter of an SPH density estimate, std(rho_i) / mean(rho_i).

    Parameters
    ----------
    pos : ndarray (N, 3)
        Positions in the periodic cube [0, box)^3.
    box : float
        Cube edge.
    eta : float
        Kernel support in units of the mean spacing (2 -> ~33 neighbours for the cubic spline).
    """
    n = len(pos)
    d = box / n ** (1.0 / 3.0)
    h = eta * d
    tree = cKDTree(np.mod(pos, box), boxsize=box)
    pairs = tree.query_pairs(h, output_type="ndarray")
    dx = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    dx -= box * np.round(dx / box)
    w = _cubic_w(np.sqrt(np.sum(dx**2, axis=1)) / h)
    rho = np.full(n, _cubic_w(0.0))
    np.add.at(rho, pairs[:, 0], w)
    np.add.at(rho, pairs[:, 1], w)
    return float(np.std(rho) / np.mean(rho))


def relax_glass(n: int, seed: int = 0, cutoff: float = 2.0, step: float = 0.3,
                tol: float = 1e-2, max_iter: int = 400, check_every: int = 10):
    """Relax N random points in the periodic unit cube into a glass (algorithm in module notes).

    Parameters
    ----------
    n : int
        Number of points.
    seed : int
        Seed of the initial random points.
    cutoff : float
        Repulsion range in mean spacings.
    step : float
        Displacement per iteration for unit force, in mean spacings.
    tol : float
        Target density scatter (std / mean of the SPH density).
    max_iter : int
        Iteration cap.
    check_every : int
        Iterations between convergence checks.

    Returns
    -------
    pos : ndarray (n, 3)
        Positions in [0, 1)^3.
    info : dict
        ``scatter`` (final density scatter), ``iterations``, ``converged`` (scatter < tol).
    """
    rng = np.random.default_rng(seed)
    pos = rng.random((n, 3))
    d = n ** (-1.0 / 3.0)
    r_c = cutoff * d
    scatter = density_scatter(pos)
    it = 0
    for it in range(1, max_iter + 1):
        tree = cKDTree(pos, boxsize=1.0)
        pairs = tree.query_pairs(r_c, output_type="ndarray")
        dx = pos[pairs[:, 0]] - pos[pairs[:, 1]]
        dx -= np.round(dx)
        r = np.sqrt(np.sum(dx**2, axis=1))
        r = np.maximum(r, 1e-12 * d)  # coincident random points: any direction will do
        f = ((1.0 - r / r_c) ** 2 / r)[:, None] * dx
        force = np.zeros_like(pos)
        np.add.at(force, pairs[:, 0], f)
        np.add.at(force, pairs[:, 1], -f)
        # Cap the largest move at one step (early random configurations have huge forces).
        fmax = np.sqrt(np.max(np.sum(force**2, axis=1))) if len(pairs) else 0.0
        pos = np.mod(pos + step * d * force / max(1.0, fmax), 1.0)
        if it % check_every == 0:
            new = density_scatter(pos)
            stalled = new > 0.98 * scatter
            scatter = new
            if scatter < tol or stalled:
                break
    else:
        scatter = density_scatter(pos)
    return pos, {"scatter": scatter, "iterations": it, "converged": bool(scatter < tol)}


def make_glass(n: int, seed: int = 0, use_cache: bool = True, **kwargs) -> np.ndarray:
    """A glass of n points in the periodic unit cube, from the disk cache when available.

    Parameters
    ----------
    n : int
        Number of points.
    seed : int
        Random seed; with n it is the cache key.
    use_cache : bool
        Read/write the cache (see :func:`cache_dir`).
    **kwargs
        Passed to :func:`relax_glass` (they are part of the cache file name when not default).

    Returns
    -------
    ndarray (n, 3)
    """
    tag = "".join(f"_{k}{v}" for k, v in sorted(kwargs.items()))
    path = cache_dir() / f"glass_v{GLASS_VERSION}_N{n}_seed{seed}{tag}.npz"
    if use_cache and path.exists():
        with np.load(path) as f:
            return f["pos"]
    pos, info = relax_glass(n, seed, **kwargs)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
        np.savez(tmp, pos=pos, **{k: np.asarray(v) for k, v in info.items()})
        os.replace(tmp, path)  # atomic: concurrent builders never see a partial file
    return pos


def tile_glass(glass: np.ndarray, counts, lo, hi) -> np.ndarray:
    """Replicate a unit-cube glass counts[0] x counts[1] x counts[2] times to fill a box.

    Each copy is scaled to a cell of edge (hi - lo) / counts; the result is periodic in the box.
    """
    counts = np.asarray(counts, dtype=int)
    lo = np.asarray(lo, dtype=float)
    cell = (np.asarray(hi, dtype=float) - lo) / counts
    offsets = np.stack(np.meshgrid(*[np.arange(c) for c in counts], indexing="ij"),
                       axis=-1).reshape(-1, 3)
    return (lo + (offsets[:, None, :] + glass[None, :, :]) * cell).reshape(-1, 3)

"""Tests of the periodic particle-mesh long-range gravity solver."""

import math

import numpy as np
import pytest

from pesph.cosmology.pm import PMSolver, cic_assign, cic_interpolate, long_range_point_force

L, G = 1.0, 1.0


def _ewald_long_range(d, r_s, kmax_rs=6.5):
    """Exact periodic long-range acceleration of a unit point mass, by direct k-space summation.

    a(d) = -(4 pi G / L^3) sum_{k != 0} k exp(-k^2 r_s^2) / k^2 sin(k . d) with the mean density
    removed (k = 0 dropped); summed over all k (not only the mesh's) up to k r_s = kmax_rs,
    where the Gaussian is < 1e-18.
    """
    m = int(math.ceil(kmax_rs / (r_s * 2 * math.pi / L)))
    kk = 2 * math.pi * np.arange(-m, m + 1) / L
    kx, ky, kz = np.meshgrid(kk, kk, kk, indexing="ij")
    k2 = kx**2 + ky**2 + kz**2
    keep = (k2 > 0) & (k2 * r_s**2 < kmax_rs**2)
    kv = np.c_[kx[keep], ky[keep], kz[keep]]
    w = np.exp(-k2[keep] * r_s**2) / k2[keep]
    return -(4 * math.pi * G / L**3) * (np.sin(d @ kv.T) * w) @ kv


def _single_source_errors(pm, n_src=3, n_pts=300, seed=0):
    rng = np.random.default_rng(seed)
    out_r, out_err, out_ratio = [], [], []
    for _ in range(n_src):
        xp = rng.random((1, 3))
        u = rng.normal(size=(n_pts, 3))
        u /= np.linalg.norm(u, axis=1)[:, None]
        r = np.exp(rng.uniform(math.log(pm.cell), math.log(L / 4), n_pts))
        pts = xp + u * r[:, None]
        # massless probes: they receive the interpolated field but do not source it
        acc = pm.accelerations(np.vstack([xp, pts]), np.r_[1.0, np.zeros(n_pts)])[1:]
        ref = _ewald_long_range(pts - xp, pm.r_s)
        out_r.append(r / pm.cell)
        out_err.append(np.linalg.norm(acc - ref, axis=1) / np.linalg.norm(ref, axis=1))
        out_ratio.append((acc * ref).sum(1) / (ref * ref).sum(1))
    return np.concatenate(out_r), np.concatenate(out_err), np.concatenate(out_ratio)


def test_reference_equals_isolated_split_force_plus_background():
    # For r < L/4 the periodic long-range force of a point mass is the isolated erf formula minus the
    # pull of the uniform neutralising background, (4 pi/3) G rho_bar r, up to O(r^3) image terms.
    r_s = 1.25 / 32
    r = np.linspace(0.05, 0.25, 9)
    d = np.c_[r, 0.3 * r, -0.2 * r] / math.sqrt(1 + 0.09 + 0.04)
    rr = np.linalg.norm(d, axis=1)
    radial = -(_ewald_long_range(d, r_s) * d).sum(1) / rr
    iso = long_range_point_force(rr, 1.0, r_s, G) - 4 * math.pi / 3 * G / L**3 * rr
    assert np.allclose(radial, iso, rtol=1e-2)
    inner = rr < 0.15
    assert np.allclose(radial[inner], iso[inner], rtol=1e-3)


@pytest.mark.parametrize("gradient", ["fd4", "ik"])
def test_single_particle_long_range_force(gradient):
    pm = PMSolver(32, L, G=G, gradient=gradient)
    r, err, ratio = _single_source_errors(pm)
    mid, far = (r >= 3) & (r < 5), r >= 5
    # Measured over 5 source positions (32^3 mesh, r_s = 1.25 cells): rms 1.4-1.6 % at 3-5 cells and
    # 0.7-1.0 % at 5-8 cells (anisotropy of CIC); mean radial ratio 0.98-1.01 at 2-3 cells depending
    # on where the source sits in its cell, 0.992-1.004 at 3-5 cells, 0.999-1.001 beyond 5 cells.
    assert np.sqrt(np.mean(err[mid] ** 2)) < 0.025
    assert np.sqrt(np.mean(err[far] ** 2)) < 0.012
    assert abs(np.mean(ratio[mid]) - 1) < 0.01
    assert abs(np.mean(ratio[far]) - 1) < 0.003
    assert err[r >= 2].max() < 0.08


def test_deconvolution_removes_the_bias():
    r, _, ratio = _single_source_errors(PMSolver(32, L, G=G, deconvolve=False))
    sel = (r >= 2) & (r < 5)
    # without the sinc^4 division the CIC smoothing weakens the force by 5-10 % at 2-5 cells
    assert np.mean(ratio[sel]) < 0.96


@pytest.mark.parametrize("gradient", ["fd4", "ik"])
def test_momentum_conservation(gradient):
    rng = np.random.default_rng(3)
    pos, m = rng.random((2000, 3)), rng.uniform(0.5, 1.5, 2000)
    acc = PMSolver(32, L, G=G, gradient=gradient, workers=2).accelerations(pos, m)
    scale = np.abs(acc).mean() * m.sum()
    assert np.all(np.abs(m @ acc) < 1e-12 * scale)


def test_cic_assignment_conserves_mass_and_interpolates_linear_fields():
    rng = np.random.default_rng(4)
    pos, m = rng.random((5000, 3)) * 2 - 0.5, rng.random(5000)  # outside [0, L) too: wrapped
    rho = cic_assign(pos, m, 16, L)
    assert rho.sum() * (L / 16) ** 3 == pytest.approx(m.sum(), rel=1e-13)
    # a field linear in x between nodes is reproduced exactly by CIC (away from the periodic seam)
    n = 16
    f = np.broadcast_to((np.arange(n) * 0.5)[:, None, None], (n, n, n))
    x = rng.uniform(0, (n - 1) / n, (100, 3))
    assert np.allclose(cic_interpolate(f, x, L), x[:, 0] * n * 0.5, rtol=1e-12)


@pytest.mark.parametrize("mode", [1, 3])
def test_sinusoidal_density_mesh_potential(mode):
    # rho = rho0 (1 + A cos k x): phi = -4 pi G rho0 A cos(kx) exp(-k^2 r_s^2) / k^2 exactly.
    n, rho0, A = 32, 2.0, 0.3
    k = 2 * math.pi * mode / L
    x = np.arange(n) * L / n
    rho = np.broadcast_to((rho0 * (1 + A * np.cos(k * x)))[:, None, None], (n, n, n)).copy()
    for r_s_cells in (None, 1.25):
        pm = PMSolver(n, L, G=G, r_s_cells=r_s_cells, deconvolve=False, gradient="ik")
        split = math.exp(-(k * pm.r_s) ** 2)
        phi = pm.potential_mesh_from_density(rho)
        ref = -4 * math.pi * G * rho0 * A * np.cos(k * x) / k**2 * split
        assert np.allclose(phi[:, 3, 5], ref, rtol=0, atol=1e-12 * abs(ref).max())
        acc, _ = pm.acceleration_mesh_from_density(rho)
        aref = -4 * math.pi * G * rho0 * A * np.sin(k * x) / k * split
        assert np.allclose(acc[0][:, 1, 2], aref, atol=1e-12 * abs(aref).max())
        assert np.abs(acc[1:]).max() < 1e-12 * abs(aref).max()


def test_sinusoidal_density_from_particles():
    # Particles on a lattice 4x finer than the mesh in x, masses modulated by 1 + A cos(kx): the
    # deconvolved PM acceleration approaches the analytic split force of the continuous density.
    n, nsub, A = 32, 4, 0.2
    k = 2 * math.pi / L
    g = (np.arange(n * nsub) + 0.5) / (n * nsub) * L
    gy = (np.arange(n) + 0.5) / n * L
    X, Y, Z = np.meshgrid(g, gy, gy, indexing="ij")
    pos = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    m = (1 + A * np.cos(k * pos[:, 0])) / len(pos)  # rho0 = 1
    pm = PMSolver(n, L, G=G, gradient="fd4")
    acc = pm.accelerations(pos, m)
    aref = -4 * math.pi * G * A * np.sin(k * pos[:, 0]) / k * math.exp(-(k * pm.r_s) ** 2)
    assert np.abs(acc[:, 0] - aref).max() < 2e-3 * abs(aref).max()
    assert np.abs(acc[:, 1:]).max() < 1e-10 * abs(aref).max()

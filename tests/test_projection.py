"""Projected gas density images (pesph.analysis.projection, H19 Fig. 4): the projected kernel
against direct quadrature, a single particle against the analytic column, the mass of random
particles in the column against a Monte Carlo integral of their kernels, streaming, and the
``pesph figures projection`` command."""

import math

import h5py
import numpy as np
import pytest
from scipy import integrate

from analysis_helpers import write_cosmo_snapshot
from pesph import cli
from pesph.errors import InputError
from pesph.analysis.projection import Projector, project_snapshot, projected_kernel

pytest.importorskip("pesph._engine")


def cubic_w(q):
    """The M4 cubic spline in the support convention, sigma w(q) with sigma = 8/pi (Monaghan &
    Lattanzio 1985), written out here independently of the engine."""
    q = np.asarray(q, float)
    w = np.where(q < 0.5, 1 - 6 * q**2 + 6 * q**3, np.where(q < 1, 2 * (1 - q) ** 3, 0.0))
    return 8.0 / np.pi * w


def _cubic_scalar(q):
    if q < 0.5:
        return 8.0 / np.pi * (1 - 6 * q * q + 6 * q**3)
    return 8.0 / np.pi * 2 * (1 - q) ** 3 if q < 1 else 0.0


def cubic_column(b, t1=-1.0, t2=1.0):
    """H^2 Sigma / m: int_{t1}^{t2} W(sqrt(b^2 + s^2)) ds by quadrature."""
    return integrate.quad(lambda s: _cubic_scalar(math.sqrt(b * b + s * s)), t1, t2, limit=200,
                          points=[v for v in (-np.sqrt(max(0.25 - b * b, 0)), 0.0,
                                              np.sqrt(max(0.25 - b * b, 0))) if t1 < v < t2])[0]


_B = np.linspace(0.0, 1.0, 801)


@pytest.fixture(scope="module")
def column_grid():
    """cubic_column on a fine grid of b, for interpolation (quadrature per pixel is slow)."""
    return np.array([cubic_column(b) for b in _B]), np.array([cubic_column(b, -1.0, 0.0) for b in _B])


@pytest.mark.parametrize("kernel", ["cubic", "quintic", "wendland-c2", "wendland-c4"])
def test_projected_kernel_tables_are_normalised(kernel):
    K = projected_kernel(kernel)
    b = np.linspace(0, 1, 20001)
    assert np.trapezoid(2 * np.pi * b * K.column(b), b) == pytest.approx(1.0, abs=2e-5)
    assert K.slab_fraction(-1.0, 1.0) == pytest.approx(1.0, abs=1e-5)
    assert K.slab_fraction(0.0, 1.0) == pytest.approx(0.5, abs=1e-5)


def test_cubic_table_matches_quadrature():
    K = projected_kernel("cubic")
    for b in (0.0, 0.2, 0.45, 0.5, 0.7, 0.95):
        assert K.column(b) == pytest.approx(cubic_column(b), rel=2e-4, abs=1e-6)
        assert K.slab(b, -0.3, 0.6) == pytest.approx(cubic_column(b, -0.3, 0.6), rel=1e-3,
                                                     abs=1e-5)


def _single(H_pix, depth=np.inf, z=0.0, n=128, width=64.0):
    p = width / n
    # centre off the pixel grid, so that the footprint is not symmetric
    pos = np.array([[0.37 * p, -0.21 * p, z]])
    proj = Projector([0, 0, 0], width, depth, n, "z", "cubic")
    proj.add(pos, [2.5], [H_pix * p])
    img = proj.result()
    c = (np.arange(n) + 0.5) * p - 0.5 * width
    R = np.hypot(c[:, None] - pos[0, 0], c[None, :] - pos[0, 1])
    return img, R / (H_pix * p), H_pix * p


@pytest.mark.parametrize("H_pix", [6.0, 20.0, 40.0])
def test_single_particle_column_is_the_analytic_projected_kernel(H_pix, column_grid):
    img, b, H = _single(H_pix)
    inside = b < 0.95
    want = 2.5 / H**2 * np.interp(b[inside], _B, column_grid[0])
    got = img.surface_density[inside]
    # the exact-mass rescaling (small particles) moves the profile by its discretisation error
    assert np.max(np.abs(got / want - 1)) < (0.01 if H_pix < 24 else 2e-3)
    assert np.all(img.surface_density[b >= 1] == 0)
    assert img.mass_in_image == pytest.approx(2.5, rel=1e-12 if H_pix < 24 else 2e-3)


def test_a_slab_face_through_the_particle_takes_its_half(column_grid):
    H_pix = 10.0
    img, b, H = _single(H_pix, depth=40.0, z=20.0)     # the slab is -20 < z < 20: t in [-4, 0]
    inside = b < 0.95
    want = 2.5 / H**2 * np.interp(b[inside], _B, column_grid[1])
    assert np.max(np.abs(img.surface_density[inside] / want - 1)) < 0.01
    assert img.mass_in_image == pytest.approx(1.25, rel=1e-4)


def _kernel_fraction_in_box(pos, H, half, rng, n_mc=4000):
    """Fraction of each particle's cubic kernel inside |x|, |y| < half[0:2], |z| < half[2]:
    Monte Carlo over points drawn from the kernel (radius by inverse CDF of 4 pi q^2 W)."""
    q = np.linspace(0, 1, 4001)
    cdf = integrate.cumulative_trapezoid(4 * np.pi * q**2 * cubic_w(q), q, initial=0)
    cdf /= cdf[-1]
    out = np.empty(len(pos))
    for i in range(len(pos)):
        r = np.interp(rng.random(n_mc), cdf, q) * H[i]
        u = rng.normal(size=(n_mc, 3))
        pts = pos[i] + u / np.linalg.norm(u, axis=1)[:, None] * r[:, None]
        out[i] = np.mean(np.all(np.abs(pts) < half, axis=1))
    return out


def test_random_particles_give_the_image_the_kernel_mass_of_the_column():
    rng = np.random.default_rng(3)
    n, box = 3000, 100.0
    pos = rng.random((n, 3)) * box
    mass = rng.uniform(0.5, 1.5, n)
    width, depth, res = 40.0, 30.0, 128          # pixel 0.3125: H from 0.2 to 30 pixels
    H = 10 ** rng.uniform(np.log10(0.06), np.log10(9.0), n)
    proj = Projector([50.0, 50.0, 50.0], width, depth, res, "z", "cubic", box=box)
    proj.add(pos, mass, H)
    img = proj.result()
    assert img.mass_in_image == pytest.approx(img.surface_density.sum() * img.pixel**2, rel=1e-12)
    d = (pos - 50.0 + 0.5 * box) % box - 0.5 * box
    near = np.all(np.abs(d) < np.array([20.0, 20.0, 15.0]) + H[:, None], axis=1)
    frac = _kernel_fraction_in_box(d[near], H[near], np.array([20.0, 20.0, 15.0]), rng)
    want = float(np.sum(mass[near] * frac))
    assert img.mass_in_image == pytest.approx(want, rel=0.01)
    # a centre-in-the-column count differs from the kernel-integrated one by more than that
    centre_count = float(mass[np.all(np.abs(d) < [20.0, 20.0, 15.0], axis=1)].sum())
    assert abs(centre_count / want - 1) > 0.01


def test_whole_box_image_wraps_and_holds_every_particle():
    rng = np.random.default_rng(5)
    n, box = 2000, 10.0
    pos = rng.random((n, 3)) * box
    H = 10 ** rng.uniform(-2, 0.3, n)
    proj = Projector([5.0, 5.0, 5.0], box, box, 64, "x", "cubic", box=box)
    proj.add(pos, np.ones(n), H)
    img = proj.result()
    assert img.mass_in_image == pytest.approx(n, rel=1e-11)
    assert np.all(img.surface_density > 0)     # periodic: no empty edge pixels


# ---------------------------------------------------------------------------- snapshots
A, BOX = 0.5, 2000.0


def _snapshot(path, rng, n_gas=6000):
    """Gas: a uniform background plus a dense clump at (1400, 600, 1000) around the densest
    dark matter; H from the local density (64 neighbours)."""
    clump = np.array([1400.0, 600.0, 1000.0])
    bg = rng.random((n_gas // 2, 3)) * BOX
    cl = clump + rng.normal(scale=40.0, size=(n_gas - n_gas // 2, 3))
    pos = np.mod(np.vstack([bg, cl]), BOX)
    H = np.concatenate([np.full(len(bg), 2.0 * BOX / len(bg) ** (1 / 3)),
                        np.full(len(cl), 30.0)])
    gas = {"pos": pos, "mass": np.full(n_gas, 1e7), "rho": np.full(n_gas, 1e3),
           "T": np.full(n_gas, 1e4), "extra": {"SmoothingLength": H}}
    dm_bg = rng.random((4000, 3)) * BOX
    dm_cl = clump + rng.normal(scale=30.0, size=(2000, 3))
    dm = {"pos": np.mod(np.vstack([dm_bg, dm_cl]), BOX), "mass": np.full(6000, 5e7)}
    write_cosmo_snapshot(path, A, BOX, gas=gas, dm=dm)
    return clump, gas


def test_project_snapshot_streams_in_chunks_and_finds_the_halo(tmp_path):
    rng = np.random.default_rng(11)
    clump, gas = _snapshot(tmp_path / "s.hdf5", rng)
    one = project_snapshot(tmp_path / "s.hdf5", "halo", resolution=96, progress=False)
    assert np.allclose(one.centre, clump, atol=5.0)
    assert one.width == pytest.approx(BOX / 16)
    # a bound of 0.01 MiB reads the 6000 particles in chunks of 1024 rows: the same image
    many = project_snapshot(tmp_path / "s.hdf5", list(one.centre), resolution=96,
                            max_memory_mb=0.01, zoom=4, progress=False)
    np.testing.assert_allclose(many.surface_density, one.surface_density, rtol=1e-12, atol=0)
    # 0.5 MiB: the most massive halo found on spatial tiles, the same centre and image
    tiled = project_snapshot(tmp_path / "s.hdf5", "halo", resolution=96, max_memory_mb=0.5,
                             progress=False)
    assert np.allclose(tiled.centre, one.centre, rtol=0, atol=1e-9 * BOX)
    np.testing.assert_allclose(tiled.surface_density, one.surface_density, rtol=1e-9, atol=0)
    with pytest.raises(InputError, match="cannot hold one tile"):
        project_snapshot(tmp_path / "s.hdf5", "halo", resolution=96, max_memory_mb=0.01,
                         progress=False)
    # the whole box in one image holds the whole gas mass
    whole = project_snapshot(tmp_path / "s.hdf5", "box", resolution=64, progress=False)
    assert whole.mass_in_image == pytest.approx(gas["mass"].sum(), rel=1e-10)
    assert whole.overdensity.mean() == pytest.approx(
        gas["mass"].sum() / BOX**3 / (whole.mean_column / whole.depth), rel=1e-10)


def test_pesph_figures_projection_writes_the_image_and_its_numbers(tmp_path, capsys):
    rng = np.random.default_rng(12)
    _snapshot(tmp_path / "s.hdf5", rng)
    out = tmp_path / "fig"
    code = cli.main(["figures", "projection", str(tmp_path / "s.hdf5"), "--centre", "box",
                     "--zoom", "1", "--resolution", "48", "--output", str(out)])
    assert code == 0, capsys.readouterr().err
    for name in ("projection.png", "projection.json", "projection.csv", "projection.hdf5"):
        assert (out / name).exists(), name
    with h5py.File(out / "projection.hdf5") as f:
        (g,) = f.values()
        sd = g["SurfaceDensity"][()]
        assert sd.shape == (48, 48)
        assert g.attrs["width_kpc"] == pytest.approx(BOX / 2)
        assert sd.sum() * (BOX / 2 / 48) ** 2 == pytest.approx(g.attrs["mass_in_image_msun"],
                                                                rel=1e-12)
    # no silent overwrite; options of the projection only
    code = cli.main(["figures", "projection", str(tmp_path / "s.hdf5"), "--output", str(out)])
    assert code == 2 and "exists" in capsys.readouterr().err
    code = cli.main(["figures", "phases", str(tmp_path / "s.hdf5"), "--width", "3",
                     "--output", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert code == 2 and "--width is an option of the projection" in err
    code = cli.main(["figures", "projection", str(tmp_path / "s.hdf5"), "--centre", "1,2",
                     "--output", str(tmp_path / "q")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "--centre must be" in err
    code = cli.main(["figures", "projection", str(tmp_path / "s.hdf5"), "--centre", "1400,600,1000",
                     "--width", "300", "--resolution", "32", "--output", str(tmp_path / "c")])
    assert code == 0
    data = __import__("json").loads((tmp_path / "c" / "projection.json").read_text())
    entry = next(iter(data["data"].values()))
    assert entry["centre_kpc"] == [1400.0, 600.0, 1000.0] and entry["width_kpc"] == 300.0


def test_a_snapshot_without_smoothing_lengths_is_a_one_line_error(tmp_path, capsys):
    gas = {"pos": np.random.default_rng(1).random((100, 3)) * BOX, "mass": np.ones(100),
           "rho": np.ones(100), "T": np.ones(100)}
    write_cosmo_snapshot(tmp_path / "s.hdf5", A, BOX, gas=gas)
    code = cli.main(["figures", "projection", str(tmp_path / "s.hdf5"), "--centre", "box",
                     "--output", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "SmoothingLength" in err

"""Projected gas density images rendered from the SPH kernel (Huang et al. 2019 Fig. 4).

A gas particle of mass m and kernel support radius H (the snapshot's ``SmoothingLength``) at
(x, y, z) spreads its mass with the run's kernel W(r, H) = sigma w(r/H) / H^3
(``Kernel.name``: cubic, quintic, Wendland C2/C4; cpp/include/pesph/kernels.hpp). The surface
density it gives a line of sight at projected distance R through a slab z1 < z' < z2 is

    Sigma(R) = m / H^2 [g(R/H, (z2 - z)/H) - g(R/H, (z1 - z)/H)],
    g(b, t) = int_0^t sigma w(sqrt(b^2 + s^2)) ds          (odd in t, g(b, t > sqrt(1-b^2)) const),

and the slab holds the mass fraction C((z2 - z)/H) - C((z1 - z)/H) of the particle,
C(t) = int_0^1 2 pi b g(b, t) db (C(1) = 1/2). g and C are tabulated once per kernel from the
engine's kernel (``pesph._engine.kernel_w``; cumulative trapezoids on 4096 steps, bilinear
interpolation on a 513 x 513 table: relative errors < 1e-5).

Pixels (the C++ loop ``pesph._engine.project_particles``, cpp/src/analysis/projection.cpp):
a particle whose support spans at most ``EXACT_BELOW`` pixels evaluates Sigma at the centres of
the pixels of its footprint and rescales the values so that they hold exactly its slab mass (the
footprint is computed whole, also beyond the image edge, so a particle at the edge gives the
image the part of its mass on the image's pixels); one that spans no pixel centre puts its slab
mass in the pixel of its centre. Larger particles are sampled at the pixel centres with the
analytic normalisation (sampling error below 1e-3). So the image holds the kernel-integrated gas
mass of the column whatever H / pixel, to the pixel discretisation of the image edges
(tests/test_projection.py), where sampling at pixel centres alone loses or gains mass for
particles of one to a few pixels. An image as wide as the box wraps periodically; a slab as deep
as the box holds every particle whole.

Work: :func:`project_snapshot` reads Coordinates, Masses and SmoothingLength of the gas in row
chunks (``max_memory_mb``, :mod:`pesph.analysis.stream`) and adds each chunk to the image
(OpenMP over particles with per-thread images, GIL released), so memory is one chunk plus the
image (x threads). Units: positions, widths and depths in comoving kpc (no h), Sigma in Msun per
comoving kpc^2; the overdensity is Sigma / (depth x mean comoving baryon density), the slab's
mean gas density over the cosmic baryon mean (the rho / <rho> of H19 Fig. 4).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np


#: a particle whose support spans at most this many pixels is renormalised to its exact mass
EXACT_BELOW = 24
#: table sizes of g(b, t) (b, t in [0, 1]) and of the fine cumulative integral along t
N_TABLE, N_FINE = 513, 4097
AXES = {"x": (1, 2, 0), "y": (2, 0, 1), "z": (0, 1, 2)}


@dataclass(frozen=True)
class ProjectedKernel:
    """g(b, t) and C(t) of the module docstring for one kernel."""

    name: str
    g: np.ndarray = field(repr=False)        #: (N_TABLE, N_TABLE): g[i, j] = g(b_i, t_j)
    C: np.ndarray = field(repr=False)        #: (N_TABLE,): C(t_j)

    def column(self, b):
        """Sigma H^2 / m of a line of sight through the whole kernel, 2 g(b, 1)."""
        return 2.0 * np.interp(np.asarray(b, float), np.linspace(0, 1, N_TABLE), self.g[:, -1])

    def slab(self, b, t1, t2):
        """g(b, t2) - g(b, t1) (b, t in units of H; broadcast)."""
        return self._g(b, t2) - self._g(b, t1)

    def slab_fraction(self, t1, t2):
        """Mass fraction of the kernel between t1 < z/H < t2."""
        return self._C(t2) - self._C(t1)

    def _C(self, t):
        t = np.asarray(t, float)
        return np.sign(t) * np.interp(np.abs(t), np.linspace(0, 1, N_TABLE), self.C)

    def _g(self, b, t):
        n = N_TABLE - 1
        b = np.clip(np.asarray(b, float), 0.0, 1.0) * n
        t = np.asarray(t, float)
        ta = np.clip(np.abs(t), 0.0, 1.0) * n
        i = np.minimum(b.astype(np.int64), n - 1)
        j = np.minimum(ta.astype(np.int64), n - 1)
        fb, ft = b - i, ta - j
        g = self.g
        v = ((g[i, j] * (1 - ft) + g[i, j + 1] * ft) * (1 - fb)
             + (g[i + 1, j] * (1 - ft) + g[i + 1, j + 1] * ft) * fb)
        return np.sign(t) * v


@lru_cache(maxsize=None)
def projected_kernel(name: str) -> ProjectedKernel:
    """The tables of kernel ``name`` (cubic, quintic, wendland-c2, wendland-c4)."""
    from pesph import _engine

    b = np.linspace(0.0, 1.0, N_TABLE)
    s = np.linspace(0.0, 1.0, N_FINE)
    q = np.sqrt(b[:, None] ** 2 + s[None, :] ** 2)
    w = np.asarray(_engine.kernel_w(name, np.minimum(q, 1.0).ravel().tolist())).reshape(q.shape)
    w[q >= 1.0] = 0.0
    ds = s[1] - s[0]
    cum = np.concatenate([np.zeros((N_TABLE, 1)),
                          np.cumsum(0.5 * (w[:, 1:] + w[:, :-1]) * ds, axis=1)], axis=1)
    step = (N_FINE - 1) // (N_TABLE - 1)
    g = cum[:, ::step]
    # C(t) = int 2 pi b g(b, t) db (trapezoid in b on the table grid; g(1, t) = 0)
    db = b[1] - b[0]
    f = 2.0 * np.pi * b[:, None] * g
    C = np.sum(0.5 * (f[1:] + f[:-1]), axis=0) * db
    C *= 0.5 / C[-1]     # the kernel is normalised: remove the quadrature's 4e-6 so that C(1) = 1/2
    return ProjectedKernel(name, np.ascontiguousarray(g), C)


@dataclass
class Projection:
    """A projected image and how it was made (units in the module docstring)."""

    surface_density: np.ndarray     #: (resolution, resolution) [Msun / comoving kpc^2]; [i, j]: x_i, y_j
    centre: np.ndarray              #: comoving kpc
    width: float
    depth: float
    axis: str
    kernel: str
    n_particles: int                #: gas particles that touched the slab
    mass_in_image: float            #: Msun
    extent: tuple = ()              #: (x0, x1, y0, y1) of the image, comoving kpc around centre
    mean_column: float = float("nan")  #: mean baryon column of the slab [Msun / kpc^2]
    snapshot: str = ""
    redshift: float = float("nan")

    @property
    def overdensity(self) -> np.ndarray:
        """Sigma / (depth x mean baryon density): the slab's gas density over the cosmic mean."""
        return self.surface_density / self.mean_column

    @property
    def pixel(self) -> float:
        return self.width / self.surface_density.shape[0]


class Projector:
    """Accumulates particles into one image (see the module docstring).

    Parameters
    ----------
    centre : (3,) comoving kpc
    width, depth : comoving kpc (depth: the slab along the line of sight)
    resolution : pixels per side
    axis : "x", "y" or "z", the line of sight
    kernel : kernel name
    box : periodic box edge (comoving kpc) or None; an image as wide as the box wraps
    threads : OpenMP threads of the C++ loop (0: the default)
    """

    def __init__(self, centre, width, depth, resolution, axis="z", kernel="cubic", box=None,
                 threads=0):
        if axis not in AXES:
            raise ValueError(f"axis must be x, y or z, got {axis!r}")
        if box is not None and width > box * (1 + 1e-9):
            raise ValueError(f"the width {width:g} kpc exceeds the box ({box:g} kpc)")
        if not (width > 0 and depth > 0 and int(resolution) >= 1):
            raise ValueError("width and depth must be > 0 and the resolution >= 1 pixel")
        self.centre = np.asarray(centre, float).reshape(3)
        self.width, self.depth, self.n = float(width), float(depth), int(resolution)
        self.axis, self.box = axis, box
        self.kern = projected_kernel(kernel)
        self.p = self.width / self.n
        self.mass = np.zeros((self.n, self.n))
        self.n_particles = 0
        self.threads = int(threads)
        from pesph import _engine

        self._engine = _engine
        # an image of the whole box wraps periodically; a slab as deep as the box holds every
        # particle whole (each once)
        self.periodic = box is not None and abs(self.width - box) <= 1e-9 * box
        if box is not None and self.depth >= box * (1 - 1e-9):
            self.depth = float("inf")

    def add(self, pos, mass, hsml) -> None:
        """Add gas particles: comoving positions (N, 3), masses, support radii H [kpc]."""
        pos = np.asarray(pos, float)
        d = pos - self.centre
        if self.box is not None:
            d = (d + 0.5 * self.box) % self.box - 0.5 * self.box
        ix, iy, iz = AXES[self.axis]
        x, y, z = d[:, ix], d[:, iy], d[:, iz]
        H = np.asarray(hsml, float)
        half, halfz = 0.5 * self.width, 0.5 * self.depth
        sel = (np.abs(x) < half + H) & (np.abs(y) < half + H) & (np.abs(z) < halfz + H) & (H > 0)
        if not np.any(sel):
            return
        x, y, z, H, m = x[sel], y[sel], z[sel], H[sel], np.asarray(mass, float)[sel]
        t1, t2 = (-halfz - z) / H, (halfz - z) / H
        m_slab = m * self.kern.slab_fraction(t1, t2)
        keep = m_slab > 0
        self.n_particles += int(keep.sum())
        x, y, H, t1, t2, m = (v[keep] for v in (x, y, H, t1, t2, m))
        # pixel units: the image spans [0, n) on both axes
        p = self.p
        self._engine.project_particles(
            np.ascontiguousarray((x + half) / p), np.ascontiguousarray((y + half) / p),
            np.ascontiguousarray(H / p), np.ascontiguousarray(t1), np.ascontiguousarray(t2),
            np.ascontiguousarray(m), self.kern.g, self.kern.C, self.mass, EXACT_BELOW,
            self.periodic, self.threads)

    def result(self) -> Projection:
        img = self.mass / self.p**2
        half = 0.5 * self.width
        return Projection(img, self.centre, self.width, min(self.depth, self.box or self.depth),
                          self.axis, self.kern.name,
                          self.n_particles, float(self.mass.sum()), (-half, half, -half, half))


# ---------------------------------------------------------------------------- snapshots
#: bytes per particle of a streamed chunk (positions, mass, H and the selection temporaries)
PROJECTION_BYTES_PER_PARTICLE = 240


def most_massive_halo_centre(path, b: float = 0.2, max_memory_mb=None) -> np.ndarray:
    """Centre of mass [comoving kpc] of the most massive friends-of-friends group (linking
    length b times the mean dark-matter spacing; Davis et al. 1985) of the dark matter of
    snapshot ``path`` (the engine's O(N)-memory FoF, ``pesph._engine.fof_labels``)."""
    from pesph import _engine
    from pesph.analysis.fof import _periodic_centre
    from pesph.analysis.snapshot_data import open_hdf5, read_header
    from pesph.analysis.stream import chunk_rows, read_scaled
    from pesph.errors import InputError

    hd = read_header(path)
    snap_box = hd.box
    if hd.counts["dm"] == 0:
        raise InputError(f"{path}: no dark matter (PartType1) to find the most massive halo; "
                         "give --centre X,Y,Z or --centre box")
    from pesph.analysis import tiles as T

    if hd.counts["dm"] * MASSIVE_HALO_BYTES > T.memory_bytes(max_memory_mb):
        return _most_massive_on_tiles(path, hd, b, max_memory_mb)
    rows = chunk_rows(48, max_memory_mb)
    with open_hdf5(path, "snapshot") as f:       # positions and masses only
        grp = f["PartType1"]
        _need(path, grp, "PartType1", ("Coordinates", "Masses"))
        pos = read_scaled(grp["Coordinates"], hd.length, rows)
        mass = read_scaled(grp["Masses"], hd.mass, rows)
    pos = np.mod(pos, snap_box, out=pos)
    pos[pos >= snap_box] = 0.0
    link = b * (snap_box**3 / len(pos)) ** (1.0 / 3.0)
    labels = np.asarray(_engine.fof_labels(np.ascontiguousarray(pos), snap_box, link))
    group_mass = np.bincount(labels, weights=mass)
    members = np.flatnonzero(labels == int(np.argmax(group_mass)))
    return _periodic_centre(pos[members], mass[members], snap_box)


#: bytes per dark-matter particle of the whole-box search for the most massive halo
MASSIVE_HALO_BYTES = 80


def _most_massive_on_tiles(path, hd, b, max_memory_mb) -> np.ndarray:
    """:func:`most_massive_halo_centre` on spatial tiles (:mod:`pesph.analysis.tiles`) when the
    dark matter does not fit the bound: the same group, its centre to round-off."""
    from pesph.analysis import tiles as T
    from pesph.analysis.snapshot_data import open_hdf5
    from pesph.analysis.stream import chunk_rows, iter_rows

    box, n = hd.box, hd.counts["dm"]
    link = b * (box**3 / n) ** (1.0 / 3.0)
    hist = T.position_histograms(path, hd, ("dm",), max_memory_mb)["dm"]
    grid = T.choose_tiles(hist, box, link, T.FOF_TILE_BYTES, max_memory_mb,
                          f"the FoF of {path}")
    rows = chunk_rows(2 * 48, max_memory_mb)

    def records(dtype):
        with open_hdf5(path, "snapshot") as f:
            grp = f["PartType1"]
            _need(path, grp, "PartType1", ("Coordinates", "Masses"))
            for a, c in iter_rows(n, rows):
                rec = np.zeros(c - a, dtype=dtype)
                rec["row"] = np.arange(a, c)
                rec["pos"] = grp["Coordinates"][a:c]
                rec["pos"] *= hd.length
                rec["mass"] = grp["Masses"][a:c]
                rec["mass"] *= hd.mass
                yield rec

    with T.scratch() as tmp:
        spill = T.Spill(tmp, T.record_dtype([("mass", np.float64)]))
        T.bin_records(grid, spill, records(spill.dtype),
                      T.Progress(f"dark matter of {path} to {grid.count} tiles", n), max_memory_mb)
        # groups of >= 20 members only (all components would be O(N) summaries)
        cat = T.tiled_fof(grid, spill, link, min_members=20, what=f"FoF of {path}").catalogue
    if not len(cat):
        from pesph.errors import InputError

        raise InputError(f"{path}: no friends-of-friends group of 20 or more dark-matter "
                         "particles; give --centre X,Y,Z or --centre box")
    return cat.centre_of_mass[0]


def _need(path, grp, name, datasets) -> None:
    from pesph.errors import InputError

    for d in datasets:
        if d not in grp:
            why = " (the kernel support the projection needs)" if d == "SmoothingLength" else ""
            raise InputError(f"{path}: {name} has no {d} dataset{why}")


def project_snapshot(path, centre="halo", width=None, depth=None, resolution: int = 512,
                     axis: str = "z", zoom: float | None = None, max_memory_mb=None,
                     threads: int = 0, progress: bool = True) -> Projection:
    """The projected gas surface density of snapshot ``path`` (see the module docstring).

    Parameters
    ----------
    centre
        ``"halo"`` (the most massive FoF halo, :func:`most_massive_halo_centre`), ``"box"``
        (the box centre) or (x, y, z) in comoving kpc.
    width, depth
        Image width and slab depth [comoving kpc]; default width: box / 2^zoom, depth: width.
    zoom
        Magnification of H19 Fig. 4 ("4x": box / 16); default 4 around a halo, 0 (the whole
        box) otherwise.
    resolution
        Pixels per side.
    axis
        Line of sight.
    """
    from pesph.analysis.snapshot_data import open_hdf5, read_header
    from pesph.analysis.stream import Progress, chunk_rows, iter_rows, read_scaled
    from pesph.errors import InputError

    path = str(path)
    hd = read_header(path)
    box = hd.box
    if isinstance(centre, str):
        if centre == "halo":
            c = most_massive_halo_centre(path, max_memory_mb=max_memory_mb)
        elif centre == "box":
            c = np.full(3, 0.5 * box)
        else:
            raise InputError(f"centre must be halo, box or three numbers, got {centre!r}")
    else:
        c = np.asarray(centre, float).reshape(3)
    if zoom is None:
        zoom = 4.0 if isinstance(centre, str) and centre == "halo" else 0.0
    width = box / 2.0**zoom if width is None else float(width)
    depth = width if depth is None else float(depth)
    if not 0 < width <= box * (1 + 1e-9):
        raise InputError(f"--width must lie in (0, box = {box:g} kpc], got {width:g}")
    if not depth > 0:
        raise InputError(f"--depth must be > 0, got {depth:g}")
    kernel = hd.kernel or "cubic"
    proj = Projector(c, width, min(depth, box), resolution, axis, kernel, box, threads)
    n = hd.counts["gas"]
    if n == 0:
        raise InputError(f"{path}: no gas (PartType0) to project")
    rows = chunk_rows(PROJECTION_BYTES_PER_PARTICLE, max_memory_mb)
    bar = Progress(f"projection of {path}", n) if progress else None
    with open_hdf5(path, "snapshot") as f:
        grp = f["PartType0"]
        _need(path, grp, "PartType0", ("Coordinates", "Masses", "SmoothingLength"))
        for a, b in iter_rows(n, rows):
            sel = (a, b)
            proj.add(read_scaled(grp["Coordinates"], hd.length, select=sel),
                     read_scaled(grp["Masses"], hd.mass, select=sel),
                     read_scaled(grp["SmoothingLength"], hd.length, select=sel))
            if bar is not None:
                bar.update(b)
    if bar is not None:
        bar.close()
    out = proj.result()
    # mean baryon density, comoving: the physical one times a^3
    out.mean_column = hd.mean_baryon_density() * hd.a**3 * out.depth
    out.snapshot, out.redshift = path, hd.z
    return out

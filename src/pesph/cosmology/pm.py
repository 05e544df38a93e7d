"""Particle-mesh (PM) long-range gravity for periodic boxes (the long-range half of TreePM).

Follows the TreePM split of Springel (2005, MNRAS 364, 1105, GADGET-2 paper, section 2.2,
eqs. 19-21), after Bagla (2002): in Fourier space the long-range potential is

    phi_long(k) = -4 pi G rho(k) / k^2 * exp(-k^2 r_s^2),          (Springel 2005 eq. 19)

and the short-range remainder, left to the tree, has the pair factor
erfc(r / 2 r_s) + (r / (r_s sqrt(pi))) exp(-r^2 / 4 r_s^2). By default r_s = 1.25 mesh cells
(GADGET-2's ASMTH).

Mesh pipeline (all comoving; units follow the inputs, G defaults to kpc (km/s)^2 / 1e10 Msun):
1. Cloud-in-cell (CIC) mass assignment (Hockney & Eastwood 1981, sec. 5-3); density = mass / cell
   volume. Two implementations with the same result to the last bit (``PMSolver(mesh="cxx")``, the
   default, and ``mesh="numpy"``): the threaded C++ one in the engine (cpp/src/pm_mesh.cpp, which
   also does steps 4 (fd4) and 5), and the NumPy reference below (``np.bincount`` over the 8 corner
   cells), kept for tests.
2. Real FFT (``scipy.fft.rfftn`` with ``workers`` threads).
3. Green's function -4 pi G / k^2 with the Gaussian split factor exp(-k^2 r_s^2). The CIC window
   of one assignment is W(k) = prod_i sinc^2(k_i Delta / 2) (sinc x = sin x / x); because the force
   is CIC-interpolated back, the window enters twice, so the Green's function is divided by
   W(k)^2 = prod_{i=x,y,z} sinc^4(k_i Delta / 2) (as in GADGET-2; no aliasing correction).
   The k = 0 mode is set to zero (the mean density does not source peculiar forces).
4. Acceleration g = -grad phi, either spectrally (``gradient="ik"``: g(k) = -i k phi(k), with the
   Nyquist component of k set to 0 so that the derivative stays real and antisymmetric), or by the
   4-point finite difference on the mesh (``gradient="fd4"``, GADGET-2's choice):
   dphi/dx_i = [8 (phi_{i+1} - phi_{i-1}) - (phi_{i+2} - phi_{i-2})] / (12 Delta).
5. CIC interpolation of g back to the particles (same kernel as the assignment, so the self-force of
   a particle vanishes and the total momentum is conserved to rounding).

The result is the comoving peculiar acceleration -grad_x phi for the comoving density contrast;
in comoving integration the engine multiplies by its own a-factors (dw/dt = -grad_x phi_c / a for
w = a^2 dx/dt, Springel 2005 section 3.1, with the gravity kick factor int da / (a^2 H) already absorbing them).
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.fft

from .background import G_INTERNAL

try:  # the threaded C++ mesh operations (cpp/src/pm_mesh.cpp)
    from pesph import _engine as _cxx
except ImportError:  # pragma: no cover - a source checkout without the compiled engine
    _cxx = None


def _cic_weights(pos, n_mesh, box_size):
    """Lower corner index (N,3) and the fractional offsets (N,3) of the CIC kernel.

    Mesh nodes sit at x_j = j * Delta, j = 0 .. n-1 (periodic); a particle contributes to the 8 nodes
    of the cell containing it with weights prod_i (1 - |x_i - x_j,i| / Delta).
    """
    cell = box_size / n_mesh
    s = np.asarray(pos, dtype=float) / cell
    s = np.mod(s, n_mesh)
    i0 = np.floor(s).astype(np.int64)
    d = s - i0
    i0 %= n_mesh  # guard s == n_mesh after rounding
    return i0, d


def _corners(i0, d, n):
    """Yield (flat index, weight) for the 8 CIC corners.

    The per-axis wrapped indices (already scaled to flat strides) and weights are computed once,
    so each corner costs two additions and two multiplications per particle.
    """
    ax = []
    for c, stride in zip(range(3), (n * n, n, 1)):
        lo = i0[:, c]
        hi = lo + 1
        hi[hi == n] = 0
        ax.append(((lo * stride, 1.0 - d[:, c]), (hi * stride, d[:, c])))
    for bx, wx in ax[0]:
        for by, wy in ax[1]:
            bxy, wxy = bx + by, wx * wy
            for bz, wz in ax[2]:
                yield bxy + bz, wxy * wz


def cic_assign(pos, mass, n_mesh: int, box_size: float):
    """CIC density on a periodic n_mesh^3 mesh (mass per unit comoving volume).

    Parameters
    ----------
    pos : (N, 3) array
        Comoving positions (any real values; wrapped into [0, box_size)).
    mass : float or (N,) array
        Particle masses.
    """
    n = int(n_mesh)
    i0, d = _cic_weights(pos, n, box_size)
    m = np.broadcast_to(np.asarray(mass, dtype=float), (len(i0),))
    rho = np.zeros(n**3)
    for idx, w in _corners(i0, d, n):
        rho += np.bincount(idx, weights=w * m, minlength=n**3)
    return rho.reshape(n, n, n) / (box_size / n) ** 3


def cic_interpolate(field, pos, box_size: float):
    """CIC interpolation of a periodic mesh field (shape (n,n,n) or (c,n,n,n)) to positions."""
    field = np.asarray(field)
    scalar = field.ndim == 3
    n = field.shape[-1]
    i0, d = _cic_weights(pos, n, box_size)
    if scalar:
        f = field.reshape(-1)
        out = np.zeros(len(i0))
        for idx, w in _corners(i0, d, n):
            out += f[idx] * w
        return out
    # components last, so one gather fetches all components of a node from contiguous memory
    f = np.ascontiguousarray(field.reshape(field.shape[0], -1).T)
    out = np.zeros((len(i0), f.shape[1]))
    for idx, w in _corners(i0, d, n):
        out += f[idx] * w[:, None]
    return out


def mesh_wavenumbers(n_mesh: int, box_size: float):
    """Angular wavenumbers (kx, ky, kz_rfft) broadcastable to the rfftn output shape."""
    k = 2.0 * math.pi * scipy.fft.fftfreq(n_mesh, d=box_size / n_mesh)
    kz = 2.0 * math.pi * scipy.fft.rfftfreq(n_mesh, d=box_size / n_mesh)
    return k[:, None, None], k[None, :, None], kz[None, None, :]


def cic_window(n_mesh: int):
    """CIC assignment window W(k) = prod_i sinc^2(k_i Delta/2) on the rfftn grid."""
    m = scipy.fft.fftfreq(n_mesh)  # k_i Delta / (2 pi)
    mz = scipy.fft.rfftfreq(n_mesh)
    # np.sinc(x) = sin(pi x)/(pi x), and k_i Delta/2 = pi m_i.
    return (np.sinc(m)[:, None, None] * np.sinc(m)[None, :, None] * np.sinc(mz)[None, None, :]) ** 2


class PMSolver:
    """Periodic particle-mesh solver for the long-range TreePM force (Springel 2005 sec. 2.2).

    Parameters
    ----------
    n_mesh : int
        Mesh cells per dimension.
    box_size : float
        Comoving box side (kpc/h in the h-scaled system).
    G : float
        Gravitational constant in the caller's units [kpc (km/s)^2 / 1e10 Msun].
    r_s_cells : float or None
        Split scale r_s in mesh cells [1.25]; None or 0 gives the plain (unsplit) PM force.
    gradient : {"fd4", "ik"}
        Differencing of the potential (see module docstring).
    deconvolve : bool
        Divide by prod sinc^4 (CIC assignment plus interpolation windows).
    workers : int
        Threads for scipy.fft and for the C++ mesh operations.
    mesh : {"cxx", "numpy"}
        Implementation of the CIC assignment, the fd4 gradient and the CIC interpolation: the
        threaded C++ one (default) or the NumPy reference. Both give bit-for-bit the same
        accelerations, for any number of threads (tests/test_cosmo_pm.py).
    """

    def __init__(self, n_mesh: int, box_size: float, G: float = G_INTERNAL, r_s_cells: float | None = 1.25,
                 gradient: str = "fd4", deconvolve: bool = True, workers: int = 1, mesh: str = "cxx"):
        if gradient not in ("fd4", "ik"):
            raise ValueError("gradient must be 'fd4' or 'ik'")
        if mesh not in ("cxx", "numpy"):
            raise ValueError("mesh must be 'cxx' or 'numpy'")
        if mesh == "cxx" and _cxx is None:
            raise RuntimeError("PMSolver(mesh='cxx') needs the compiled engine (pesph._engine)")
        self.n, self.L, self.G = int(n_mesh), float(box_size), float(G)
        self.cell = self.L / self.n
        self.r_s = (r_s_cells or 0.0) * self.cell
        self.gradient, self.workers, self.mesh = gradient, int(workers), mesh
        self.deconvolve = bool(deconvolve)
        #: seconds spent in each stage of :meth:`accelerations`, cumulative (benchmarks): CIC assignment,
        #: forward + inverse FFT of the potential, Green's function product, gradient (fd4, or the
        #: three inverse FFTs of "ik"), CIC interpolation
        self.timers = {"assign": 0.0, "fft": 0.0, "green": 0.0, "gradient": 0.0, "interpolate": 0.0}
        kx, ky, kz = mesh_wavenumbers(self.n, self.L)
        k2 = kx**2 + ky**2 + kz**2
        k2[0, 0, 0] = 1.0
        green = -4.0 * math.pi * self.G / k2 * np.exp(-k2 * self.r_s**2)
        if deconvolve:
            green = green / cic_window(self.n) ** 2
        green[0, 0, 0] = 0.0
        self.green = green
        nyq = self.n // 2 if self.n % 2 == 0 else None
        self._kd = []  # derivative wavenumbers, Nyquist zeroed (real, antisymmetric derivative)
        for ax, kk in enumerate((kx, ky, kz)):
            kk = kk.copy()
            if nyq is not None:
                sl = [slice(None)] * 3
                sl[ax] = nyq
                kk[tuple(sl)] = 0.0
            self._kd.append(kk)

    # --- mesh operations, C++ or NumPy (same bits) ---

    def assign(self, pos, mass):
        """CIC density mesh (n, n, n) of the particles (mass per unit comoving volume)."""
        if self.mesh == "numpy":
            return cic_assign(pos, mass, self.n, self.L)
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        m = np.ascontiguousarray(np.broadcast_to(np.asarray(mass, dtype=np.float64), (len(pos),)))
        return _cxx.cic_assign(pos, m, self.n, self.L, threads=self.workers)

    def interpolate(self, field, pos, components_last: bool = False):
        """CIC interpolation of a mesh field: (n,n,n) -> (N,); (3,n,n,n) -> (N,3), or (n,n,n,3) with
        ``components_last``."""
        f = np.asarray(field)
        if self.mesh == "numpy":
            return cic_interpolate(np.moveaxis(f, -1, 0) if components_last and f.ndim == 4 else f, pos, self.L)
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        f = np.ascontiguousarray(f, dtype=np.float64)
        return _cxx.cic_interpolate(f, pos, self.L, components_first=f.ndim == 4 and not components_last,
                                    threads=self.workers)

    def _fd4(self, phi):
        if self.mesh == "cxx":
            return _cxx.pm_fd4_gradient(np.ascontiguousarray(phi, dtype=np.float64), self.cell,
                                        threads=self.workers)  # (n, n, n, 3)
        return np.stack([-(8.0 * (np.roll(phi, -1, ax) - np.roll(phi, 1, ax))
                           - (np.roll(phi, -2, ax) - np.roll(phi, 2, ax))) / (12.0 * self.cell)
                         for ax in range(3)])  # (3, n, n, n)

    def potential_mesh_from_density(self, rho):
        """Long-range potential on the mesh from a mesh density (mass per volume), comoving."""
        rho_k = scipy.fft.rfftn(rho, workers=self.workers)
        return scipy.fft.irfftn(rho_k * self.green, s=rho.shape, workers=self.workers)

    def _acc_mesh(self, rho):
        """(-grad phi_long on the mesh, phi mesh, whether the components are the last axis)."""
        t0 = time.perf_counter()
        rho_k = scipy.fft.rfftn(rho, workers=self.workers)
        ta = time.perf_counter()
        phi_k = rho_k * self.green
        tb = time.perf_counter()
        phi = scipy.fft.irfftn(phi_k, s=rho.shape, workers=self.workers)
        t1 = time.perf_counter()
        if self.gradient == "ik":
            acc = np.stack([scipy.fft.irfftn(-1j * kd * phi_k, s=rho.shape, workers=self.workers)
                            for kd in self._kd])
        else:
            acc = self._fd4(phi)
        t2 = time.perf_counter()
        self.timers["fft"] += (ta - t0) + (t1 - tb)
        self.timers["green"] += tb - ta
        self.timers["gradient"] += t2 - t1
        return acc, phi, self.gradient == "fd4" and self.mesh == "cxx"

    def acceleration_mesh_from_density(self, rho):
        """Mesh acceleration -grad phi_long, shape (3, n, n, n), and the potential mesh."""
        acc, phi, last = self._acc_mesh(rho)
        return (np.moveaxis(acc, -1, 0) if last else acc), phi

    def accelerations(self, pos, mass, return_potential: bool = False, mesh_sum=None):
        """Long-range comoving accelerations -grad phi_long at the particles, shape (N, 3).

        With ``return_potential`` also the CIC-interpolated long-range potential at the particles
        (which includes the particle's own smoothed self-potential, as in GADGET).

        ``mesh_sum``: in a run across domains, a function that replaces the density mesh of this
        rank's particles, in place, by the sum over every rank's (an ``Allreduce``): each rank
        then solves the whole mesh and interpolates to its own particles.
        """
        t0 = time.perf_counter()
        rho = self.assign(pos, mass)
        if mesh_sum is not None:
            mesh_sum(rho)
        self.timers["assign"] += time.perf_counter() - t0
        acc_mesh, phi, last = self._acc_mesh(rho)
        t0 = time.perf_counter()
        acc = self.interpolate(acc_mesh, pos, components_last=last)
        self.timers["interpolate"] += time.perf_counter() - t0
        if return_potential:
            return acc, self.interpolate(phi, pos)
        return acc


def long_range_point_force(r, M, r_s, G: float = G_INTERNAL):
    """Magnitude of the long-range force per unit mass of an isolated point mass (attractive).

    F(r) = G M / r^2 [erf(r / 2 r_s) - r / (r_s sqrt(pi)) exp(-r^2 / 4 r_s^2)]: the complement of
    the short-range factor of Springel (2005) eq. 21, i.e. the force of the potential
    -G M erf(r / 2 r_s) / r (eq. 20).
    """
    from scipy.special import erf

    r = np.asarray(r, dtype=float)
    return G * M / r**2 * (erf(r / (2 * r_s)) - r / (r_s * math.sqrt(math.pi)) * np.exp(-(r**2) / (4 * r_s**2)))

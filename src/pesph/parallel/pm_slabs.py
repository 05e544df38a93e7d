"""The long-range (PM) force of TreePM across domains on a mesh cut into x-slabs.

The serial solver (:class:`pesph.cosmology.pm.PMSolver`) holds the whole n^3 mesh; summed over
the ranks (``PMSolver.accelerations(..., mesh_sum=...)``) every rank still holds it, ~52 n^3 bytes with the
transforms and the three acceleration components: 7 GB per rank for 512^3, more than a node has
for the 1024^3 of a 2x288^3 box. Here rank r holds only the x-planes ``[r n / P, (r+1) n / P)``
(:func:`pesph.parallel.fft.slab_range`) of every mesh, ~52 n^3 / P bytes:

1. each particle goes to the owners of the two x-planes its cloud-in-cell touches (one rank, or
   two at a slab edge), with its position and mass (32 bytes);
2. each owner assigns what it received to its planes only (the serial CIC weights, corners
   outside its slab skipped), divided by the cell volume as the serial assignment;
3. the slab FFT (:class:`pesph.parallel.fft.SlabFFT`), the serial Green's function
   (Springel 2005 eq. 22 with the CIC deconvolution) on the rank's k-columns, the inverse;
4. the fourth-order gradient (the serial ``fd4``) with two ghost planes on each side from the
   neighbouring slabs (``Sendrecv``), hence at least two planes per rank (n >= 2P; below that the
   summed whole mesh is used);
5. each owner interpolates the acceleration of its planes' corners to the particles it
   received and sends the partial sums back, where the one or two parts are added.

The accelerations equal the serial solver's to round-off (the FFT's one-dimensional transforms
are the serial ones in the same order; the sums over corners run in another grouping).
Comoving positions and masses; -grad phi_long comoving, as the serial solver.
"""

from __future__ import annotations

import math

import numpy as np

from pesph.parallel.comm import is_serial
from pesph.parallel.exchange import alltoallv
from pesph.parallel.fft import SlabFFT, slab_range


#: Parallel.pm_mesh auto: slabs once the whole mesh with its transforms and the accelerations
#: (~52 bytes a cell) would take more than this per rank
WHOLE_MESH_LIMIT_BYTES = 2 * 2**30


def slabs_wanted(choice: str, n_mesh: int) -> bool:
    """Whether ``Parallel.pm_mesh`` asks for slabs for an n_mesh^3 mesh."""
    return choice == "slabs" or (choice == "auto" and 52 * n_mesh**3 > WHOLE_MESH_LIMIT_BYTES)


def slabs_possible(n_mesh: int, size: int) -> bool:
    """Whether every rank's slab has the two planes the fourth-order gradient reaches across."""
    return all(b - a >= 2 for a, b in (slab_range(n_mesh, r, size) for r in range(size)))


class SlabPM:
    """The slab-decomposed counterpart of ``PMSolver.accelerations`` (collective).

    Parameters
    ----------
    comm : mpi4py communicator
    solver : pesph.cosmology.pm.PMSolver
        The serial solver of the run: mesh size, box, G, r_s and the CIC deconvolution (fd4
        gradient only).
    """

    def __init__(self, comm, solver):
        if solver.gradient != "fd4":
            raise ValueError("the slab PM implements the fd4 gradient only")
        self.comm = comm
        self.rank = 0 if is_serial(comm) else comm.Get_rank()
        self.size = 1 if is_serial(comm) else comm.Get_size()
        self.n, self.L, self.cell = solver.n, solver.L, solver.cell
        if not slabs_possible(self.n, self.size):
            raise ValueError(f"a {self.n}^3 mesh has fewer than 2 planes per rank on {self.size} "
                             "ranks")
        self.fft = SlabFFT(comm, self.n, workers=solver.workers)
        self.owner_of_plane = np.empty(self.n, dtype=np.int64)
        for r, (a, b) in enumerate(self.fft.bounds):
            self.owner_of_plane[a:b] = r
        # The serial Green's function (PMSolver.__init__) on this rank's k-columns, element by
        # element the same arithmetic.
        kx, ky, kz = self.fft.wavenumbers(self.L)
        k2 = kx**2 + ky**2 + kz**2
        zero = k2 == 0.0
        k2 = np.where(zero, 1.0, k2)
        green = -4.0 * math.pi * solver.G / k2 * np.exp(-k2 * solver.r_s**2)
        if solver.deconvolve:
            from pesph.cosmology.pm import cic_window

            green = green / cic_window(self.n)[:, self.fft.y0:self.fft.y1, :] ** 2
        green[zero] = 0.0
        self.green = green

    # -- cloud-in-cell on this rank's planes
    def _corners(self, pos):
        """(flat index into the slab or -1, weight) of the 8 CIC corners of each particle, as the
        serial ``_corners`` (x lower/upper, then y, then z)."""
        from pesph.cosmology.pm import _cic_weights

        n, x0, nx = self.n, self.fft.x0, self.fft.x1 - self.fft.x0
        i0, d = _cic_weights(pos, n, self.L)
        axes = []
        for c, stride in zip(range(3), (n * n, n, 1)):
            lo = i0[:, c]
            hi = lo + 1
            hi[hi == n] = 0
            if c == 0:  # local plane, or -1 outside the slab
                lo_l = np.where((lo >= x0) & (lo < x0 + nx), lo - x0, -1)
                hi_l = np.where((hi >= x0) & (hi < x0 + nx), hi - x0, -1)
                axes.append(((lo_l, 1.0 - d[:, c]), (hi_l, d[:, c])))
            else:
                axes.append(((lo * stride, 1.0 - d[:, c]), (hi * stride, d[:, c])))
        for px, wx in axes[0]:
            inside = px >= 0
            bx = np.where(inside, px, 0) * (n * n)
            for by, wy in axes[1]:
                for bz, wz in axes[2]:
                    yield np.where(inside, bx + by + bz, -1), wx * wy * wz

    def _assign(self, pos, mass) -> np.ndarray:
        nx = self.fft.x1 - self.fft.x0
        size = nx * self.n * self.n
        rho = np.zeros(size)
        # corners outside the slab add an exact 0 to cell 0 (no compression by a mask: it costs
        # more than the whole sum)
        for idx, w in self._corners(pos):
            keep = idx >= 0
            rho += np.bincount(np.where(keep, idx, 0), weights=np.where(keep, w * mass, 0.0),
                               minlength=size)
        return rho.reshape(nx, self.n, self.n) / self.cell**3

    def _gradient(self, phi) -> np.ndarray:
        """-grad phi on the slab, shape (nx, n, n, 3): the serial fd4 stencil, the x-differences
        over two ghost planes from each neighbouring slab."""
        lo, hi = self._ghost_planes(phi)
        ext = np.concatenate([lo, phi, hi], axis=0)   # planes x0-2 .. x1+1
        c = 12.0 * self.cell
        ax = -(8.0 * (ext[3:-1] - ext[1:-3]) - (ext[4:] - ext[:-4])) / c
        ay = -(8.0 * (np.roll(phi, -1, 1) - np.roll(phi, 1, 1))
               - (np.roll(phi, -2, 1) - np.roll(phi, 2, 1))) / c
        az = -(8.0 * (np.roll(phi, -1, 2) - np.roll(phi, 1, 2))
               - (np.roll(phi, -2, 2) - np.roll(phi, 2, 2))) / c
        return np.stack([ax, ay, az], axis=-1)

    def _ghost_planes(self, phi):
        """The two planes below this slab (from the rank on the left, periodic) and the two
        above (from the right)."""
        if self.size == 1:
            return phi[-2:], phi[:2]
        from mpi4py import MPI

        left, right = (self.rank - 1) % self.size, (self.rank + 1) % self.size
        below = np.empty((2,) + phi.shape[1:])
        above = np.empty((2,) + phi.shape[1:])
        self.comm.Sendrecv([np.ascontiguousarray(phi[-2:]), MPI.DOUBLE], dest=right, sendtag=1,
                           recvbuf=[below, MPI.DOUBLE], source=left, recvtag=1)
        self.comm.Sendrecv([np.ascontiguousarray(phi[:2]), MPI.DOUBLE], dest=left, sendtag=2,
                           recvbuf=[above, MPI.DOUBLE], source=right, recvtag=2)
        return below, above

    def _interpolate(self, acc, pos) -> np.ndarray:
        flat = acc.reshape(-1, 3)
        out = np.zeros((len(pos), 3))
        for idx, w in self._corners(pos):
            keep = idx >= 0
            out += flat[np.where(keep, idx, 0)] * np.where(keep, w, 0.0)[:, None]
        return out

    # -- the force
    def accelerations(self, pos, mass) -> np.ndarray:
        """Long-range comoving accelerations of this rank's particles, shape (N, 3)."""
        pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 3)
        mass = np.broadcast_to(np.asarray(mass, dtype=np.float64), (len(pos),))
        n = self.n
        ix = np.floor(np.mod(pos[:, 0] / self.cell, n)).astype(np.int64) % n
        first = self.owner_of_plane[ix]
        second = self.owner_of_plane[(ix + 1) % n]
        two = second != first
        rows = np.concatenate([np.arange(len(pos)), np.flatnonzero(two)])
        dest = np.concatenate([first, second[two]])
        got = alltoallv(self.comm, {"pos": pos[rows], "m": mass[rows], "row": rows,
                                    "from": np.full(len(rows), self.rank, dtype=np.int64)},
                        dest, purpose="pm_slabs")
        # in mesh order (x, y, z cell of the lower corner): the corner gathers and the
        # bincounts then walk the slab nearly in order instead of at random
        cell = np.floor(np.mod(got["pos"] / self.cell, n)).astype(np.int64) % n
        order = np.argsort((cell[:, 0] * n + cell[:, 1]) * n + cell[:, 2], kind="stable")
        p_sorted = got["pos"][order]
        rho = self._assign(p_sorted, got["m"][order])
        phi = self.fft.inverse(self.fft.forward(rho) * self.green)
        del rho
        part = np.empty((len(order), 3))
        part[order] = self._interpolate(self._gradient(phi), p_sorted)
        back = alltoallv(self.comm, {"acc": part, "row": got["row"]}, got["from"],
                         purpose="pm_slabs")
        out = np.zeros((len(pos), 3))
        np.add.at(out, back["row"], back["acc"])  # one or two parts (a + b = b + a exactly)
        return out


__all__ = ["SlabPM", "slabs_possible", "slabs_wanted"]

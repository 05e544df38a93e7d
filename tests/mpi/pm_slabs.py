"""The slab PM (pesph.parallel.pm_slabs) against the serial PMSolver on the whole mesh
(argv: n_mesh). Clustered particles, shared at random over the ranks (a particle's rank need not
hold its planes). Run by tests/test_parallel_mpi.py under mpiexec."""
import sys

import numpy as np

from pesph.cosmology.pm import PMSolver
from pesph.parallel import world
from pesph.parallel.pm_slabs import SlabPM

comm = world()
rank, size = comm.Get_rank(), comm.Get_size()
n = int(sys.argv[1])
L = 25.0
rng = np.random.default_rng(11)
centres = rng.uniform(0, L, (6, 3))
pos = np.concatenate([rng.uniform(0, L, (3000, 3)),
                      np.mod(centres[rng.integers(0, 6, 3000)] + rng.normal(0, 0.6, (3000, 3)), L)])
pos[:5, 0] = [0.0, L * (1 - 1e-16), L / n * np.floor(n / size), 12.5, -0.3]  # edges, a wrap
mass = rng.uniform(0.5, 1.5, len(pos))
solver = PMSolver(n, L, G=43.0, r_s_cells=1.25)
ref = solver.accelerations(np.mod(pos, L), mass)
share = rng.integers(0, size, len(pos))
mine = np.flatnonzero(share == rank)
got = SlabPM(comm, solver).accelerations(pos[mine], mass[mine])
err = np.abs(got - ref[mine]).max() / np.abs(ref).max()
worst = comm.allreduce(float(err), op=__import__("mpi4py").MPI.MAX)
assert worst < 1e-12, worst
if rank == 0:
    print(f"pm slabs ok: {n}^3 on {size} ranks, max error {worst:.1e} of the largest")

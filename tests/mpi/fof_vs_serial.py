"""Distributed FoF on every rank's share of a clustered periodic set against the serial FoF of
the whole set (run by tests/test_parallel_mpi.py under mpiexec)."""
import sys

import numpy as np

from pesph.analysis.fof import friends_of_friends
from pesph.parallel import world
from pesph.parallel.fof import distributed_fof, group_masses

comm = world()
rank, size = comm.Get_rank(), comm.Get_size()
rng = np.random.default_rng(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
L = 10.0
centres = rng.uniform(0, L, (15, 3))
centres[0] = [0.05, 5.0, 9.95]  # a group across the periodic corner
pos = np.concatenate([np.mod(c + rng.normal(0, 0.25, (200, 3)), L) for c in centres]
                     + [rng.uniform(0, L, (2000, 3))])
n = len(pos)
ids = (rng.permutation(n) + 100).astype(np.uint64)
mass = rng.uniform(1, 2, n)
vel = rng.normal(0, 1, (n, 3))
serial = friends_of_friends(pos, L, b=0.2, mass=mass, vel=vel, min_members=20)
# a random (not spatial) share of the particles on each rank
share = rng.integers(0, size, n)
mine = np.flatnonzero(share == rank)
cat, gid = distributed_fof(comm, pos[mine], ids[mine], L, b=0.2, mass=mass[mine], vel=vel[mine],
                           min_members=20)
assert len(cat) == len(serial) > 10, (len(cat), len(serial))
for g in range(len(cat)):
    assert set(cat.members[g].tolist()) == set(ids[serial.members[g]].tolist()), g
np.testing.assert_allclose(cat.mass, serial.mass, rtol=1e-13)
np.testing.assert_array_equal(cat.count, serial.count)
np.testing.assert_allclose(cat.centre_of_mass, serial.centre_of_mass, atol=1e-12 * L)
np.testing.assert_allclose(cat.velocity, serial.velocity, rtol=1e-12, atol=1e-13)
np.testing.assert_array_equal(gid, serial.group_id[mine])
# the winds' per-particle group masses (every group, lone particles their own mass) against
# the serial FoF of the whole set with no size cut
link = serial.linking_length
every = friends_of_friends(pos, L, linking_length=link, mass=mass, min_members=1)
gm = group_masses(comm, pos[mine], ids[mine], mass[mine], L, link)
np.testing.assert_allclose(gm, every.mass[every.group_id[mine]], rtol=1e-13)
# two sums from one find (the galaxy find the winds and the tracking share): the total mass and
# the mass of a subset (every third particle, as the baryons among all types)
sub = np.where(np.arange(n) % 3 == 0, mass, 0.0)
two = group_masses(comm, pos[mine], ids[mine], np.stack([mass, sub], 1)[mine], L, link)
assert two.shape == (len(mine), 2)
np.testing.assert_array_equal(two[:, 0], gm)
sub_sums = np.bincount(every.group_id, weights=sub, minlength=len(every.mass))
np.testing.assert_allclose(two[:, 1], sub_sums[every.group_id[mine]], rtol=1e-13, atol=1e-300)
if rank == 0:
    print(f"fof ok: {len(cat)} groups on {size} ranks")

"""Star-to-gas returns across domains (pesph.parallel.enrichment.return_to_gas) against the
serial engine's neighbour choice (Engine.nearest_gas_weights) and mixing (enrichment_deposit):
a jittered periodic gas lattice with star particles on and near the domain boundaries and the
periodic faces, each with a pending return. After the transfer every gas particle's mass,
velocity and abundances and every star's mass agree with the serial transfer to round-off, and
mass, momentum and every element are conserved. Prints the bytes the returns sent between ranks.
argv: n_ngb. Run by tests/test_parallel_gravity.py under mpiexec."""
import sys

import numpy as np

from pesph import _engine
from pesph.parallel import world
from pesph.parallel.comm import SerialComm
from pesph.parallel.decomposition import decompose
from pesph.parallel.enrichment import ABUNDANCES, PENDING, PENDING_MASS, return_to_gas
from pesph.parallel.exchange import TRAFFIC

comm = world()
rank, size = comm.Get_rank(), comm.Get_size()
n_ngb = int(sys.argv[1])
rng = np.random.default_rng(5)
n1 = 10
g = (np.arange(n1) + 0.5) / n1
gas = np.mod(np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
             + rng.normal(0, 0.1 / n1, (n1**3, 3)), 1.0)
# stars: random, on the first Morton cuts (x, y, z = 0.5) and by the periodic faces
stars = np.vstack([rng.random((12, 3)), [[0.5, 0.5, 0.5], [0.499, 0.2, 0.7], [0.01, 0.99, 0.5],
                                         [0.999, 0.001, 0.999], [0.3, 0.5001, 0.25]]])
pos = np.vstack([gas, stars])
n, ns = len(pos), len(stars)
types = np.r_[np.zeros(len(gas)), np.full(ns, 4)].astype(np.uint8)
mass = np.r_[np.full(len(gas), 1.0 / len(gas)) * rng.uniform(0.8, 1.2, len(gas)), np.full(ns, 0.01)]
vel = rng.normal(0, 1.0, (n, 3))
ids = np.arange(n, dtype=np.uint64)


def make(rows):
    p = _engine.EngineParams()
    p.kernel.name = "quintic"
    p.initial_conditions.periodic, p.initial_conditions.box_size = True, [1.0, 1.0, 1.0]
    p.gravity.enabled, p.gravity.long_range, p.gravity.r_split = True, True, 0.05
    e = _engine.Engine(p, pos[rows], vel[rows], mass[rows], np.full(len(rows), 1e-3),
                       np.zeros(len(rows)), ids[rows], types[rows])
    X0 = np.array([0.74, 0.25, 1e-3, 4e-3, 5e-4, 1e-3, 1e-2])
    for k, name in enumerate(ABUNDANCES):
        e.declare_field(name, "enrichment", 1, True, [0, 4], float(X0[k]))
    for name in (PENDING_MASS,) + PENDING:
        e.declare_field(name, "enrichment", 1, False, [4], 0.0)
    s = np.flatnonzero(np.asarray(e.type) == 4)
    sid = np.asarray(e.ids)[s] - len(gas)
    e.field(PENDING_MASS)[s] = 1e-4 * (1.0 + sid)  # a different return per star
    for k, name in enumerate(PENDING):
        e.field(name)[s] = 1e-4 * (1.0 + sid) * (0.3 if k == 0 else 0.01 * (k + 1))
    return e


# the serial transfer on every particle: the C++ neighbour choice and mixing of the module
serial = make(np.arange(n))
src = np.flatnonzero(np.asarray(serial.type) == 4).astype(np.uint32)
off, j, w, H = serial.nearest_gas_weights(list(src), n_ngb)
pm = np.asarray(serial.field(PENDING_MASS))
dm, d_el, v = [], [], []
for k, s in enumerate(src):
    dM = pm[s]
    el = np.array([0.0] + [np.asarray(serial.field(nm))[s] for nm in PENDING])
    el[0] = dM - el[1] - el[-1]
    for q in range(off[k], off[k + 1]):
        dm.append(w[q] * dM)
        d_el.append(w[q] * el)
        v.append(np.asarray(serial.vel)[s])
serial.enrichment_deposit(list(j), dm, list(np.ravel(d_el)), list(np.ravel(v)), list(np.ravel(v)))
given = np.array([np.sum(np.asarray(dm)[off[k]:off[k + 1]]) for k in range(len(src))])
serial.take_mass(list(src), list(given))

# the same across domains: this rank's share of a Morton-curve decomposition
dec = decompose(SerialComm(), pos, np.zeros(3), 1.0, n_domains=size)
mine = np.flatnonzero(dec.domain_of_positions(pos) == rank)
e = make(mine)
M0 = comm.allreduce(float(np.sum(np.asarray(e.mass))))
out = return_to_gas(comm, e, dec, 1.0, n_ngb, "quintic")
assert comm.allreduce(out["sources"]) == ns, out
assert np.all(np.asarray(e.field(PENDING_MASS)) == 0.0)
names = ["mass", "vel"] + list(ABUNDANCES)


def table(engine):
    d = {"ids": np.asarray(engine.ids).copy(), "mass": np.asarray(engine.mass).copy(),
         "vel": np.asarray(engine.vel).copy()}
    d.update({nm: np.asarray(engine.field(nm)).copy() for nm in ABUNDANCES})
    return d


parts = comm.allgather(table(e))
whole = {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}
o = np.argsort(whole["ids"])
ref = table(serial)
r = np.argsort(ref["ids"])
assert np.array_equal(whole["ids"][o], ref["ids"][r])
if rank == 0:
    for k in names:
        a, b = whole[k][o], ref[k][r]
        err = np.abs(a - b).max() / np.abs(b).max()
        assert err <= 1e-12, (k, err)
    M1 = whole["mass"].sum()
    assert abs(M1 - M0) <= 1e-14 * M0, (M0, M1)
    p0, p1 = (mass[:, None] * vel).sum(axis=0), (whole["mass"][:, None] * whole["vel"]).sum(axis=0)
    assert np.abs(p1 - p0).max() <= 1e-13 * np.abs(mass[:, None] * vel).sum()
    gained = (whole["mass"][o] - mass)[: len(gas)]
    assert np.all(gained >= 0.0)
traffic = comm.allreduce(TRAFFIC["enrichment"])
if rank == 0:
    print(f"enrichment returns across domains agree with serial; bytes between ranks {traffic}")

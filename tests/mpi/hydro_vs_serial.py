"""A Sedov-like blast in a periodic box stepped across domains against the serial engine: after
a fixed number of steps every particle's state agrees with the serial run to round-off.
argv: formulation kernel n_ngb steps bulk-speed [output.npz [limiter] [wake]]. With "wake",
half-way through, particles near the first Morton cuts and elsewhere are woken between steps
(Engine.wake, the feedback hook of the winds): collective across domains, where their density
and force see their neighbours on other ranks. Run by tests/test_parallel_mpi.py under mpiexec."""
import sys

import numpy as np

from pesph import _engine
from pesph.parallel import world
from pesph.parallel.exchange import TRAFFIC
from pesph.parallel.step import distribute

comm = world()
rank, size = comm.Get_rank(), comm.Get_size()
formulation, kernel, n_ngb, steps = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
n1 = 12
g = (np.arange(n1) + 0.5) / n1
pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
rng = np.random.default_rng(11)
pos = np.mod(pos + rng.normal(0, 0.05 / n1, pos.shape), 1.0)
n = len(pos)
u = np.full(n, 1e-3)
# the blast at the box centre, where the Morton curve's first cuts meet, in a bulk flow that
# carries every particle across domain boundaries (migrations inside the step)
hot = np.argsort(np.sum((pos - 0.5) ** 2, axis=1))[:8]
u[hot] += 1.0 / (8 / n)
bulk = np.array([float(sys.argv[5]), 0.3 * float(sys.argv[5]), 0.0]) if len(sys.argv) > 5 else 0.0
vel = np.zeros_like(pos) + bulk


def make():
    p = _engine.EngineParams()
    p.hydro.formulation, p.kernel.name, p.kernel.n_ngb = formulation, kernel, n_ngb
    p.initial_conditions.periodic, p.initial_conditions.box_size = True, [1.0, 1.0, 1.0]
    p.time_integration.time_end, p.time_integration.limiter = 1.0, "limiter" in sys.argv[7:]
    return _engine.Engine(p, pos, vel, np.full(n, 1.0 / n), u, np.zeros(n),
                          np.arange(n, dtype=np.uint64), np.zeros(n, dtype=np.uint8))


serial = make()
dist = make()
ex = distribute(comm, dist, 1.0)
woken_serial = woken_dist = 0
n_fed = 0
for k in range(steps):
    woken_serial += int(serial.step()["n_woken"])
    woken_dist += int(dist.step()["n_woken"])
    if "wake" in sys.argv[7:] and k in (steps // 3, steps // 2):
        # every 5th particle within two spacings of the x = 0.5 cut, and a few others
        sp = np.asarray(serial.pos)
        sid = np.asarray(serial.ids)
        fed = np.sort(sid[((np.abs(sp[:, 0] - 0.5) < 2.0 / n1) & (sid % 5 == 0)) | (sid % 97 == 0)])
        n_fed += len(fed)
        serial.wake(np.flatnonzero(np.isin(sid, fed)).astype(np.uint32))
        dist.wake(np.flatnonzero(np.isin(np.asarray(dist.ids), fed)).astype(np.uint32))
woken_dist = comm.allreduce(woken_dist)
assert woken_dist == woken_serial, (woken_dist, woken_serial)  # the limiter's wake-ups, summed
assert dist.ti_current == serial.ti_current and dist.step_count == serial.step_count
names = ["pos", "vel", "entropy", "h", "rho", "acc", "dAdt", "alpha", "bin", "ti_begin"]
state, sstate = dist.get_state(), serial.get_state()
mine = {k: np.asarray(state[k]) for k in names + ["ids"]}
parts = comm.allgather(mine)
whole = {k: np.concatenate([q[k] for q in parts]) for k in mine}
o = np.argsort(whole["ids"])
ref = {k: np.asarray(sstate[k])[np.argsort(np.asarray(serial.ids))] for k in names}
assert np.array_equal(whole["ids"][o], np.arange(n)), "particles lost or duplicated"
worst = {}
for k in names:
    a, b = whole[k][o], ref[k]
    if k in ("bin", "ti_begin"):
        assert np.array_equal(a, b), k
        continue
    scale = np.abs(b).max() or 1.0
    worst[k] = float(np.abs(a - b).max() / scale)
    assert worst[k] < 1e-9, (k, worst[k])
ghost_bytes = comm.allreduce(TRAFFIC["ghosts"])
active = int(np.asarray(serial.active).sum())
if rank == 0 and len(sys.argv) > 6:
    np.savez(sys.argv[6], **{k: whole[k][o] for k in names})
if rank == 0:
    print(f"hydro ok: {size} ranks, {steps} steps, worst relative difference "
          f"{max(worst.values()):.2e} ({max(worst, key=worst.get)}), ghost traffic "
          f"{ghost_bytes / steps / 1024:.1f} KiB/step, {ex.n_migrated} migrated, {woken_serial} woken, "
          f"{n_fed} fed back")

"""pesph.parallel on one rank (no MPI needed): Morton keys, the work/memory-balanced Morton
decomposition, halo export lists against brute force, distributed FoF through the one-rank path,
and particle migration between engines with module fields (the C++ export/import API)."""

import numpy as np
import pytest

from pesph.analysis.fof import friends_of_friends
from pesph.parallel import SerialComm
from pesph.parallel.decomposition import (Decomposition, activity_work, decompose, load_imbalance,
                                          morton_keys)
from pesph.parallel.exchange import alltoallv, migrate
from pesph.parallel.fof import distributed_fof
from pesph.parallel.ghosts import export_targets

COMM = SerialComm()


def test_morton_keys_interleave_bits_x_highest():
    rng = np.random.default_rng(0)
    cells = rng.integers(0, 1 << 21, (200, 3))
    pos = (cells + 0.5) / (1 << 21)
    keys = morton_keys(pos, np.zeros(3), 1.0)
    for (x, y, z), k in zip(cells, keys):
        expect = 0
        for b in range(21):
            expect |= (((int(x) >> b) & 1) << (3 * b + 2)) | (((int(y) >> b) & 1) << (3 * b + 1)) \
                | (((int(z) >> b) & 1) << (3 * b))
        assert int(k) == expect


def _clustered(n=20000, seed=1):
    rng = np.random.default_rng(seed)
    dense = np.mod(0.3 + rng.normal(0, 0.03, (n // 2, 3)), 1.0)
    return np.concatenate([dense, rng.uniform(0, 1, (n - n // 2, 3))])


@pytest.mark.parametrize("n_domains", [2, 3, 7])
def test_decomposition_balances_work_on_contiguous_curve_segments(n_domains):
    pos = _clustered()
    rng = np.random.default_rng(2)
    work = rng.uniform(0.5, 1.5, len(pos)) * (1 + 9 * (np.linalg.norm(pos - 0.3, axis=1) < 0.05))
    dec = decompose(COMM, pos, np.zeros(3), 1.0, work=work, n_domains=n_domains, memory_cap=10.0)
    assert np.all(np.diff(dec.domain) >= 0)  # contiguous on the curve
    assert dec.count.sum() == len(pos) and np.isclose(dec.work.sum(), work.sum())
    # per-domain work from the particles themselves equals the leaf sums, and is balanced to
    # within the largest leaf (at most 1/(8 n) of the total by construction)
    d = dec.domain_of_positions(pos)
    per = np.bincount(d, weights=work, minlength=n_domains)
    np.testing.assert_allclose(per, dec.work_per_domain())
    assert dec.imbalance() < 1.0 + 2 * n_domains * dec.work.max() / work.sum()
    assert dec.imbalance() < 1.3


def test_memory_cap_overrides_work_balance():
    pos = _clustered()
    work = np.where(pos[:, 0] < 0.5, 100.0, 1.0)  # work concentrated in half the box
    free = decompose(COMM, pos, np.zeros(3), 1.0, work=work, n_domains=4, memory_cap=100.0)
    capped = decompose(COMM, pos, np.zeros(3), 1.0, work=work, n_domains=4, memory_cap=1.3)
    mean = len(pos) / 4
    assert free.count_per_domain().max() > 1.3 * mean  # the work split alone breaks the cap
    assert capped.memory_cap_met and capped.count_per_domain().max() <= 1.3 * mean
    assert capped.imbalance() > free.imbalance()  # work balance was traded for memory


def test_leaf_boxes_tile_the_cube_and_contain_their_particles():
    pos = _clustered(5000)
    dec = decompose(COMM, pos, np.zeros(3), 1.0, n_domains=5)
    corner, side = dec.leaf_boxes()
    assert np.isclose((side**3).sum(), 1.0)
    leaf = dec.leaf_of(morton_keys(pos, dec.lower, dec.size))
    assert np.all(pos >= corner[leaf]) and np.all(pos < corner[leaf] + side[leaf, None])


@pytest.mark.parametrize("box", [None, 1.0])
@pytest.mark.parametrize("per_particle,masked", [(False, False), (True, False), (True, True)])
def test_export_targets_against_brute_force(box, per_particle, masked):
    """Every (particle, domain) pair within the radius (scalar, or one per particle) of a cube of
    another domain (of the flagged cubes only, with a mask), each once."""
    pos = _clustered(4000, seed=5)
    dec = decompose(COMM, pos, np.zeros(3), 1.0, n_domains=4)
    own = dec.domain_of_positions(pos)
    corner, side = dec.leaf_boxes()
    rng = np.random.default_rng(7)
    leaves = rng.uniform(size=len(dec.domain)) < 0.5 if masked else None
    for rank in range(4):
        p = pos[own == rank]
        r = rng.uniform(0.005, 0.08, len(p)) if per_particle else 0.04
        idx, dom = export_targets(p, r, dec, rank, box, leaves=leaves)
        assert np.all(np.diff(dom * len(p) + idx) > 0)  # sorted by domain, then index; unique
        got = set(zip(idx.tolist(), dom.tolist()))
        d = np.abs(p[:, None, :] - (corner + 0.5 * side[:, None])[None])
        if box is not None:
            d = np.minimum(d, box - d)
        dist = np.linalg.norm(np.maximum(d - 0.5 * side[None, :, None], 0), axis=2)
        near = (dist < np.broadcast_to(r, len(p))[:, None]) & (dec.domain[None, :] != rank)
        if masked:
            near &= leaves[None, :]
        expect = {(i, int(dec.domain[l])) for i, l in zip(*np.nonzero(near))}
        assert got == expect and len(expect) > 0


def test_activity_work_shares_phase_seconds_by_activity():
    w = activity_work([3, 4, 4, 3], [0, 0, 1, 1], seconds_hydro=3.0, seconds_gravity=6.0)
    np.testing.assert_allclose(w.sum(), 9.0)
    np.testing.assert_allclose(w[:2], [2.0 + 2.0, 1.0 + 1.0])  # hydro 2:1, gravity 2:1:1:2
    assert load_imbalance([1, 1, 1]) == 1.0 and load_imbalance([3, 1]) == 1.5


def test_distributed_fof_one_rank_equals_serial():
    rng = np.random.default_rng(4)
    pos = np.concatenate([np.mod(c + rng.normal(0, 0.02, (150, 3)), 1.0)
                          for c in rng.uniform(0, 1, (8, 3))] + [rng.uniform(0, 1, (1500, 3))])
    ids = np.arange(len(pos), dtype=np.uint64)[::-1].copy()
    ser = friends_of_friends(pos, 1.0, min_members=20)
    cat, gid = distributed_fof(COMM, pos, ids, 1.0, min_members=20)
    assert len(cat) == len(ser) > 3
    np.testing.assert_array_equal(gid, ser.group_id)
    for a, b in zip(cat.members, ser.members):
        assert set(a.tolist()) == set(ids[b].tolist())


def test_alltoallv_one_rank_keeps_rows_and_rejects_bad_ranks():
    out = alltoallv(COMM, {"a": np.arange(6).reshape(3, 2)}, [0, 0, 0])
    np.testing.assert_array_equal(out["a"], np.arange(6).reshape(3, 2))
    with pytest.raises(ValueError, match="out of range"):
        alltoallv(COMM, {"a": np.arange(3)}, [0, 1, 0])


def test_engine_export_import_moves_every_array_and_module_field():
    from engine_helpers import engine, lattice, params

    pos = lattice(6, jitter=0.2, seed=1)
    p = params("density-entropy", "cubic", 32, time_end=0.2)
    rng = np.random.default_rng(1)
    a = engine(p, pos, vel=rng.normal(0, 0.05, pos.shape))
    a.declare_field("Tag", "test", 1)
    a.declare_field("Vec", "test", 3)
    for _ in range(3):
        a.step()
    a.field("Tag")[:] = np.asarray(a.ids, dtype=float) * 3
    a.field("Vec")[:] = np.asarray(a.ids, dtype=float)[:, None] * [1, 2, 3]
    before = a.get_state()
    half = np.flatnonzero(np.asarray(a.pos)[:, 0] < 0.5).astype(np.uint32)
    moved = a.export_particles(half)
    assert {"pos", "entropy", "Tag", "Vec", "ti_begin", "bin"} <= set(moved)
    a.remove_particles(half)
    assert a.n == len(pos) - len(half)
    a.import_particles(moved)
    a.after_migration()
    after = a.get_state()
    o1, o2 = np.argsort(before["ids"]), np.argsort(after["ids"])
    for k, v in before.items():
        if isinstance(v, np.ndarray) and v.shape[:1] == (len(pos),) and k not in ("tree_leaves",):
            np.testing.assert_array_equal(np.asarray(after[k])[o2], v[o1], err_msg=k)
    a.step()  # the rebuilt tree steps on
    bad = dict(moved)
    bad.pop("Tag")
    with pytest.raises(ValueError, match="'Tag' is missing"):
        a.import_particles(bad)


def test_partial_ghost_rows_carry_the_arrays_given_and_zeros():
    """The tree walk's ghosts of collisionless particles: only ids, pos, mass, type are sent; the
    other arrays of those rows are zero, and partial rows are refused outside ghosts or without
    the arrays the walk reads."""
    from engine_helpers import engine, lattice, params
    from pesph.parallel.step import LIGHT_GHOST_ARRAYS

    pos = lattice(4, jitter=0.1, seed=3)
    e = engine(params("density-entropy", "cubic", 32, limiter=False), pos,
               vel=np.full(pos.shape, 0.3))
    e.set_exchange(lambda eng, stage, value: value)
    light = e.export_particles(np.arange(3, dtype=np.uint32), list(LIGHT_GHOST_ARRAYS))
    assert set(light) == set(LIGHT_GHOST_ARRAYS)
    with pytest.raises(ValueError, match="partial rows only as ghosts"):
        e.import_particles(light, partial=True)
    with pytest.raises(ValueError, match="need 'mass'"):
        e.import_particles({k: v for k, v in light.items() if k != "mass"}, ghost=True,
                           partial=True)
    n = e.n
    e.import_particles(light, ghost=True, partial=True)
    assert e.n == n + 3
    np.testing.assert_array_equal(np.asarray(e.pos)[n:], np.asarray(e.pos)[:3])
    np.testing.assert_array_equal(np.asarray(e.mass)[n:], np.asarray(e.mass)[:3])
    assert np.all(np.asarray(e.vel)[n:] == 0.0) and np.all(np.asarray(e.vel)[:3] == 0.3)
    assert np.all(np.asarray(e.ghost)[n:] == 1) and np.all(np.asarray(e.active)[n:] == 0)


def test_migrate_one_rank_is_identity():
    from engine_helpers import engine, lattice, params

    e = engine(params("density-entropy", "cubic", 32), lattice(4))
    assert migrate(COMM, e, np.zeros(e.n)) == {"sent": 0, "received": 0}
    with pytest.raises(ValueError, match="destinations"):
        migrate(COMM, e, np.zeros(3))


def test_distributed_step_on_one_rank_matches_the_serial_step():
    from engine_helpers import engine, lattice, params
    from pesph.parallel.step import distribute

    pos = lattice(8, jitter=0.2, seed=2)
    u = np.where(np.linalg.norm(pos - 0.5, axis=1) < 0.15, 5.0, 0.01)
    a = engine(params("density-entropy", "cubic", 32, limiter=False), pos, u=u)
    b = engine(params("density-entropy", "cubic", 32, limiter=False), pos, u=u)
    ex = distribute(COMM, b, 1.0)
    assert b.distributed and ex.n_ghosts == 0
    for _ in range(8):
        a.step()
        b.step()
    assert b.n == a.n and not np.asarray(b.ghost).any()
    oa, ob = np.argsort(np.asarray(a.ids)), np.argsort(np.asarray(b.ids))
    np.testing.assert_array_equal(np.asarray(b.timebin)[ob], np.asarray(a.timebin)[oa])
    for name in ("pos", "vel", "entropy", "h"):
        x, y = np.asarray(getattr(a, name))[oa], np.asarray(getattr(b, name))[ob]
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-12 * np.abs(x).max(), err_msg=name)
    assert "exchange" in b.timings()


def test_distributed_step_refuses_gravity_without_the_treepm_cut():
    """Tree gravity with open boundaries has no cut-off radius for the halo of ghosts: refused
    (periodic TreePM crosses domains: tests/test_parallel_gravity.py)."""
    from engine_helpers import engine, lattice, params

    e = engine(params("density-entropy", "cubic", 32, periodic=False, limiter=False,
                      Gravity={"enabled": True}),
               lattice(4))
    with pytest.raises(ValueError, match="gravity crosses domains only as TreePM"):
        e.set_exchange(lambda eng, stage, value: value)
    with pytest.raises(RuntimeError, match="only used by a distributed step"):
        e.import_particles(e.export_particles(np.arange(2, dtype=np.uint32)), ghost=True)


def test_slab_fft_on_one_rank_is_scipy_rfftn():
    import scipy.fft

    from pesph.parallel.fft import SlabFFT

    rho = np.random.default_rng(3).normal(size=(12, 12, 12))
    fft = SlabFFT(COMM, 12)
    np.testing.assert_allclose(fft.forward(rho), scipy.fft.rfftn(rho), rtol=0, atol=1e-12)
    np.testing.assert_allclose(fft.inverse(fft.forward(rho)), rho, rtol=0, atol=1e-14)


def test_distributed_step_with_open_boundaries_on_one_rank():
    from engine_helpers import engine, lattice, params
    from pesph.parallel.step import distribute

    pos = lattice(6, jitter=0.2, seed=4)
    u = np.where(np.linalg.norm(pos - 0.5, axis=1) < 0.2, 2.0, 0.01)
    a = engine(params("density-entropy", "cubic", 32, periodic=False), pos, u=u)
    b = engine(params("density-entropy", "cubic", 32, periodic=False), pos, u=u)
    ex = distribute(COMM, b, None)
    assert np.all(ex.dec.lower < pos.min(axis=0)) and np.all(ex.dec.lower + ex.dec.size > pos.max(axis=0))
    for _ in range(4):
        a.step()
        b.step()
    oa, ob = np.argsort(np.asarray(a.ids)), np.argsort(np.asarray(b.ids))
    np.testing.assert_allclose(np.asarray(b.pos)[ob], np.asarray(a.pos)[oa], rtol=0, atol=1e-12)


def test_wake_between_steps_of_a_distributed_run_is_collective():
    from engine_helpers import engine, lattice, params
    from pesph.parallel.step import DomainStep, distribute

    e = engine(params("density-entropy", "cubic", 32, limiter=True), lattice(6, jitter=0.2))
    ex = distribute(COMM, e, 1.0)
    calls = []

    def recording(engine_, stage, value):
        calls.append(stage)
        return DomainStep.__call__(ex, engine_, stage, value)

    e.set_exchange(recording)
    e.step()
    assert {0, 1, 2, 3, 4, 5} <= set(calls)  # the step's exchange points, limiter included
    calls.clear()
    e.wake(np.arange(5, dtype=np.uint32))  # feedback: collective, with the step's exchanges
    assert {8, 1, 2, 3} <= set(calls)  # wake_sum, import_ghosts, check_ghosts, update_ghosts
    assert not np.asarray(e.ghost).any()  # the wake's ghosts are gone again
    e.step()
    assert calls
    e.set_exchange(None)


def test_run_driver_on_one_rank_without_mpi_matches_serial_and_restarts_from_its_set(tmp_path):
    """The distributed run driver on the one-rank stand-in (no MPI needed): the same snapshots as
    the serial driver to round-off, a restart set (one file + index) from which the run continues
    bit for bit, and a multi-rank-style merge of the set's states."""
    import json

    import h5py

    from frontend_helpers import blast_ic, params_file
    from pesph.driver import Simulation
    from pesph.parallel import restart as rset
    from pesph.parallel.run import DistributedSimulation, restart_set_exists

    blast_ic(tmp_path / "ic.hdf5", n_side=8)
    p = params_file(tmp_path, "ic.hdf5", TimeIntegration={"time_end": 0.03})
    Simulation(p, tmp_path / "serial").run()
    DistributedSimulation(p, tmp_path / "whole", comm=SerialComm()).run()
    stopped = DistributedSimulation(p, tmp_path / "part", comm=SerialComm())
    assert stopped.run(max_steps=4)["status"] == "interrupted"
    assert restart_set_exists(tmp_path / "part") and not restart_set_exists(tmp_path / "serial")
    index = json.loads((tmp_path / "part" / "restart" / "ranks" / "index.json").read_text())
    assert index["ranks"] == 1 and index["counts"] == [512] and index["meta"]["step"] == 4
    DistributedSimulation(None, tmp_path / "part", restart=True, comm=SerialComm()).run()

    def final(d):
        with h5py.File(sorted(d.glob("snapshot_*.hdf5"))[-1], "r") as f:
            o = np.argsort(f["PartType0/ParticleIDs"][()])
            return {k: f["PartType0"][k][()][o] for k in ("Coordinates", "Density", "Entropies")}

    ref, whole, part = final(tmp_path / "serial"), final(tmp_path / "whole"), final(tmp_path / "part")
    for k in ref:
        np.testing.assert_array_equal(whole[k], part[k])
        assert np.abs(whole[k] - ref[k]).max() <= 1e-9 * np.abs(ref[k]).max()
    # merging two files' states: arrays concatenated, counters of the first, the largest next_id
    from pesph.io import read_restart

    state = read_restart(rset.rank_file(tmp_path / "whole" / "restart" / "ranks", 0)).state
    half = {k: (v[:100] if isinstance(v, np.ndarray) and v.ndim and len(v) == 512 else v)
            for k, v in state.items()}
    half["n"] = 100
    merged = rset.merge_states([half, state])
    assert merged["n"] == 612 and len(merged["pos"]) == 612 and "tree_topology" not in merged
    assert len(merged["gacc"]) == 0  # arrays the run does not use stay empty
    empty = rset.merge_states([], template=state)
    assert empty["n"] == 0 and len(empty["pos"]) == 0
    assert rset.files_of_rank(2, 1, 3) == [1] and rset.files_of_rank(2, 2, 3) == [] \
        and rset.files_of_rank(5, 1, 2) == [3, 4]


def test_slab_pm_needs_two_mesh_planes_per_rank():
    """The slab PM's fd4 gradient reaches two planes into each neighbouring slab, so every rank
    needs two planes; otherwise the run falls back to the whole, summed mesh."""
    from pesph.parallel.pm_slabs import slabs_possible

    assert slabs_possible(16, 3) and slabs_possible(8, 4) and slabs_possible(64, 32)
    assert not slabs_possible(8, 5) and not slabs_possible(64, 33)


def test_slab_pm_by_default_once_the_whole_mesh_is_large():
    """Parallel.pm_mesh auto: the whole mesh (faster) while it takes at most 2 GiB per rank
    (~52 bytes a cell: 256^3 is 0.8 GiB), slabs beyond (512^3 would be 6.5 GiB per rank)."""
    from pesph.parallel.pm_slabs import slabs_wanted

    assert not slabs_wanted("auto", 256) and slabs_wanted("auto", 512)
    assert slabs_wanted("slabs", 16) and not slabs_wanted("whole", 1024)

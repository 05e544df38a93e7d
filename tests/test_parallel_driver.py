"""`mpiexec -n N pesph run`: the run driver with one domain per rank (pesph.parallel.run) against
the serial run, reproducibility, repartitioning, restart sets on other rank counts, and the
faults (too many ranks, a mismatched multi-file IC set, a rank that dies). Skipped without mpi4py
and mpiexec; each run is a small periodic Sedov blast (12^3 particles, 20-30 steps)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from frontend_helpers import params_file
from mpi_helpers import (SCRIPTS, mpi_env, mpiexec, needs_mpi, one_error_line, pesph,
                         read_snapshot, run_ok)
from pesph.io import write_ic

pytestmark = needs_mpi

N_SIDE = 12


def sedov_ic(path: Path, bulk: float = 8.0) -> Path:
    """A Sedov blast at the box centre (where the first Morton cuts meet) of a jittered lattice in
    a bulk flow that carries particles across the domain boundaries."""
    g = (np.arange(N_SIDE) + 0.5) / N_SIDE
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    rng = np.random.default_rng(3)
    pos = np.mod(pos + rng.normal(0.0, 0.05 / N_SIDE, pos.shape), 1.0)
    n = len(pos)
    u = np.full(n, 1e-3)
    hot = np.argsort(np.sum((pos - 0.5) ** 2, axis=1), kind="stable")[:8]
    u[hot] += 1.0 / (8.0 / n)
    vel = np.zeros_like(pos) + np.array([bulk, 0.3 * bulk, 0.0])
    write_ic(path, pos, vel, np.full(n, 1.0 / n), u, box_size=1.0, overwrite=True)
    return path


def sedov_params(tmp_path: Path, name: str = "params.yml", **sections) -> Path:
    if not (tmp_path / "ic.hdf5").exists():
        sedov_ic(tmp_path / "ic.hdf5")
    base = {"TimeIntegration": {"time_end": 0.012, "courant": 0.2},
            "Snapshots": {"delta_time": 0.006}, "Statistics": {"every_n_steps": 1}}
    for k, v in sections.items():
        base.setdefault(k, {}).update(v)
    return params_file(tmp_path, "ic.hdf5", name=name, **base)




def script(ranks: int, *args, timeout: float = 240.0) -> subprocess.CompletedProcess:
    cmd = [mpiexec(), "-n", str(ranks), sys.executable, str(SCRIPTS / "driver_steps.py"),
           *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=mpi_env())


def snapshot(directory: Path, index: int) -> dict:
    """Every gas dataset of snapshot `index` (one file or a multi-file set), in ID order."""
    return {k: v for (_, k), v in read_snapshot(directory, index).items()}


def statistics(directory: Path) -> np.ndarray:
    return np.genfromtxt(Path(directory) / "statistics.csv", delimiter=",", names=True)


def assert_identical(a: Path, b: Path, index: int) -> None:
    sa, sb = snapshot(a, index), snapshot(b, index)
    assert sa.keys() == sb.keys()
    for k in sa:
        np.testing.assert_array_equal(sa[k], sb[k], err_msg=k)


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """The Sedov case and its serial and 2-rank runs, shared by the tests of this module."""
    d = tmp_path_factory.mktemp("sedov")
    p = sedov_params(d)
    run_ok(None, "run", p, "-o", d / "serial")
    proc = run_ok(2, "run", p, "-o", d / "r2")
    assert "2 domains on the Morton curve" in proc.stderr
    return d


def test_sedov_on_2_and_3_ranks_agrees_with_serial_and_is_rank_count_independent(case, tmp_path):
    """The serial run and the runs on 2 and 3 ranks after the same steps: positions, velocities,
    entropies, H, densities and accelerations agree to 1e-9 of each field's largest value (the
    domains' tree is rebuilt every step, the serial one refreshed between rebuilds, so their sums
    differ at round-off, 1e-15-1e-14 here; a missing neighbour changes a density at 1e-2), the
    time-bins exactly; 2 and 3 ranks are bit-identical to each other (the neighbour sums run in
    Morton order over own particles and ghosts alike, whatever the domains); mass, momentum and
    energy are conserved as in the serial run."""
    tmp_path = case
    out = run_ok(3, "run", case / "params.yml", "-o", case / "r3")
    assert out.stdout.count("run complete") == 1  # rank 0 alone prints
    assert not [x for x in out.stderr.splitlines() if x.startswith("pesph[rank")]
    ref = snapshot(tmp_path / "serial", 2)
    for n in (2, 3):
        files = sorted((tmp_path / f"r{n}").glob("snapshot_0002.*.hdf5"))
        assert [f.name for f in files] == [f"snapshot_0002.{k}.hdf5" for k in range(n)]
        got = snapshot(tmp_path / f"r{n}", 2)
        np.testing.assert_array_equal(got["ParticleIDs"], ref["ParticleIDs"])
        np.testing.assert_array_equal(got["TimeBin"], ref["TimeBin"])
        for k in ("Coordinates", "Velocities", "Entropies", "SmoothingLength", "Density",
                  "Accelerations", "InternalEnergy"):
            scale = np.abs(ref[k]).max()
            assert np.abs(got[k] - ref[k]).max() <= 1e-9 * scale, k
        s, r = statistics(tmp_path / f"r{n}"), statistics(tmp_path / "serial")
        np.testing.assert_array_equal(s["step"], r["step"])
        # sums over 1728 particles in another order: round-off up to ~N eps
        np.testing.assert_allclose(s["mass"], r["mass"], rtol=1e-12)
        for c in ("px", "py", "pz"):  # momentum: zero to round-off, as in serial
            assert np.abs(s[c] - r[c]).max() < 1e-12 * np.abs(r["px"]).max() + 1e-14
        np.testing.assert_allclose(s["total"], r["total"], rtol=1e-12)
        np.testing.assert_allclose(s["rel_energy_error"], r["rel_energy_error"], atol=1e-12)
        timings = np.genfromtxt(tmp_path / f"r{n}" / "timings.csv", delimiter=",", names=True)
        assert (timings["comm_bytes"] > 0).all() and (timings["imbalance"] >= 1.0).all()
        summary = json.loads((tmp_path / f"r{n}" / "timings_summary.json").read_text())
        assert summary["ranks"] == n and len(summary["per_rank"]) == n
        assert summary["n_particles"] == N_SIDE**3
        assert sum(r["migrated_in_steps"] for r in summary["per_rank"]) > 0  # the flow crossed
    assert_identical(tmp_path / "r2", tmp_path / "r3", 2)


def test_same_rank_count_is_bit_for_bit_with_and_without_repartitioning(case, tmp_path):
    """Two runs on 2 ranks are bit-identical; so is a run on 3 ranks that repartitions by
    measured work every 2 steps (threshold 1: always), with a single-file snapshot."""
    q = sedov_params(case, "repartition.yml",
                     Parallel={"imbalance_threshold": 1.0, "check_every_n_steps": 2,
                               "num_files_per_snapshot": 1})
    run_ok(2, "run", case / "params.yml", "-o", tmp_path / "b")
    assert_identical(case / "r2", tmp_path / "b", 2)
    proc = run_ok(3, "run", q, "-o", tmp_path / "c")
    assert "repartitioned" in proc.stderr and "load imbalance" in proc.stderr
    assert (tmp_path / "c" / "snapshot_0002.hdf5").exists()
    summary = json.loads((tmp_path / "c" / "timings_summary.json").read_text())
    assert summary["repartitions"] >= 2
    assert_identical(case / "r2", tmp_path / "c", 2)


def test_restart_on_another_rank_count_continues_bit_for_bit(case, tmp_path):
    """A 2-rank run stopped after 6 steps (a restart set: one file per rank and an index)
    continued on 3 ranks, on 2, and on one rank without mpiexec, ends bit-identical to the run
    that was not stopped; a one-rank run's restart file continues on 2 ranks too."""
    import shutil

    p = case / "params.yml"
    proc = script(2, p, tmp_path / "stopped", 6)
    assert proc.returncode == 0 and "driver interrupted at step 6" in proc.stdout, proc.stderr
    index = json.loads((tmp_path / "stopped" / "restart" / "ranks" / "index.json").read_text())
    assert index["ranks"] == 2 and index["meta"]["step"] == 6
    assert sum(index["counts"]) == N_SIDE**3
    for ranks, name in ((3, "to3"), (2, "to2"), (None, "to1")):
        shutil.copytree(tmp_path / "stopped", tmp_path / name)
        proc = run_ok(ranks, "run", "-o", tmp_path / name, "--restart")
        assert "restarted from" in proc.stderr
        assert_identical(case / "r2", tmp_path / name, 2)
    serial = tmp_path / "serial"
    proc = subprocess.run([sys.executable, "-c", (
        "import sys; from pesph.driver import Simulation; "
        "s = Simulation(sys.argv[1], sys.argv[2]); s.run(max_steps=6)"), str(p), str(serial)],
        capture_output=True, text=True, env=mpi_env(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    run_ok(2, "run", "-o", serial, "--restart")
    assert (serial / "restart" / "ranks" / "index.json").exists()
    got, ref = snapshot(serial, 2), snapshot(case / "r2", 2)
    for k in ("Coordinates", "Density", "Entropies"):
        assert np.abs(got[k] - ref[k]).max() <= 1e-9 * np.abs(ref[k]).max(), k



def test_more_ranks_than_the_problem_can_use_is_refused(case, tmp_path):
    p = sedov_params(case, "many.yml", Kernel={"n_ngb": 1000})
    proc = pesph(2, "run", p, "-o", tmp_path / "out")
    line = one_error_line(proc)
    assert "1728 gas particles cannot be split over 2 MPI ranks" in line
    assert "use at most 1 ranks" in line and not (tmp_path / "out" / "statistics.csv").exists()


def test_gravity_with_open_boundaries_on_several_ranks_is_refused_with_one_line(case, tmp_path):
    """Gravity crosses domains only as TreePM (periodic); a tree force without the cut-off would
    need every domain's multipoles (tests/test_parallel_gravity.py runs TreePM)."""
    p = sedov_params(case, "gravity.yml", Gravity={"enabled": True, "softening_gas": 0.01},
                     InitialConditions={"periodic": False})
    line = one_error_line(pesph(2, "run", p, "-o", tmp_path / "out"))
    assert "gravity crosses domains only as TreePM in a periodic box" in line


def test_multi_file_ics_on_several_ranks_and_a_mismatched_set(case, tmp_path):
    """A 2-file IC set runs on 3 ranks as the single file does; a set whose second file belongs
    to another snapshot is refused in one line."""
    from pesph.io import read_ic
    from pesph.io.snapshot import write_snapshot

    sedov_ic(tmp_path / "ic.hdf5")
    data = read_ic(tmp_path / "ic.hdf5", periodic=True)
    n = len(data["pos"])
    half = n // 2
    total = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint64)
    for k, sl in enumerate((slice(0, half), slice(half, n))):
        parts = {"Coordinates": data["pos"][sl], "Velocities": data["vel"][sl],
                 "Masses": data["mass"][sl], "InternalEnergy": data["u"][sl],
                 "ParticleIDs": data["ids"][sl]}
        write_snapshot(tmp_path / f"set.{k}.hdf5", parts, {"BoxSize": 1.0, "NumFilesPerSnapshot": 2},
                       total_counts=total)
    p = sedov_params(tmp_path, "set.yml", InitialConditions={"file": "set.0.hdf5"})
    run_ok(3, "run", p, "-o", tmp_path / "set")
    assert_identical(case / "r2", tmp_path / "set", 2)
    # the second file of another 2-file snapshot: the totals differ
    other = {"Coordinates": data["pos"][:10], "Velocities": data["vel"][:10],
             "Masses": data["mass"][:10], "InternalEnergy": data["u"][:10],
             "ParticleIDs": data["ids"][:10]}
    write_snapshot(tmp_path / "set.1.hdf5", other, {"BoxSize": 1.0, "NumFilesPerSnapshot": 2},
                   total_counts=np.array([20, 0, 0, 0, 0, 0], dtype=np.uint64), overwrite=True)
    line = one_error_line(pesph(2, "run", p, "-o", tmp_path / "bad"))
    assert "set.1.hdf5: its header does not match" in line


@pytest.mark.parametrize("how", ["raise", "kill"])
def test_a_rank_that_dies_stops_every_rank_and_leaves_the_last_restart_set(case, tmp_path, how):
    """Rank 1 of 2 fails after step 5 (an exception, or SIGKILL): the run stops on every rank
    (no hang) with a message naming the rank; the restart set of step 4 or 5, written
    every step here, is complete and the run continues from it to the end."""
    p = sedov_params(case, f"dies-{how}.yml", Restarts={"every_wall_minutes": 1e-6})
    out = tmp_path / "out"
    proc = script(2, p, out, 0, "fail=1:5:" + how, timeout=120)
    assert proc.returncode != 0
    if how == "raise":
        assert "pesph: error: rank 1 of 2 failed: RuntimeError: injected failure at step 5" \
            in proc.stderr, proc.stderr
    else:  # the launcher names the dead process, rank 0's log says which rank it was
        import re

        pid = re.search(r"PID (\d+)", proc.stdout + proc.stderr)
        assert pid, proc.stdout + proc.stderr
        assert f"rank 1 pid {pid.group(1)} on" in proc.stderr, proc.stderr
    index = json.loads((out / "restart" / "ranks" / "index.json").read_text())
    assert index["meta"]["step"] in (4, 5)
    run_ok(2, "run", "-o", out, "--restart")
    assert_identical(case / "r2", out, 2)


def test_open_boundaries_with_repartitioning_agree_with_serial(tmp_path):
    """A blast without periodic boundaries (the domains tile a cube around the particles) on 2
    ranks, repartitioned every 2 steps, agrees with the serial run to 1e-9 of each field's
    largest value."""
    from frontend_helpers import blast_ic

    blast_ic(tmp_path / "ic.hdf5", n_side=8)
    p = params_file(tmp_path, "ic.hdf5", InitialConditions={"periodic": False},
                    TimeIntegration={"time_end": 0.02},
                    Parallel={"imbalance_threshold": 1.0, "check_every_n_steps": 2})
    run_ok(None, "run", p, "-o", tmp_path / "serial")
    proc = run_ok(2, "run", p, "-o", tmp_path / "r2")
    assert "repartitioned" in proc.stderr
    ref, got = snapshot(tmp_path / "serial", 2), snapshot(tmp_path / "r2", 2)
    for k in ("Coordinates", "Velocities", "Entropies", "Density", "Accelerations"):
        assert np.abs(got[k] - ref[k]).max() <= 1e-9 * np.abs(ref[k]).max(), k


def test_cooling_outside_comoving_runs_across_domains_agrees_with_serial(tmp_path):
    """A cooling blast (non-comoving: HM12 background at z = 0, primordial cooling; n_H ~ 0.03
    cm^-3, 8 particles at ~1e7 K in gas at ~1e4 K, so the blast radiates a good part of its energy
    within the run) in a bulk flow across the domain boundaries, on 2 ranks repartitioned every 3
    steps and on 3 ranks: the gas as the serial run's to 1e-9 of each field's largest value, and the
    energy bookkeeping (radiated energy, summed over the ranks, and the relative energy error) as
    the serial run's, row by row. The cooling module's mid-step state lives in module fields (they
    migrate with the particles) and the step's pending rates are kept by particle ID, since the
    ghosts leave the rows of a domain between the step hook and its end."""
    g = (np.arange(N_SIDE) + 0.5) / N_SIDE
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pos = np.mod(pos + np.random.default_rng(5).normal(0.0, 0.05 / N_SIDE, pos.shape), 1.0)
    n = len(pos)
    u = np.full(n, 210.0)  # (km/s)^2: ~1e4 K
    u[np.argsort(np.sum((pos - 0.5) ** 2, axis=1), kind="stable")[:8]] = 2.1e5  # ~1e7 K
    vel = np.zeros_like(pos) + np.array([40.0, 12.0, 0.0])  # km/s: ~0.5 kpc in the run
    write_ic(tmp_path / "ic.hdf5", pos, vel, np.full(n, 1e-4 / n), u, box_size=1.0,
             overwrite=True)
    p = params_file(tmp_path, "ic.hdf5", TimeIntegration={"time_end": 0.012, "courant": 0.2},
                    Snapshots={"delta_time": 0.006}, Statistics={"every_n_steps": 1},
                    Cooling={"enabled": True, "redshift": 0.0},
                    Parallel={"imbalance_threshold": 1.0, "check_every_n_steps": 3})
    run_ok(None, "run", p, "-o", tmp_path / "serial")
    r = statistics(tmp_path / "serial")
    assert r["radiated"][-1] > 0.1 * r["thermal"][0]  # the blast cooled
    ref = snapshot(tmp_path / "serial", 2)
    for ranks in (2, 3):
        proc = run_ok(ranks, "run", p, "-o", tmp_path / f"r{ranks}")
        assert ranks == 3 or "repartitioned" in proc.stderr
        got = snapshot(tmp_path / f"r{ranks}", 2)
        np.testing.assert_array_equal(got["ParticleIDs"], ref["ParticleIDs"])
        np.testing.assert_array_equal(got["TimeBin"], ref["TimeBin"])
        for k in ("Coordinates", "Velocities", "Entropies", "Density", "InternalEnergy"):
            assert np.abs(got[k] - ref[k]).max() <= 1e-9 * np.abs(ref[k]).max(), k
        s = statistics(tmp_path / f"r{ranks}")
        np.testing.assert_array_equal(s["step"], r["step"])
        np.testing.assert_allclose(s["radiated"], r["radiated"], rtol=1e-9,
                                   atol=1e-12 * np.abs(r["radiated"]).max())
        np.testing.assert_allclose(s["rel_energy_error"], r["rel_energy_error"], atol=1e-9)

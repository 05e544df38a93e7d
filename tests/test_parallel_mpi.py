"""pesph.parallel under mpiexec with 1-3 ranks (oversubscribed on CI's two cores): distributed FoF
identical to serial FoF, particle migration with module fields, multi-file snapshots read by yt and
pynbody, IC shares, `pesph run` under mpiexec (the driver's own tests: test_parallel_driver.py), the distributed hydro step with the limiter against
the serial engine, the slab FFT and the slab PM. Skipped without mpi4py and mpiexec."""

import pytest

from mpi_helpers import needs_mpi, run_mpi

pytestmark = needs_mpi


@pytest.mark.parametrize("ranks", [2, 3])  # one rank: tests/test_parallel.py, in process
def test_distributed_fof_identical_to_serial(ranks):
    assert "fof ok" in run_mpi(ranks, "fof_vs_serial.py")


@pytest.mark.parametrize("ranks,files", [(2, 2), (3, 3), (3, 2)])
def test_multi_file_snapshot_read_as_one_by_yt_and_pynbody(tmp_path, ranks, files):
    import warnings

    import numpy as np

    yt = pytest.importorskip("yt")
    pynbody = pytest.importorskip("pynbody")
    from pesph.config.sections import Units
    from pesph.parallel.snapshots import snapshot_files

    yt.set_log_level(40)
    base = tmp_path / "snapshot_0001.hdf5"
    run_mpi(ranks, "multifile_snapshot.py", base, files)
    paths = snapshot_files(base)
    assert [p.name for p in paths] == [f"snapshot_0001.{k}.hdf5" for k in range(files)]
    # the script's lattice: IDs 1..216, rank r holds ID % ranks == r, the last rank none
    ids = np.arange(1, 217)
    expect = np.sort(ids[(ids % ranks) != ranks - 1])
    ad = yt.load(str(paths[0])).all_data()
    np.testing.assert_array_equal(np.sort(ad["PartType0", "ParticleIDs"].d.astype(int)), expect)
    np.testing.assert_array_equal(np.sort(ad["PartType1", "ParticleIDs"].d.astype(int)), expect + 216)
    rho = ad["PartType0", "Density"].in_units("g/cm**3").d[np.argsort(ad["PartType0", "ParticleIDs"].d)]
    rng = np.random.default_rng(0)
    rng.uniform(50.0, 500.0, 216)
    rho_code = rng.uniform(1.0, 3.0, 216)[expect - 1]
    units = Units()
    np.testing.assert_allclose(rho, rho_code * units.UnitMass_in_g / units.UnitLength_in_cm**3,
                               rtol=1e-5)  # yt's kpc differs from pesph's by 2e-7
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = pynbody.load(str(tmp_path / "snapshot_0001"))  # the set, named without .K
        np.testing.assert_array_equal(np.sort(np.asarray(s.gas["iord"]).astype(int)), expect)
        assert len(s.dm) == len(expect)


def test_multi_file_snapshot_set_checked_on_reading(tmp_path):
    import shutil

    from pesph.errors import InputError
    from pesph.parallel.snapshots import snapshot_files

    run_mpi(2, "multifile_snapshot.py", tmp_path / "a_0000.hdf5", 2)
    run_mpi(3, "multifile_snapshot.py", tmp_path / "b_0000.hdf5", 3)
    shutil.copy(tmp_path / "b_0000.1.hdf5", tmp_path / "a_0000.1.hdf5")
    with pytest.raises(InputError, match="does not match"):
        snapshot_files(tmp_path / "a_0000.0.hdf5")
    (tmp_path / "b_0000.2.hdf5").unlink()
    with pytest.raises(InputError, match="missing file of the 3-file snapshot"):
        snapshot_files(tmp_path / "b_0000.hdf5")


@pytest.mark.parametrize("ranks", [2, 3])  # one rank: tests/test_parallel.py, in process
def test_migration_moves_every_array_and_module_field(ranks):
    assert "migrate ok" in run_mpi(ranks, "migrate_engine.py")


def _pesph_under_mpiexec(ranks, tmp_path, extra_env=None):
    import subprocess
    import sys

    from frontend_helpers import blast_ic, params_file
    from mpi_helpers import mpi_env, mpiexec

    blast_ic(tmp_path / "ic.hdf5", n_side=6)
    p = params_file(tmp_path, "ic.hdf5", TimeIntegration={"time_end": 0.002})
    env = mpi_env(**(extra_env or {}))
    cmd = [mpiexec(), "-n", str(ranks), sys.executable, "-m", "pesph.cli", "run", str(p),
           "-o", str(tmp_path / "out")]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)


def test_pesph_run_on_one_rank_under_mpiexec_runs_as_serial(tmp_path):
    proc = _pesph_under_mpiexec(1, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "run complete" in proc.stdout
    assert (tmp_path / "out" / "timings.csv").exists()


def test_pesph_run_on_several_ranks_without_mpi4py_stops_with_one_line(tmp_path):
    # N serial copies writing into one output directory must not start
    proc = _pesph_under_mpiexec(2, tmp_path, {"PESPH_NO_MPI": "1"})
    assert proc.returncode != 0 and "mpi4py is not installed" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "out").exists()


def test_pesph_run_on_two_ranks_runs_across_domains(tmp_path):
    proc = _pesph_under_mpiexec(2, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("run complete") == 1 and "2 domains on the Morton curve" in proc.stderr
    assert (tmp_path / "out" / "restart" / "ranks" / "index.json").exists()


@pytest.mark.parametrize("ranks", [1, 2, 3])
def test_ic_shares_of_single_and_multi_file_sets(tmp_path, ranks):
    import numpy as np

    from pesph.io import write_ic

    # a multi-file set written by 3 ranks (gas + dark matter, one empty file), read by `ranks`
    run_mpi(3, "multifile_snapshot.py", tmp_path / "set_0000.hdf5", 3)
    run_mpi(ranks, "ic_shares.py", tmp_path / "set_0000.0.hdf5", 1, tmp_path / "a.npy")
    got = np.load(tmp_path / "a.npy")
    ids = np.arange(1, 217)
    gas = np.sort(ids[(ids % 3) != 2])
    np.testing.assert_array_equal(got[:, 0], np.concatenate([gas, gas + 216]))
    np.testing.assert_array_equal(got[:, 1], np.repeat([0, 1], len(gas)))
    # a single file, and a duplicate ID reported on every rank
    rng = np.random.default_rng(1)
    pos = rng.uniform(0, 1, (50, 3))
    write_ic(tmp_path / "one.hdf5", pos, np.zeros_like(pos), np.ones(50), np.ones(50),
             box_size=1.0, ids=np.arange(50) + 7)
    run_mpi(ranks, "ic_shares.py", tmp_path / "one.hdf5", 0, tmp_path / "b.npy")
    got = np.load(tmp_path / "b.npy")
    np.testing.assert_array_equal(got[:, 0], np.arange(50) + 7)
    np.testing.assert_array_equal(got[:, 2:], pos)
    write_ic(tmp_path / "dup.hdf5", pos, np.zeros_like(pos), np.ones(50), np.ones(50),
             box_size=1.0, ids=np.arange(50) % 49)
    out = run_mpi(ranks, "ic_shares.py", tmp_path / "dup.hdf5", 0, tmp_path / "c.npy")
    # every rank raised the error (the ranks' lines may interleave)
    assert out.count("ParticleIDs are not unique (ID 0 appears more than once)") == ranks, out


def test_hydro_across_domains_agrees_with_serial(tmp_path):
    """A Sedov blast at the box centre (where the first Morton cuts meet) in a bulk flow that
    carries particles across domain boundaries, with the time-step limiter and its wake-ups:
    30 steps at 1, 2 and 3 ranks agree with the serial engine to 1e-9 of each field's largest
    value (checked in the script: round-off from the tree rebuilt every step; the time-bins, step
    starts and the number of wake-ups exactly), with migrations inside the step, and are
    bit-identical to each other. Twice, particles by the x = 0.5 cut are woken between steps
    (Engine.wake, the winds' feedback hook; collective across domains)."""
    import numpy as np

    results = []
    for ranks in (1, 2, 3):
        out = run_mpi(ranks, "hydro_vs_serial.py", "density-entropy", "cubic", 32, 30, 20,
                      tmp_path / f"r{ranks}.npz", "limiter", "wake")
        assert "hydro ok" in out and " 0 woken" not in out and " 0 fed back" not in out
        if ranks > 1:
            assert " 0 migrated" not in out  # particles did cross domain boundaries
        results.append(np.load(tmp_path / f"r{ranks}.npz"))
    for other in results[1:]:
        for k in results[0].files:
            np.testing.assert_array_equal(other[k], results[0][k], err_msg=k)


def test_pesph_across_three_domains_agrees_with_serial(tmp_path):
    """PESPH with feedback wake-ups: the pressure sums Y of the gas around a woken particle are
    recomputed by their owners, wherever they live."""
    out = run_mpi(3, "hydro_vs_serial.py", "pressure-entropy", "quintic", 64, 30, 20,
                  tmp_path / "p.npz", "limiter", "wake")
    assert "hydro ok" in out and " 0 woken" not in out and " 0 migrated" not in out
    assert " 0 fed back" not in out


@pytest.mark.parametrize("ranks,n", [(2, 16), (3, 17)])
def test_slab_fft_and_pm_potential_equal_the_serial_transform(ranks, n):
    assert "fft ok" in run_mpi(ranks, "slab_fft.py", n)


@pytest.mark.parametrize("ranks,n", [(2, 16), (3, 16), (4, 8)])
def test_slab_pm_accelerations_equal_the_serial_solver(ranks, n):
    """The long-range force on x-slabs (pesph.parallel.pm_slabs: particles to the owners of their
    CIC planes, slab FFT, fd4 with ghost planes, partial interpolations back) equals the serial
    PMSolver's on the whole mesh to 1e-12 of the largest (round-off: 1e-15 measured), for
    clustered particles shared at random, particles on slab edges and the periodic wrap, and
    slabs of two planes (8^3 on 4 ranks)."""
    assert "pm slabs ok" in run_mpi(ranks, "pm_slabs.py", n)

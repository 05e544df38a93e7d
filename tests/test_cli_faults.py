"""Bad inputs and faults: filesystem errors (unwritable paths, a file in the way, a full disk),
non-finite states, impossible neighbour numbers and thread counts. Each ends in a one-line error
(exit 2) that names what failed, keeps the last complete snapshot and a restart file, and leaves
no temporary files behind."""

import errno
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import pesph
from frontend_helpers import blast_ic, params_file
from pesph import cli
from pesph.driver import Simulation
from pesph.errors import ConfigError
from pesph.io import read_restart

pytest.importorskip("pesph._engine")

SRC = str(Path(pesph.__file__).resolve().parents[1])


def run_cli(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err):
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("pesph: t = ")]
    assert len(lines) >= 1, err
    errors = [ln for ln in lines if ln.startswith("pesph: error: ")]
    assert len(errors) == 1, err
    assert "Traceback" not in err
    return errors[0]


def temporaries(directory):
    return sorted(p.name for p in Path(directory).rglob(".*tmp-*"))


def small_run(tmp_path, **sections):
    blast_ic(tmp_path / "ic.hdf5", n_side=6)
    return params_file(tmp_path, "ic.hdf5", **sections)


# ----------------------------------------------------------------------------- command line
@pytest.mark.parametrize("threads", ["-1", "0"])
def test_threads_must_be_positive(tmp_path, capsys, threads):
    p = small_run(tmp_path)
    with pytest.raises(SystemExit) as exc:  # argparse's usage error: exit status 2
        run_cli(capsys, "run", str(p), "-o", str(tmp_path / "o"), "--threads", threads)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"'{threads}': the thread count must be >= 1" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("threads", [-1, 0])
def test_simulation_threads_must_be_positive(tmp_path, threads):
    p = small_run(tmp_path)
    with pytest.raises(ConfigError, match=f"--threads must be a positive integer, got {threads}"):
        Simulation(p, tmp_path / "o", threads=threads)
    assert not (tmp_path / "o").exists()


def test_neighbour_number_above_particle_number(tmp_path, capsys):
    blast_ic(tmp_path / "ic.hdf5", n_side=4)  # 64 particles
    p = params_file(tmp_path, "ic.hdf5", Kernel={"n_ngb": 100})
    code, _, err = run_cli(capsys, "run", str(p), "-o", str(tmp_path / "o"), "--threads", "1")
    assert code == 2
    assert (f"{p}: Kernel.n_ngb = 100 exceeds the number of gas particles in "
            f"{tmp_path / 'ic.hdf5'} (64)") in one_line_error(err)


def test_kernel_at_its_cap_is_warned_once_with_counts(tmp_path, caplog):
    from pesph.driver import Simulation

    blast_ic(tmp_path / "ic.hdf5", n_side=5)  # 125 particles: H cannot reach 120 neighbours
    p = params_file(tmp_path, "ic.hdf5", Kernel={"n_ngb": 120}, Statistics={"every_n_steps": 1})
    with caplog.at_level(logging.WARNING, logger="pesph"):
        Simulation(p, tmp_path / "o", threads=1).run(max_steps=3)
    warnings = [r.getMessage() for r in caplog.records if "at its cap" in r.getMessage()]
    assert len(warnings) == 1, warnings
    msg = warnings[0]
    assert "of 125 gas particles is at its cap, half the periodic box (0.4999)" in msg
    count = int(msg.split("the kernel support H of ")[1].split(" ")[0])
    assert 0 < count <= 125
    assert "instead of Kernel.n_ngb = 120" in msg


def test_coincident_particles_are_refused(tmp_path, capsys):
    from frontend_helpers import lattice
    from pesph.io import write_ic

    pos = lattice(4, 1.0)
    pos[10] = pos[3]
    write_ic(tmp_path / "ic.hdf5", pos, np.zeros_like(pos), 1.0 / 64, 1.0, box_size=1.0)
    p = params_file(tmp_path, "ic.hdf5")
    code, _, err = run_cli(capsys, "run", str(p), "-o", str(tmp_path / "o"))
    assert code == 2
    assert "gas particles ID 4 and ID 11 are at the same position" in one_line_error(err)


# ----------------------------------------------------------------------------- non-finite states
def test_non_finite_initial_state_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    """Coincident particles (let past the IC check) make the engine's initial forces NaN: the
    full scan before the first step names the particle and field; there is no good state to
    write as a restart file."""
    import pesph.driver as driver
    import pesph.io.ic as ic

    monkeypatch.setattr(ic, "_check_coincident", lambda *a: None)
    real_read = driver.read_ic

    def read_with_twins(*args, **kwargs):
        data = real_read(*args, **kwargs)
        data["pos"][20] = data["pos"][7]
        return data

    monkeypatch.setattr(driver, "read_ic", read_with_twins)
    p = small_run(tmp_path)
    code, _, err = run_cli(capsys, "run", str(p), "-o", str(tmp_path / "o"), "--threads", "1")
    assert code == 2
    line = one_line_error(err)
    assert ("non-finite vel (nan) of gas particle ID 8 in the state the run starts from (step 0) "
            "(t = 0); no restart file written") in line
    assert not (tmp_path / "o" / "restart" / "restart.hdf5").exists()
    assert not list((tmp_path / "o").glob("snapshot_*"))


def test_engine_scan_finds_the_first_non_finite_particle():
    """find_non_finite scans the last step's active particles (all=False) or every particle."""
    from frontend_helpers import lattice
    from pesph import _engine
    from pesph.config import config_from_dict, to_engine_params

    pos = lattice(5, 1.0)
    n = len(pos)
    cfg = config_from_dict({"Hydro": {"preset": "desph"}, "TimeIntegration": {"time_end": 1.0},
                            "InitialConditions": {"file": "x", "periodic": True, "box_size": 1.0}})
    eng = _engine.Engine(to_engine_params(cfg, [1.0] * 3), pos, np.zeros_like(pos),
                         np.full(n, 1.0 / n), np.full(n, 1.0), np.zeros(n),
                         np.arange(1, n + 1, dtype=np.uint64))
    assert eng.find_non_finite(True) is None
    eng.step()
    assert eng.find_non_finite() is None
    state = eng.get_state()
    k = int(np.flatnonzero(state["ids"] == 42)[0])
    state["entropy"][k] = np.inf
    bad = _engine.Engine.from_state(to_engine_params(cfg, [1.0] * 3), state).find_non_finite(True)
    assert bad == {"index": k, "id": 42, "type": 0, "field": "entropy", "value": float("inf")}


class _FailingEngine:
    """The real engine, except that its scan reports a bad particle after step ``bad_step``."""

    def __init__(self, engine, bad_step):
        object.__setattr__(self, "_e", engine)
        object.__setattr__(self, "_bad_step", bad_step)

    def __getattr__(self, name):
        return getattr(self._e, name)

    def find_non_finite(self, all=False):
        if self._e.step_count >= self._bad_step:
            return {"index": 0, "id": 17, "type": 0, "field": "u", "value": float("inf")}
        return self._e.find_non_finite(all)


@pytest.mark.parametrize("ratio,kept_step", [(0.0, 2), (float("inf"), 0)])
def test_restart_after_non_finite_state_is_the_last_kept_good_step(tmp_path, monkeypatch,
                                                                   ratio, kept_step):
    """The in-memory copy of the last good state is refreshed once stepping took KEEP_COST_RATIO
    times what a copy costs (0: after every step; inf: only the initial state is kept); the
    restart written at the failure is that state and continues the run."""
    from pesph.driver import Simulation
    from pesph.errors import NumericalError

    p = small_run(tmp_path, TimeIntegration={"time_end": 0.05})
    sim = Simulation(p, tmp_path / "o", threads=1)
    sim.KEEP_COST_RATIO = ratio
    build = sim._build_engine
    monkeypatch.setattr(sim, "_build_engine", lambda: _FailingEngine(build(), 3))
    with pytest.raises(NumericalError, match=r"non-finite u \(inf\) of gas particle ID 17 after "
                                             r"step 3 .*the last good state kept, step "
                                             rf"{kept_step} \(t = "):
        sim.run()
    meta = read_restart(tmp_path / "o" / "restart" / "restart.hdf5").meta
    assert meta["step"] == kept_step
    result = Simulation(None, tmp_path / "o", threads=1, restart=True).run()
    assert result["status"] == "completed" and result["time"] == pytest.approx(0.05)


def test_non_finite_state_without_a_kept_copy_leaves_the_restart_files(tmp_path, monkeypatch):
    """Restarts.keep_good_state: false keeps no copy of the state (memory); the failure names the
    option and writes nothing."""
    from pesph.driver import Simulation
    from pesph.errors import NumericalError

    p = small_run(tmp_path, TimeIntegration={"time_end": 0.05}, Restarts={"keep_good_state": False})
    sim = Simulation(p, tmp_path / "o", threads=1)
    build = sim._build_engine
    monkeypatch.setattr(sim, "_build_engine", lambda: _FailingEngine(build(), 3))
    with pytest.raises(NumericalError, match=r"ID 17 after step 3 .*Restarts.keep_good_state is "
                                             r"false"):
        sim.run()
    assert sim._good is None
    assert not (tmp_path / "o" / "restart" / "restart.hdf5").exists()


# ----------------------------------------------------------------------------- filesystem
def test_output_path_under_a_regular_file(tmp_path, capsys):
    p = small_run(tmp_path)
    (tmp_path / "afile").write_text("x")
    code, _, err = run_cli(capsys, "run", str(p), "-o", str(tmp_path / "afile" / "o"))
    assert code == 2
    assert (f"{tmp_path / 'afile' / 'o'}: cannot create the output directory: "
            f"{tmp_path / 'afile'} is a file, not a directory") in one_line_error(err)


def test_output_directory_not_writable(tmp_path, capsys, monkeypatch):
    p = small_run(tmp_path)
    out = tmp_path / "o"
    real = Path.write_text

    def denied(self, *args, **kwargs):
        if self.name == "used_parameters.yml":
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", denied)
    code, _, err = run_cli(capsys, "run", str(p), "-o", str(out))
    assert code == 2
    assert (f"{out / 'used_parameters.yml'}: could not write the parameter record: Permission "
            "denied") in one_line_error(err)


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores permission bits")
def test_output_directory_not_writable_for_real(tmp_path, capsys):
    p = small_run(tmp_path)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        code, _, err = run_cli(capsys, "run", str(p), "-o", str(locked / "o"))
    finally:
        locked.chmod(0o700)
    assert code == 2 and "Permission denied" in one_line_error(err)


def test_unwritable_snapshot_keeps_last_snapshot_and_writes_restart(tmp_path, capsys,
                                                                    monkeypatch):
    import pesph.driver as driver

    p = small_run(tmp_path, TimeIntegration={"time_end": 0.03})
    out = tmp_path / "o"
    real = driver.write_snapshot

    def second_fails(path, *args, **kwargs):
        if Path(path).name == "snapshot_0002.hdf5":
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(driver, "write_snapshot", second_fails)
    code, _, err = run_cli(capsys, "run", str(p), "-o", str(out), "--threads", "1")
    assert code == 2
    line = one_line_error(err)
    assert line == (f"pesph: error: {out / 'snapshot_0002.hdf5'}: could not write the snapshot: "
                    f"Permission denied; last complete snapshot {out / 'snapshot_0001.hdf5'}; "
                    f"restart file written to {out / 'restart' / 'restart.hdf5'} (continue "
                    "with --restart once the path is writable)")
    assert sorted(q.name for q in out.glob("snapshot_*")) == ["snapshot_0000.hdf5",
                                                              "snapshot_0001.hdf5"]
    monkeypatch.setattr(driver, "write_snapshot", real)
    code, _, err = run_cli(capsys, "-q", "run", "-o", str(out), "--restart", "--threads", "1")
    assert code == 0, err
    assert sorted(q.name for q in out.glob("snapshot_*")) == [f"snapshot_000{k}.hdf5"
                                                              for k in range(4)]


@pytest.mark.parametrize("restart_too", [False, True], ids=["snapshot", "snapshot-and-restart"])
def test_disk_full(tmp_path, capsys, monkeypatch, restart_too):
    """ENOSPC from the writer: half a file reaches the disk, then the error. The temporary file
    goes, the complete snapshots stay, and a restart file is written (or, when that fails too,
    the previous one is kept)."""
    import pesph.io.atomic as atomic

    p = small_run(tmp_path, TimeIntegration={"time_end": 0.03},
                  Restarts={"every_wall_minutes": 1e-9})  # a periodic restart after every step
    out = tmp_path / "o"
    real = atomic._write_chunk
    state = {"full": False}

    def writer(path, file, data):
        if Path(path).name.startswith(".snapshot_0002"):
            state["full"] = True
        if state["full"] and (restart_too or ".snapshot" in Path(path).name):
            file.write(bytes(data)[: len(bytes(data)) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, file, data)

    monkeypatch.setattr(atomic, "_write_chunk", writer)
    code, _, err = run_cli(capsys, "run", str(p), "-o", str(out), "--threads", "1")
    assert code == 2
    line = one_line_error(err)
    head = f"{out / 'snapshot_0002.hdf5'}: could not write the snapshot: No space left on device"
    last = f"last complete snapshot {out / 'snapshot_0001.hdf5'}"
    if restart_too:
        assert (f"{head}, nor the restart file (No space left on device); {last}; the previous "
                f"restart file {out / 'restart' / 'restart.hdf5'} is kept") in line
    else:
        assert f"{head}; {last}; restart file written to {out / 'restart' / 'restart.hdf5'}" in line
    assert temporaries(out) == []
    assert not (out / "restart" / "restart.hdf5.new").exists()
    for snap in out.glob("snapshot_*.hdf5"):
        with h5py.File(snap, "r") as f:
            assert len(f["PartType0/Density"]) == 216
    assert read_restart(out / "restart" / "restart.hdf5").meta["time"] < 0.03


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (Linux)")
def test_disk_full_for_real_leaves_hdf5_closed_and_no_file(tmp_path):
    """A real ENOSPC from the kernel (the temporary file is a link to /dev/full) in the middle of
    HDF5's writes: an ordinary OSError, nothing left on disk, and a clean interpreter exit (HDF5
    left holding a half-written file crashes at exit)."""
    code = f"""
import errno, os, numpy as np
from pathlib import Path
from pesph.io import write_snapshot
target = Path({str(tmp_path / "snap.hdf5")!r})
Path(target.parent, f".{{target.name}}.tmp-{{os.getpid()}}").symlink_to("/dev/full")
n = 50000
try:
    write_snapshot(target, {{"Coordinates": np.zeros((n, 3)), "Masses": np.ones(n),
                             "ParticleIDs": np.arange(n, dtype=np.uint64)}})
except OSError as exc:
    print("errno", exc.errno)
"""
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["errno", str(errno.ENOSPC)]
    assert list(tmp_path.iterdir()) == []


def _dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_temporary_files_are_removed_on_the_next_start(tmp_path, capsys, caplog):
    p = small_run(tmp_path, TimeIntegration={"time_end": 0.01})
    out = tmp_path / "o"
    code, _, err = run_cli(capsys, "-q", "run", str(p), "-o", str(out), "--threads", "1")
    assert code == 0, err
    # What a kill -9 in the middle of a snapshot write leaves behind; a live writer's file stays.
    stale = out / f".snapshot_0005.hdf5.tmp-{_dead_pid()}"
    live = out / f".snapshot_0006.hdf5.tmp-{os.getpid()}"
    stale.write_bytes(b"half a file")
    live.write_bytes(b"being written")
    with caplog.at_level(logging.INFO, logger="pesph"):
        code, _, err = run_cli(capsys, "run", str(p), "-o", str(out), "--restart", "--threads",
                               "1")
    assert code == 0, err
    assert not stale.exists() and live.exists()
    assert f"removed {stale} (left by an interrupted write)" in caplog.text


def test_killed_during_the_first_restart_write_gives_a_way_forward(tmp_path, capsys):
    p = small_run(tmp_path, TimeIntegration={"time_end": 0.01})
    out = tmp_path / "o"
    code, _, err = run_cli(capsys, "-q", "run", str(p), "-o", str(out), "--threads", "1")
    assert code == 0, err
    # As if killed while writing the first restart file: only its temporary file exists.
    for f in (out / "restart").iterdir():
        f.unlink()
    (out / "restart" / f".restart.hdf5.new.tmp-{_dead_pid()}").write_bytes(b"partial")
    code, _, err = run_cli(capsys, "run", str(p), "-o", str(out), "--restart")
    assert code == 2
    assert ("no readable restart file in" in one_line_error(err)
            and "start it again with --overwrite instead of --restart" in err)
    code, _, err = run_cli(capsys, "-q", "run", str(p), "-o", str(out), "--overwrite",
                           "--threads", "1")
    assert code == 0, err
    assert temporaries(out) == []


def test_restart_left_before_its_final_rename_is_used(tmp_path):
    from pesph.io import latest_restart, write_restart

    write_restart(tmp_path / "restart.hdf5", {"x": np.arange(3)}, "a: 1", {"step": 1})
    write_restart(tmp_path / "restart.hdf5", {"x": np.arange(4)}, "a: 1", {"step": 2})
    # Killed between the two renames: the complete newest file is still called .new.
    os.replace(tmp_path / "restart.hdf5", tmp_path / "restart.hdf5.new")
    assert latest_restart(tmp_path) == tmp_path / "restart.hdf5.new"
    assert read_restart(latest_restart(tmp_path)).meta["step"] == 2


def test_closed_stdout_still_writes_restart_and_reports_on_stderr(tmp_path):
    """``pesph run ... | tee log`` with tee killed by Ctrl-C: stdout is a closed pipe when the run
    prints its summary; the restart file is written and the interrupt message goes to stderr."""
    blast_ic(tmp_path / "ic.hdf5", n_side=8)
    p = params_file(tmp_path, "ic.hdf5", TimeIntegration={"time_end": 0.5, "courant": 0.01},
                    Snapshots={"delta_time": 0.25})
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-m", "pesph.cli", "run", str(p), "-o", str(tmp_path / "o"),
           "--threads", "1"]
    read_end, write_end = os.pipe()
    proc = subprocess.Popen(cmd, env=env, stdout=write_end, stderr=subprocess.PIPE, text=True)
    os.close(write_end)
    os.close(read_end)  # the reader is gone: any write to stdout now fails with EPIPE
    timings = tmp_path / "o" / "timings.csv"
    deadline = time.time() + 60
    while time.time() < deadline and (not timings.exists() or timings.stat().st_size < 200):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "BrokenPipeError" not in err
    assert "pesph: interrupted at t = " in err and "restart file written to" in err
    assert (tmp_path / "o" / "restart" / "restart.hdf5").exists()


def test_killed_run_continues_from_a_kept_good_state_newer_than_its_restart(tmp_path, caplog):
    """A run killed outright leaves restart/last_good.hdf5 (a complete, checked state) that may be
    newer than restart.hdf5; --restart continues from the newer one (starting would overwrite
    it), and the result is the run that was never stopped, bit for bit."""
    p = small_run(tmp_path, TimeIntegration={"time_end": 0.05})
    whole = Simulation(p, tmp_path / "whole", threads=1)
    whole.run()
    out = tmp_path / "o"
    Simulation(p, out, threads=1).run(max_steps=3)
    rdir = out / "restart"
    older = rdir / "older.hdf5"
    shutil.copyfile(rdir / "restart.hdf5", older)
    Simulation(None, out, threads=1, restart=True).run(max_steps=4)
    newest = read_restart(rdir / "restart.hdf5").meta["step"]
    assert newest > 3
    # As a SIGKILL leaves it: the newest state is only the kept good one.
    os.replace(rdir / "restart.hdf5", rdir / "last_good.hdf5")
    for f in rdir.glob("restart.hdf5*"):
        f.unlink()
    os.replace(older, rdir / "restart.hdf5")
    assert read_restart(rdir / "restart.hdf5").meta["step"] == 3
    with caplog.at_level(logging.INFO, logger="pesph"):
        sim = Simulation(None, out, threads=1, restart=True)
    assert f"last_good.hdf5 (step {newest}) is newer than" in caplog.text
    sim.run()
    for name in ("pos", "vel", "entropy", "h"):
        np.testing.assert_array_equal(getattr(sim.engine, name), getattr(whole.engine, name))
    assert sim.engine.step_count == whole.engine.step_count

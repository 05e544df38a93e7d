"""The pesph command line: exit codes, one-line errors, run/info, Ctrl-C, plugins."""

import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest

import pesph

from frontend_helpers import blast_ic, params_file
from pesph import cli

# Where the pesph under test lives (src/ in a developer tree, site-packages after `pip install .`),
# so that subprocesses import the same package.
SRC = str(Path(pesph.__file__).resolve().parents[1])


def run_cli(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("pesph: error: ")
    assert "Traceback" not in err
    return lines[0]


def test_config_error_exit_2(tmp_path, capsys):
    p = tmp_path / "p.yml"
    p.write_text("Kernel: {n_ngbs: 32}\n")
    code, out, err = run_cli(capsys, "run", str(p), "--output", str(tmp_path / "o"))
    assert code == 2
    line = one_line_error(err)
    assert line == f"pesph: error: {p}: Kernel.n_ngbs: unknown parameter; did you mean 'n_ngb'?"
    assert not (tmp_path / "o").exists()


def test_missing_parameter_file_and_bad_preset(tmp_path, capsys):
    code, _, err = run_cli(capsys, "run", str(tmp_path / "none.yml"))
    assert code == 2 and "none.yml: parameter file not found" in one_line_error(err)
    p = params_file(tmp_path, "ic.hdf5")
    code, _, err = run_cli(capsys, "run", str(p), "--preset", "desp", "-o", str(tmp_path / "o"))
    assert code == 2
    assert "Hydro.preset: unknown preset 'desp'; did you mean 'desph'?" in one_line_error(err)
    code, _, err = run_cli(capsys, "run")
    assert code == 2 and "a parameter file is required" in one_line_error(err)


def test_input_error_exit_2(tmp_path, capsys):
    pytest.importorskip("pesph._engine")
    p = params_file(tmp_path, "missing_ic.hdf5")
    code, _, err = run_cli(capsys, "run", str(p), "-o", str(tmp_path / "o"))
    assert code == 2
    assert "missing_ic.hdf5: initial-condition file not found" in one_line_error(err)


def test_output_exists_exit_2(tmp_path, capsys):
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "x").write_text("x")
    p = params_file(tmp_path, "ic.hdf5")
    code, _, err = run_cli(capsys, "run", str(p), "-o", str(tmp_path / "o"))
    assert code == 2 and "output directory is not empty" in one_line_error(err)


def test_info_errors_and_output(tmp_path, capsys):
    code, _, err = run_cli(capsys, "info", str(tmp_path / "nothing.hdf5"))
    assert code == 2 and "nothing.hdf5: input file not found" in one_line_error(err)
    (tmp_path / "junk.hdf5").write_text("junk")
    code, _, err = run_cli(capsys, "info", str(tmp_path / "junk.hdf5"))
    assert code == 2 and "not an HDF5 file" in one_line_error(err)
    blast_ic(tmp_path / "ic.hdf5", n_side=4)
    code, out, err = run_cli(capsys, "info", str(tmp_path / "ic.hdf5"))
    assert code == 0 and "initial conditions" in out and "PartType0 64" in out
    assert "InternalEnergy" in out and "(64,)" in out


def test_run_then_info_on_snapshot(tmp_path, capsys):
    pytest.importorskip("pesph._engine")
    blast_ic(tmp_path / "ic.hdf5", n_side=6)
    p = params_file(tmp_path, "ic.hdf5", TimeIntegration={"time_end": 0.01})
    out_dir = tmp_path / "o"
    code, out, err = run_cli(capsys, "-q", "run", str(p), "-o", str(out_dir), "--threads", "1",
                             "--preset", "pesph")
    assert code == 0, err
    assert "run complete at t = 0.01" in out and "phase" in out and "total" in out
    assert (out_dir / "used_parameters.yml").read_text().count("preset: pesph") == 1
    code, out, _ = run_cli(capsys, "info", str(out_dir / "snapshot_0001.hdf5"))
    assert code == 0 and "snapshot" in out.splitlines()[0]
    assert "scheme: pressure-entropy, quintic kernel with 32.0 neighbours, mm97 viscosity" in out
    # A second run into the same directory is refused, --overwrite allows it.
    code, _, err = run_cli(capsys, "-q", "run", str(p), "-o", str(out_dir))
    assert code == 2
    code, _, err = run_cli(capsys, "-q", "run", str(p), "-o", str(out_dir), "--overwrite")
    assert code == 0, err


def test_sigint_subprocess_writes_restart_and_restart_completes(tmp_path):
    pytest.importorskip("pesph._engine")
    blast_ic(tmp_path / "ic.hdf5", n_side=8)
    # Long enough that the run is still stepping when the signal arrives.
    p = params_file(tmp_path, "ic.hdf5", TimeIntegration={"time_end": 0.5, "courant": 0.01},
                    Snapshots={"delta_time": 0.25})
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-m", "pesph.cli", "run", str(p), "-o", str(tmp_path / "o"),
           "--threads", "1"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    timings = tmp_path / "o" / "timings.csv"
    deadline = time.time() + 60
    while time.time() < deadline and (not timings.exists() or timings.stat().st_size < 200):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert "pesph: interrupted at t = " in err and "restart file written to" in err
    assert f"continue with: pesph run {p} --output {tmp_path / 'o'} --restart" in err
    assert (tmp_path / "o" / "restart" / "restart.hdf5").exists()
    proc = subprocess.run(cmd + ["--restart"], env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "run complete at t = 0.5" in proc.stdout
    assert (tmp_path / "o" / "snapshot_0002.hdf5").exists()


def test_plugins_register_their_subcommands(monkeypatch, capsys):
    calls = []

    def register(subparsers):
        p = subparsers.add_parser("hello", help="test plugin")
        p.add_argument("--name", default="world")
        p.set_defaults(func=lambda args: calls.append(args.name) or 0)

    module = types.ModuleType("fake_pesph_plugin")
    module.register = register
    monkeypatch.setitem(sys.modules, "fake_pesph_plugin", module)
    monkeypatch.setattr(cli, "_PLUGIN_MODULES", ["fake_pesph_plugin"])
    code, _, _ = run_cli(capsys, "hello", "--name", "sph")
    assert code == 0 and calls == ["sph"]
    assert cli._PLUGIN_MODULES  # the real list is restored by monkeypatch


def test_a_plugin_that_fails_to_import_is_not_hidden(monkeypatch):
    """A subcommand module of the package that cannot be imported is a bug: it must surface, not
    silently remove the subcommand."""
    monkeypatch.setattr(cli, "_PLUGIN_MODULES", ["pesph.does_not_exist.cli"])
    with pytest.raises(ModuleNotFoundError):
        cli.build_parser()


def test_stdout_closed_by_the_reader_stops_quietly(tmp_path):
    """`pesph info FILE | head -1`: the reader leaves, pesph stops without a message (exit 141)."""
    ic = tmp_path / "ic.hdf5"
    blast_ic(ic, n_side=4)
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    # far more text than a pipe buffers (64 KiB), so pesph is still writing when the reader leaves
    proc = subprocess.Popen([sys.executable, "-m", "pesph.cli", "info"] + [str(ic)] * 400,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert err == "" and proc.returncode == cli.EXIT_BROKEN_PIPE


def test_no_command_prints_help(capsys):
    code, out, _ = run_cli(capsys)
    assert code == 2 and "run" in out and "info" in out


def test_console_entry_point_declared():
    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert 'pesph = "pesph.cli:main"' in text


def test_a_hydrodynamics_run_does_not_load_scipy(tmp_path):
    """`pesph run` of a problem without a PM or cosmology keeps SciPy out of the process: its
    integrate/fft/spatial submodules hold ~50 MB resident (docs/performance.md, "SciPy on
    demand"), 50 B/particle at 10^6. The packages that every run loads (pesph.cosmology for its
    PM module, pesph.ics for the CLI) export their names on first use."""
    blast_ic(tmp_path / "ic.hdf5", n_side=6)
    p = params_file(tmp_path, "ic.hdf5", TimeIntegration={"time_end": 0.002})
    code = ("import sys; from pesph.cli import main; "
            f"rc = main(['-q', 'run', {str(p)!r}, '-o', {str(tmp_path / 'out')!r}]); "
            "loaded = sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'); "
            "print('scipy modules:', loaded); sys.exit(rc or (1 if loaded else 0))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": SRC}, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-2000:]
    assert (tmp_path / "out" / "statistics.csv").exists()

"""Running a script under ``mpiexec -n N`` (oversubscribed on a small machine); the tests that
need it skip when mpi4py or an MPI launcher is missing (``pip install pesph[mpi]`` brings both)."""

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).parent / "mpi"


def package_root() -> str:
    """The directory holding the pesph package this test process imported (the source tree in
    development, site-packages after `pip install .`), so that the ranks import the same one."""
    import pesph

    return str(Path(pesph.__file__).resolve().parents[1])


def mpi_env(**extra) -> dict:
    """The ranks' environment: one OpenMP thread each and this process's pesph first on the path."""
    return dict(os.environ, OMP_NUM_THREADS="1", **extra,
                PYTHONPATH=os.pathsep.join([package_root(), os.environ.get("PYTHONPATH", "")]))


def mpiexec() -> str | None:
    here = Path(sys.executable).parent
    return shutil.which("mpiexec", path=f"{here}{os.pathsep}{os.environ.get('PATH', '')}")


needs_mpi = pytest.mark.skipif(importlib.util.find_spec("mpi4py") is None or mpiexec() is None,
                               reason="needs mpi4py and mpiexec (pip install pesph[mpi])")


def run_mpi(n: int, script: str, *args, timeout: float = 240.0) -> str:
    """Run tests/mpi/<script> on n ranks with one OpenMP thread each; returns its stdout and
    fails the test with the ranks' output if any rank fails."""
    launcher = mpiexec()
    version = subprocess.run([launcher, "--version"], capture_output=True, text=True).stdout
    extra = ["--oversubscribe"] if "Open MPI" in version or "OpenRTE" in version else []
    env = mpi_env()
    cmd = [launcher, *extra, "-n", str(n), sys.executable, str(SCRIPTS / script), *map(str, args)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    if proc.returncode != 0:
        pytest.fail(f"{' '.join(cmd)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}")
    return proc.stdout


def pesph(ranks: int | None, *args, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """`pesph ARGS` on `ranks` MPI ranks (None: without mpiexec), one OpenMP thread each."""
    cmd = [sys.executable, "-m", "pesph.cli", *map(str, args)]
    if ranks is not None:
        cmd = [mpiexec(), "-n", str(ranks), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=mpi_env())


def run_ok(ranks: int | None, *args) -> subprocess.CompletedProcess:
    proc = pesph(ranks, *args)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def one_error_line(proc) -> str:
    """The run failed with exactly one error line (rank 0's) and no traceback."""
    lines = [x for x in proc.stderr.splitlines() if x.startswith("pesph: error")]
    assert proc.returncode != 0 and len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def read_snapshot(directory, index: int, types=("PartType0",)) -> dict:
    """Every dataset of the particle types ``types`` in snapshot ``index`` of ``directory`` (one
    file or a multi-file set), each type in ID order, keyed by (type, dataset)."""
    import h5py
    import numpy as np

    files = sorted(Path(directory).glob(f"snapshot_{index:04d}*.hdf5"))
    assert files, f"no snapshot {index} in {directory}"
    parts: dict = {}
    for path in files:
        with h5py.File(path, "r") as f:
            for pt in types:
                if pt in f:
                    # every name (aliases of one dataset included), in subgroups too
                    # (ElementAbundance/...)
                    todo = [(k, f[pt][k]) for k in f[pt]]
                    while todo:
                        name, obj = todo.pop()
                        if isinstance(obj, h5py.Group):
                            todo += [(f"{name}/{k}", obj[k]) for k in obj]
                        else:
                            parts.setdefault((pt, name), []).append(obj[()])
    out = {k: np.concatenate(v) for k, v in parts.items()}
    res = {}
    for pt in types:
        if (pt, "ParticleIDs") in out:
            order = np.argsort(out[(pt, "ParticleIDs")])
            res.update({k: v[order] for k, v in out.items() if k[0] == pt})
    return res

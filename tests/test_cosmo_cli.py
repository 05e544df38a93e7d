"""End-to-end tests of ``pesph ic cosmo`` and ``pesph analyse``."""

import json
import os
import subprocess
import sys

import h5py
import numpy as np

from pesph.cosmology.cli import main


def test_ic_then_analyse(tmp_path):
    out = tmp_path / "ics.hdf5"
    assert main(["ic", "cosmo", "--box", "20", "--n", "16", "--z-start", "50", "--gas",
                 "--seed", "3", "--power-model", "eh98", "--output", str(out)]) == 0
    with h5py.File(out, "r") as f:
        assert f["Header"].attrs["Redshift"] == 50.0
        assert f["PartType1/Coordinates"].shape == (16**3, 3)
        assert f["PartType0/InternalEnergy"].shape == (16**3,)
        assert f["Header"].attrs["BoxSize"] == 20000.0
    assert main(["ic", "cosmo", "--box", "20", "--n", "16", "--output", str(out)]) == 2  # exists
    for what in ("power", "fof"):
        prefix = tmp_path / what
        assert main(["analyse", what, str(out), "--output", str(prefix), "--n-mesh", "32",
                     "--no-shot-noise", "--power-model", "eh98"]) == 0
        data = json.loads((tmp_path / f"{what}.json").read_text())
        assert (tmp_path / f"{what}.png").stat().st_size > 0
    data = json.loads((tmp_path / "power.json").read_text())
    k, p, lin = map(np.array, (data["k_h_mpc"], data["power_mpc3_h3"], data["linear_theory"]))
    low = k < 0.5 * np.pi * 16 / 20 / 2
    # one 16^3 realisation, few modes per bin: only a sanity bound (the estimator itself is
    # tested in test_analysis_power_spectrum.py and test_cosmo_ics.py)
    assert np.all(np.abs(p[low] / lin[low] - 1) < 1.0)


def test_module_entry_point(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pesph.cosmology.cli", "ic", "cosmo", "--box", "10",
                        "--n", "8", "--power-model", "eh98", "--output", str(tmp_path / "a.hdf5")],
                       capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)})
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "a.hdf5").exists()


def test_ic_into_a_new_directory_and_an_unwritable_one(tmp_path, capsys):
    """The command the example parameter files give (`--output runs/ics/...`) creates the
    missing directories; a path under a regular file is a one-line error, and nothing is left."""
    out = tmp_path / "runs" / "ics" / "box.hdf5"
    assert main(["ic", "cosmo", "--box", "10", "--n", "4", "--power-model", "eh98",
                 "--output", str(out)]) == 0
    assert out.exists() and not list(out.parent.glob(".*tmp*"))
    (tmp_path / "afile").write_text("x")
    bad = tmp_path / "afile" / "box.hdf5"
    capsys.readouterr()
    assert main(["ic", "cosmo", "--box", "10", "--n", "4", "--power-model", "eh98",
                 "--output", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pesph: error: ic cosmo: {bad}: cannot write the initial conditions")
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1

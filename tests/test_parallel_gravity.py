"""TreePM gravity, comoving cooling, star formation, enrichment and winds across domains (docs/mpi.md, "Gravity"): `mpiexec -n N
pesph run` of a 2 x 8^3 comoving box (gas and dark matter, z = 49 to 19, adiabatic or cooling)
against the serial run, and a restart set continued on other rank counts (cooling outside
comoving runs across domains: tests/test_parallel_driver.py).

With every tree node opened (Gravity.err_tol_force_acc = 1e-12, opening_angle = 0.01) the short-
range force is the pair sum within r_cut, whatever the tree: the runs then agree with the serial
run to round-off (the PM mesh is summed over the ranks in another order; the neighbour sums run
over another tree), and a particle missing from a domain's halo changes its neighbours' forces at
~1e-3 of the largest. Bound: 1e-9 of each field's largest value, as for hydrodynamics
(tests/test_parallel_driver.py). Skipped without mpi4py and mpiexec."""

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from mpi_helpers import (SCRIPTS, mpi_env, mpiexec, needs_mpi, one_error_line, pesph,
                         read_snapshot, run_ok)

pytestmark = needs_mpi

EXACT = {"err_tol_force_acc": 1.0e-12, "opening_angle": 0.01}




def box_params(d: Path, name: str, gravity=None, **sections) -> Path:
    params = {"InitialConditions": {"file": "ics.hdf5", "periodic": True},
              "Hydro": {"preset": "desph"},
              "TimeIntegration": {"time_end": 0.05},
              "Gravity": {"enabled": True, "softening_gas": 20.0, "softening_dm": 20.0,
                          **(gravity or {})},
              "Cosmology": {"enabled": True, "Omega_m": 0.3, "Omega_L": 0.7, "Omega_b": 0.045,
                            "h": 0.7},
              "Snapshots": {"redshifts": [29.0, 19.0]},
              "Statistics": {"every_n_steps": 1},
              "Restarts": {"every_wall_minutes": 0},
              "Parallel": {"pm_mesh": "slabs"}}  # (auto would keep the whole 16^3 mesh)
    for k, v in sections.items():
        params.setdefault(k, {}).update(v)
    path = d / name
    path.write_text(yaml.safe_dump(params))
    return path


def snapshot(directory: Path, index: int) -> dict:
    """Gas and dark matter of snapshot `index`, keyed by (type, dataset), in ID order."""
    return read_snapshot(directory, index, ("PartType0", "PartType1"))


def assert_close(ref_dir: Path, got_dir: Path, index: int = 1, bound: float = 1e-9) -> None:
    ref, got = snapshot(ref_dir, index), snapshot(got_dir, index)
    assert ref.keys() == got.keys()
    np.testing.assert_array_equal(ref[("PartType1", "ParticleIDs")],
                                  got[("PartType1", "ParticleIDs")])
    for k in [("PartType0", f) for f in ("Coordinates", "Velocities", "Entropies", "Density",
                                         "Accelerations", "SmoothingLength")] + \
            [("PartType1", f) for f in ("Coordinates", "Velocities")]:
        scale = np.abs(ref[k]).max()
        assert np.abs(got[k] - ref[k]).max() <= bound * scale, k


def stop_on_2_continue_on_3(params: Path, d: Path, step: int) -> None:
    """Run `params` on 2 ranks into d/stopped, interrupted after `step` steps (its restart set
    written), then continue a copy of it, d/to3, on 3 ranks to the end."""
    import shutil

    cmd = [mpiexec(), "-n", "2", sys.executable, str(SCRIPTS / "driver_steps.py"), str(params),
           str(d / "stopped"), str(step)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=mpi_env())
    assert proc.returncode == 0 and f"driver interrupted at step {step}" in proc.stdout, proc.stderr
    shutil.copytree(d / "stopped", d / "to3")
    run_ok(3, "run", "-o", d / "to3", "--restart")


def star_forming_box(d: Path, name: str, **sections) -> Path:
    """A box that forms stars by z ~ 16: 2 x 8^3 in 2 Mpc/h with sigma_8 = 3, z = 49 to 13.3
    (~220 steps), cooling, star formation and enrichment (accretion tracking off), plus
    `sections`; its IC file is written into d."""
    from pesph.cli import main

    assert main(["ic", "cosmo", "--box", "2", "--n", "8", "--gas", "--z-start", "49",
                 "--power-model", "eh98", "--sigma-8", "3", "--seed", "3",
                 "--output", str(d / "ics.hdf5")]) in (0, None)
    base = dict(TimeIntegration={"time_end": 0.07},
                Gravity={"softening_gas": 10.0, "softening_dm": 10.0},
                Snapshots={"redshifts": [19.0, 13.5]}, Cooling={"enabled": True},
                StarFormation={"enabled": True}, Enrichment={"enabled": True},
                Tracking={"accretion": False})
    return box_params(d, name, EXACT, **{**base, **sections})


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    """The IC file, and the serial and 2-rank runs with every tree node opened."""
    from pesph.cli import main

    d = tmp_path_factory.mktemp("cosmo")
    assert main(["ic", "cosmo", "--box", "4", "--n", "8", "--gas", "--z-start", "49",
                 "--power-model", "eh98", "--seed", "3", "--output", str(d / "ics.hdf5")]) in (0, None)
    p = box_params(d, "exact.yml", EXACT)
    run_ok(None, "run", p, "-o", d / "serial")
    proc = run_ok(2, "run", p, "-o", d / "r2")
    assert "2 domains on the Morton curve" in proc.stderr and "TreePM" in proc.stderr
    assert "TreePM mesh: 16^3 in x-slabs of 8-8 planes over 2 ranks" in proc.stderr
    return d


def test_treepm_on_2_and_3_ranks_agrees_with_serial(box, tmp_path):
    """Gas and dark matter after 64 steps (every particle active, 2 PM steps) on 2 ranks, and on
    3 ranks repartitioned every 4 steps, agree with the serial run to round-off; mass and
    momentum as the serial run's. The PM mesh is cut in x-slabs (pesph.parallel.pm_slabs); on 2
    ranks also whole on every rank, summed over the ranks (Parallel.pm_mesh: whole)."""
    q = box_params(box, "exact3.yml", EXACT,
                   Parallel={"imbalance_threshold": 1.0, "check_every_n_steps": 4})
    proc = run_ok(3, "run", q, "-o", tmp_path / "r3")
    assert "repartitioned" in proc.stderr and "x-slabs of 5-6 planes over 3 ranks" in proc.stderr
    w = box_params(box, "whole.yml", EXACT, Parallel={"pm_mesh": "whole"})
    proc = run_ok(2, "run", w, "-o", tmp_path / "whole")
    assert "x-slabs" not in proc.stderr
    for d in (box / "r2", tmp_path / "r3", tmp_path / "whole"):
        assert_close(box / "serial", d)
        ref = np.genfromtxt(box / "serial" / "statistics.csv", delimiter=",", names=True)
        got = np.genfromtxt(d / "statistics.csv", delimiter=",", names=True)
        assert len(ref) == len(got) == 65
        np.testing.assert_array_equal(ref["step"], got["step"])
        np.testing.assert_allclose(got["mass"], ref["mass"], rtol=1e-12)  # N eps: sum order
        np.testing.assert_allclose(got["kinetic"], ref["kinetic"], rtol=1e-9)
        p_scale = np.abs(ref["px"]).max() + np.abs(ref["kinetic"]).max() ** 0.5
        for c in ("px", "py", "pz"):
            assert np.abs(got[c] - ref[c]).max() <= 1e-9 * p_scale, c
    summary = json.loads((box / "r2" / "timings_summary.json").read_text())
    assert summary["ranks"] == 2


def test_treepm_restart_set_continues_on_other_rank_counts(box, tmp_path):
    """A 2-rank run stopped after 20 steps continues on 3 ranks and on one rank to the end of the
    uninterrupted run (round-off: the mesh sums over other rank counts)."""
    import shutil

    p = box / "exact.yml"
    cmd = [mpiexec(), "-n", "2", sys.executable, str(SCRIPTS / "driver_steps.py"), str(p),
           str(tmp_path / "stopped"), "20"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=mpi_env())
    assert proc.returncode == 0 and "driver interrupted at step 20" in proc.stdout, proc.stderr
    for ranks, name in ((3, "to3"), (None, "to1")):
        shutil.copytree(tmp_path / "stopped", tmp_path / name)
        proc = run_ok(ranks, "run", "-o", tmp_path / name, "--restart")
        assert "restarted from" in proc.stderr
        assert_close(box / "r2", tmp_path / name)


def test_treepm_with_a_hierarchy_of_time_steps(box, tmp_path):
    """Eight gas particles near the box centre made 10^9 times hotter: they and their neighbours
    (the limiter) take short steps while the rest waits, so most steps have few active particles
    and the gravity ghosts are those within r_cut of the cubes holding them. Against serial to
    round-off, as above."""
    import shutil

    ic = tmp_path / "ics.hdf5"
    shutil.copyfile(box / "ics.hdf5", ic)
    with h5py.File(ic, "r+") as f:
        g = f["PartType0"]
        pos = g["Coordinates"][()]
        box_size = float(np.atleast_1d(f["Header"].attrs["BoxSize"])[0])
        hot = np.argsort(np.sum((pos - 0.5 * box_size) ** 2, axis=1), kind="stable")[:8]
        u = g["InternalEnergy"][()]
        u[hot] *= 1e9
        g["InternalEnergy"][...] = u
    p = box_params(tmp_path, "hot.yml", EXACT, TimeIntegration={"time_end": 0.025})
    run_ok(None, "run", p, "-o", tmp_path / "serial")
    run_ok(2, "run", p, "-o", tmp_path / "r2")
    stats = np.genfromtxt(tmp_path / "serial" / "timings.csv", delimiter=",", names=True)
    n_gas_dm = 2 * 8**3
    assert np.count_nonzero(stats["n_active"] < n_gas_dm // 4) > len(stats) // 2
    assert_close(tmp_path / "serial", tmp_path / "r2", index=0)  # the final snapshot, z = 39


def test_treepm_with_a_domain_of_dark_matter_only(box, tmp_path):
    """The gas squeezed into x < L/4 while the dark matter fills the box: on 4 ranks the last
    domain of the Morton curve holds dark matter only (no SPH loop runs there; its particles
    still need the gas ghosts of the other domains for gravity, and send their own). Against
    serial to round-off."""
    import shutil

    ic = tmp_path / "ics.hdf5"
    shutil.copyfile(box / "ics.hdf5", ic)
    with h5py.File(ic, "r+") as f:
        pos = f["PartType0"]["Coordinates"][()]
        pos[:, 0] = 0.25 * pos[:, 0]
        f["PartType0"]["Coordinates"][...] = pos
    p = box_params(tmp_path, "squeezed.yml", EXACT, TimeIntegration={"time_end": 0.025})
    run_ok(None, "run", p, "-o", tmp_path / "serial")
    proc = run_ok(4, "run", p, "-o", tmp_path / "r4")
    assert "4 domains on the Morton curve" in proc.stderr
    gas_per_file = []
    for k in range(4):
        with h5py.File(tmp_path / "r4" / f"snapshot_0000.{k}.hdf5", "r") as f:
            gas_per_file.append(int(f["Header"].attrs["NumPart_ThisFile"][0]))
    assert 0 in gas_per_file, gas_per_file  # a domain of dark matter only
    assert_close(tmp_path / "serial", tmp_path / "r4", index=0)


def test_treepm_with_the_default_opening_criterion(box, tmp_path):
    """With GADGET's relative criterion (err_tol 0.005) the domains' trees differ from the serial
    tree, so the forces differ within the criterion's error; over the run the fields stay within
    1e-3 of the serial run's largest value (a lost PM contribution or a missing halo is 1e-2)."""
    p = box_params(box, "default.yml")
    run_ok(None, "run", p, "-o", tmp_path / "serial")
    run_ok(2, "run", p, "-o", tmp_path / "r2")
    assert_close(tmp_path / "serial", tmp_path / "r2", bound=1e-3)



def test_comoving_cooling_and_temperature_tracking_on_2_ranks_agree_with_serial(box, tmp_path):
    """Primordial cooling and photoheating (the engine's C++ module, HM12 background) and the
    maximum-temperature tracking, z = 49 to 9 (128 steps): gas and dark matter, the tracked
    maximum temperatures and the radiated energy (summed over the ranks) as the serial run's, to
    round-off."""
    p = box_params(box, "cooling.yml", EXACT, Cooling={"enabled": True},
                   TimeIntegration={"time_end": 0.1}, Snapshots={"redshifts": [19.0, 9.0]})
    run_ok(None, "run", p, "-o", tmp_path / "serial")
    run_ok(2, "run", p, "-o", tmp_path / "r2")
    assert_close(tmp_path / "serial", tmp_path / "r2")
    ref, got = snapshot(tmp_path / "serial", 1), snapshot(tmp_path / "r2", 1)
    for k in ("MaximumTemperature", "MaximumTemperatureTime", "Temperature"):
        r, g = ref[("PartType0", k)], got[("PartType0", k)]
        assert np.abs(g - r).max() <= 1e-9 * np.abs(r).max(), k
    a = np.genfromtxt(tmp_path / "serial" / "statistics.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "r2" / "statistics.csv", delimiter=",", names=True)
    assert a["radiated"][-1] != 0.0
    np.testing.assert_allclose(b["radiated"], a["radiated"], rtol=1e-9,
                               atol=1e-9 * np.abs(a["radiated"]).max())
    # Stopped after 100 steps on 2 ranks (after reionisation, the radiated energy a third of
    # its final value), continued on 3: the radiated energy, a per-rank sum in
    # each restart file, is summed over the files each rank reads, so the column goes on as the
    # run that was not stopped.
    stop_on_2_continue_on_3(p, tmp_path, 100)
    c = np.genfromtxt(tmp_path / "to3" / "statistics.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(c["step"], a["step"])
    np.testing.assert_allclose(c["radiated"], a["radiated"], rtol=1e-9,
                               atol=1e-9 * np.abs(a["radiated"]).max())
    assert_close(tmp_path / "serial", tmp_path / "to3")


def test_star_formation_and_enrichment_across_domains_and_on_another_rank_count(tmp_path):
    """Springel & Hernquist (2003) star formation, cooling and enrichment (SNII self-enrichment,
    star-particle returns to their nearest gas) in a box that forms stars by z ~ 16 (2 x 8^3 in
    2 Mpc/h, sigma_8 = 3): stopped on 2 ranks after the first stars (step 150 of ~220),
    continued on 3. The gas (abundances included), the star particles (positions, masses,
    formation times, abundances) and the stellar-mass, SFR and metal-mass columns are the serial
    run's to round-off: the draws hash (seed, ID, step), not the domain. Spawned IDs differ from
    the serial run's (per-rank streams) but are unique over the ranks, before and after the
    restart on 3."""
    p = star_forming_box(tmp_path, "sf.yml")
    run_ok(None, "run", p, "-o", tmp_path / "serial")
    stop_on_2_continue_on_3(p, tmp_path, 150)
    assert_close(tmp_path / "serial", tmp_path / "to3")
    types = ("PartType0", "PartType4")
    ref = read_snapshot(tmp_path / "serial", 2, types)
    got = read_snapshot(tmp_path / "to3", 2, types)
    metals = [f"ElementAbundance/{e}" for e in ("Hydrogen", "Helium", "Carbon", "Oxygen",
                                                "Silicon", "Iron")] + ["Metallicity"]
    for k in metals + ["Masses", "StarFormationRate"]:
        x, y = ref[("PartType0", k)], got[("PartType0", k)]
        assert np.abs(y - x).max() <= 1e-9 * np.abs(x).max(), k
    assert ref[("PartType0", "Metallicity")].max() > 0.0  # the gas was enriched
    n_stars = len(ref[("PartType4", "ParticleIDs")])
    assert n_stars >= 2
    ids = got[("PartType4", "ParticleIDs")]
    assert len(np.unique(ids)) == n_stars
    assert not np.isin(ids, got[("PartType0", "ParticleIDs")]).any()
    # the same stars, matched by formation time (the IDs differ by design)
    r = np.argsort(ref[("PartType4", "StellarFormationTime")])
    g = np.argsort(got[("PartType4", "StellarFormationTime")])
    for k in ["StellarFormationTime", "Masses", "InitialMass", "Coordinates",
              "BirthDensity"] + metals:
        x, y = ref[("PartType4", k)][r], got[("PartType4", k)][g]
        assert np.abs(y - x).max() <= 1e-9 * np.abs(x).max(), k
    a = np.genfromtxt(tmp_path / "serial" / "statistics.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "to3" / "statistics.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(b["step"], a["step"])
    for k in ("stellar_mass", "stellar_mass_formed", "sfr_total_msun_per_yr", "metal_mass",
              "metal_mass_stars"):
        np.testing.assert_allclose(b[k], a[k], rtol=1e-9, atol=1e-9 * np.abs(a[k]).max())


def test_ezw_winds_and_accretion_tracking_across_domains_agree_with_serial(tmp_path):
    """ezw winds (Huang et al. 2019 eqs. 24-26) with star formation, enrichment and the accretion
    tracking (H19 §5.3; in this small box galaxies from 8 gas masses up, FoF linking length 0.2
    of the mean dark-matter separation) on 2 ranks: the
    on-the-fly FoF galaxy masses over all ranks (pesph.parallel.fof.group_masses), the
    launches (hash draws of ID and step), the collective wake of the launched particles, and
    the same galaxy membership and accretion events as the serial run.
    The same particles are launched at the same times with the same galaxy masses and launched
    mass, and the gas agrees with the serial run to round-off (1e-9 of each field's largest
    value). The star returns must reach the gas at the serial point of the step, before the
    launches read the masses (a return applied after a kick mixes the kick into the star's
    ejecta: 1e-8 of the largest velocity)."""
    p = star_forming_box(tmp_path, "winds.yml", Winds={"model": "ezw", "linking_b": 0.2},
                         Tracking={"accretion": True, "min_galaxy_gas_masses": 8.0})
    run_ok(None, "run", p, "-o", tmp_path / "serial")
    run_ok(2, "run", p, "-o", tmp_path / "r2")
    ref = read_snapshot(tmp_path / "serial", 2)
    got = read_snapshot(tmp_path / "r2", 2)
    np.testing.assert_array_equal(got[("PartType0", "ParticleIDs")],
                                  ref[("PartType0", "ParticleIDs")])
    np.testing.assert_array_equal(got[("PartType0", "WindFlag")], ref[("PartType0", "WindFlag")])
    assert ref[("PartType0", "WindFlag")].sum() >= 3  # winds were launched
    for k in ("WindLaunchTime", "GalaxyMass"):
        x, y = ref[("PartType0", k)], got[("PartType0", k)]
        assert np.abs(y - x).max() <= 1e-12 * np.abs(x).max(), k
    for k in ("Coordinates", "Velocities", "Density", "Entropies", "Masses", "Metallicity",
              "DelayTime", "StarFormationRate"):
        x, y = ref[("PartType0", k)], got[("PartType0", k)]
        assert np.abs(y - x).max() <= 1e-9 * max(np.abs(x).max(), 1e-300), k
    a = np.genfromtxt(tmp_path / "serial" / "statistics.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "r2" / "statistics.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(b["wind_launches"], a["wind_launches"])
    for k in ("InGalaxy", "AccretionCount"):
        np.testing.assert_array_equal(got[("PartType0", k)], ref[("PartType0", k)], err_msg=k)
    assert ref[("PartType0", "InGalaxy")].sum() > 0 and ref[("PartType0", "AccretionCount")].sum() > 0
    x, y = ref[("PartType0", "AccretionTime")], got[("PartType0", "AccretionTime")]
    assert np.abs(y - x).max() <= 1e-12 * np.abs(x).max()
    np.testing.assert_allclose(b["wind_mass_launched"], a["wind_mass_launched"], rtol=1e-9)
    # one galaxy find per due step, shared by the winds and the tracking, as on one rank
    finds = json.loads((tmp_path / "serial" / "timings_summary.json").read_text())["galaxy_finds"]
    per_rank = json.loads((tmp_path / "r2" / "timings_summary.json").read_text())["per_rank"]
    assert finds > 0 and [r["galaxy_finds"] for r in per_rank] == [finds, finds]


@pytest.mark.parametrize("ranks", [2, 3])
def test_star_returns_reach_gas_on_other_ranks(ranks):
    """The enrichment returns of stars on and near domain boundaries and periodic faces go to
    their nearest gas over all ranks exactly as the serial transfer (tests/mpi/
    enrichment_vs_serial.py: masses, velocities, abundances to 1e-12; mass and momentum
    conserved), and part of them does cross ranks."""
    proc = subprocess.run([mpiexec(), "-n", str(ranks), sys.executable,
                           str(SCRIPTS / "enrichment_vs_serial.py"), "32"],
                          capture_output=True, text=True, timeout=300, env=mpi_env())
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = proc.stdout.strip().splitlines()[-1]
    assert "agree with serial" in line and int(line.split()[-1]) > 0, line


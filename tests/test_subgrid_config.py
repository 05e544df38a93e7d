"""Bad values in the StarFormation, Enrichment and Winds sections are one-line errors at load
time that name the key (pesph.config), through the Python API and `pesph run`."""

import pytest

from pesph import cli
from pesph.config import config_from_dict
from pesph.errors import ConfigError

BASE = {"TimeIntegration": {"time_end": 1.0}, "InitialConditions": {"file": "ic.hdf5"}}
SF = {"enabled": True}

# (sections, the key the message must name)
BAD = [
    # star formation: negative or zero time-scales, efficiencies and temperatures
    ({"StarFormation": {**SF, "t0_star_Gyr": -2.1}}, "StarFormation.t0_star_Gyr"),
    ({"StarFormation": {**SF, "beta": -0.1}}, "StarFormation.beta"),
    ({"StarFormation": {**SF, "beta": 1.0}}, "StarFormation.beta"),
    ({"StarFormation": {**SF, "A0": -1000}}, "StarFormation.A0"),
    ({"StarFormation": {**SF, "recycled_fraction": -0.18}}, "StarFormation.recycled_fraction"),
    ({"StarFormation": {**SF, "recycled_fraction": 1.0}}, "StarFormation.recycled_fraction"),
    ({"StarFormation": {**SF, "T_SN": 0.0}}, "StarFormation.T_SN"),
    ({"StarFormation": {**SF, "T_c": -10.0}}, "StarFormation.T_c"),
    ({"StarFormation": {**SF, "density_threshold_nH": -0.13}},
     "StarFormation.density_threshold_nH"),
    ({"StarFormation": {**SF, "overdensity_min": -1.0}}, "StarFormation.overdensity_min"),
    ({"StarFormation": {**SF, "generations": 0}}, "StarFormation.generations"),
    ({"StarFormation": {**SF, "t0_star_Gyr": float("inf")}}, "StarFormation.t0_star_Gyr"),
    ({"StarFormation": {**SF, "T_SN": ".inf"}}, "StarFormation.T_SN"),
    ({"StarFormation": {**SF, "A0": float("nan")}}, "StarFormation.A0"),
    # enrichment: unknown yield tables, negative rates and masses, nothing to do
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "snii_yields": "woosley95"}},
     "Enrichment.snii_yields"),
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "snia_yields": "nomoto84"}},
     "Enrichment.snia_yields"),
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "agb_yields": "marigo01"}},
     "Enrichment.agb_yields"),
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "snia_rate_A": -4.4e-14}},
     "Enrichment.snia_rate_A"),
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "snia_prompt_B": -1e-3}},
     "Enrichment.snia_prompt_B"),
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "snia_prompt_B": 1.0}},
     "Enrichment.snia_prompt_B"),
    ({"StarFormation": {**SF, "recycled_fraction": 0.0},
      "Enrichment": {"enabled": True}}, "Enrichment.snia_prompt_B"),
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "imf_min_mass": -0.1}},
     "Enrichment.imf_min_mass"),
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "imf_max_mass": 5.0}},
     "Enrichment.snii_min_mass"),
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "return_interval_Myr": -5.0}},
     "Enrichment.return_interval_Myr"),
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "initial_metallicity": 1.5}},
     "Enrichment.initial_metallicity"),
    ({"StarFormation": SF, "Enrichment": {"enabled": True, "snii": False, "snia": False,
                                          "agb": False}}, "Enrichment.enabled"),
    ({"Enrichment": {"enabled": True}}, "Enrichment.enabled"),
    # winds: zero or negative speeds and loadings, an unknown model, a percolating FoF
    ({"StarFormation": SF, "Winds": {"model": "constant", "v_wind_kms": 0.0}},
     "Winds.v_wind_kms"),
    ({"StarFormation": SF, "Winds": {"model": "constant", "v_wind_kms": -484.0}},
     "Winds.v_wind_kms"),
    ({"StarFormation": SF, "Winds": {"model": "constant", "eta": -2.0}}, "Winds.eta"),
    ({"StarFormation": SF, "Winds": {"model": "ezw", "sigma0_kms": 0.0}}, "Winds.sigma0_kms"),
    ({"StarFormation": SF, "Winds": {"model": "ezw", "sigma_break_kms": -75.0}},
     "Winds.sigma_break_kms"),
    ({"StarFormation": SF, "Winds": {"model": "ezw", "fL_sun_min": 0.5}}, "Winds.fL_sun_min"),
    ({"StarFormation": SF, "Winds": {"model": "ezw", "decouple_time_yr": 0.0}},
     "Winds.decouple_time_yr"),
    ({"StarFormation": SF, "Winds": {"model": "ezw", "recouple_density": 1.5}},
     "Winds.recouple_density"),
    ({"StarFormation": SF, "Winds": {"model": "ezw", "linking_b": 0.0}}, "Winds.linking_b"),
    ({"StarFormation": SF, "Winds": {"model": "ezw", "linking_b": 2.0}}, "Winds.linking_b"),
    ({"StarFormation": SF, "Winds": {"model": "ezw", "linking_length": -1.0}},
     "Winds.linking_length"),
    ({"StarFormation": SF, "Winds": {"model": "ezw", "fof_interval": -1}}, "Winds.fof_interval"),
    ({"StarFormation": SF, "Winds": {"model": "superwind"}}, "Winds.model"),
    ({"Winds": {"model": "ezw"}}, "Winds.model"),
    ({"Tracking": {"enabled": False, "accretion": True}}, "Tracking.accretion"),
    ({"Tracking": {"min_galaxy_gas_masses": -1}}, "Tracking.min_galaxy_gas_masses"),
]


@pytest.mark.parametrize("sections, key", BAD, ids=[f"{k}-{i}" for i, (_, k) in enumerate(BAD)])
def test_bad_subgrid_values_are_one_line_errors_naming_the_key(sections, key):
    with pytest.raises(ConfigError) as exc:
        config_from_dict({**BASE, **sections}, source="run.yml")
    msg = str(exc.value)
    assert msg.startswith(f"run.yml: {key}: ") and "\n" not in msg, msg


def test_the_paper_defaults_and_presets_load():
    from pesph.config.presets import RUN_PRESETS

    config_from_dict({**BASE, "StarFormation": SF, "Enrichment": {"enabled": True},
                      "Winds": {"model": "ezw"}})
    for name in RUN_PRESETS:
        config_from_dict({**BASE, "Run": {"preset": name}})


def test_pesph_run_reports_a_zero_wind_speed_in_one_line(tmp_path, capsys):
    p = tmp_path / "run.yml"
    p.write_text("TimeIntegration: {time_end: 1.0}\nInitialConditions: {file: ic.hdf5}\n"
                 "StarFormation: {enabled: true}\nWinds: {model: constant, v_wind_kms: 0}\n")
    code = cli.main(["run", str(p), "--output", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith(f"pesph: error: {p}: Winds.v_wind_kms: must be > 0")
    assert not (tmp_path / "out").exists()

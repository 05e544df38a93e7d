"""CoolingConfig validation: errors are ValueErrors with one-line messages naming the key."""

import pytest

from pesph.cooling import CoolingConfig, CoolingConfigError, CoolingModel


def test_defaults():
    c = CoolingConfig()
    assert c.uvb == "hm12" and c.metals == "none" and c.temperature_floor == 10.0
    assert CoolingConfig.from_dict(c.to_dict()) == c


@pytest.mark.parametrize("kw, key", [
    ({"uvb": "hm96"}, "uvb"),
    ({"metals": "wiersma"}, "metals"),
    ({"cie_table": "x"}, "cie_table"),
    ({"temperature_floor": 1.0}, "temperature_floor"),
    ({"temperature_floor": float("nan")}, "temperature_floor"),
    ({"uvb_above_zmax": "hold"}, "uvb_above_zmax"),
    ({"reionisation_redshift": -1.0}, "reionisation_redshift"),
    ({"cooling_timestep": 0.0}, "cooling_timestep"),
    ({"helium_mass_fraction": 0.7}, "helium_mass_fraction"),
    ({"metals": "wiersma09"}, "wiersma09_path"),
    ({"tables_path": 3}, "tables_path"),
])
def test_bad_values_name_the_key(kw, key):
    with pytest.raises(CoolingConfigError) as exc:
        CoolingConfig(**kw)
    msg = str(exc.value)
    assert msg.startswith(key + ":") and "\n" not in msg
    assert isinstance(exc.value, ValueError)


def test_unknown_key_suggests_closest():
    with pytest.raises(CoolingConfigError, match="temperature_flor: unknown.*temperature_floor"):
        CoolingConfig.from_dict({"temperature_flor": 100.0})


def test_alias_and_model_accepts_mapping():
    assert CoolingConfig(metals="photoionized").metals == "photoionised"
    m = CoolingModel({"uvb": "none"})
    assert m.config.uvb == "none"


def test_errors_subclass_project_hierarchy_when_present():
    try:
        from pesph.errors import ConfigError
    except ImportError:
        pytest.skip("pesph.errors not present")
    assert issubclass(CoolingConfigError, ConfigError)

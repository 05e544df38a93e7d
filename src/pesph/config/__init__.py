"""YAML parameter system: validated sections, presets and the engine translation.

Typical use::

    from pesph.config import load_config, to_yaml, to_engine_params
    config = load_config("params.yml")           # validated, preset and defaults applied
    open("used_parameters.yml", "w").write(to_yaml(config))
    params = to_engine_params(config)            # pesph._engine.EngineParams
"""

from pesph.config.engine_params import engine_param_values, to_engine_params
from pesph.config.fields import param
from pesph.config.loader import (Config, config_from_dict, load_config, read_yaml, replace,
                                 resolve, section_docs, to_yaml)
from pesph.config.presets import PRESETS
from pesph.config.sections import SECTIONS, register_section
from pesph.errors import ConfigError

__all__ = ["Config", "ConfigError", "PRESETS", "SECTIONS", "config_from_dict",
           "engine_param_values", "load_config", "param", "read_yaml", "register_section",
           "replace", "resolve", "section_docs", "to_engine_params", "to_yaml"]

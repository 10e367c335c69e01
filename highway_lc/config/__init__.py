"""The env's configuration: its schema, the reading of the YAML files that set it, and its validation.

- :mod:`~highway_lc.config.schema`: every key, its unit, default, range and meaning (:data:`ALL_KEYS`),
  :func:`default_config`
- :mod:`~highway_lc.config.loading`: the bounded reading of a user's YAML files, :func:`load_env_config`
- :mod:`~highway_lc.config.validation`: :func:`validate_config`, one line naming the first bad key or value

A backend's own keys and refusals need its env class: :mod:`highway_lc.envs.backend_config` checks them
(``validate_overrides``, ``backend_keys``).
"""

from __future__ import annotations

from highway_lc.config.loading import (
    CONFIGS_DIR,
    load_env_config,
    load_yaml,
    read_yaml_mapping,
    resolve_config_path,
    short_text,
    yaml_error_line,
)
from highway_lc.config.schema import (
    ALL_KEYS,
    HIGHWAY_ENV_KEYS,
    MAX_WEIGHT,
    SCENARIO_KEYS,
    STRESS_KEYS,
    Key,
    Number,
    active_stress_keys,
    config_table_markdown,
    default_config,
    plain_config,
    plain_value,
)
from highway_lc.config.validation import check_names, check_value, check_values, validate_config

__all__ = [
    "ALL_KEYS",
    "CONFIGS_DIR",
    "HIGHWAY_ENV_KEYS",
    "MAX_WEIGHT",
    "SCENARIO_KEYS",
    "STRESS_KEYS",
    "Key",
    "Number",
    "active_stress_keys",
    "check_names",
    "check_value",
    "check_values",
    "config_table_markdown",
    "default_config",
    "load_env_config",
    "load_yaml",
    "plain_config",
    "plain_value",
    "read_yaml_mapping",
    "resolve_config_path",
    "short_text",
    "validate_config",
    "yaml_error_line",
]

"""A backend's checks of a config beyond the schema: the keys its env class adds, and what it refuses.

They need the backends' env classes (imported from the registry's entry points, not their simulators),
so they live here, above :mod:`highway_lc.config`.
"""

from __future__ import annotations

from typing import Any

from highway_lc.config.schema import Key, default_config, plain_config
from highway_lc.config.validation import validate_config
from highway_lc.envs.registration import env_class_for


def backend_keys(backend: str = "highway-env") -> dict[str, Key]:
    """The keys a backend adds to the schema: its env class's ``EXTRA_CONFIG_KEYS``.

    :param backend: ``highway-env``, ``sumo`` or ``batched`` (imports the env's module, not SUMO)
    :raises ValueError: unknown backend
    """
    return dict(env_class_for(backend).EXTRA_CONFIG_KEYS)


def validate_overrides(overrides: Any, backend: str = "highway-env") -> dict:
    """Check config overrides as the backend's env would at ``gym.make``, without building one.

    :param overrides: the overrides (e.g. a ``--config`` file's mapping)
    :param backend: ``highway-env``, ``sumo`` or ``batched``
    :return: the overrides with numpy scalars as Python numbers
    :raises ValueError: unknown backend, not a mapping, or naming the first unknown key or invalid value
    """
    if not isinstance(overrides, dict):
        raise ValueError(f"config must be a dict, got {type(overrides).__name__}")
    env_class = env_class_for(backend)
    extra_keys = dict(env_class.EXTRA_CONFIG_KEYS)
    overrides = plain_config(overrides)
    merged = {**default_config(extra_keys), **overrides}
    validate_config(merged, extra_keys)
    env_class.check_backend_config(merged)  # e.g. the batched backend's unsupported keys
    return overrides

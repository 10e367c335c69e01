"""What the batched backend accepts: its config (the schema's, minus what the kernels do not implement), an
action array and a thread count, each checked with one error naming the problem."""

from __future__ import annotations

import numba
import numpy as np

from highway_lc import config as config_schema
from highway_lc.backends.batched.drivers import LEVEL_KEYS

#: Keys whose non-default values the kernels do not implement, with the reason.
UNSUPPORTED = {
    "show_trajectories": "the batched backend records no vehicle history",
    "neighbour_vehicles_connected_lanes": "the kernels implement the connected-lane neighbour search only",
    "traffic_politeness": "the kernels' MOBIL has no politeness term (highway-env's default 0, the nominal traffic's)",
}


def batched_config(config: dict | None) -> dict:
    """The full config of the batched backend: defaults merged with ``config``, validated.

    :raises ValueError: an unknown key, an invalid value, or a key the batched backend cannot honour
    """
    if config is not None and not isinstance(config, dict):
        raise ValueError(f"config must be a dict, got {type(config).__name__}")
    merged = {**config_schema.default_config(), **(config or {})}
    config_schema.validate_config(merged)
    check_supported(merged)
    return merged


def check_supported(config: dict) -> None:
    """Refuse the keys of a full config whose values the kernels do not implement.

    :raises ValueError: naming the key and why
    """
    for key, reason in UNSUPPORTED.items():
        if config[key] != config_schema.ALL_KEYS[key].default:
            raise ValueError(f"config key {key!r} = {config[key]!r} is not supported by the batched backend: {reason}")
    for key in config_schema.active_stress_keys(config):
        if key not in LEVEL_KEYS:  # (a stress key the kernels do not implement)
            raise ValueError(
                f"config key {key!r} = {config[key]!r} is not supported by the batched backend: its kernels run "
                f"the traffic perturbations {', '.join(LEVEL_KEYS)} only (the others need --backend highway-env)"
            )


def check_actions(actions, num_envs: int) -> np.ndarray:
    """``actions`` as an array of ``num_envs`` integers in 0..5.

    :raises ValueError: a bad action array
    """
    actions = np.asarray(actions)
    if actions.shape != (num_envs,) or not np.issubdtype(actions.dtype, np.integer):
        raise ValueError(
            f"actions must be {num_envs} integers in 0..5, got shape {actions.shape} dtype {actions.dtype}"
        )
    if actions.size and (actions.min() < 0 or actions.max() > 5):
        raise ValueError(f"actions must be integers in 0..5, got {actions.min()}..{actions.max()}")
    return actions


def check_num_threads(num_threads: int | None) -> int:
    """``num_threads`` checked against Numba's thread pool (None: the whole pool).

    :raises ValueError: not an integer in 1..``NUMBA_NUM_THREADS``
    """
    pool = numba.config.NUMBA_NUM_THREADS
    if num_threads is None:
        return pool
    if not isinstance(num_threads, (int, np.integer)) or isinstance(num_threads, bool) or not 1 <= num_threads <= pool:
        raise ValueError(f"num_threads must be an integer in 1..{pool} (NUMBA_NUM_THREADS), got {num_threads!r}")
    return int(num_threads)

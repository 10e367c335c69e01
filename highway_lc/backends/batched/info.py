"""The ``info`` of the batched envs, built from the batch's arrays: one column per key for every env.

Every env has every key at every step, the reset included, with one type each (gymnasium's
``VectorEnv._add_info`` fixes a key's dtype from the first env that has it): ``action`` is ``-1`` and
the reward terms are 0 at a reset, and with the shield ``info["shield"]`` is always there (``-1`` actions,
no intervention, no penalty at a reset). The keys and types are the highway-env backend's
(:meth:`~highway_lc.envs.env.ExitLaneChangeEnv._info`, :class:`~highway_lc.policies.shield.SafetyShield`).

:func:`info_columns` gives the columns, :func:`env_info` one env's ``info`` from them (Python scalars, as
a ``gym.Env`` returns them) and :func:`vector_info` the ``info`` a gymnasium ``VectorEnv`` returns
(``key`` and its mask ``_key``), equal to what ``_add_info`` builds env by env.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from highway_lc.backends.batched.simulation import REWARD_KEYS
from highway_lc.backends.batched.state import MODE_NAMES

if TYPE_CHECKING:
    from highway_lc.backends.batched.batch import BatchSimulator

_MODE_NAMES = np.array(MODE_NAMES, dtype=object)


def info_columns(sim: BatchSimulator) -> dict[str, Any]:
    """Every env's ``info`` as one array per key (nested dicts for ``rewards`` and ``shield``).

    :param sim: the batch, after a reset or a step
    """
    s, envs = sim.state, np.arange(sim.num_envs)
    q = s.ego_slot
    origin = s.origin_lane.astype(np.int64)
    columns: dict[str, Any] = {
        "speed": s.speed[envs, q].astype(np.float64),
        "crashed": s.crashed[envs, q].astype(np.bool_),
        "action": sim.info_actions.copy(),
        "rewards": {key: sim.rewards[:, k].copy() for k, key in enumerate(REWARD_KEYS)},
        "is_success": sim.success(),
        "distance_to_exit": (sim.geometry.x_exit - s.x[envs, q]).astype(np.float64),
        "lane_change_mode": _MODE_NAMES[s.mode.astype(np.int64)],
        "current_lane": origin,
        "target_lane": np.minimum(origin + 1, sim.geometry.target_lane).astype(np.int64),
        "completed_changes": s.completed_changes.astype(np.int64),
        "completed_aborts": s.completed_aborts.astype(np.int64),
        "vehicles_count": s.count.astype(np.int64),
        "traffic_collisions": s.traffic_collisions.astype(np.int64),
    }
    if sim.shield:
        intervened = sim.info_actions != sim.info_proposed
        columns["shield"] = {
            "intervened": intervened,
            "proposed_action": sim.info_proposed.copy(),
            "executed_action": sim.info_actions.copy(),
            "penalty": np.where(intervened, sim.shield_penalty, 0.0),
        }
    return columns


def env_info(columns: dict[str, Any], e: int) -> dict[str, Any]:
    """Env ``e``'s ``info`` (Python ``float``, ``int``, ``bool``, ``str``) from :func:`info_columns`.

    :param columns: the columns
    :param e: env number
    """
    return {key: env_info(value, e) if isinstance(value, dict) else _scalar(value[e]) for key, value in columns.items()}


def _scalar(value: Any) -> Any:
    """A NumPy scalar as the Python one (an object array's entry is one already)."""
    return value.item() if isinstance(value, np.generic) else value


def vector_info(columns: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """The ``info`` of a gymnasium ``VectorEnv`` whose envs ``mask`` have these columns' info.

    As ``VectorEnv._add_info`` builds it: each key with its own mask ``_key``; the entries of the other
    envs are 0 (``None`` in object arrays).

    :param columns: the columns (not modified)
    :param mask: the envs that have an info, boolean, one per env
    """
    infos: dict[str, Any] = {}
    for key, value in columns.items():
        if isinstance(value, dict):
            infos[key] = vector_info(value, mask)
        else:
            array = value.copy()
            array[~mask] = None if array.dtype == object else 0
            infos[key] = array
        infos[f"_{key}"] = mask.copy()
    return infos

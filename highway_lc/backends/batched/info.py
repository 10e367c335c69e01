"""The ``info`` of the batched envs, built from the batch's arrays: one column per key for every env.

Every env has every key at every step, the reset included, with one type each (gymnasium's
``VectorEnv._add_info`` fixes a key's dtype from the first env that has it): ``action`` is ``-1`` and
the reward terms are 0 at a reset, and with the shield ``info["shield"]`` is always there (``-1`` actions,
no intervention, no penalty at a reset). The keys and types are the highway-env backend's
(:meth:`~highway_lc.envs.env.ExitLaneChangeEnv._info`, :class:`~highway_lc.policies.shield.SafetyShield`).

:func:`info_columns` gives the columns, :func:`env_info` one env's ``info`` from them (Python scalars, as
a ``gym.Env`` returns them), :func:`env_infos` every env's (each column converted once: an SB3 step
builds one dict per env) and :func:`vector_info` the ``info`` a gymnasium ``VectorEnv`` returns
(``key`` and its mask ``_key``), equal to what ``_add_info`` builds env by env.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from highway_lc.backends.batched.simulation import REWARD_KEYS
from highway_lc.backends.batched.state import MODE_NAMES

_MODE_NAMES = np.array(MODE_NAMES, dtype=object)


def info_columns(sim: Any, envs: np.ndarray | None = None) -> dict[str, Any]:
    """The ``info`` of envs as one array per key (nested dicts for ``rewards`` and ``shield``).

    :param sim: the :class:`~highway_lc.backends.batched.batch.BatchSimulator`, after a reset or a step
    :param envs: env numbers (default: every env, in order)
    """
    s = sim.state
    envs = np.arange(sim.num_envs) if envs is None else np.asarray(envs, dtype=np.int64)
    q = s.ego_slot[envs]
    origin = s.origin_lane[envs]  # the state's arrays are float64 / int64 / bool: indexing copies them
    actions, proposed, rewards = sim.info_actions[envs], sim.info_proposed[envs], sim.rewards[envs].T
    columns: dict[str, Any] = {
        "speed": s.speed[envs, q],
        "crashed": s.crashed[envs, q],
        "ego_at_fault": ego_at_fault_column(sim, envs),
        "action": actions,
        "rewards": dict(zip(REWARD_KEYS, rewards, strict=True)),
        "is_success": sim.success(envs),
        "distance_to_exit": sim.geometry.x_exit - s.x[envs, q],
        "lane_change_mode": _MODE_NAMES[s.mode[envs]],
        "current_lane": origin,
        "target_lane": np.minimum(origin + 1, sim.geometry.target_lane),
        "completed_changes": s.completed_changes[envs],
        "completed_aborts": s.completed_aborts[envs],
        "vehicles_count": s.count[envs],
        "traffic_collisions": s.traffic_collisions[envs],
    }
    if sim.shield:
        intervened = actions != proposed
        columns["shield"] = {
            "intervened": intervened,
            "proposed_action": proposed,
            "executed_action": actions.copy(),
            "penalty": np.where(intervened, sim.shield_penalty, 0.0),
        }
    return columns


def ego_at_fault_column(sim: Any, envs: np.ndarray) -> np.ndarray:
    """``info["ego_at_fault"]`` of envs: here every collision of the ego, an upper bound of the rule's count.

    The responsibility rule (:mod:`highway_lc.envs.responsibility`) judges the state at the collision's
    simulation frame; the batch's frames run compiled and its state is read at the decision's end, when
    the crashed vehicles have slid on (seen: a follower that hit the ego 10 m ahead of it a second later,
    which the rule would read as the ego running into it). So the batch does not judge: a crashed ego is
    counted at fault, and ``ego_at_fault`` equals ``crashed`` (a crash ends the episode: on its last step).

    :param sim: the batch simulator
    :param envs: env numbers
    """
    s = sim.state
    return s.crashed[envs, s.ego_slot[envs]].copy()


def env_info(columns: dict[str, Any], e: int) -> dict[str, Any]:
    """Env ``e``'s ``info`` (Python ``float``, ``int``, ``bool``, ``str``) from :func:`info_columns`.

    :param columns: the columns
    :param e: the env's position in the columns
    """
    return {key: env_info(value, e) if isinstance(value, dict) else _scalar(value[e]) for key, value in columns.items()}


def env_infos(columns: dict[str, Any]) -> list[dict[str, Any]]:
    """Every env's ``info`` from :func:`info_columns`, as :func:`env_info` gives each (the same Python types).

    :param columns: the columns
    """
    # ``tolist`` makes a column's Python scalars in one call (``item`` entry by entry cost ~20x more), and each
    # env's dict is built from its row at once (``dict(zip(...))``), not key by key.
    return _rows({key: _rows(value) if isinstance(value, dict) else value for key, value in columns.items()})


def _rows(columns: dict[str, Any]) -> list[dict[str, Any]]:
    """One dict per env from columns (arrays, or lists of the nested dicts already made)."""
    keys = list(columns)
    lists = [value if isinstance(value, list) else value.tolist() for value in columns.values()]
    return [dict(zip(keys, row, strict=True)) for row in zip(*lists, strict=True)]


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

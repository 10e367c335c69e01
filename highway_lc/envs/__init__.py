"""The gymnasium environment of the exit lane change: :class:`ExitLaneChangeEnv`, its 6-action space
(:class:`LaneChangeAction`), its 21-feature observation (:class:`LaneChangeObservation`), the paper's
reward terms and the registration of the ids (``highway_lc:exit-lane-change-v0``, ...)."""

from __future__ import annotations

from highway_lc.envs.action import ACTIONS_COUNT, LaneChangeAction, describe_action, split_action
from highway_lc.envs.env import ExitLaneChangeEnv
from highway_lc.envs.observation import FEATURE_NAMES, OBSERVATION_SIZE, LaneChangeObservation
from highway_lc.envs.registration import BACKEND_IDS, ENV_IDS, env_id_for, register_envs
from highway_lc.envs.reward import JerkAccumulator, reward_components

__all__ = [
    "ACTIONS_COUNT",
    "BACKEND_IDS",
    "ENV_IDS",
    "FEATURE_NAMES",
    "OBSERVATION_SIZE",
    "ExitLaneChangeEnv",
    "JerkAccumulator",
    "LaneChangeAction",
    "LaneChangeObservation",
    "describe_action",
    "env_id_for",
    "register_envs",
    "reward_components",
    "split_action",
]

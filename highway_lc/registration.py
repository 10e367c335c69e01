"""Gymnasium registration of the package's environments (gymnasium 1.x has no plugin entry points)."""

from __future__ import annotations

import gymnasium as gym

#: Registered ids and the config overrides they stand for.
ENV_IDS: dict[str, dict] = {
    "exit-lane-change-v0": {},
    "exit-lane-change-light-v0": {"traffic_density": 10.0, "onramp_flow": 200.0},
}


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS`; calling it again does nothing."""
    for env_id, overrides in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="highway_lc.env:ExitLaneChangeEnv",
            kwargs={"config": dict(overrides)} if overrides else {},
        )

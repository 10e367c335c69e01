"""Gymnasium registration of the package's environments (gymnasium 1.x has no plugin entry points)."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

import gymnasium as gym

if TYPE_CHECKING:
    from highway_lc.envs.env import ExitLaneChangeEnv

#: Registered ids and the config overrides they stand for.
ENV_IDS: dict[str, dict] = {
    "exit-lane-change-v0": {},
    "exit-lane-change-light-v0": {"traffic_density": 10.0, "onramp_flow": 200.0},
    "exit-lane-change-sumo-v0": {},
    "exit-lane-change-batched-v0": {},
}
#: Entry points of the ids that are not the highway-env backend. The string keeps registration free of
#: SUMO: the SUMO env (and libsumo) is imported only by ``gym.make``.
ENTRY_POINTS: dict[str, str] = {
    "exit-lane-change-sumo-v0": "highway_lc.backends.sumo.env:SumoExitLaneChangeEnv",
    "exit-lane-change-batched-v0": "highway_lc.backends.batched.envs:BatchedExitLaneChangeEnv",
}
#: ``gym.make_vec`` entry points (one batch of compiled envs instead of N copies).
VECTOR_ENTRY_POINTS: dict[str, str] = {
    "exit-lane-change-batched-v0": "highway_lc.backends.batched.envs:BatchedVectorEnv"
}
DEFAULT_ENTRY_POINT = "highway_lc.envs.env:ExitLaneChangeEnv"
#: Registered id of each simulation backend (``--backend`` of the command line).
BACKEND_IDS: dict[str, str] = {
    "highway-env": "highway_lc:exit-lane-change-v0",
    "sumo": "highway_lc:exit-lane-change-sumo-v0",
    "batched": "highway_lc:exit-lane-change-batched-v0",
}


def env_id_for(backend: str) -> str:
    """The registered id of a backend's scenario.

    :param backend: ``highway-env``, ``sumo`` or ``batched``
    :raises ValueError: unknown backend
    """
    if backend not in BACKEND_IDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKEND_IDS)}")
    return BACKEND_IDS[backend]


def env_class_for(backend: str) -> type[ExitLaneChangeEnv]:
    """The env class of a backend, imported from its entry point (the class's module, not its simulator).

    Its ``EXTRA_CONFIG_KEYS`` are the backend's own config keys (see
    :func:`highway_lc.envs.backend_config.validate_overrides`).

    :param backend: ``highway-env``, ``sumo`` or ``batched``
    :raises ValueError: unknown backend
    """
    env_id = env_id_for(backend).split(":", 1)[1]
    module, _, name = ENTRY_POINTS.get(env_id, DEFAULT_ENTRY_POINT).partition(":")
    return getattr(importlib.import_module(module), name)


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS`; calling it again does nothing."""
    for env_id, overrides in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=ENTRY_POINTS.get(env_id, DEFAULT_ENTRY_POINT),
            vector_entry_point=VECTOR_ENTRY_POINTS.get(env_id),
            kwargs={"config": dict(overrides)} if overrides else {},
        )

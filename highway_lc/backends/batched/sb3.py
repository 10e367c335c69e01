"""The batched backend as a Stable-Baselines3 ``VecEnv`` (its own module: importing SB3 imports torch)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.backends.batched.envs import _batch_actions, _masks, _observation_space, _seeds
from highway_lc.backends.batched.info import env_info, env_infos, info_columns
from highway_lc.envs.action import ACTIONS_COUNT


class BatchedSB3VecEnv(VecEnv):
    """Stable-Baselines3 ``VecEnv`` over one batch, as SB3's ``DummyVecEnv`` over single envs: reset at once,
    the last observation in ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` at every step
    (True for a time-limit end), the new episode's reset info in ``reset_infos``; float32 rewards.

    :param num_envs: number of envs
    :param config: config overrides
    :param seed: seed of the first reset (env i gets ``seed + i``); None: unseeded
    :param shield: put the batched safety shield in front of every env (True or ``"model"``, or ``"worst-case"``;
        ``env_method("action_masks")`` gives its masks, as ``MaskablePPO`` asks a ``VecEnv`` for them)
    :param shield_penalty: its R_p (<= 0)
    :param num_threads: Numba threads of the step, 1 to ``NUMBA_NUM_THREADS`` (default: all); results do not
        depend on it
    :param levels: the traffic drivers' perturbations per env (``BatchSimulator``'s: env i gets
        ``levels[i % len(levels)]``, stress overrides of ``config``)
    """

    def __init__(
        self,
        num_envs: int,
        config: dict | None = None,
        seed: int | None = None,
        shield: bool | str = False,
        shield_penalty: float = -1.0,
        num_threads: int | None = None,
        levels: list[dict] | None = None,
    ) -> None:
        self.sim = BatchSimulator(
            num_envs, config, shield=shield, shield_penalty=shield_penalty, num_threads=num_threads, levels=levels
        )
        self.render_mode = None
        super().__init__(self.sim.num_envs, _observation_space(), spaces.Discrete(ACTIONS_COUNT))
        self._first_seed = seed
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = self._seeds if any(s is not None for s in self._seeds) else _seeds(self._first_seed, self.num_envs)
        self._first_seed = None
        self.sim.reset_envs(range(self.num_envs), seeds)
        self._reset_seeds()
        self.reset_infos = env_infos(info_columns(self.sim))
        return self.sim.observations()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = _batch_actions(np.asarray(actions).reshape(-1), self.num_envs)

    def step_wait(self):
        sim, actions = self.sim, self._actions
        sim.step(actions)
        obs = sim.observations()
        rewards = sim.reward().astype(np.float32)
        terminated, truncated = sim.terminated(), sim.truncated()
        dones = terminated | truncated
        infos = env_infos(info_columns(sim))
        for e, info in enumerate(infos):
            info["TimeLimit.truncated"] = bool(truncated[e] and not terminated[e])
        done = np.flatnonzero(dones)
        for e in done:
            infos[e]["terminal_observation"] = obs[e].copy()
        if len(done):
            sim.reset_envs(done)
            obs = sim.observations()
            columns = info_columns(sim)
            for e in done:
                self.reset_infos[e] = env_info(columns, int(e))
        return obs, rewards, dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list:
        if attr_name == "action_masks":  # each env's masks method (MaskablePPO checks has_attr first)
            if not self.sim.shield:
                raise AttributeError("the batched vec env has action masks only with shield=True")
            return [lambda e=e: _masks(self.sim)[e] for e in self._get_indices(indices)]
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"the batched vec env's envs have no settable attribute {attr_name!r}")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        if method_name == "action_masks" and not method_args and not method_kwargs:
            masks = _masks(self.sim)
            return [masks[e] for e in self._get_indices(indices)]
        raise AttributeError(f"the batched vec env's envs have no method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices) -> list:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

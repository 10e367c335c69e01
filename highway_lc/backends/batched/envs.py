"""The batched backend behind gymnasium's and Stable-Baselines3's interfaces.

- :class:`BatchedVectorEnv`: a gymnasium ``VectorEnv`` (``gym.make_vec("highway_lc:exit-lane-change-batched-v0",
  num_envs=N, config={...})``), equal to gymnasium's ``SyncVectorEnv`` over N single envs in autoreset mode
  **SAME_STEP** (see the class).
- :class:`BatchedExitLaneChangeEnv`: one env as a ``gym.Env`` (``gym.make``), no autoreset.
- :class:`~highway_lc.backends.batched.sb3.BatchedSB3VecEnv`: an SB3 ``VecEnv`` over the same batch.

``shield=True`` puts the batched safety shield (:mod:`.shield`, ``SafetyShield``'s semantics) in front of
every env: ``info["shield"]``, the penalty in the reward, and ``action_masks()`` for ``MaskablePPO``.

Seeding: ``reset(seed=s)`` gives env ``i`` the seed ``s + i`` (a list gives one seed per env), and a seed
gives the same scene as on the highway-env backend.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from highway_lc.backends.batched.accepts import check_supported
from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.backends.batched.info import info_columns, vector_info
from highway_lc.envs.action import ACTIONS_COUNT, split_action
from highway_lc.envs.observation import CLIP, OBSERVATION_SIZE


def _observation_space() -> spaces.Box:
    return spaces.Box(low=-CLIP, high=CLIP, shape=(OBSERVATION_SIZE,), dtype=np.float32)


def _seeds(seed, num_envs: int) -> list:
    """Per-env seeds of a reset: ``seed + i``, a list of one per env, or None each."""
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, (list, tuple, np.ndarray)):
        if len(seed) != num_envs:
            raise ValueError(f"got {len(seed)} seeds for {num_envs} envs")
        return [None if s is None else int(s) for s in seed]
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an integer, a list of integers or None, got {seed!r}")
    return [int(seed) + i for i in range(num_envs)]


def _reset_mask(mask, num_envs: int) -> np.ndarray:
    """The envs a reset resets: ``options["reset_mask"]`` (checked as ``SyncVectorEnv`` does) or all."""
    if mask is None:
        return np.ones(num_envs, dtype=np.bool_)
    if not isinstance(mask, np.ndarray) or mask.shape != (num_envs,) or mask.dtype != np.bool_ or not mask.any():
        raise ValueError(f"options['reset_mask'] must be a boolean array of {num_envs} with a True, got {mask!r}")
    return mask.copy()


def _batch_actions(actions, num_envs: int) -> np.ndarray:
    """Validate a batch of actions: one integer in 0..5 per env."""
    array = np.asarray(actions)
    if array.shape == () and num_envs == 1:
        array = array.reshape(1)
    if array.shape != (num_envs,) or not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"actions must be {num_envs} integers in 0..5, got {array.dtype} array of shape {array.shape}")
    if array.size and (array.min() < 0 or array.max() >= ACTIONS_COUNT):
        raise ValueError(f"actions must be integers in 0..5, got {array.min()}..{array.max()}")
    return array.astype(np.int64)


class BatchedVectorEnv(VectorEnv):
    """``num_envs`` envs of the scenario in one batch, as ``SyncVectorEnv(..., autoreset_mode=SAME_STEP)`` over
    ``num_envs`` :class:`BatchedExitLaneChangeEnv` returns them (observations, rewards, terminations,
    truncations and infos).

    Autoreset mode ``AutoresetMode.SAME_STEP`` (``metadata["autoreset_mode"]``): an env whose episode ends is
    reset within the same ``step``. Its observation and info are then the new episode's first (``action``
    -1, reward terms 0); the episode's last observation is in ``info["final_obs"]`` (an object array,
    ``None`` for the other envs) and its last info in ``info["final_info"]`` (each key masked by
    ``_key``: 0 for the other envs), both masked by ``info["_final_obs"]`` / ``info["_final_info"]``.
    The new episode continues the env's random stream (seed only at ``reset``). Every info key is there
    for every env at every step with one dtype (:mod:`.info`), so each ``info["_key"]`` is all True.

    :param num_envs: number of envs, 1 to ``BatchSimulator.MAX_NUM_ENVS`` (16,384; ValueError otherwise)
    :param config: config overrides (the schema of :mod:`highway_lc.config`)
    :param shield: put the batched safety shield in front of every env (True or ``"model"``, or ``"worst-case"``)
    :param shield_penalty: its R_p (<= 0)
    :param render_mode: not supported (None)
    :param num_threads: Numba threads of the step, 1 to ``NUMBA_NUM_THREADS`` (default: all); results do not
        depend on it
    :param levels: the traffic drivers' perturbations per env (``BatchSimulator``'s: env i gets
        ``levels[i % len(levels)]``, stress overrides of ``config``)
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        config: dict | None = None,
        shield: bool | str = False,
        render_mode: str | None = None,
        shield_penalty: float = -1.0,
        num_threads: int | None = None,
        levels: list[dict] | None = None,
        **kwargs: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"the batched backend does not render (render_mode={render_mode!r})")
        if kwargs.pop("max_episode_steps", None) is not None:
            raise ValueError("max_episode_steps is not supported: the episode length is config key 'duration'")
        if kwargs:
            raise ValueError(f"unknown argument(s) of the batched env: {', '.join(map(repr, kwargs))}")
        self.sim = BatchSimulator(
            num_envs, config, shield=shield, shield_penalty=shield_penalty, num_threads=num_threads, levels=levels
        )
        self.num_envs = self.sim.num_envs
        self.render_mode = None
        self.single_observation_space = _observation_space()
        self.single_action_space = spaces.Discrete(ACTIONS_COUNT)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._started = False

    @property
    def config(self) -> dict:
        """The full config of the batch."""
        return self.sim.config

    def reset(self, *, seed=None, options: dict | None = None):
        """Reset every env (``seed + i`` for env i, or a list of seeds), or those of ``options["reset_mask"]``
        (a boolean array, as ``SyncVectorEnv`` has it: the others keep their episode, their info is masked)."""
        options = dict(options or {})
        mask = _reset_mask(options.pop("reset_mask", None), self.num_envs)
        if options:
            raise ValueError(f"reset options other than 'reset_mask' are not supported, got {sorted(options)}")
        seeds = _seeds(seed, self.num_envs)
        envs = np.flatnonzero(mask)
        self.sim.reset_envs(envs, [seeds[e] for e in envs])
        self._started = True
        return self.sim.observations(), vector_info(info_columns(self.sim), mask)

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        actions = _batch_actions(actions, self.num_envs)
        sim = self.sim
        sim.step(actions)
        obs = sim.observations()
        rewards = sim.reward()
        terminated, truncated = sim.terminated(), sim.truncated()
        done = terminated | truncated
        every = np.ones(self.num_envs, dtype=np.bool_)
        if not done.any():
            return obs, rewards, terminated, truncated, vector_info(info_columns(sim), every)
        final_obs = np.full(self.num_envs, None, dtype=object)
        for e in np.flatnonzero(done):
            final_obs[e] = obs[e]
        final_info = vector_info(info_columns(sim), done)
        sim.reset_envs(np.flatnonzero(done))
        infos = vector_info(info_columns(sim), every)
        infos.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info, _final_info=done.copy())
        return sim.observations(), rewards, terminated, truncated, infos

    def action_masks(self) -> np.ndarray:
        """The shield's safe actions of every env, shape (num_envs, 6) (needs ``shield=True``)."""
        return _masks(self.sim)


def _masks(sim: BatchSimulator) -> np.ndarray:
    if not sim.shield:
        raise RuntimeError("action_masks() needs the shield: make the env with shield=True")
    return sim.action_masks()


class BatchedExitLaneChangeEnv(gym.Env):
    """One env of the batched backend as a ``gym.Env`` (same observations, rewards, info as the others).

    :param config: config overrides
    :param shield: put the batched safety shield in front of the env (True or ``"model"``, or ``"worst-case"``)
    :param render_mode: not supported (None; ``highway-lc render`` mirrors the batch into highway-env's road)
    :param shield_penalty: the shield's R_p (<= 0)
    """

    metadata = {"render_modes": []}
    #: The backend adds no config keys to the schema (see :func:`highway_lc.envs.backend_config.backend_keys`).
    EXTRA_CONFIG_KEYS: dict = {}

    @classmethod
    def check_simulator(cls) -> None:
        """Nothing to check: Numba is a dependency of the package."""

    @classmethod
    def check_backend_config(cls, config: dict) -> None:
        """Refuse, by name, a key of a full config the kernels cannot honour (:data:`accepts.UNSUPPORTED`)."""
        check_supported(config)

    def __init__(
        self,
        config: dict | None = None,
        shield: bool | str = False,
        render_mode: str | None = None,
        shield_penalty: float = -1.0,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"the batched backend does not render (render_mode={render_mode!r})")
        self.sim = BatchSimulator(1, config, shield=shield, shield_penalty=shield_penalty)
        self.observation_space = _observation_space()
        self.action_space = spaces.Discrete(ACTIONS_COUNT)
        self._started = False

    @property
    def config(self) -> dict:
        return self.sim.config

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options:
            raise ValueError(f"reset options are not supported by the batched backend, got {sorted(options)}")
        super().reset(seed=seed)
        self.sim.reset_envs([0], [seed])
        self._started = True
        return self.sim.observations()[0], self.sim.info(0)

    def step(self, action):
        split_action(action)  # a bad action fails here with the other backends' message
        if not self._started:
            raise RuntimeError("call reset() before step()")
        self.sim.step(np.array([int(action)], dtype=np.int64))
        sim = self.sim
        return (
            sim.observations()[0],
            float(sim.reward()[0]),
            bool(sim.terminated()[0]),
            bool(sim.truncated()[0]),
            sim.info(0),
        )

    def action_masks(self) -> np.ndarray:
        """The shield's safe actions, shape (6,) (needs ``shield=True``).

        :raises RuntimeError: before the first ``reset()``
        """
        if not self._started:
            raise RuntimeError("action_masks() needs a scene: call reset() first")
        return _masks(self.sim)[0]

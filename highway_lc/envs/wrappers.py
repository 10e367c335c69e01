"""Stress wrappers of the ego's side (``highway-lc stress``): noise on what it observes, delay on what it does.

:func:`highway_lc.experiments.env_factory.make_env` applies them from the config keys ``observation_noise``
and ``ego_action_delay`` (their defaults: no wrapper), under the safety shield: the shield still sees the true
scene and checks the action the policy chooses now, while the ego executes the delayed one (a stale check is
part of the stress).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np

from highway_lc.envs.observation import CLIP, OBSERVATION_SIZE

#: Noise std of each of the 21 features at level 1, in SI units (index as in :mod:`highway_lc.envs.observation`):
#: about an automotive sensor set's: GNSS/map for the distance to the exit, odometry for the ego's speed and
#: acceleration, lane detection for lateral positions, radar for the neighbours (range ~1 m, speed ~0.5 m/s;
#: their acceleration, a differentiated quantity, is the noisiest).
EGO_NOISE_SCALE = (2.0, 0.2, 0.2, 0.1, 0.05)  # distance to exit m, speed m/s, acc m/s^2, lateral m, lateral speed m/s
NEIGHBOUR_NOISE_SCALE = (1.0, 0.5, 0.5, 0.2)  # relative distance m, speed m/s, acc m/s^2, lateral m
NOISE_SCALE = np.array(EGO_NOISE_SCALE + NEIGHBOUR_NOISE_SCALE * 4, dtype=np.float64)
assert NOISE_SCALE.shape == (OBSERVATION_SIZE,)
#: Added to the reset's seed: the noise's stream differs from every other stream seeded with it.
NOISE_STREAM = 0x0B5E
#: The action executed before ``k`` actions were chosen: keep the lane, follow the current-lane leader.
NEUTRAL_ACTION = 0


class ObservationNoise(gym.ObservationWrapper):
    """Seeded Gaussian noise on the normalised observation: std ``level x NOISE_SCALE / the feature's divisor``.

    :param env: the scenario's env (its ``observation_type.scales()`` normalise the SI scales)
    :param level: the noise level (0: none; 1: :data:`NOISE_SCALE`)
    """

    def __init__(self, env: gym.Env, level: float) -> None:
        super().__init__(env)
        self.level = float(level)
        self.rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:  # the same noise for the same episode, whatever ran before
            self.rng = np.random.default_rng([int(seed), NOISE_STREAM])
        return super().reset(seed=seed, options=options)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        scenario: Any = self.env.unwrapped  # an ExitLaneChangeEnv (gymnasium types it as Env)
        std = self.level * NOISE_SCALE / scenario.observation_type.scales()
        noisy = observation + self.rng.normal(0.0, std)
        return np.clip(noisy, -CLIP, CLIP).astype(np.float32)


class ActionDelay(gym.Wrapper):
    """The ego executes the action chosen ``delay`` decisions ago (:data:`NEUTRAL_ACTION` before that).

    :param env: the scenario's env
    :param delay: decisions between choosing an action and executing it
    """

    def __init__(self, env: gym.Env, delay: int) -> None:
        super().__init__(env)
        self.delay = int(delay)
        self.pending: deque[int] = deque()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.pending = deque([NEUTRAL_ACTION] * self.delay)
        return super().reset(seed=seed, options=options)

    def step(self, action):
        self.pending.append(int(np.asarray(action).reshape(-1)[0]))
        return super().step(self.pending.popleft())

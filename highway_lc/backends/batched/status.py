"""What the vector envs read of a :class:`~highway_lc.backends.batched.batch.BatchSimulator` after a step:
each env's episode status (crashed, success, terminated, truncated), reward, info dict and observation,
all computed from the batch's arrays."""

from __future__ import annotations

import numpy as np

from highway_lc.backends.batched import info as batch_info
from highway_lc.backends.batched import simulation
from highway_lc.backends.batched.state import BatchState
from highway_lc.road.geometry import ExitRampGeometry


class EpisodeStatus:
    """The per-env read-outs of a batch; a base of :class:`~highway_lc.backends.batched.batch.BatchSimulator`,
    which sets the attributes below."""

    num_envs: int
    config: dict
    geometry: ExitRampGeometry
    state: BatchState
    episode: np.ndarray
    rewards: np.ndarray
    obs: np.ndarray
    shield: bool
    shield_penalty: float
    proposed_actions: np.ndarray
    last_actions: np.ndarray

    def crashed(self, envs: np.ndarray | None = None) -> np.ndarray:
        """The ego crashed, per env (of ``envs``, default all)."""
        s = self.state
        envs = np.arange(self.num_envs) if envs is None else envs
        return s.crashed[envs, s.ego_slot[envs]]

    def success(self, envs: np.ndarray | None = None) -> np.ndarray:
        """The target lane reached before the exit, no crash, per env (of ``envs``, default all)."""
        reached = self.episode[:, simulation.E_REACHED] if envs is None else self.episode[envs, simulation.E_REACHED]
        return (reached > 0) & ~self.crashed(envs)

    def past_exit(self) -> np.ndarray:
        """The ego has reached the exit point (its x), per env."""
        s = self.state
        return s.x[np.arange(self.num_envs), s.ego_slot] >= self.geometry.x_exit

    def missed_exit(self) -> np.ndarray:
        """``reward.missed_exit`` of every env: past the exit point, the target lane never reached, no collision."""
        return self.past_exit() & (self.episode[:, simulation.E_REACHED] == 0) & ~self.crashed()

    def terminated(self) -> np.ndarray:
        done = self.crashed() | self.past_exit()
        if self.config["terminate_on_success"]:
            done |= self.success()
        return done

    def truncated(self) -> np.ndarray:
        return self.episode[:, simulation.E_TIME] >= self.config["duration"]

    def reward(self) -> np.ndarray:
        return self.rewards[:, 0] + self.rewards[:, 1] + self.rewards[:, 2]

    def info(self, e: int) -> dict:
        """``ExitLaneChangeEnv``'s info dict of env ``e`` (:mod:`.info`: every key at every step; ``action``
        the executed action, -1 after a reset); with the shield, ``info["shield"]`` as
        :class:`~highway_lc.policies.shield.SafetyShield` has it."""
        return batch_info.env_infos(batch_info.info_columns(self, np.array([e])))[0]

    def observations(self) -> np.ndarray:
        """The normalised observations, float32 as the other backends'."""
        return self.obs.astype(np.float32)

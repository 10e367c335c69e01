"""What the vector envs read of a :class:`~highway_lc.backends.batched.batch.BatchSimulator` after a step:
each env's episode status (crashed, success, terminated, truncated), reward, info dict and observation,
all computed from the batch's arrays."""

from __future__ import annotations

from typing import Any

import numpy as np

from highway_lc.backends.batched import simulation
from highway_lc.backends.batched.state import MODE_NAMES, BatchState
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

    def crashed(self) -> np.ndarray:
        s = self.state
        return s.crashed[np.arange(self.num_envs), s.ego_slot]

    def success(self) -> np.ndarray:
        return (self.episode[:, simulation.E_REACHED] > 0) & ~self.crashed()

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

    def info(self, e: int, action: Any = None) -> dict:
        """``ExitLaneChangeEnv``'s info dict of env ``e`` (after a step, ``action`` given); with the shield,
        ``info["shield"]`` as :class:`~highway_lc.policies.shield.SafetyShield` has it and ``info["action"]``
        the executed action, as the wrapped env sees it."""
        s, q = self.state, int(self.state.ego_slot[e])
        origin = int(s.origin_lane[e])
        shielded = {}
        if self.shield and action is not None:
            proposed, executed = int(self.proposed_actions[e]), int(self.last_actions[e])
            action = executed
            shielded = {
                "shield": {
                    "intervened": executed != proposed,
                    "proposed_action": proposed,
                    "executed_action": executed,
                    "penalty": self.shield_penalty if executed != proposed else 0.0,
                }
            }
        return {
            "speed": float(s.speed[e, q]),
            "crashed": bool(s.crashed[e, q]),
            "action": action,
            "rewards": dict(zip(simulation.REWARD_KEYS, self.rewards[e].tolist())),
            "is_success": bool(self.success()[e]),
            "distance_to_exit": float(self.geometry.x_exit - s.x[e, q]),
            "lane_change_mode": MODE_NAMES[int(s.mode[e])],
            "current_lane": origin,
            "target_lane": min(origin + 1, self.geometry.target_lane),
            "completed_changes": int(s.completed_changes[e]),
            "completed_aborts": int(s.completed_aborts[e]),
            "vehicles_count": int(s.count[e]),
            "traffic_collisions": int(s.traffic_collisions[e]),
            **shielded,
        }

    def observations(self) -> np.ndarray:
        """The normalised observations, float32 as the other backends'."""
        return self.obs.astype(np.float32)

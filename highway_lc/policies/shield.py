"""Safety intervention (the paper's section IV-C): label actions catastrophic or safe, replace the former.

Before each decision the shield scores every action by a predictor over a short horizon:

- ``mode="model"`` (the default, the paper's shield): :class:`~highway_lc.policies.prediction.TrajectoryPredictor`
  predicts the other vehicles with the simulator's own models (IDM, lateral speed kept to the target lane);
- ``mode="worst-case"``: :class:`~highway_lc.policies.worst_case.WorstCasePredictor` also checks every
  behaviour of the neighbours within stated bounds (accelerations, reaction delay, lane changes already
  under way), RSS-style reachable sets; what it guarantees is in its module.

An action is **catastrophic** when its score is negative. A catastrophic action is replaced: while
changing lanes by an abort, otherwise by lane keeping, following the closer of the two leaders; if that
is catastrophic too, by the action with the largest score. The penalty ``R_p`` is then added to the
reward and to its safety term.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from highway_lc.envs.action import check_action, encode
from highway_lc.policies.prediction import (
    LANE_MARGIN,
    LENGTH,
    WIDTH,
    TrajectoryPredictor,
    box_half_extents,
    footprint_half_extents,
)
from highway_lc.policies.worst_case import WorstCasePredictor
from highway_lc.vehicle.ego import ABORT, CHANGING, KEEP

#: The shield's modes: how the other vehicles' behaviour is predicted.
SHIELD_MODES = ("model", "worst-case")

# Re-exported: the predictor and its footprints were this module's before it was split (the batched
# backend compiles them from here).
__all__ = [
    "LANE_MARGIN",
    "LENGTH",
    "SHIELD_MODES",
    "WIDTH",
    "SafetyShield",
    "TrajectoryPredictor",
    "WorstCasePredictor",
    "box_half_extents",
    "footprint_half_extents",
    "mode_predictor",
]


def mode_predictor(mode: str, predictor: TrajectoryPredictor | None = None) -> TrajectoryPredictor:
    """The predictor of a shield ``mode``: ``predictor`` if it is of the mode's class (a
    :class:`WorstCasePredictor` for ``"worst-case"``, a plain :class:`TrajectoryPredictor` for ``"model"``; the
    mode names the results, the predictor makes them), else the mode's with its defaults when it is None.

    :raises ValueError: a predictor of the other mode's class, naming both
    """
    if predictor is None:
        return WorstCasePredictor() if mode == "worst-case" else TrajectoryPredictor()
    if isinstance(predictor, WorstCasePredictor) != (mode == "worst-case"):
        raise ValueError(
            f"predictor {type(predictor).__name__} does not fit shield mode {mode!r}: a WorstCasePredictor for "
            "'worst-case', another TrajectoryPredictor for 'model'"
        )
    return predictor


class SafetyShield(gym.Wrapper):
    """Replaces catastrophic actions by safe ones before they are executed, and penalises them.

    ``info["shield"] = {"intervened", "proposed_action", "executed_action", "penalty"}`` every step (after a
    reset: no intervention, actions -1).
    :meth:`action_masks` gives the safe actions, for sb3-contrib's ``MaskablePPO``.

    >>> import gymnasium as gym, highway_lc
    >>> env = highway_lc.SafetyShield(gym.make("highway_lc:exit-lane-change-light-v0"))
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(2)
    >>> sorted(info["shield"])
    ['executed_action', 'intervened', 'penalty', 'proposed_action']

    :param env: an ``exit-lane-change`` env (possibly wrapped)
    :param penalty: R_p, added to the reward when the shield intervenes (<= 0)
    :param predictor: the predictor (default: the ``mode``'s, with its defaults)
    :param mode: ``"model"`` (predict traffic with the simulator's models) or ``"worst-case"`` (also every
        behaviour within the bounds of :class:`~highway_lc.policies.worst_case.WorstCasePredictor`)
    :raises ValueError: a positive penalty, an unknown mode, a predictor of the other mode's class
    """

    def __init__(
        self,
        env: gym.Env,
        penalty: float = -1.0,
        predictor: TrajectoryPredictor | None = None,
        mode: str = "model",
    ):
        super().__init__(env)
        if penalty > 0:
            raise ValueError(f"shield penalty must be <= 0, got {penalty}")
        if mode not in SHIELD_MODES:
            raise ValueError(f"unknown shield mode {mode!r}: expected one of {', '.join(SHIELD_MODES)}")
        self.penalty = float(penalty)
        self.mode = mode
        self.predictor = mode_predictor(mode, predictor)
        self._scores: np.ndarray | None = None
        # highway-env builds a throw-away scene in __init__: the user's scene exists once gymnasium's order
        # enforcer has seen a reset (a bare env, e.g. a hand-built scene, is taken as it is).
        try:
            self._has_scene = bool(env.get_wrapper_attr("has_reset"))
        except AttributeError:
            self._has_scene = True

    def _current_scores(self) -> np.ndarray:
        if self._scores is None:
            self._scores = self.predictor.clearances(self.env.unwrapped)
        return self._scores

    def action_masks(self) -> np.ndarray:
        """Boolean mask of the safe actions (at least one True: the least catastrophic if none is safe).

        :raises RuntimeError: before the first ``reset()``
        """
        if not self._has_scene:
            raise RuntimeError("SafetyShield.action_masks() needs a scene: call reset() first")
        scores = self._current_scores()
        mask = scores >= 0.0
        if not mask.any():
            mask[int(np.argmax(scores))] = True
        return mask

    def replacement(self, proposed: int) -> int:
        """The action executed instead of a catastrophic ``proposed`` one (``proposed`` if it is safe)."""
        mask = self.action_masks()
        if mask[proposed]:
            return proposed
        scores = self._current_scores()
        ego = self.env.unwrapped.vehicle
        lateral = ABORT if ego.mode == CHANGING else KEEP
        s = ego.surroundings
        leaders = [s.current_leader, s.target_leader]
        gaps = [v.position[0] - ego.position[0] if v is not None else np.inf for v in leaders]
        closer = int(np.argmin(gaps))  # follow the closer leader: the more cautious speed
        for candidate in (encode(lateral, closer), encode(lateral, 1 - closer)):
            if mask[candidate]:
                return candidate
        safe = np.flatnonzero(mask)
        return int(safe[np.argmax(scores[safe])])

    def reset(self, **kwargs):
        self._scores = None
        obs, info = self.env.reset(**kwargs)
        self._has_scene = True
        # The reset's info has the step's keys with their types (a vector env's info keeps one dtype a key).
        info["shield"] = {"intervened": False, "proposed_action": -1, "executed_action": -1, "penalty": 0.0}
        return obs, info

    def step(self, action):
        proposed = check_action(action)  # the env splits the executed action
        executed = self.replacement(proposed)
        intervened = executed != proposed
        penalty = self.penalty if intervened else 0.0
        obs, reward, terminated, truncated, info = self.env.step(executed)
        self._scores = None
        info["shield"] = {
            "intervened": bool(intervened),
            "proposed_action": int(proposed),
            "executed_action": int(executed),
            "penalty": float(penalty),
        }
        if "rewards" in info:
            info["rewards"] = {
                **info["rewards"],
                "shield_penalty": penalty,
                "safety": info["rewards"]["safety"] + penalty,
            }
        return obs, reward + penalty, terminated, truncated, info

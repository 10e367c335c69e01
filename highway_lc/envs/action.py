"""The paper's action space: ``Discrete(6)``, ``action = 2 * lateral + longitudinal``.

======  ==================  =============================
action  lateral             longitudinal (leader to follow)
======  ==================  =============================
0       0 keep lane         0 current-lane leader
1       0 keep lane         1 target-lane leader
2       1 change lane       0 current-lane leader
3       1 change lane       1 target-lane leader
4       2 abort change      0 current-lane leader
5       2 abort change      1 target-lane leader
======  ==================  =============================
"""

from __future__ import annotations

import numbers

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.action import ActionType

from highway_lc.vehicle.ego import LaneChangeVehicle

ACTIONS_COUNT = 6
LATERAL_NAMES = ("keep", "change", "abort")
LONGITUDINAL_NAMES = ("follow current-lane leader", "follow target-lane leader")


def split_action(action) -> tuple[int, int]:
    """Validate an action and split it into (lateral, longitudinal).

    :param action: an integer in 0..5 (Python or NumPy integer, or a 0-d integer array)
    :raises ValueError: for anything else
    """
    if isinstance(action, np.ndarray):
        if action.shape != () or not np.issubdtype(action.dtype, np.integer):
            raise ValueError(
                f"action must be an integer in 0..5, got an array of shape {action.shape} and dtype {action.dtype}"
            )
        action = action.item()
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, numbers.Integral):
        raise ValueError(f"action must be an integer in 0..5, got {type(action).__name__} {action!r}")
    if not 0 <= int(action) < ACTIONS_COUNT:
        raise ValueError(f"action must be an integer in 0..5, got {int(action)}")
    return divmod(int(action), 2)


def describe_action(action: int) -> str:
    """Human-readable name of an action, e.g. ``'change + follow target-lane leader'``."""
    lateral, longitudinal = split_action(action)
    return f"{LATERAL_NAMES[lateral]} + {LONGITUDINAL_NAMES[longitudinal]}"


class LaneChangeAction(ActionType):
    """Discrete(6) lateral x longitudinal commands for a :class:`LaneChangeVehicle`."""

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env)
        self.last_action: int | None = None

    def space(self) -> spaces.Space:
        return spaces.Discrete(ACTIONS_COUNT)

    @property
    def vehicle_class(self) -> type:
        return LaneChangeVehicle

    def act(self, action) -> None:
        lateral, longitudinal = split_action(action)
        self.last_action = 2 * lateral + longitudinal
        # The road's act() that follows computes the acceleration for the new command.
        self.controlled_vehicle.command(lateral, longitudinal)

    def get_available_actions(self) -> list[int]:
        return list(range(ACTIONS_COUNT))

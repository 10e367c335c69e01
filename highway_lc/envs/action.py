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

from highway_lc.vehicle.ego import ABORT, CHANGE, FOLLOW_CURRENT, FOLLOW_TARGET, KEEP, LaneChangeVehicle

LATERAL_NAMES = ("keep", "change", "abort")  # indexed by KEEP, CHANGE, ABORT (the ego's lateral commands)
LONGITUDINAL_NAMES = ("follow current-lane leader", "follow target-lane leader")  # FOLLOW_CURRENT, FOLLOW_TARGET
ACTIONS_COUNT = len(LATERAL_NAMES) * len(LONGITUDINAL_NAMES)  # 6
#: Short names of the 6 actions, indexed by action (keys of the action statistics, CSV columns):
#: ``keep_current``, ``keep_target``, ``change_current``, ..., ``abort_target`` (the leader followed).
ACTION_NAMES = tuple(f"{lateral}_{leader}" for lateral in LATERAL_NAMES for leader in ("current", "target"))
__all__ = [
    "ABORT",
    "ACTIONS_COUNT",
    "ACTION_NAMES",
    "CHANGE",
    "FOLLOW_CURRENT",
    "FOLLOW_TARGET",
    "KEEP",
    "LaneChangeAction",
    "check_action",
    "describe_action",
    "encode",
    "split_action",
]


def encode(lateral, longitudinal):
    """The action of a lateral and a longitudinal command (the inverse of :func:`split_action`).

    :param lateral: ``KEEP``, ``CHANGE`` or ``ABORT`` (an int or an integer array)
    :param longitudinal: ``FOLLOW_CURRENT`` or ``FOLLOW_TARGET`` (an int or an integer array)
    :return: ``2 * lateral + longitudinal``, of the arguments' type
    """
    return len(LONGITUDINAL_NAMES) * lateral + longitudinal


def split_action(action) -> tuple[int, int]:
    """Validate an action and split it into (lateral, longitudinal).

    :param action: an integer in 0..5 (Python or NumPy integer, or a 0-d integer array)
    :raises ValueError: for anything else
    """
    return divmod(check_action(action), len(LONGITUDINAL_NAMES))


def check_action(action) -> int:
    """Validate an action: the Python int of an integer in 0..5.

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
    return int(action)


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
        self.command(*split_action(action))

    def command(self, lateral: int, longitudinal: int) -> None:
        """Give the ego a validated command pair (the env splits each step's action once, in ``step``).

        :param lateral: ``KEEP``, ``CHANGE`` or ``ABORT``
        :param longitudinal: ``FOLLOW_CURRENT`` or ``FOLLOW_TARGET``
        """
        self.last_action = encode(lateral, longitudinal)
        # The road's act() that follows computes the acceleration for the new command.
        self.controlled_vehicle.command(lateral, longitudinal)

    def get_available_actions(self) -> list[int]:
        return list(range(ACTIONS_COUNT))

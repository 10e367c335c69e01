"""Rule-based and naive policies with the agent's action space, for comparison (the paper's Table II).

Every policy here works from the *normalised* 21-feature observation alone (it de-normalises it with
:func:`observation_scales`), so it runs anywhere a trained model runs, SubprocVecEnv workers included,
and has Stable-Baselines3's ``predict(observation, state, episode_start, deterministic)`` signature for
a single observation ``(21,)`` or a batch ``(n, 21)``.

Rule-based agents (:class:`GapBaseline`, :class:`TTCBaseline`) decide each step from the target-lane
leader C1 and follower C3:

- criterion holds  -> lateral 1 *change* (starts a change when idle, continues it while changing,
  resumes it while aborting);
- criterion fails  -> lateral 2 *abort* (returns to the origin lane while changing; while idle it is a
  no-op, i.e. the ego keeps its lane and waits).

Longitudinally they follow the current-lane leader (longitudinal 0) by default, in both cases;
``follow_target=True`` follows the target-lane leader C1 instead, so that the ego adjusts its speed to
the gap it is waiting for (the README's "Baselines" section compares the two).
A missing neighbour is observed as a vehicle at the edge of perception moving with the ego, so it never
blocks a change.
"""

from __future__ import annotations

from collections.abc import Callable
from types import SimpleNamespace

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from highway_lc import config as config_schema
from highway_lc.envs.action import ABORT, ACTIONS_COUNT, CHANGE, FOLLOW_CURRENT, FOLLOW_TARGET, KEEP, encode
from highway_lc.envs.observation import FEATURE_NAMES, OBSERVATION_SIZE, LaneChangeObservation

#: Vehicle length used to turn centre-to-centre distances into bumper-to-bumper gaps [m].
VEHICLE_LENGTH = float(Vehicle.LENGTH)  # 5 m, every vehicle of the scenario

# Indices of the features the rules use (see :mod:`highway_lc.envs.observation`).
EGO_SPEED = FEATURE_NAMES.index("speed")
C1_DISTANCE, C1_SPEED = FEATURE_NAMES.index("C1_relative_distance"), FEATURE_NAMES.index("C1_speed")
C3_DISTANCE, C3_SPEED = FEATURE_NAMES.index("C3_relative_distance"), FEATURE_NAMES.index("C3_speed")


def observation_scales(env_config: dict | None = None) -> np.ndarray:
    """The divisors that normalise the observation, for an env configuration.

    :param env_config: config overrides (``None``: the default configuration)
    :return: shape (21,), as :meth:`LaneChangeObservation.scales` of an env with that configuration
    """
    config = {**config_schema.default_config(), **(env_config or {})}
    # The observation type owns the formula; it only reads ``self.env.config``, so a stand-in env is enough
    # (and avoids building a whole scenario just to read 21 numbers).
    stand_in = SimpleNamespace(env=SimpleNamespace(config=config))
    return LaneChangeObservation.scales(stand_in)  # type: ignore[arg-type]  # duck-typed: only .env.config is read


def _as_batch(observation) -> tuple[np.ndarray, bool]:
    """(observation as (n, 21), whether it was a single observation)."""
    obs = np.asarray(observation, dtype=np.float64)
    single = obs.ndim == 1
    batch = obs.reshape(1, -1) if single else obs
    if batch.ndim != 2 or batch.shape[1] != OBSERVATION_SIZE:
        raise ValueError(
            f"observation must have shape ({OBSERVATION_SIZE},) or (n, {OBSERVATION_SIZE}), got {obs.shape}"
        )
    return batch, single


def _finish(actions: np.ndarray, single: bool, state):
    actions = actions.astype(np.int64)
    return (actions[0] if single else actions), state


class Policy:
    """Base class: SB3-style ``predict`` over :meth:`decide`, which maps a batch of observations to actions."""

    name = "policy"

    def decide(self, observations: np.ndarray) -> np.ndarray:
        """Actions for normalised observations of shape (n, 21).

        :param observations: normalised observations
        :return: integer actions, shape (n,)
        """
        raise NotImplementedError

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Stable-Baselines3's signature: ``(actions, state)``; the policies are deterministic and stateless.

        :param observation: one normalised observation (21,) or a batch (n, 21)
        :param state: ignored (returned as is)
        :param episode_start: ignored
        :param deterministic: ignored (always deterministic)
        :return: an integer action (0-d array) for one observation, an (n,) array for a batch, and ``state``
        """
        batch, single = _as_batch(observation)
        return _finish(self.decide(batch), single, state)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class KeepPolicy(Policy):
    """Always action 0: keep the lane, follow the current-lane leader (never reaches the exit lane)."""

    name = "keep"

    def decide(self, observations: np.ndarray) -> np.ndarray:
        return np.full(len(observations), encode(KEEP, FOLLOW_CURRENT), dtype=np.int64)


class ChangePolicy(Policy):
    """Always action 2: change lanes at once, whatever the traffic (follow the current-lane leader)."""

    name = "change"

    def decide(self, observations: np.ndarray) -> np.ndarray:
        return np.full(len(observations), encode(CHANGE, FOLLOW_CURRENT), dtype=np.int64)


class MaskedChangePolicy(Policy):
    """Change whenever the safety shield allows it: the first action the shield's masks allow of change,
    keep, abort (following the current-lane leader), then keep, change, abort following the target-lane one.

    A rule built on the shield's 3 s prediction instead of a gap or TTC threshold, and the bar for a policy
    trained with the shield's masks (``--algo maskable-ppo``): such a policy only chooses among the actions
    the masks allow, so it has learned something only where it beats this rule. It needs the masks: run it
    behind the shield (``--shield``), which passes them as ``action_masks`` as it does to ``MaskablePPO``.

    >>> import numpy as np
    >>> policy = MaskedChangePolicy()
    >>> int(policy.predict(np.zeros(21), action_masks=np.array([1, 1, 0, 1, 1, 1], dtype=bool))[0])  # change masked
    0
    """

    name = "masked-change"
    #: rollouts pass the shield's masks to a policy with this attribute (as to a ``MaskablePPO`` model)
    uses_action_masks = True
    PREFERENCE = tuple(
        encode(lateral, longitudinal)
        for longitudinal, laterals in ((FOLLOW_CURRENT, (CHANGE, KEEP, ABORT)), (FOLLOW_TARGET, (KEEP, CHANGE, ABORT)))
        for lateral in laterals
    )

    NEEDS_MASKS = "masked-change needs the shield's action masks: run it behind the shield (--shield)"

    def decide(self, observations: np.ndarray) -> np.ndarray:
        raise ValueError(self.NEEDS_MASKS)  # (observations alone are not enough)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True, action_masks=None):
        """:meth:`Policy.predict` with the shield's masks.

        :param action_masks: the allowed actions, shape (6,) or (n, 6), at least one per row (the shield's
            ``action_masks()``: the least catastrophic action when every action is)
        :raises ValueError: without masks, or masks of the wrong shape or with a row allowing nothing
        """
        batch, single = _as_batch(observation)
        if action_masks is None:
            raise ValueError(self.NEEDS_MASKS)
        masks = np.asarray(action_masks, dtype=bool)
        shapes = [(len(batch), ACTIONS_COUNT)] + ([(ACTIONS_COUNT,)] if single else [])
        if masks.shape not in shapes:
            raise ValueError(f"action_masks must have shape {shapes[-1]}, got {masks.shape}")
        masks = masks.reshape(len(batch), ACTIONS_COUNT)
        if not masks.any(axis=1).all():
            raise ValueError("action_masks allow no action in some row")
        ranked = masks[:, list(self.PREFERENCE)]
        return _finish(np.asarray(self.PREFERENCE)[ranked.argmax(axis=1)], single, state)


class RuleBaseline(Policy):
    """Change when :meth:`is_safe` holds for the target-lane leader and follower, abort otherwise.

    :param threshold: the criterion's threshold (unit: see the subclass)
    :param env_config: config overrides of the env the observations come from (for de-normalising)
    :param follow_target: longitudinal command: follow the target-lane leader (True) or the current one (default)
    """

    default_threshold = 0.0
    unit = ""

    def __init__(
        self, threshold: float | None = None, env_config: dict | None = None, follow_target: bool = False
    ) -> None:
        threshold = self.default_threshold if threshold is None else float(threshold)
        if not np.isfinite(threshold) or threshold < 0:
            raise ValueError(f"{self.name} threshold must be a finite number >= 0, got {threshold}")
        self.threshold = threshold
        self.follow_target = bool(follow_target)
        self.scales = observation_scales(env_config)

    def decide(self, observations: np.ndarray) -> np.ndarray:
        si = observations * self.scales
        lateral = np.where(self.is_safe(si), CHANGE, ABORT)
        return encode(lateral, FOLLOW_TARGET if self.follow_target else FOLLOW_CURRENT)

    def is_safe(self, si: np.ndarray) -> np.ndarray:
        """Whether changing is safe, for observations in SI units, shape (n, 21) -> (n,) bool."""
        raise NotImplementedError

    @staticmethod
    def gaps(si: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bumper-to-bumper gaps to the target-lane leader and follower [m] (negative: overlapping)."""
        return si[:, C1_DISTANCE] - VEHICLE_LENGTH, -si[:, C3_DISTANCE] - VEHICLE_LENGTH

    def __repr__(self) -> str:
        return f"{type(self).__name__}(threshold={self.threshold:g})"


class GapBaseline(RuleBaseline):
    """Change when both bumper-to-bumper gaps, to C1 ahead and C3 behind, exceed ``threshold`` metres.

    Gap = |centre-to-centre distance| - 5 m (the vehicle length).
    """

    name = "gap"
    default_threshold = 10.0
    unit = "m"

    def is_safe(self, si: np.ndarray) -> np.ndarray:
        lead_gap, follow_gap = self.gaps(si)
        return (lead_gap > self.threshold) & (follow_gap > self.threshold)


def time_to_collision(gap: np.ndarray, closing_speed: np.ndarray) -> np.ndarray:
    """``gap / closing_speed`` [s]; infinite when not closing, 0 when already overlapping (gap <= 0).

    :param gap: bumper-to-bumper gap [m]
    :param closing_speed: rate at which the gap shrinks [m/s]
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(closing_speed > 0, gap / closing_speed, np.inf)
    return np.where(gap <= 0, 0.0, ttc)


class TTCBaseline(RuleBaseline):
    """Change when the time-to-collision to both C1 ahead and C3 behind exceeds ``threshold`` seconds.

    TTC = bumper-to-bumper gap / closing speed (ego faster than C1, or C3 faster than the ego); it is
    infinite when the gap is not closing, and 0 when the vehicles already overlap.
    """

    name = "ttc"
    default_threshold = 3.0
    unit = "s"

    def is_safe(self, si: np.ndarray) -> np.ndarray:
        lead_gap, follow_gap = self.gaps(si)
        ego_speed = si[:, EGO_SPEED]
        lead_ttc = time_to_collision(lead_gap, ego_speed - si[:, C1_SPEED])
        follow_ttc = time_to_collision(follow_gap, si[:, C3_SPEED] - ego_speed)
        return (lead_ttc > self.threshold) & (follow_ttc > self.threshold)


#: Policy names and their factories ``(threshold, env_config) -> Policy``.
POLICIES: dict[str, Callable[..., Policy]] = {
    "keep": lambda threshold=None, env_config=None: KeepPolicy(),
    "change": lambda threshold=None, env_config=None: ChangePolicy(),
    "masked-change": lambda threshold=None, env_config=None: MaskedChangePolicy(),
    "gap": lambda threshold=None, env_config=None: GapBaseline(threshold, env_config),
    "ttc": lambda threshold=None, env_config=None: TTCBaseline(threshold, env_config),
}


def make_policy(name: str, threshold: float | None = None, env_config: dict | None = None) -> Policy:
    """A policy by name: ``keep``, ``change``, ``masked-change`` (needs the shield), ``gap`` or ``ttc``.

    :param name: policy name
    :param threshold: threshold of ``gap`` [m] / ``ttc`` [s] (default: the class default; ignored by others)
    :param env_config: config overrides of the env (for de-normalising observations)
    :raises ValueError: for an unknown name or a bad threshold
    """
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose one of {', '.join(POLICIES)}")
    return POLICIES[name](threshold=threshold, env_config=env_config)

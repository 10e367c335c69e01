"""Episode results and their statistics: rates with 95% Wilson intervals, returns, reward components,
shield interventions, the actions taken and the lane changes and aborts started (by the policy or the shield).

:class:`EpisodeAccumulator` builds an episode's :class:`EpisodeResult` from its steps' ``info``, the same
on every backend (highway-env and SUMO through the env, the batched backend through ``BatchSimulator.info``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from highway_lc.envs.action import ACTION_NAMES, LONGITUDINAL_NAMES
from highway_lc.envs.reward import REWARD_COMPONENTS  # summed over an episode and averaged over episodes
from highway_lc.vehicle.ego import ABORTING, CHANGING

#: The manoeuvres whose starts are counted, and who started them.
MANOEUVRES = ("change", "abort")
STARTERS = ("policy", "shield")


@dataclass
class EpisodeResult:
    """Outcome of one episode."""

    seed: int
    episode_return: float
    success: bool
    collision: bool
    episode_time: float  # simulated seconds
    decisions: int
    interventions: int
    rewards: dict[str, float] = field(default_factory=dict)  # components summed over the episode
    aborts: int = 0  # lane changes the ego reversed back to its lane
    # The paper's episode: its code ends an episode when the lane change completes, so its returns sum the
    # rewards up to and including that step (the full return when the change never completes). None: not
    # recorded (evaluations saved before this field).
    return_to_change: float | None = None
    # The action statistics (None: not recorded, in evaluations saved before these fields).
    actions: dict[str, int] | None = None  # decisions at which the policy chose each action (ACTION_NAMES)
    shield_actions: dict[str, int] | None = None  # the shield's replacements, by the action executed instead
    # Manoeuvres started: a change (from the lane centre, or resumed during an abort) or an abort (during a
    # change), by the policy's own lateral command or by the shield's replacement of it.
    policy_changes: int | None = None
    shield_changes: int | None = None
    policy_aborts: int | None = None
    shield_aborts: int | None = None
    first_change_time: float | None = None  # decision time of the first change started [s] (None: none started)
    first_change_distance: float | None = None  # the ego's distance to the exit then [m]
    # The collision responsibility rule blamed the ego (highway_lc.envs.responsibility; False without a
    # collision). None: not recorded (evaluations saved before this field): unknown, neither at fault nor not.
    ego_at_fault: bool | None = None


def started_manoeuvre(before: dict, after: dict) -> str | None:
    """The manoeuvre a decision started, ``"change"``, ``"abort"`` or None, from the ``info`` before and after it.

    Read from the ego's mode and completion counters (every backend reports them), so a manoeuvre that starts
    and completes within the decision (a short abort at the start of a change) counts too.

    :param before: the ``info`` of the previous step (or of the reset)
    :param after: the ``info`` of the decision's step
    """
    was, now = before["lane_change_mode"], after["lane_change_mode"]
    if was != CHANGING and (now == CHANGING or after["completed_changes"] > before["completed_changes"]):
        return "change"
    if was == CHANGING and (now == ABORTING or after["completed_aborts"] > before["completed_aborts"]):
        return "abort"
    return None


class EpisodeAccumulator:
    """What an episode adds up from its steps' ``info``; every backend's rollout uses it.

    :param info: the reset's ``info`` (the ego's mode, counters and distance to the exit before the first decision)
    :param decision_period: seconds between two decisions (``1 / policy_frequency``)
    """

    def __init__(self, info: dict, decision_period: float) -> None:
        self.total, self.decisions, self.interventions = 0.0, 0, 0
        self.rewards = dict.fromkeys(REWARD_COMPONENTS, 0.0)
        self.to_change: float | None = None  # the return when the change completed (the paper's episode end)
        self.decision_period = float(decision_period)
        self.actions = dict.fromkeys(ACTION_NAMES, 0)
        self.shield_actions = dict.fromkeys(ACTION_NAMES, 0)
        self.starts = {(who, what): 0 for who in STARTERS for what in MANOEUVRES}
        self.first_change: tuple[float, float] | None = None  # (time, distance to the exit)
        self._before = info

    @property
    def return_to_change(self) -> float:
        """:attr:`EpisodeResult.return_to_change`: the full return when the change never completed."""
        return self.total if self.to_change is None else self.to_change

    def add(self, action: int, reward: float, info: dict) -> None:
        """One decision: the policy's ``action``, the step's ``reward`` and ``info`` (``info["shield"]`` if
        shielded)."""
        shield = info.get("shield")
        proposed, executed = (shield["proposed_action"], shield["executed_action"]) if shield else (action, action)
        self.actions[ACTION_NAMES[proposed]] += 1
        if executed != proposed:
            self.interventions += 1
            self.shield_actions[ACTION_NAMES[executed]] += 1
        what = started_manoeuvre(self._before, info)
        if what is not None:
            # The policy's when its own lateral command was executed (the shield may have changed the leader only).
            n = len(LONGITUDINAL_NAMES)
            who = "policy" if proposed // n == executed // n else "shield"
            self.starts[who, what] += 1
            if what == "change" and self.first_change is None:
                self.first_change = (self.decisions * self.decision_period, float(self._before["distance_to_exit"]))
        self._before = info
        self.total += float(reward)
        if self.to_change is None and info["is_success"]:
            self.to_change = self.total
        self.decisions += 1
        for key in REWARD_COMPONENTS:
            self.rewards[key] += float(info["rewards"][key])

    def result(self, seed: int, info: dict, episode_time: float) -> EpisodeResult:
        """The episode's :class:`EpisodeResult` after its last step.

        :param seed: its reset seed
        :param info: the last step's ``info``
        :param episode_time: simulated seconds
        """
        first_time, first_distance = self.first_change or (None, None)
        return EpisodeResult(
            seed=int(seed),
            episode_return=self.total,
            success=bool(info["is_success"]),
            collision=bool(info["crashed"]),
            episode_time=float(episode_time),
            decisions=self.decisions,
            interventions=self.interventions,
            rewards=self.rewards,
            aborts=int(info.get("completed_aborts", 0)),
            return_to_change=self.return_to_change,
            actions=self.actions,
            shield_actions=self.shield_actions,
            policy_changes=self.starts["policy", "change"],
            shield_changes=self.starts["shield", "change"],
            policy_aborts=self.starts["policy", "abort"],
            shield_aborts=self.starts["shield", "abort"],
            first_change_time=first_time,
            first_change_distance=first_distance,
            ego_at_fault=bool(info["ego_at_fault"]),
        )


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default); (0, 1) for no trials.

    :param successes: number of positive outcomes
    :param trials: number of trials
    :param z: normal quantile of the confidence level
    """
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    denominator = 1 + z**2 / trials
    centre = (p + z**2 / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z**2 / (4 * trials**2)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize(results: list[EpisodeResult]) -> dict:
    """Aggregate metrics of episodes (rates in [0, 1], 95% Wilson intervals, per-episode averages)."""
    n = len(results)
    successes = sum(r.success for r in results)
    collisions = sum(r.collision for r in results)
    decisions = sum(r.decisions for r in results)
    interventions = sum(r.interventions for r in results)
    returns = np.array([r.episode_return for r in results], dtype=float)
    to_change = [r.return_to_change for r in results if r.return_to_change is not None]
    return {
        "episodes": n,
        "success_rate": successes / n if n else 0.0,
        "success_rate_ci95": list(wilson_interval(successes, n)),
        "collision_rate": collisions / n if n else 0.0,
        "collision_rate_ci95": list(wilson_interval(collisions, n)),
        **ego_at_fault_rate(results),
        "average_return": float(returns.mean()) if n else 0.0,
        "return_std": float(returns.std()) if n else 0.0,
        # None unless every episode recorded it (a mean over a subset would not be the same episodes').
        "average_return_to_change": float(np.mean(to_change)) if n and len(to_change) == n else None,
        "mean_episode_time": float(np.mean([r.episode_time for r in results])) if n else 0.0,
        "decisions": decisions,
        "shield_interventions": interventions,
        "shield_intervention_rate": interventions / decisions if decisions else 0.0,
        "episodes_with_abort": sum(r.aborts > 0 for r in results),
        "action_statistics": action_statistics(results),
        "reward_components": {
            k: float(np.mean([r.rewards[k] for r in results])) if n else 0.0 for k in REWARD_COMPONENTS
        },
        "per_episode": [asdict(r) for r in results],
    }


def ego_at_fault_rate(results: list[EpisodeResult]) -> dict:
    """``ego_at_fault_rate`` and its 95% Wilson interval: the share of episodes whose collision the
    responsibility rule blames on the ego. None (both) unless every episode recorded it: an episode saved
    before the field is unknown, and a rate over a subset would not be the collision rate's episodes.
    """
    if not results or any(r.ego_at_fault is None for r in results):
        return {"ego_at_fault_rate": None, "ego_at_fault_rate_ci95": None}
    n, blamed = len(results), sum(bool(r.ego_at_fault) for r in results)
    return {"ego_at_fault_rate": blamed / n, "ego_at_fault_rate_ci95": list(wilson_interval(blamed, n))}


def action_statistics(results: list[EpisodeResult]) -> dict | None:
    """What the policy chose and the shield replaced, and the aborts started, over episodes.

    :return: ``action_shares`` (the policy's choices) and ``shield_replacement_shares`` (the actions the shield
        executed instead; they sum to the intervention rate), fractions of all decisions by action name; the
        share of episodes with an abort started by the policy and by the shield (95% Wilson intervals); the mean
        number of aborts and changes started per episode, by whom; the mean time [s] and distance to the exit
        [m] of the first change started, over the episodes that started one. None unless every episode
        recorded its actions (evaluations saved before them).
    """
    if not results or any(r.actions is None for r in results):
        return None
    n, decisions = len(results), sum(r.decisions for r in results)

    def share(field_name: str) -> dict[str, float]:
        return {
            a: sum(getattr(r, field_name)[a] for r in results) / decisions if decisions else 0.0 for a in ACTION_NAMES
        }

    stats: dict = {"action_shares": share("actions"), "shield_replacement_shares": share("shield_actions")}
    for who in STARTERS:
        with_abort = sum(getattr(r, f"{who}_aborts") > 0 for r in results)
        stats[f"{who}_abort_episode_rate"] = with_abort / n
        stats[f"{who}_abort_episode_rate_ci95"] = list(wilson_interval(with_abort, n))
    for who in STARTERS:
        for what in MANOEUVRES:
            stats[f"mean_{who}_{what}s"] = float(np.mean([getattr(r, f"{who}_{what}s") for r in results]))
    stats["mean_aborts"] = stats["mean_policy_aborts"] + stats["mean_shield_aborts"]
    first = [(r.first_change_time, r.first_change_distance) for r in results if r.first_change_time is not None]
    stats["episodes_with_change"] = len(first)
    stats["mean_first_change_time"] = float(np.mean([t for t, _ in first])) if first else None
    stats["mean_first_change_distance"] = float(np.mean([d for _, d in first])) if first else None
    return stats

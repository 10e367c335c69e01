"""Episode results and their statistics: rates with 95% Wilson intervals, returns, reward components,
shield interventions.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from highway_lc.envs.reward import REWARD_COMPONENTS  # summed over an episode and averaged over episodes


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
        "average_return": float(returns.mean()) if n else 0.0,
        "return_std": float(returns.std()) if n else 0.0,
        # None unless every episode recorded it (a mean over a subset would not be the same episodes').
        "average_return_to_change": float(np.mean(to_change)) if n and len(to_change) == n else None,
        "mean_episode_time": float(np.mean([r.episode_time for r in results])) if n else 0.0,
        "decisions": decisions,
        "shield_interventions": interventions,
        "shield_intervention_rate": interventions / decisions if decisions else 0.0,
        "episodes_with_abort": sum(r.aborts > 0 for r in results),
        "reward_components": {
            k: float(np.mean([r.rewards[k] for r in results])) if n else 0.0 for k in REWARD_COMPONENTS
        },
        "per_episode": [asdict(r) for r in results],
    }

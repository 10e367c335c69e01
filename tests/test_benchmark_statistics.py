"""The benchmark's statistical claims, over 100 seeded episodes of the default dense scenario (slow).

Run with ``pytest -m slow tests/test_benchmark_statistics.py`` (about 30 minutes on 2 cores). The
README's numbers for these policies come from ``highway-lc evaluate`` with the same seeds.
"""

import pytest

from highway_lc.experiments.evaluation.rollouts import evaluate_policy
from highway_lc.experiments.seeds import TUNING_SEED

EPISODES, SEED = 100, TUNING_SEED  # the README's reference points: tuning seeds, never the final evaluations'


pytestmark = pytest.mark.slow(reason="statistical checks over many whole episodes (minutes each)")


def test_keep_lane_forever_never_succeeds():
    metrics = evaluate_policy("keep", episodes=EPISODES, seed=SEED)
    assert metrics["success_rate"] == 0.0


@pytest.fixture(scope="module")
def change_at_once():
    return evaluate_policy("change", episodes=EPISODES, seed=SEED)


def test_changing_at_once_collides_often(change_at_once):
    assert change_at_once["collision_rate"] >= 0.10


def test_the_shield_cuts_the_reckless_policy_collisions(change_at_once):
    shielded = evaluate_policy("change", episodes=EPISODES, seed=SEED, shield=True)
    assert shielded["collision_rate"] <= 0.02
    assert shielded["collision_rate"] < change_at_once["collision_rate"]

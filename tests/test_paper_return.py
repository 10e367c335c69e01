"""The paper's episode definition (issue 17): the return up to the step where the lane change completes,
recorded next to the full-episode return, summarised and shown in Table II."""

from __future__ import annotations

import pytest

from highway_lc.experiments.analysis.reports import format_summary, table_markdown, table_rows
from highway_lc.experiments.env_factory import make_env
from highway_lc.experiments.evaluation.rollouts import run_episode
from highway_lc.experiments.evaluation.statistics import EpisodeResult, summarize
from highway_lc.policies.baselines import TTCBaseline

#: The hard level's short road: episodes of ~25 s.
SHORT = {"distance_to_exit": 300.0, "onramp_position": 100.0, "traffic_density": 15.0, "onramp_flow": 200.0}


def test_return_to_change_is_the_return_of_an_episode_that_ends_at_the_change():
    seed = 30_000_001
    full_env = make_env("highway-env", SHORT)
    ended_env = make_env("highway-env", {**SHORT, "terminate_on_success": True})
    try:
        full = run_episode(full_env, TTCBaseline(2.0, env_config=SHORT), seed)
        ended = run_episode(ended_env, TTCBaseline(2.0, env_config=SHORT), seed)
    finally:
        full_env.close()
        ended_env.close()
    assert full.success and ended.success
    assert ended.decisions < full.decisions  # the full episode goes on to the exit
    # The same scene and actions up to the change: the same rewards (no bit-identity claim: summed floats).
    assert full.return_to_change == pytest.approx(ended.episode_return, rel=1e-9, abs=1e-9)
    assert ended.return_to_change == pytest.approx(ended.episode_return, rel=1e-12, abs=1e-12)
    # Every reward term is <= 0: the longer sum is the smaller.
    assert full.episode_return < full.return_to_change


def _result(seed: int, ret: float, to_change: float | None) -> EpisodeResult:
    return EpisodeResult(
        seed, ret, True, False, 10.0, 20, 0, {"comfort": 0.0, "efficiency": ret, "safety": 0.0}, 0, to_change
    )


def test_summary_and_table_two_show_it_only_when_every_episode_has_it():
    metrics = summarize([_result(0, -10.0, -4.0), _result(1, -20.0, -6.0)])
    assert metrics["average_return_to_change"] == pytest.approx(-5.0)
    assert metrics["per_episode"][0]["return_to_change"] == -4.0
    old = summarize([_result(0, -10.0, None), _result(1, -20.0, -6.0)])  # e.g. merged with an old file's rows
    assert old["average_return_to_change"] is None
    table = table_markdown({"ttc(2)": metrics, "old": old}).splitlines()
    assert "average return to the change (paper's episode)" in table[0]
    assert table[2].startswith("| ttc(2) | -15.00 | -5.00 |") and table[3].startswith("| old | -15.00 | - |")
    assert table_rows({"ttc(2)": metrics})[0]["average_return_to_change"] == -5.0
    assert "to the change (paper's episode)  -5.00" in format_summary("ttc(2)", {**metrics, "seed": 0})
    saved_before = {k: v for k, v in metrics.items() if k != "average_return_to_change"}  # a file written before
    assert "| x | -15.00 | - |" in table_markdown({"x": saved_before})


def test_the_batched_rollout_sums_the_same_way():
    """One accumulator for every backend's rollout: the return to the change is the sum up to the first success."""
    from highway_lc.experiments.evaluation.statistics import EpisodeAccumulator

    rewards = {"comfort": 0.0, "efficiency": -1.0, "safety": 0.0}
    start = {"lane_change_mode": "idle", "completed_changes": 0, "completed_aborts": 0, "distance_to_exit": 800.0}
    sums = EpisodeAccumulator(start, 0.5)
    for reward, success in ((-1.0, False), (-2.0, True), (-4.0, True)):
        sums.add(0, reward, {**start, "is_success": success, "rewards": rewards})
    assert (sums.total, sums.return_to_change) == (-7.0, -3.0)
    never = EpisodeAccumulator(start, 0.5)
    never.add(0, -5.0, {**start, "is_success": False, "rewards": rewards})
    assert never.return_to_change == -5.0

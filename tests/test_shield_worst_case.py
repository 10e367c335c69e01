"""The shield's worst-case mode: stricter than the model where a neighbour's bounds allow a collision, equal
where they do not; its mode's validation; the command line's ``--shield [MODE]``."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import make_empty_env

from highway_lc import SafetyShield
from highway_lc.cli.main import build_parser
from highway_lc.policies.worst_case import CHECKS, WorstCasePredictor, hardest_braking, rss_distance
from highway_lc.road.perturbations import DriverPerturbation

CHANGES = [2, 3]  # change, following either leader


def _masks(env, mode: str) -> np.ndarray:
    return SafetyShield(env, mode=mode).action_masks()


def test_a_close_faster_follower_in_the_target_lane_is_allowed_by_the_model_and_refused_by_the_worst_case():
    env = make_empty_env(ego_initial_speed=20.0)
    # The model's follower brakes by IDM once the ego is in its lane, in time; accelerating for 0.6 s more
    # and braking no harder than the ego, it would not.
    env.add_vehicle(env.geometry.target_lane, x=-20.0, speed=24.0, target_speed=24.0)
    assert _masks(env, "model")[CHANGES].all()
    assert not _masks(env, "worst-case")[CHANGES].any()
    assert _masks(env, "worst-case")[[0, 1]].all()  # lane keeping stays allowed: the fallback


def test_a_far_follower_and_a_far_leader_are_allowed_by_both():
    env = make_empty_env(ego_initial_speed=20.0)
    env.add_vehicle(env.geometry.target_lane, x=-90.0, speed=20.0)
    env.add_vehicle(env.geometry.target_lane, x=40.0, speed=20.0)
    assert _masks(env, "model").all()
    assert _masks(env, "worst-case").all()


def test_worst_case_replaces_the_change_by_lane_keeping():
    env = make_empty_env(ego_initial_speed=20.0)
    env.add_vehicle(env.geometry.target_lane, x=-20.0, speed=24.0, target_speed=24.0)
    shield = SafetyShield(env, mode="worst-case")
    assert shield.replacement(2) in (0, 1)
    assert SafetyShield(env, mode="model").replacement(2) == 2


def test_worst_case_is_at_least_as_strict_as_the_model_in_traffic():
    env = gym.make("highway_lc:exit-lane-change-v0")
    env.reset(seed=5)
    base = env.unwrapped
    model, worst = SafetyShield(env, mode="model"), SafetyShield(env, mode="worst-case")
    for _ in range(8):
        m, w = model.predictor.clearances(base), worst.predictor.clearances(base)
        assert np.all(w <= m)
        env.step(0)
    env.close()


def test_a_leader_that_brake_checks_needs_a_longer_gap_than_its_comfort_braking():
    # A brake check (6 m/s^2) overrides the IDM's 4.5 m/s^2 limit: RSS's gap to a leader in the target lane
    # grows from ~7 m to ~18 m at 20 m/s, so a change behind one 22 m ahead is refused only if it brake-checks.
    masks = {}
    for checks in (False, True):
        env = make_empty_env(ego_initial_speed=20.0)
        leader = env.add_vehicle(env.geometry.target_lane, x=22.0, speed=20.0)
        if checks:
            leader.perturbation = DriverPerturbation(0, 0.05, 6.0, 15, np.random.default_rng(0))
        env.vehicle.observe_surroundings()
        assert hardest_braking(leader) == (6.0 if checks else 4.5)
        masks[checks] = _masks(env, "worst-case")
    assert masks[False][3] and not masks[True][3]  # change, following the target lane's leader
    checks = SafetyShield(env, mode="worst-case").predictor.check_scores(env)
    assert checks["leader_now"][3] < 0 <= checks["model"][3]  # what refuses it: the leader, now


def test_check_scores_name_the_check_that_refuses_and_make_the_score():
    env = make_empty_env(ego_initial_speed=20.0)
    env.add_vehicle(env.geometry.target_lane, x=-20.0, speed=24.0, target_speed=24.0)  # a close faster follower
    predictor = WorstCasePredictor()
    checks = predictor.check_scores(env)
    assert set(checks) == set(CHECKS)
    assert (checks["follower"][CHANGES] < 0).all() and (checks["model"][CHANGES] >= 0).all()
    assert np.isinf(checks["follower"][[0, 1]]).all()  # lane keeping never starts to overlap it
    np.testing.assert_array_equal(np.min(np.stack(list(checks.values())), axis=0), predictor.clearances(env))


def test_rss_distance():
    # equal speeds and braking, no response time: no distance needed; a 1 s response at 20 m/s: 20 m
    assert rss_distance(20.0, 20.0, 0.0, 0.0, 4.5, 4.5) == 0.0
    assert rss_distance(20.0, 20.0, 1.0, 0.0, 4.5, 4.5) == pytest.approx(20.0)
    assert rss_distance(10.0, 30.0, 0.0, 0.0, 4.5, 4.5) == 0.0  # a faster leader


def test_bad_mode_is_refused_by_name():
    env = make_empty_env()
    with pytest.raises(ValueError, match="'optimistic'"):
        SafetyShield(env, mode="optimistic")
    with pytest.raises(ValueError, match="reaction_delay"):
        WorstCasePredictor(reaction_delay=-1.0)


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        ([], False),
        (["--shield"], "model"),
        (["--shield", "worst-case"], "worst-case"),
        (["--shield", "model"], "model"),
    ],
)
def test_cli_shield_option_parses(argv, expected):
    args = build_parser().parse_args(["evaluate", "--policy", "keep", *argv, "--episodes", "1"])
    assert args.shield == expected


def test_the_worst_case_shield_evaluates_on_the_batched_backend_as_on_highway_env():
    """The compiled worst-case shield (``--shield worst-case --backend batched``) against ``SafetyShield``'s on the
    same seeds: the same outcomes and returns (the scores' equality is tests/test_batched_shield.py's)."""
    from highway_lc.experiments.evaluation.rollouts import evaluate_policy

    runs = {
        backend: evaluate_policy(
            "change", {"duration": 15.0}, episodes=2, seed=25_000_000, shield="worst-case", backend=backend
        )
        for backend in ("highway-env", "batched")
    }
    for backend, run in runs.items():
        assert run["shield_mode"] == "worst-case", backend
    a, b = (runs[k]["per_episode"] for k in ("highway-env", "batched"))
    assert [e["success"] for e in a] == [e["success"] for e in b]
    np.testing.assert_allclose([e["episode_return"] for e in a], [e["episode_return"] for e in b], atol=1e-6)
    assert [e["interventions"] for e in a] == [e["interventions"] for e in b]
    assert runs["batched"]["shield_interventions"] > 0  # the shield did refuse changes the rule proposed


def test_refusals_count_the_binding_check_of_each_refused_proposal():
    from highway_lc.experiments.stress.refusals import refusals, refusals_markdown
    from highway_lc.policies.baselines import make_policy

    seeds = [25_000_001]  # dense traffic: the change the rule proposes at once is refused (a follower)
    counts, proposed, successes = refusals(make_policy("change"), {"duration": 10.0}, seeds)
    assert proposed > 0 and 0 < sum(counts.values()) <= proposed and set(counts) <= set(CHECKS)
    assert successes == 0
    table = refusals_markdown(counts, proposed, successes, seeds)
    assert f"proposed {proposed} changes" in table and "| follower |" in table

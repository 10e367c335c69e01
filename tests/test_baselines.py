"""Rule-based and naive policies: criteria on hand-built observations, batches, real scenes."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_empty_env

from highway_lc.envs.observation import OBSERVATION_SIZE
from highway_lc.policies.baselines import (
    ChangePolicy,
    GapBaseline,
    KeepPolicy,
    MaskedChangePolicy,
    TTCBaseline,
    make_policy,
    observation_scales,
    time_to_collision,
)

SCALES = observation_scales()


def observation(
    c1_dx: float = 100.0, c3_dx: float = -100.0, ego_v: float = 25.0, c1_v: float = 25.0, c3_v: float = 25.0
) -> np.ndarray:
    """A normalised observation with the given target-lane leader C1 and follower C3 (SI inputs)."""
    si = np.zeros(OBSERVATION_SIZE)
    si[0], si[1] = 800.0, ego_v
    si[5], si[6] = 100.0, ego_v  # C0 far ahead
    si[13], si[14] = -100.0, ego_v  # C2 far behind
    si[9], si[10] = c1_dx, c1_v
    si[17], si[18] = c3_dx, c3_v
    return (si / SCALES).astype(np.float32)


def lateral(action) -> int:
    return int(action) // 2


def test_scales_match_the_env(light_env):
    env = light_env.unwrapped
    np.testing.assert_allclose(observation_scales(dict(env.config)), env.observation_type.scales())
    np.testing.assert_allclose(observation_scales({"perception_distance": 150.0})[5], 150.0)


def test_gap_uses_bumper_to_bumper_distance():
    policy = GapBaseline(10.0)
    # 15.5 m centre to centre = 10.5 m gap > 10: change; 14.5 m = 9.5 m gap: abort (= wait while idle).
    assert lateral(policy.predict(observation(c1_dx=15.5))[0]) == 1
    assert lateral(policy.predict(observation(c1_dx=14.5))[0]) == 2
    assert lateral(policy.predict(observation(c3_dx=-14.5))[0]) == 2
    assert lateral(policy.predict(observation(c3_dx=-15.5))[0]) == 1


def test_ttc_counts_only_closing_vehicles():
    policy = TTCBaseline(3.0)
    # Follower 20 m behind (15 m gap), 10 m/s faster: TTC 1.5 s -> abort; 2 m/s faster: 7.5 s -> change.
    assert lateral(policy.predict(observation(c3_dx=-20.0, c3_v=35.0))[0]) == 2
    assert lateral(policy.predict(observation(c3_dx=-20.0, c3_v=27.0))[0]) == 1
    # A close leader pulling away is never a collision course; an overlapping one always is.
    assert lateral(policy.predict(observation(c1_dx=8.0, c1_v=30.0))[0]) == 1
    assert lateral(policy.predict(observation(c1_dx=3.0, c1_v=30.0))[0]) == 2
    np.testing.assert_array_equal(
        time_to_collision(np.array([10.0, 10.0, -1.0]), np.array([5.0, -1.0, 3.0])), [2.0, np.inf, 0.0]
    )


def test_rules_follow_the_current_lane_leader_by_default():
    assert GapBaseline().predict(observation())[0] == 2  # change + follow current-lane leader
    assert GapBaseline().predict(observation(c1_dx=6.0))[0] == 4  # abort + follow current-lane leader
    assert GapBaseline(follow_target=True).predict(observation())[0] == 3


def test_batch_and_single_shapes():
    batch = np.stack([observation(), observation(c1_dx=6.0), observation(c3_dx=-6.0)])
    for policy in (GapBaseline(), TTCBaseline(), KeepPolicy(), ChangePolicy()):
        actions, state = policy.predict(batch, state="s", episode_start=np.ones(3, bool), deterministic=True)
        assert actions.shape == (3,) and actions.dtype == np.int64 and state == "s"
        single, _ = policy.predict(batch[1])
        assert single.shape == () and single == actions[1]
    np.testing.assert_array_equal(GapBaseline().predict(batch)[0], [2, 4, 4])
    assert KeepPolicy().predict(batch[0])[0] == 0 and ChangePolicy().predict(batch[0])[0] == 2
    with pytest.raises(ValueError, match="shape"):
        GapBaseline().predict(np.zeros(20))


def test_registry():
    assert isinstance(make_policy("keep"), KeepPolicy)
    assert isinstance(make_policy("change"), ChangePolicy)
    assert make_policy("gap").threshold == 10.0
    assert make_policy("ttc", threshold=2.5).threshold == 2.5
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        make_policy("nope")
    with pytest.raises(ValueError, match="threshold"):
        make_policy("gap", threshold=-1.0)


def test_gap_baseline_in_a_hand_built_scene():
    """From the env's own observation: a car beside the ego blocks the change; once it is gone, change."""
    env = make_empty_env(fast_simulation=True)
    try:
        target = env.vehicle.target_lane
        blocker = env.add_vehicle(target, 2.0, env.vehicle.speed)
        policy = GapBaseline(10.0, dict(env.config))
        assert lateral(policy.predict(env.observation_type.observe())[0]) == 2
        env.road.vehicles.remove(blocker)
        assert lateral(policy.predict(env.observation_type.observe())[0]) == 1
    finally:
        env.close()


def masks(*allowed: int) -> np.ndarray:
    row = np.zeros(6, dtype=bool)
    row[list(allowed)] = True
    return row


@pytest.mark.parametrize(
    "allowed, expected",
    [
        ((0, 1, 2, 3, 4, 5), 2),  # change, following the current-lane leader, whenever allowed
        ((0, 1, 3, 4, 5), 0),  # change masked: keep
        ((1, 3, 4, 5), 4),  # keep masked too: abort
        ((1, 3, 5), 1),  # nothing with the current-lane leader: keep behind the target-lane one
        ((3, 5), 3),
        ((5,), 5),
    ],
)
def test_masked_change_takes_the_first_allowed_action(allowed, expected):
    action, _ = MaskedChangePolicy().predict(observation(), action_masks=masks(*allowed))
    assert int(action) == expected


def test_masked_change_batches_and_refuses_bad_masks():
    policy = make_policy("masked-change")
    batch = np.stack([observation()] * 2)
    actions, _ = policy.predict(batch, action_masks=np.stack([masks(0, 2), masks(0)]))
    assert actions.tolist() == [2, 0]
    with pytest.raises(ValueError, match="needs the shield's action masks"):
        policy.predict(observation())
    with pytest.raises(ValueError, match="shape"):
        policy.predict(batch, action_masks=masks(0))
    with pytest.raises(ValueError, match="allow no action"):
        policy.predict(observation(), action_masks=np.zeros(6, dtype=bool))


def test_masked_change_needs_the_shield_and_is_never_replaced():
    """Behind the shield it gets the masks, so the shield never replaces its action; without it, a clear error."""
    from highway_lc.experiments.evaluation.rollouts import evaluate_policy
    from highway_lc.policies.loading import EvaluationError

    config = {"traffic_density": 35.0, "distance_to_exit": 300.0, "onramp_position": 100.0}
    with pytest.raises(EvaluationError, match="needs the shield"):
        evaluate_policy("masked-change", config, episodes=1, seed=3, backend="batched")
    metrics = evaluate_policy("masked-change", config, episodes=4, seed=3, shield=True, backend="batched")
    assert metrics["episodes"] == 4 and metrics["decisions"] > 0
    assert metrics["shield_interventions"] == 0
    assert metrics["collision_rate"] == 0.0

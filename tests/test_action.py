"""The Discrete(6) action: decoding and bad input."""

import numpy as np
import pytest

from highway_lc.envs.action import describe_action, split_action


@pytest.mark.parametrize(
    "action, expected", [(0, (0, 0)), (1, (0, 1)), (2, (1, 0)), (3, (1, 1)), (4, (2, 0)), (5, (2, 1))]
)
def test_split(action, expected):
    assert split_action(action) == expected
    assert split_action(np.int64(action)) == expected
    assert split_action(np.array(action)) == expected


@pytest.mark.parametrize("bad", [-1, 6, 2.0, "2", None, True, np.array([1, 2]), np.array([2]), np.array(1.0)])
def test_bad_actions_raise(bad):
    with pytest.raises(ValueError, match="action must be an integer in 0..5"):
        split_action(bad)


def test_env_rejects_bad_action_before_simulating(empty_env):
    time, position = empty_env.time, empty_env.vehicle.position.copy()
    with pytest.raises(ValueError, match="got 7"):
        empty_env.step(7)
    assert empty_env.time == time and np.array_equal(empty_env.vehicle.position, position)


def test_describe():
    assert describe_action(3) == "change + follow target-lane leader"
    assert describe_action(4) == "abort + follow current-lane leader"


def test_encode_is_the_inverse_of_split_action():
    from highway_lc.envs.action import ABORT, ACTIONS_COUNT, CHANGE, FOLLOW_TARGET, check_action, encode

    assert [encode(*split_action(action)) for action in range(ACTIONS_COUNT)] == list(range(ACTIONS_COUNT))
    assert encode(np.array([CHANGE, ABORT]), FOLLOW_TARGET).tolist() == [3, 5]  # the baselines' batched use
    assert type(check_action(np.int64(4))) is int


def test_baselines_read_the_features_the_observation_table_documents():
    from highway_lc.policies import baselines

    # The table in highway_lc/envs/observation.py: 1 ego speed, 5+4k distance, 6+4k speed of Ck.
    assert (baselines.EGO_SPEED, baselines.C1_DISTANCE, baselines.C1_SPEED) == (1, 9, 10)
    assert (baselines.C3_DISTANCE, baselines.C3_SPEED) == (17, 18)

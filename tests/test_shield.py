"""The safety shield: labels, replacement, masks, penalty, vectorised use."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import make_empty_env

from highway_lc import SafetyShield
from highway_lc.policies.shield import footprint_half_extents
from highway_lc.vehicle.ego import CHANGING


def _run(env, action, steps):
    info = {}
    for _ in range(steps):
        _, _, terminated, _, info = env.step(action)
        if terminated:
            break
    return info


def _alongside_scene():
    env = make_empty_env(ego_initial_speed=20.0)
    env.add_vehicle(env.geometry.target_lane, x=2.0, speed=20.0)  # right beside the ego
    return env


def test_unshielded_change_into_a_neighbour_collides():
    info = _run(_alongside_scene(), 2, 12)
    assert info["crashed"]


def test_shielded_change_does_not_collide_and_is_replaced():
    env = SafetyShield(_alongside_scene(), penalty=-2.0)
    _, reward, _, _, info = env.step(2)
    assert info["shield"] == {
        "intervened": True,
        "proposed_action": 2,
        "executed_action": info["shield"]["executed_action"],
        "penalty": -2.0,
    }
    assert info["shield"]["executed_action"] in (0, 1)  # lane keeping
    assert info["rewards"]["shield_penalty"] == -2.0
    assert info["rewards"]["safety"] == pytest.approx(info["rewards"]["near_collision"] - 2.0)
    info = _run(env, 2, 12)
    assert not info["crashed"]


def test_safe_actions_are_left_alone_on_an_empty_road():
    env = SafetyShield(make_empty_env(ego_initial_speed=25.0))
    for action in [2, 2, 3, 4, 5, 2]:
        _, _, _, _, info = env.step(action)
        assert not info["shield"]["intervened"] and info["shield"]["executed_action"] == action
        assert info["shield"]["penalty"] == 0.0
    assert env.action_masks().all()


def test_abort_replaces_a_change_that_runs_into_a_fast_follower():
    env = make_empty_env(ego_initial_speed=20.0)
    shield = SafetyShield(env)
    shield.step(2)
    shield.step(2)  # 1 s into the change
    assert env.vehicle.mode == CHANGING
    env.add_vehicle(env.geometry.target_lane, x=env.vehicle.position[0] - 12.0, speed=30.0, target_speed=30.0)
    env.vehicle.observe_surroundings()
    _, _, _, _, info = shield.step(0)  # "keep" continues the change: catastrophic here
    assert info["shield"]["intervened"] and info["shield"]["executed_action"] in (4, 5)
    info = _run(shield, 2, 16)
    assert not info["crashed"]


def _crawling_ego_scene():
    """A crawling ego (2 m/s) behind a crawling leader; a car at 8 m/s comes up the target lane from behind."""
    env = make_empty_env(ego_initial_speed=2.0)
    env.add_vehicle(env.geometry.target_lane - 1, x=15.0, speed=2.0)
    env.add_vehicle(env.geometry.target_lane, x=-12.0, speed=8.0)
    return env


def test_yawed_slow_ego_is_not_sideswiped_by_a_passing_car():
    # At 2 m/s the change yaws the ego by ~0.3 rad: its rotated rectangle reaches ~1.7 m to the side,
    # not 1 m. An axis-aligned footprint (the first shield) let the passing car side-swipe it.
    assert _run(_crawling_ego_scene(), 2, 14)["crashed"]
    shield = SafetyShield(_crawling_ego_scene())
    interventions = 0
    for _ in range(14):
        _, _, _, _, info = shield.step(2)
        interventions += info["shield"]["intervened"]
        assert not info["crashed"]
    assert interventions > 0


def test_footprint_extents_grow_with_yaw():
    hx, hy = footprint_half_extents(20.0, 0.0)
    assert (hx, hy) == pytest.approx((2.5, 1.0))
    hx, hy = footprint_half_extents(np.array([2.0, 20.0]), np.array([0.8, 0.8]))
    assert hy[0] > 1.8 > 1.2 > hy[1] > 1.0  # slow and yawed: far wider than the 1 m half width
    assert np.all(hx <= np.hypot(2.5, 1.0) + 1e-9)  # never beyond the half diagonal


def test_masks_agree_with_the_replacement_rule(light_env):
    shield = SafetyShield(light_env)
    shield.reset(seed=5)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(40):
        mask = shield.action_masks()
        assert mask.dtype == bool and mask.shape == (6,) and mask.any()
        for action in range(6):
            replacement = shield.replacement(action)
            assert (replacement == action) == bool(mask[action])
            assert mask[replacement]
            checked += 1
        _, _, terminated, truncated, info = shield.step(int(rng.integers(6)))
        assert mask[info["shield"]["executed_action"]]
        if terminated or truncated:
            break
    assert checked >= 60


def _make_shielded():
    return SafetyShield(gym.make("highway_lc:exit-lane-change-light-v0"))


def test_works_under_vec_envs_and_with_maskable_ppo():
    from sb3_contrib.common.maskable.utils import get_action_masks
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    for vec in (DummyVecEnv([_make_shielded]), SubprocVecEnv([_make_shielded, _make_shielded], start_method="spawn")):
        try:
            vec.reset()
            masks = get_action_masks(vec)
            assert masks.shape == (vec.num_envs, 6) and masks.any(axis=1).all()
            _, _, _, infos = vec.step(np.full(vec.num_envs, 2))
            assert all("shield" in info for info in infos)
        finally:
            vec.close()


def test_rejects_positive_penalty(empty_env):
    with pytest.raises(ValueError, match="penalty must be <= 0"):
        SafetyShield(empty_env, penalty=1.0)

"""The batched safety shield against the object model's (``TrajectoryPredictor`` / ``SafetyShield``).

Same scenes on both sides (the highway-env backend's scene loaded into the batch, or the same seed):
the clearance scores of all six actions, the masks, the replacements, and whole shielded episodes
(``info["shield"]``, rewards, scene) side by side.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EMPTY_ROAD, make_empty_env

from highway_lc import SafetyShield
from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.envs.env import ExitLaneChangeEnv
from highway_lc.policies.shield import TrajectoryPredictor, WorstCasePredictor
from highway_lc.vehicle.ego import ABORTING, CHANGING
from tests.test_batched import assert_same

TOLERANCE = 1e-6
#: Random actions that change and abort often (so decisions fall mid-change and mid-abort).
ACTION_WEIGHTS = np.array([0.1, 0.1, 0.3, 0.1, 0.3, 0.1])


def assert_scores_equal(batched: np.ndarray, expected: np.ndarray) -> None:
    """Equal within the tolerance, +inf exactly where the object model has +inf."""
    assert (np.isinf(batched) == np.isinf(expected)).all(), (batched, expected)
    finite = np.isfinite(expected)
    np.testing.assert_allclose(batched[finite], expected[finite], rtol=0, atol=TOLERANCE)


def compare_decisions(config: dict, seeds, decisions: int, mode: str = "model") -> dict:
    """Random-action episodes on the highway-env backend; at every decision its scene is loaded into the
    batch and the scores, masks and all six replacements compared (the shield in ``mode``). Returns what the
    decisions covered."""
    sim = BatchSimulator(1, config, shield=mode)
    predictor = WorstCasePredictor() if mode == "worst-case" else TrajectoryPredictor()
    seen = {"decisions": 0, "changing": 0, "aborting": 0, "slow": 0, "catastrophic": 0, "replaced": 0, "inf": 0}
    for seed in seeds:
        env = ExitLaneChangeEnv(config=dict(config))
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(decisions):
            sim.load_scene(0, env)
            expected = predictor.clearances(env)
            assert_scores_equal(sim.shield_scores()[0], expected)
            shield = SafetyShield(env, mode=mode)
            np.testing.assert_array_equal(sim.action_masks()[0], shield.action_masks())
            for action in range(6):
                assert sim.replacements(np.array([action]))[0] == shield.replacement(action)
            ego = env.vehicle
            seen["decisions"] += 1
            seen["changing"] += ego.mode == CHANGING
            seen["aborting"] += ego.mode == ABORTING
            seen["slow"] += ego.speed < 5.0
            seen["catastrophic"] += bool((expected < 0).any())
            seen["replaced"] += any(shield.replacement(a) != a for a in range(6))
            seen["inf"] += bool(np.isinf(expected).any())
            _, _, terminated, truncated, _ = env.step(int(rng.choice(6, p=ACTION_WEIGHTS)))
            if terminated or truncated:
                break
    return seen


def test_scores_masks_and_replacements_equal_the_object_model_on_random_episodes():
    seen = compare_decisions({}, seeds=[0, 1], decisions=25)
    assert seen["changing"] >= 5 and seen["aborting"] >= 3 and seen["catastrophic"] >= 3, seen


def test_scores_equal_the_object_model_in_dense_traffic_with_a_slow_ego():
    config = {"traffic_density": 35.0, "ego_initial_speed": 3.0}
    seen = compare_decisions(config, seeds=[4, 6], decisions=25)
    assert seen["slow"] >= 5 and seen["catastrophic"] >= 5 and seen["replaced"] >= 5, seen


@pytest.mark.parametrize(
    "config",
    [{}, {"brake_check_rate": 0.05, "brake_check_decel": 6.0}, {"traffic_density": 35.0, "ego_initial_speed": 3.0}],
    ids=["nominal", "brake-checks", "dense-slow"],
)
def test_worst_case_scores_masks_and_replacements_equal_the_object_model(config):
    """The compiled worst-case mode against ``WorstCasePredictor`` (its checks refuse some changes the model
    allows: the decisions must include such refusals for the comparison to mean anything)."""
    seen = compare_decisions(config, seeds=[0, 3], decisions=20, mode="worst-case")
    assert seen["changing"] >= 3 and seen["catastrophic"] >= 5 and seen["replaced"] >= 5, seen


def test_a_bad_shield_mode_is_refused():
    with pytest.raises(ValueError, match="shield must be"):
        BatchSimulator(1, {}, shield="robust")


def test_scores_of_a_stopped_ego_on_an_empty_road_and_behind_a_stopped_car():
    env = make_empty_env(ego_initial_speed=0.0)
    sim = BatchSimulator(1, {**EMPTY_ROAD, "ego_initial_speed": 0.0}, shield=True)
    sim.load_scene(0, env)
    scores = sim.shield_scores()[0]
    assert np.isinf(scores).all()  # nothing to overlap
    env.add_vehicle(env.geometry.target_lane - 1, x=12.0, speed=0.0)
    env.add_vehicle(env.geometry.target_lane, x=-20.0, speed=15.0)
    env.vehicle.observe_surroundings()
    sim.load_scene(0, env)
    scores = sim.shield_scores()[0]
    assert np.isfinite(scores).all()  # both cars overlap the ego's footprint at some point
    assert_scores_equal(scores, TrajectoryPredictor().clearances(env))


def _alongside_scene():
    env = make_empty_env(ego_initial_speed=20.0)
    env.add_vehicle(env.geometry.target_lane, x=2.0, speed=20.0)  # right beside the ego
    env.vehicle.observe_surroundings()
    return env


def test_a_catastrophic_change_is_replaced_and_penalised():
    env = _alongside_scene()
    sim = BatchSimulator(1, {**EMPTY_ROAD, "ego_initial_speed": 20.0}, shield=True, shield_penalty=-2.0)
    sim.load_scene(0, env)
    scores = sim.shield_scores()[0]
    assert scores[2] < 0 and scores[0] >= 0  # changing (following the current leader) is catastrophic
    assert not sim.action_masks()[0, 2]
    sim.step(np.array([2]))
    info = sim.info(0)
    expected = SafetyShield(env, penalty=-2.0)
    _, reward, _, _, expected_info = expected.step(2)
    assert info["shield"] == expected_info["shield"]
    assert info["shield"]["intervened"] and info["shield"]["executed_action"] in (0, 1)
    assert info["shield"]["penalty"] == -2.0 and info["action"] == info["shield"]["executed_action"]
    assert info["rewards"]["shield_penalty"] == -2.0
    assert info["rewards"]["safety"] == pytest.approx(info["rewards"]["near_collision"] - 2.0)
    assert sim.reward()[0] == pytest.approx(reward, abs=TOLERANCE)
    for key, value in expected_info["rewards"].items():
        assert info["rewards"][key] == pytest.approx(value, abs=TOLERANCE), key
    for _ in range(12):  # insisting on the change: never executed into the neighbour
        sim.step(np.array([2]))
    assert not sim.crashed()[0]


def test_a_change_into_a_fast_follower_is_aborted():
    env = make_empty_env(ego_initial_speed=20.0)
    shield = SafetyShield(env)
    sim = BatchSimulator(1, {**EMPTY_ROAD, "ego_initial_speed": 20.0}, shield=True)
    sim.load_scene(0, env)
    for _ in range(2):  # 1 s into the change
        shield.step(2)
        sim.step(np.array([2]))
    env.add_vehicle(env.geometry.target_lane, x=env.vehicle.position[0] - 12.0, speed=30.0, target_speed=30.0)
    env.vehicle.observe_surroundings()
    sim.load_scene(0, env)
    _, _, _, _, info = shield.step(0)  # "keep" continues the change: catastrophic here
    sim.step(np.array([0]))
    assert sim.info(0)["shield"] == info["shield"]
    assert info["shield"]["intervened"] and info["shield"]["executed_action"] in (4, 5)


def run_shielded_side_by_side(seeds, config: dict | None = None) -> int:
    """Whole shielded episodes of random actions, ``SafetyShield(env)`` and one shielded batch of
    ``len(seeds)`` envs stepped together; everything compared after every decision. Returns the
    interventions seen."""
    config = config or {}
    sim = BatchSimulator(len(seeds), config, shield=True)
    sim.reset_envs(range(len(seeds)), seeds)
    envs = [SafetyShield(ExitLaneChangeEnv(config=dict(config))) for _ in seeds]
    for env, seed in zip(envs, seeds, strict=True):
        env.reset(seed=seed)
    rngs = [np.random.default_rng(seed) for seed in seeds]
    running = np.ones(len(seeds), dtype=bool)
    interventions = 0
    while running.any():
        actions = np.array([rng.choice(6, p=ACTION_WEIGHTS) for rng in rngs], dtype=np.int64)
        sim.step(actions, running)
        for e in np.flatnonzero(running):
            obs, reward, terminated, truncated, info = envs[e].step(int(actions[e]))
            assert_same(envs[e].unwrapped, sim, e, obs, reward, terminated, info)
            assert sim.info(e)["shield"] == info["shield"]
            assert sim.info(e)["action"] == info["action"]
            interventions += info["shield"]["intervened"]
            running[e] = not (terminated or truncated)
    return interventions


def test_shielded_episodes_side_by_side_match():
    assert run_shielded_side_by_side([4, 5]) >= 3


@pytest.mark.slow(reason="ten whole dense-traffic episodes with the shield on two backends (minutes)")
def test_shielded_episodes_side_by_side_match_on_more_seeds():
    # (Whole dense-traffic episodes can part without the shield too: see the README's batched "Shield".)
    assert run_shielded_side_by_side(list(range(10, 20))) >= 10


@pytest.mark.slow(reason="240 shield decisions scored on two backends (minutes)")
def test_scores_equal_the_object_model_on_more_seeds():
    seen = compare_decisions({"traffic_density": 35.0}, seeds=range(40, 46), decisions=40)
    assert seen["catastrophic"] >= 20, seen


def test_parallel_shield_equals_the_serial_one():
    serial = BatchSimulator(3, parallel=False, shield=True)
    parallel = BatchSimulator(3, parallel=True, shield=True)
    for sim in (serial, parallel):
        sim.reset_envs(range(3), [21, 22, 23])
    for actions in np.random.default_rng(2).integers(0, 6, (6, 3)):
        np.testing.assert_array_equal(parallel.shield_scores(), serial.shield_scores())
        serial.step(actions)
        parallel.step(actions)
        np.testing.assert_array_equal(parallel.last_actions, serial.last_actions)
        np.testing.assert_array_equal(parallel.rewards, serial.rewards)


@pytest.mark.parametrize("mode", ["model", "worst-case"])
def test_scoring_only_the_proposal_replaces_as_scoring_every_action(mode):
    # A step scores the proposed action alone and the rest only when it is unsafe: the same executed actions,
    # rewards, shield infos and (asked for afterwards) scores as a batch that scores every action first.
    config = {"traffic_density": 35.0}
    lazy, full = BatchSimulator(4, config, shield=mode), BatchSimulator(4, config, shield=mode)
    for sim in (lazy, full):
        sim.reset_envs(range(4), [31, 32, 33, 34])
    rng, replaced = np.random.default_rng(3), 0
    for _ in range(40):
        actions = rng.choice(6, size=4, p=ACTION_WEIGHTS).astype(np.int64)
        full.shield_scores()  # (every action scored: the replacements come from the full table)
        lazy.step(actions.copy())
        full.step(actions.copy())
        np.testing.assert_array_equal(lazy.last_actions, full.last_actions)
        np.testing.assert_array_equal(lazy.rewards, full.rewards)
        for e in range(4):
            assert lazy.info(e)["shield"] == full.info(e)["shield"]
        replaced += int((lazy.last_actions != actions).sum())
        np.testing.assert_array_equal(lazy.shield_scores(), full.shield_scores())
    assert replaced >= 8  # (12 and 70 measured: unsafe proposals came, so both paths ran)


def test_bad_shield_penalty_is_refused():
    with pytest.raises(ValueError, match="shield penalty must be <= 0, got 0.5"):
        BatchSimulator(1, shield=True, shield_penalty=0.5)
    with pytest.raises(ValueError, match="shield_penalty must be a number"):
        BatchSimulator(1, shield=True, shield_penalty="high")
    with pytest.raises(RuntimeError, match="shield=True"):
        BatchSimulator(1).replacements(np.array([0]))


def test_shielded_gym_and_sb3_interfaces():
    import gymnasium as gym
    from sb3_contrib.common.maskable.utils import get_action_masks

    from highway_lc.backends.batched.sb3 import BatchedSB3VecEnv

    envs = gym.make_vec("highway_lc:exit-lane-change-batched-v0", num_envs=2, shield=True)
    envs.reset(seed=0)
    assert envs.unwrapped.action_masks().shape == (2, 6)
    _, _, _, _, info = envs.step(np.array([2, 3]))
    assert info["shield"]["proposed_action"].tolist() == [2, 3]
    single = gym.make("highway_lc:exit-lane-change-batched-v0", shield=True, shield_penalty=-0.5)
    with pytest.raises(RuntimeError, match="reset"):
        single.unwrapped.action_masks()
    single.reset(seed=0)
    assert single.unwrapped.action_masks().shape == (6,)
    assert "shield" in single.step(2)[4]
    with pytest.raises(ValueError, match="shield penalty"):
        gym.make("highway_lc:exit-lane-change-batched-v0", shield=True, shield_penalty=1.0)
    venv = BatchedSB3VecEnv(2, seed=0, shield=True, shield_penalty=-1.0)
    venv.reset()
    masks = get_action_masks(venv)  # MaskablePPO's call: env_method("action_masks")
    assert masks.shape == (2, 6) and masks.any(axis=1).all()
    np.testing.assert_array_equal(masks, venv.sim.action_masks())
    _, _, _, infos = venv.step(np.array([2, 2]))
    assert all("shield" in info for info in infos)
    with pytest.raises(RuntimeError, match="shield=True"):
        BatchedSB3VecEnv(1).env_method("action_masks")
    assert venv.has_attr("action_masks") and not BatchedSB3VecEnv(1).has_attr("action_masks")


def test_maskable_ppo_trains_on_the_shielded_batch():
    from sb3_contrib import MaskablePPO

    from highway_lc.backends.batched.sb3 import BatchedSB3VecEnv

    venv = BatchedSB3VecEnv(2, config={"duration": 10.0}, seed=0, shield=True)
    model = MaskablePPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0)
    model.learn(32)
    assert model.num_timesteps == 32

"""The batched backend against the object model (the highway-env backend): same scene, same steps.

Each rule of the traffic and the ego gets a hand-built scene in which it must fire (the test checks
that it did), run on both backends with the same actions; every vehicle's position, speed and heading,
the observation and the reward must agree within tolerances (not bit for bit: FMA differs by CPU).
"""

from __future__ import annotations

import numpy as np
import pytest

from highway_lc.backends.batched.accepts import batched_config
from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.envs.env import ExitLaneChangeEnv
from tests.conftest import EMPTY_ROAD

TOLERANCE = 1e-6


def object_scene(env) -> np.ndarray:
    return np.array([[v.position[0], v.position[1], v.speed, v.heading] for v in env.road.vehicles])


def batch_scene(sim: BatchSimulator, e: int) -> np.ndarray:
    s = sim.state
    slots = s.order[e, : s.count[e]]
    return np.stack([s.x[e, slots], s.y[e, slots], s.speed[e, slots], s.heading[e, slots]], axis=1)


def assert_same(env, sim: BatchSimulator, e: int, obs, reward: float, terminated: bool, info: dict) -> None:
    a, b = object_scene(env), batch_scene(sim, e)
    assert a.shape == b.shape, f"{len(a)} vehicles on the highway-env backend, {len(b)} batched"
    np.testing.assert_allclose(b, a, rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(sim.obs[e], obs, rtol=0, atol=1e-5)  # the object model's is float32
    assert sim.reward()[e] == pytest.approx(reward, abs=TOLERANCE)
    assert bool(sim.terminated()[e]) == terminated
    batch_info = sim.info(e)
    for key in (
        "is_success",
        "crashed",
        "lane_change_mode",
        "current_lane",
        "target_lane",
        "completed_changes",
        "completed_aborts",
        "vehicles_count",
        "traffic_collisions",
    ):
        assert batch_info[key] == info[key], key
    for key, value in info["rewards"].items():
        assert batch_info["rewards"][key] == pytest.approx(value, abs=TOLERANCE), key


def run_both(env, sim: BatchSimulator, actions, e: int = 0) -> None:
    """Step the object model and the batch with the same actions, comparing after every decision."""
    for action in actions:
        obs, reward, terminated, _, info = env.step(int(action))
        batch_actions = np.zeros(sim.num_envs, dtype=np.int64)
        batch_actions[e] = action
        active = np.zeros(sim.num_envs, dtype=bool)
        active[e] = True
        sim.step(batch_actions, active)
        assert_same(env, sim, e, obs, reward, terminated, info)


@pytest.fixture(scope="module")
def empty_sim():
    return BatchSimulator(1, EMPTY_ROAD)


def hand_built(**overrides) -> ExitLaneChangeEnv:
    env = ExitLaneChangeEnv(config={**EMPTY_ROAD, **overrides})
    env.reset(seed=0)
    env.clear_traffic()
    return env


@pytest.mark.parametrize("config", [{}, {"traffic_density": 35.0, "ego_initial_speed": 20.0, "start_lane_offset": 2}])
def test_first_observation_and_scene_equal_the_highway_env_backend(config):
    seeds = [0, 1, 2]
    sim = BatchSimulator(len(seeds), config)
    sim.reset_envs(range(len(seeds)), seeds)
    for e, seed in enumerate(seeds):
        env = ExitLaneChangeEnv(config=dict(config))
        obs, info = env.reset(seed=seed)
        np.testing.assert_allclose(sim.obs[e], obs, rtol=0, atol=1e-6)
        np.testing.assert_allclose(batch_scene(sim, e), object_scene(env), rtol=0, atol=1e-9)
        assert sim.rngs[e].bit_generator.state == env.np_random.bit_generator.state  # the same draws
        assert sim.info(e)["vehicles_count"] == info["vehicles_count"]
        slots = sim.state.order[e, : sim.state.count[e]]
        lanes = [sim.table.indexes[k] for k in sim.state.lane[e, slots]]
        assert lanes == [v.lane_index for v in env.road.vehicles]
        np.testing.assert_allclose(sim.state.timer[e, slots[:-1]], [v.timer for v in env.road.vehicles[:-1]], atol=1e-9)


def test_dense_traffic_with_inflows_and_random_actions_matches_for_ten_seconds():
    sim = BatchSimulator(1)
    sim.reset_envs([0], [7])
    env = ExitLaneChangeEnv()
    env.reset(seed=7)
    actions = np.random.default_rng(7).integers(0, 6, 20)
    run_both(env, sim, actions)
    assert sim.state.inserted[0].sum() > 0 and sim.state.removed_behind[0] > 0  # inflow and culling happened


def _slot(sim: BatchSimulator, vehicle_index: int) -> int:
    return int(sim.state.order[0, vehicle_index])


def test_idm_follower_brakes_behind_a_slow_leader(empty_sim):
    env = hand_built()
    env.add_vehicle(0, 60.0, 10.0, target_speed=10.0)
    env.add_vehicle(0, 35.0, 22.0, target_speed=25.0)
    empty_sim.load_scene(0, env)
    run_both(env, empty_sim, [0, 0])
    assert empty_sim.state.acceleration[0, _slot(empty_sim, 2)] < -1.0


def test_mobil_changes_for_an_incentive_and_not_when_unsafe(empty_sim):
    env = hand_built()
    env.add_vehicle(0, 200.0, 10.0, target_speed=10.0)
    env.add_vehicle(0, 182.0, 20.0, target_speed=28.0)
    empty_sim.load_scene(0, env)
    run_both(env, empty_sim, [0, 0, 0])
    slot = _slot(empty_sim, 2)
    assert empty_sim.table.indexes[empty_sim.state.target_lane[0, slot]][2] == 1  # changes to lane 1

    env = hand_built()
    env.add_vehicle(0, 200.0, 10.0, target_speed=10.0)
    env.add_vehicle(0, 182.0, 20.0, target_speed=28.0)
    env.add_vehicle(1, 160.0, 28.0, target_speed=28.0)  # fast, close behind in lane 1: MOBIL's safety says no
    empty_sim.load_scene(0, env)
    run_both(env, empty_sim, [0, 0, 0])
    slot = _slot(empty_sim, 2)
    assert empty_sim.table.indexes[empty_sim.state.target_lane[0, slot]][2] == 0


def test_exit_traffic_changes_toward_the_target_lane(empty_sim):
    env = hand_built()
    env.add_vehicle(1, 120.0, 22.0, wants_exit=True)
    empty_sim.load_scene(0, env)
    run_both(env, empty_sim, [0] * 8)
    slot = _slot(empty_sim, 1)
    assert empty_sim.table.indexes[empty_sim.state.lane[0, slot]][2] == 2


def test_onramp_vehicle_merges(empty_sim):
    env = hand_built()
    g = env.geometry
    ramp = env.traffic.make_vehicle(("b", "c", g.ramp_lane), 10.0, 20.0, wants_exit=False)
    env.road.vehicles.append(ramp)
    empty_sim.load_scene(0, env)
    run_both(env, empty_sim, [0] * 8)
    slot = _slot(empty_sim, 1)
    assert empty_sim.table.indexes[empty_sim.state.lane[0, slot]][2] == g.target_lane


def test_ego_quintic_change_abort_and_resume(empty_sim):
    env = hand_built()
    env.add_vehicle(1, 40.0, 20.0)
    empty_sim.load_scene(0, env)
    run_both(env, empty_sim, [2, 0, 4, 0, 3, 0])
    assert empty_sim.state.completed_aborts[0] == 0 and empty_sim.state.mode[0] == 1  # resumed: changing
    np.testing.assert_allclose(empty_sim.state.plan[0, 2:], env.vehicle.plan.coefficients, atol=1e-9)
    run_both(env, empty_sim, [0] * 10)
    assert empty_sim.state.completed_changes[0] == 1


def test_ego_abort_returns_to_the_origin_lane(empty_sim):
    env = hand_built()
    empty_sim.load_scene(0, env)
    run_both(env, empty_sim, [2, 0, 4, 0, 0, 0, 0, 0, 0])
    assert empty_sim.state.completed_aborts[0] == 1


def test_collision_of_the_ego_with_a_stopped_car(empty_sim):
    env = hand_built(ego_initial_speed=20.0)
    env.vehicle.speed = 20.0
    env.add_vehicle(1, 9.0, 0.0, target_speed=0.0)
    empty_sim.load_scene(0, env)
    run_both(env, empty_sim, [0])
    assert empty_sim.crashed()[0] and empty_sim.terminated()[0]
    assert empty_sim.info(0)["ego_at_fault"] is True  # it ran into a standing car


def test_batched_ego_at_fault_counts_every_collision_of_the_ego(empty_sim):
    """The batch does not judge (its state is read after the crash's frame): an upper bound, documented."""
    env = hand_built(ego_initial_speed=5.0)
    env.vehicle.target_speed = 5.0
    env.add_vehicle(env.vehicle.origin_lane, -14.0, 30.0)
    empty_sim.load_scene(0, env)
    # Each backend on its own, up to its crash: their crash kinematics part at the impact (not compared here).
    for _ in range(5):
        _, _, terminated, _, info = env.step(0)
        if terminated:
            break
    for _ in range(5):
        empty_sim.step(np.zeros(1, dtype=np.int64), np.ones(1, dtype=bool))
        if empty_sim.terminated()[0]:
            break
    batch_info = empty_sim.info(0)
    assert info["crashed"] and batch_info["crashed"]
    assert info["ego_at_fault"] is False  # the highway-env backend judges: the follower's fault
    assert batch_info["ego_at_fault"] is True


def test_culling_behind_the_ego_and_inflow_draws(empty_sim):
    env = hand_built()
    env.add_vehicle(0, -195.0, 0.0, target_speed=0.0)
    empty_sim.load_scene(0, env)
    run_both(env, empty_sim, [0] * 4)
    assert empty_sim.state.removed_behind[0] == 1

    config = {"traffic_density": 1.0, "upstream_flow": 1800.0, "onramp_flow": 900.0}
    env = hand_built(**config)
    sim = BatchSimulator(1, config)
    sim.load_scene(0, env)
    run_both(env, sim, [0] * 12)
    assert sim.state.inserted[0].sum() >= 3 and sim.state.inserted[0, -1] >= 1


def test_ramp_column_front_starts_able_to_stop_at_the_lane_end():
    seeds = [3, 6]  # scenes whose front ramp vehicle would start too fast to stop at the lane's end
    sim = BatchSimulator(len(seeds))
    sim.reset_envs(range(len(seeds)), seeds)
    for e, seed in enumerate(seeds):
        env = ExitLaneChangeEnv()
        env.reset(seed=seed)
        np.testing.assert_allclose(batch_scene(sim, e), object_scene(env), rtol=0, atol=1e-9)
        g = env.geometry
        lane = env.road.network.get_lane(("b", "c", g.ramp_lane))
        front = max(
            (v for v in env.road.vehicles if v.lane_index == ("b", "c", g.ramp_lane)), key=lambda v: v.position[0]
        )
        room = float(np.linalg.norm(lane.position(lane.length, 0.0) - front.position)) - 10.0
        assert front.speed == pytest.approx(np.sqrt(4.5 * room), abs=1e-9)  # the rule set its speed


def _record(env, sim: BatchSimulator, actions, slot: int) -> np.ndarray:
    """``run_both``, recording the batch's (speed, heading, lane id) of ``slot`` after every decision."""
    rows = []
    for action in actions:
        run_both(env, sim, [action])
        s = sim.state
        rows.append((s.speed[0, slot], s.heading[0, slot], sim.table.indexes[s.lane[0, slot]][2]))
    return np.array(rows)


def test_traffic_brakes_to_a_stop_without_reversing(empty_sim):
    env = hand_built(ego_initial_speed=0.0)
    env.add_vehicle(0, 60.0, 0.0)  # stopped cars in lanes 0 and 1: the follower can only brake
    env.add_vehicle(1, 60.0, 0.0)
    env.add_vehicle(0, 35.0, 12.0, target_speed=12.0)
    empty_sim.load_scene(0, env)
    rows = _record(env, empty_sim, [0] * 20, _slot(empty_sim, 3))
    assert rows[-1, 0] == 0.0 and rows[:, 0].min() >= 0.0 and rows[-1, 2] == 0  # stopped in its lane


def test_slow_traffic_change_keeps_the_heading_bound(empty_sim):
    env = hand_built(ego_initial_speed=0.0)
    env.add_vehicle(0, 30.0, 2.0, target_speed=2.0, wants_exit=True)  # must go right, crawling
    empty_sim.load_scene(0, env)
    rows = _record(env, empty_sim, [0] * 12, _slot(empty_sim, 1))
    assert rows[-1, 2] > 0 and np.abs(rows[:, 1]).max() <= 0.3 + 0.02  # changed; stock steering yaws to 0.78


def test_traffic_abandons_a_change_that_became_unsafe(empty_sim, monkeypatch):
    from highway_lc.road.traffic import TrafficVehicle

    abandoned = []
    change_lane_policy = TrafficVehicle.change_lane_policy

    def spy(vehicle):  # the object model's repeated safety test fired (not highway-env's contested rule)
        target = vehicle.target_lane_index
        ongoing = vehicle.lane_index != target and vehicle.lane_index[:2] == target[:2]
        change_lane_policy(vehicle)
        if ongoing and vehicle.target_lane_index == vehicle.lane_index and not vehicle._is_safe_change(target):
            abandoned.append(vehicle)

    monkeypatch.setattr(TrafficVehicle, "change_lane_policy", spy)
    env = hand_built()
    changer = env.add_vehicle(1, 100.0, 10.0, target_speed=10.0, wants_exit=True)
    env.add_vehicle(2, 20.0, 20.0, target_speed=20.0)  # closes in on the changer's target lane
    empty_sim.load_scene(0, env)
    rows = _record(env, empty_sim, [0] * 8, _slot(empty_sim, 1))
    assert abandoned == [changer] and rows[-1, 2] == 1


def test_ego_change_while_braking_to_a_stop_is_time_scaled(empty_sim):
    env = hand_built(ego_initial_speed=6.0)
    env.add_vehicle(1, 18.0, 0.0)  # a stopped car ahead in the ego's lane
    empty_sim.load_scene(0, env)
    q = int(empty_sim.state.ego_slot[0])
    rows = _record(env, empty_sim, [2] * 10, q)
    s = empty_sim.state
    assert rows[-1, 0] == 0.0 and s.mode[0] == 1 and s.clock[0] < s.plan[0, 0] + s.plan[0, 1]  # frozen mid-change
    assert np.abs(rows[:, 1]).max() <= 0.3 + 1e-12


def test_ego_abort_at_low_speed_brakes_the_real_lateral_speed():
    config = {"ego_initial_speed": 1.0, "ego_desired_speed": 5.0}  # below 5.7 m/s: the plan's clock runs slow
    env = hand_built(**config)
    sim = BatchSimulator(1, {**EMPTY_ROAD, **config})
    sim.load_scene(0, env)
    rows = _record(env, sim, [2] * 4 + [4] * 16, int(sim.state.ego_slot[0]))
    assert sim.state.completed_aborts[0] == 1 and rows[:, 0].max() <= 5.0
    assert np.abs(rows[:, 1]).max() <= 0.3 + 1e-12


def test_unsupported_config_is_refused_by_name():
    with pytest.raises(ValueError, match="show_trajectories"):
        batched_config({"show_trajectories": True})
    with pytest.raises(ValueError, match="unknown config key 'trafic_density'"):
        batched_config({"trafic_density": 3})


def test_bad_actions_are_refused(empty_sim):
    with pytest.raises(ValueError, match="0..5"):
        empty_sim.step(np.array([7]))
    with pytest.raises(ValueError, match="integers"):
        empty_sim.step(np.array([0.5]))


# --------------------------------------------------------------------------- interfaces


def test_make_vec_is_the_batch_with_same_step_autoreset():
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    envs = gym.make_vec("highway_lc:exit-lane-change-batched-v0", num_envs=3, config={"duration": 10.0})
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, info = envs.reset(seed=11)
    assert obs.shape == (3, 21) and obs.dtype == np.float32
    single = ExitLaneChangeEnv(config={"duration": 10.0})
    first, _ = single.reset(seed=12)  # env 1 gets seed + 1
    np.testing.assert_allclose(obs[1], first, atol=1e-6)
    ended = False
    for _ in range(21):  # 10 s at 2 Hz: every env ends by truncation at the latest
        obs, rewards, terminated, truncated, info = envs.step(np.zeros(3, dtype=np.int64))
        if (terminated | truncated).any():
            ended = True
            assert info["_final_obs"][terminated | truncated].all()
            assert "is_success" in info["final_info"]
            e = int(np.flatnonzero(terminated | truncated)[0])
            assert info["distance_to_exit"][e] == pytest.approx(800.0, abs=1.0)  # the new episode's
    assert ended
    with pytest.raises(ValueError, match="0..5"):
        envs.step(np.array([0, 9, 0]))


def test_single_env_passes_gymnasium_check_env_and_matches_the_highway_env_backend():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    env = gym.make("highway_lc:exit-lane-change-batched-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=5)
    reference = ExitLaneChangeEnv()
    expected, expected_info = reference.reset(seed=5)
    np.testing.assert_allclose(obs, expected, atol=1e-6)
    for action in (2, 0, 3):
        obs, reward, terminated, truncated, info = env.step(action)
        expected, expected_reward, *_ = reference.step(action)
        np.testing.assert_allclose(obs, expected, atol=1e-5)
        assert reward == pytest.approx(expected_reward, abs=1e-6)
    with pytest.raises(ValueError, match="action must be an integer in 0..5"):
        env.step(6)
    with pytest.raises(ValueError, match="shield penalty must be <= 0"):
        gym.make("highway_lc:exit-lane-change-batched-v0", shield=True, shield_penalty=1.0)
    with pytest.raises(ValueError, match="reset options"):
        env.reset(options={"config": {"traffic_density": 5}})


def test_sb3_vec_env_terminal_observation_and_truncation():
    from highway_lc.backends.batched.sb3 import BatchedSB3VecEnv

    venv = BatchedSB3VecEnv(2, config={"duration": 10.0}, seed=3)
    assert venv.get_attr("render_mode") == [None, None]
    obs = venv.reset()
    assert obs.shape == (2, 21)
    for _ in range(20):
        obs, rewards, dones, infos = venv.step(np.zeros(2, dtype=np.int64))
        if dones.any():
            break
    assert dones.all()  # keeping the lane behind its leader, no ego crashes: both truncated at 10 s
    for info in infos:
        assert info["terminal_observation"].shape == (21,)
        assert info["TimeLimit.truncated"] is True and not info["crashed"]


@pytest.mark.slow(reason="the fidelity command's default: twenty whole episodes on two backends (minutes)")
def test_fidelity_command_default_twenty_seeds_agree_within_a_millimetre(capsys):
    from highway_lc.backends.batched.fidelity import main

    main([])  # the default path: 20 seeds, inflows off, ego keeping its lane, 10 s
    agree = int(capsys.readouterr().out.strip().splitlines()[-1].split()[0])
    assert agree >= 18


def test_parallel_decisions_equal_serial_ones():
    serial, parallel = BatchSimulator(3, parallel=False), BatchSimulator(3, parallel=True)
    for sim in (serial, parallel):
        sim.reset_envs(range(3), [21, 22, 23])
    actions = np.random.default_rng(1).integers(0, 6, (6, 3))
    for a in actions:
        serial.step(a)
        parallel.step(a)
        np.testing.assert_array_equal(parallel.obs, serial.obs)
        np.testing.assert_array_equal(parallel.rewards, serial.rewards)


def _bench_module():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_batched

    return bench_batched


def test_benchmark_prints_both_backends_side_by_side(monkeypatch, capsys):
    bench = _bench_module()
    monkeypatch.setattr(bench, "first_call_seconds", lambda: (0.0, 0.0))  # two new processes, one compiling
    bench.main(["--densities", "10", "--num-envs", "2", "--steps", "2", "--seeds", "1"])
    out = capsys.readouterr().out
    assert "| highway-env | 10 | 1 |" in out and "| batched | 10 | 2 |" in out and "compiling" in out
    assert "| highway-env + shield | 10 | 1 |" in out and "| batched + shield | 10 | 2 |" in out  # side by side


@pytest.mark.slow(reason="the benchmark's default path times thousands of steps on two backends (minutes)")
def test_benchmark_default_path(capsys):
    _bench_module().main([])
    out = capsys.readouterr().out
    assert out.count("| batched |") == 12 and out.count("| highway-env |") == 3
    assert out.count("| batched + shield |") == 12 and out.count("| highway-env + shield |") == 3


def test_missed_exit_reward_on_the_decision_the_ego_passes_the_exit():
    config = {**EMPTY_ROAD, "distance_to_exit": 200.0, "onramp_position": 20.0, "missed_exit_reward": -50.0}
    env = ExitLaneChangeEnv(config=dict(config))
    env.reset(seed=0)
    env.clear_traffic()
    sim = BatchSimulator(1, config)
    sim.load_scene(0, env)
    terminated, paid = False, []
    while not terminated:  # keep the lane all the way: the exit is missed
        obs, reward, terminated, _, info = env.step(0)
        sim.step(np.zeros(1, dtype=np.int64))
        assert_same(env, sim, 0, obs, reward, terminated, info)
        paid.append(info["rewards"]["missed_exit"])
    assert paid[-1] == -50.0 and not any(paid[:-1]) and not info["is_success"]

"""The SUMO backend (exit-lane-change-sumo-v0): network geometry, abort, agreement with highway-env, logs.

Tests that need SUMO are skipped without libsumo (CI installs the ``sumo`` extra); the missing-SUMO
message is tested either way. libsumo runs one simulation per process, so every test closes its env.
"""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import gymnasium as gym
import numpy as np
import pytest
from conftest import EMPTY_ROAD

import highway_lc
from highway_lc.backends.sumo import MISSING_SUMO_MESSAGE
from highway_lc.policies.baselines import GapBaseline, KeepPolicy, TTCBaseline

try:
    import libsumo  # noqa: F401
    import sumolib

    HAVE_SUMO = True
except ImportError:
    HAVE_SUMO = False

needs_sumo = pytest.mark.skipif(not HAVE_SUMO, reason='needs the sumo extra: pip install "highway-lc[sumo]"')
SUMO_ID = "highway_lc:exit-lane-change-sumo-v0"
HIGHWAY_ID = "highway_lc:exit-lane-change-v0"


def hand_built(env_id: str, vehicles, **overrides):
    """Empty road (no inflow), then vehicles placed at (lane: 'origin'/'target', x, speed offset)."""
    env = gym.make(env_id, config={**EMPTY_ROAD, **overrides}).unwrapped
    env.reset(seed=0)
    env.clear_traffic()
    ego = env.vehicle
    for lane, x, dv in vehicles:
        env.add_vehicle(ego.origin_lane if lane == "origin" else ego.target_lane, x, ego.speed + dv)
    ego.observe_surroundings()
    return env


# --- without SUMO
@pytest.fixture
def without_sumo(monkeypatch):
    """Every import of SUMO's packages fails, as on a machine without the extra (``None`` in ``sys.modules``
    stops ``import`` and ``importlib.import_module`` alike)."""
    for name in ("libsumo", "sumolib", "sumo", "traci"):
        monkeypatch.setitem(sys.modules, name, None)


def test_missing_sumo_names_the_extra(without_sumo):
    with pytest.raises(ImportError) as error:
        gym.make(SUMO_ID)
    assert str(error.value) == MISSING_SUMO_MESSAGE
    assert "pip install 'highway-lc[sumo]'" in str(error.value)


def test_registration_does_not_import_sumo():
    code = (
        "import sys, highway_lc, gymnasium as gym; assert 'exit-lane-change-sumo-v0' in gym.registry; "
        "print('libsumo' in sys.modules)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "False"


def test_backend_ids():
    from highway_lc.envs.registration import env_id_for

    assert env_id_for("sumo") == SUMO_ID and env_id_for("highway-env") == HIGHWAY_ID
    with pytest.raises(ValueError, match="unknown backend 'carla'"):
        env_id_for("carla")


# --- the network
@needs_sumo
def test_network_has_the_configured_geometry(tmp_path):
    from highway_lc.backends.sumo.network import build_sumo_network
    from highway_lc.config import default_config
    from highway_lc.road.geometry import geometry_from_config

    config = {**default_config(), "lanes_count": 4, "distance_to_exit": 900.0}
    g = geometry_from_config(config)
    net = sumolib.net.readNet(str(build_sumo_network(g, 30.0, tmp_path)))
    lanes = {e.getID(): e.getLanes() for e in net.getEdges()}
    assert {k: len(v) for k, v in lanes.items()} == {
        "main_ab": 4,
        "main_bc": 5,
        "main_cd": 4,
        "main_de": 5,
        "main_ef": 4,
        "onramp": 1,
        "offramp": 1,
    }
    assert all(lane.getWidth() == pytest.approx(3.75) for edge in lanes.values() for lane in edge)
    # Our lane i is centred at y = i * 3.75 (SUMO's y flipped); SUMO lane 0 is the rightmost.
    for edge in ("main_ab", "main_cd", "main_ef"):
        for k, lane in enumerate(lanes[edge]):
            assert all(y == pytest.approx(-(3 - k) * 3.75) for _, y in lane.getShape())
    # The deceleration lane opens 900 m downstream of the ego's start (x = 0) beside the target lane.
    (x0, y0), (x1, _) = lanes["main_de"][0].getShape()[0], lanes["main_de"][0].getShape()[-1]
    assert (
        x0 == pytest.approx(900.0)
        and y0 == pytest.approx(-4 * 3.75)
        and x1 - x0 == pytest.approx(config["deceleration_lane_length"], abs=0.2)
    )
    assert [c.getTo().getID() for c in lanes["main_de"][0].getOutgoing()] == ["offramp"]
    assert lanes["main_de"][0].getIncoming() == []  # reached by a lane change only
    # The on-ramp joins the acceleration lane (SUMO lane 0 of main_bc: x_onramp..x_onramp_end), a dead end.
    accel = lanes["main_bc"][0]
    assert accel.getShape()[0][0] == pytest.approx(g.x_onramp) and accel.getShape()[-1][0] == pytest.approx(
        g.x_onramp_end
    )
    assert [lane.getEdge().getID() for lane in accel.getIncoming()] == ["onramp"]
    assert accel.getOutgoing() == []
    assert lanes["onramp"][0].getShape()[-1][1] == pytest.approx(-4 * 3.75, abs=0.05)
    # Lane-change restrictions of highway-env's road: nobody onto the acceleration lane, nobody off the deceleration
    # lane.
    edges = ET.parse(tmp_path / "exit.edg.xml").getroot()
    restricted = {(e.get("id"), lane.get("index")): lane.attrib for e in edges for lane in e.findall("lane")}
    assert (
        restricted[("main_bc", "1")]["changeRight"] == "ignoring"
        and restricted[("main_de", "0")]["changeLeft"] == "ignoring"
    )


# --- the env
@needs_sumo
def test_same_spaces_info_keys_and_initial_scene():
    sumo_env, highway_env = gym.make(SUMO_ID), gym.make(HIGHWAY_ID)
    try:
        assert (
            sumo_env.observation_space == highway_env.observation_space
            and sumo_env.action_space == highway_env.action_space
        )
        obs, info = sumo_env.reset(seed=3)
        reference, reference_info = highway_env.reset(seed=3)
        assert set(info) == set(reference_info)
        # Same probability model and random stream: the same scene, now standing in SUMO.
        np.testing.assert_allclose(obs, reference, atol=1e-5)
        obs, reward, terminated, truncated, info = sumo_env.step(0)
        _, _, _, _, reference_info = highway_env.step(0)
        assert set(info) == set(reference_info) and set(info["rewards"]) == set(reference_info["rewards"])
        assert np.isfinite(reward) and not info["crashed"]
    finally:
        sumo_env.close()
        highway_env.close()


@needs_sumo
@pytest.mark.parametrize(
    "vehicles",
    [
        [("origin", 40.0, 0.0), ("target", 30.0, 0.0)],
        [("origin", 25.0, -2.0), ("target", 18.0, 0.0), ("target", -35.0, 0.0)],
    ],
    ids=["leaders", "close-leader-and-follower"],
)
def test_hand_built_scene_agrees_with_highway_env(vehicles):
    """Same scene in both backends: first observation equal, first decisions' observation and reward close."""
    sumo_env = hand_built(SUMO_ID, vehicles)
    highway_env = hand_built(HIGHWAY_ID, vehicles)
    try:
        np.testing.assert_allclose(
            sumo_env.observation_type.observe(), highway_env.observation_type.observe(), atol=1e-5
        )
        for action in (0, 0):
            obs, reward, *_, info = sumo_env.step(action)
            reference, reference_reward, *_, reference_info = highway_env.step(action)
            # Both are IDM with the same parameters, integrated differently (SUMO's first step after a
            # load also brakes slightly before a junction): 0.02 is 2 m, 0.6 m/s, 0.09 m/s^2.
            np.testing.assert_allclose(obs, reference, atol=0.02)
            assert reward == pytest.approx(reference_reward, abs=0.05)
            assert info["rewards"]["safety"] == pytest.approx(reference_info["rewards"]["safety"], abs=0.02)
    finally:
        sumo_env.close()
        highway_env.close()


@needs_sumo
def test_abort_returns_to_the_origin_lane_centre():
    """A change reversed at 1.2 s: SUMO's own view of the ego is back on the origin lane's centre."""
    env = hand_built(SUMO_ID, [], policy_frequency=10)
    try:
        ego = env.vehicle
        origin, start_lane = ego.origin_lane, env.simulation.ego_state()["lane_index"]
        for _ in range(12):  # change for 1.2 s
            env.step(2)
        assert ego.mode == "changing" and env.simulation.ego_state()["lateral_offset"] < -0.5  # moving right
        for _ in range(40):
            env.step(4)
        state = env.simulation.ego_state()
        assert ego.mode == "idle" and ego.origin_lane == origin and ego.completed_aborts == 1
        assert state["lane_index"] == start_lane and abs(state["lateral_offset"]) < 0.01
        assert abs(ego.position[1] - env.geometry.lane_center(origin)) < 0.01
    finally:
        env.close()


@needs_sumo
def test_ego_collisions_are_the_footprint_test_as_on_highway_env():
    """SUMO's report of an ego collision counts only if the footprints touch (highway-env's definition)."""
    env = hand_built(SUMO_ID, [("target", 6.0, -5.0), ("origin", 5.5, -5.0)])
    try:
        ego = env.vehicle
        (beside,) = [v for v in env.road.vehicles if v is not ego and v.lane_index[2] == ego.target_lane]
        (ahead,) = [v for v in env.road.vehicles if v is not ego and v.lane_index[2] == ego.origin_lane]
        env.simulation.move_ego(*map(float, (*ego.position, ego.heading, ego.speed)))
        report = env.simulation.step()
        assert report.collisions == []
        report.collisions.append(("ego", beside.sumo_id))  # a contact SUMO might report: the car in the next lane
        env._mirror(report, dt=0.1)
        assert not ego.crashed and env.sumo_stats["ego_collisions_reported"] == 1
        ahead_state = report.vehicles[ahead.sumo_id]
        ahead_state.x = float(ego.position[0]) + 3.0  # now the car ahead overlaps the ego's footprint
        env._mirror(report, dt=0.1)
        assert ego.crashed
    finally:
        env.close()


@needs_sumo
def test_keep_lane_never_succeeds():
    env = gym.make(SUMO_ID, config={"distance_to_exit": 300.0, "onramp_position": 100.0, "duration": 20.0})
    try:
        for seed in range(2):
            obs, info = env.reset(seed=seed)
            done = False
            while not done:
                obs, reward, terminated, truncated, info = env.step(KeepPolicy().predict(obs)[0])
                done = terminated or truncated
            assert not info["is_success"] and info["completed_changes"] == 0
    finally:
        env.close()


@needs_sumo
def test_shield_and_baseline_run_with_no_ego_teleports_or_emergency_braking():
    """The TTC baseline behind the shield in default traffic; SUMO's warnings never name the ego."""
    env = highway_lc.SafetyShield(gym.make(SUMO_ID, config={"distance_to_exit": 400.0, "onramp_position": 150.0}))
    policy = TTCBaseline(3.0)
    try:
        for seed in range(2):
            obs, info = env.reset(seed=seed)
            done, steps = False, 0
            while not done:
                obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0])
                done, steps = terminated or truncated, steps + 1
                assert set(info["shield"]) == {"intervened", "proposed_action", "executed_action", "penalty"}
            assert not info["crashed"]
            assert env.unwrapped.sumo_stats["teleports"] == 0
    finally:
        env.close()  # libsumo writes the warnings out
    log = env.unwrapped.sumo_log()
    ego_lines = [line for line in log.splitlines() if "'ego'" in line]
    assert not [line for line in ego_lines if "teleport" in line.lower() or "emergency" in line.lower()], ego_lines


@needs_sumo
def test_sumo_warnings_are_logged_not_printed(capfd):
    """A traffic collision in a hand-built scene: SUMO's warning is in the env's log, not on the console."""
    env = hand_built(SUMO_ID, [("target", 30.0, 0.0), ("target", 32.0, 0.0)])
    try:
        env.step(0)
        assert env.traffic.stats.traffic_collisions == 2  # both removed, as highway-env's traffic model does
        assert len(env.road.vehicles) == 1
    finally:
        env.close()
    assert "collision" in env.sumo_log()
    assert "collision" not in capfd.readouterr().out + capfd.readouterr().err


@needs_sumo
def test_inflow_counters_count_sumo_insertions():
    """A light inflow on an empty road: every arrival is inserted (and counted), none waits; a heavy one backs up."""
    counts = {}
    for flow in (100.0, 3600.0):
        env = gym.make(SUMO_ID, config={**EMPTY_ROAD, "upstream_flow": flow}).unwrapped
        try:
            env.reset(seed=0)
            env.clear_traffic()
            simulation, seen = env.simulation, set()
            real_step = simulation.step

            def step(real_step=real_step, seen=seen):  # bound now: this iteration's simulation
                report = real_step()
                seen.update(vehicle_id for vehicle_id in report.vehicles if vehicle_id.startswith("lane"))
                return report

            simulation.step = step
            for _ in range(60):  # 30 s
                env.step(0)
            counts[flow] = (simulation.arrivals_inserted, len(seen), simulation.arrivals_waiting())
        finally:
            env.close()
    inserted, seen, waiting = counts[100.0]
    assert inserted == seen and 1 <= inserted and waiting == 0
    inserted, seen, waiting = counts[
        3600.0
    ]  # one vehicle per second per lane: beyond what IDM lets in at the road's start
    assert inserted == seen and waiting > 0


@needs_sumo
def test_one_simulation_per_process():
    first = gym.make(SUMO_ID, config=EMPTY_ROAD)
    try:
        with pytest.raises(RuntimeError, match="one simulation per process"):
            gym.make(SUMO_ID, config=EMPTY_ROAD)
    finally:
        first.close()
    gym.make(SUMO_ID, config=EMPTY_ROAD).close()  # once closed, a new one starts


@needs_sumo
def test_bad_sumo_config_names_the_key():
    with pytest.raises(ValueError, match="sumo_lateral_resolution"):
        gym.make(SUMO_ID, config={"sumo_lateral_resolution": 0.0})
    with pytest.raises(ValueError, match="unknown config key 'sumo_lateral_resolution'"):
        gym.make(HIGHWAY_ID, config={"sumo_lateral_resolution": 0.5})


@needs_sumo
def test_gap_baseline_evaluation_and_render_on_sumo(tmp_path):
    from highway_lc.experiments.evaluation.rollouts import evaluate_policy
    from highway_lc.experiments.rendering.gif import record_episode

    config = {"distance_to_exit": 300.0, "onramp_position": 100.0, "traffic_density": 15.0}
    metrics = evaluate_policy(GapBaseline(10.0, config), config, episodes=1, seed=20_000_000, backend="sumo")
    assert metrics["backend"] == "sumo" and metrics["episodes"] == 1
    frames, summary = record_episode(
        GapBaseline(10.0, config), config, seed=0, max_seconds=1.0, hold_seconds=0.0, backend="sumo"
    )
    assert summary["fps"] == 10 and len(frames) == 11
    assert all(frame.std() > 10 for frame in frames) and np.any(frames[0] != frames[-1])


# --- command line
QUICK_SUMO = {"distance_to_exit": 300.0, "onramp_position": 100.0, "traffic_density": 10.0, "duration": 10.0}


@needs_sumo
def test_cli_evaluate_compare_and_render_on_sumo(tmp_path, capsys):
    import yaml

    from highway_lc.cli import main

    config = tmp_path / "quick.yaml"
    config.write_text(yaml.safe_dump({"env": QUICK_SUMO}))
    out = tmp_path / "keep.json"
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "keep",
                "--backend",
                "sumo",
                "--config",
                str(config),
                "--episodes",
                "1",
                "--json",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert "success rate" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["backend"] == "sumo" and data["success_rate"] == 0.0
    assert (
        main(
            [
                "compare",
                "--policies",
                "keep",
                "change+shield",
                "--backend",
                "sumo",
                "--config",
                str(config),
                "--episodes",
                "1",
                "--out",
                str(tmp_path / "t2"),
                "--no-progress",
            ]
        )
        == 0
    )
    assert "backend sumo" in (tmp_path / "t2" / "table2.md").read_text()
    gif = tmp_path / "sumo.gif"
    assert (
        main(
            [
                "render",
                "--policy",
                "change",
                "--backend",
                "sumo",
                "--config",
                str(config),
                "--out",
                str(gif),
                "--max-seconds",
                "1",
            ]
        )
        == 0
    )
    assert gif.stat().st_size > 0


def test_cli_without_sumo_names_the_extra(without_sumo, capsys):
    from highway_lc.cli import main

    assert main(["evaluate", "--policy", "keep", "--backend", "sumo", "--episodes", "1", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"highway-lc: error: {MISSING_SUMO_MESSAGE}"]


@needs_sumo
@pytest.mark.slow(reason="five whole SUMO episodes (minutes); the fast tests run short SUMO episodes")
def test_keep_lane_never_succeeds_full_episodes():
    """Five default episodes to their end (the exit or the time limit): lane keeping never succeeds."""
    env = gym.make(SUMO_ID)
    try:
        for seed in range(20_000_000, 20_000_005):
            obs, info = env.reset(seed=seed)
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(0)
                done = terminated or truncated
            assert not info["is_success"] and info["current_lane"] == info["target_lane"] - 1
    finally:
        env.close()

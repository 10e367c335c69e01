"""The batched step's profiler (``benchmarks/profile_batched.py``, :mod:`highway_lc.backends.batched.phases`),
the A/B benchmark (``benchmarks/ab_batched.py``) and the kernels' shortcuts against the plain computation.

Here both sides are this machine's own compiled code on the same inputs, so they are compared bit
for bit: a phase run that simulated anything differently from ``decide`` would part at once.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.backends.batched.geometry import (
    P_LENGTH,
    P_WIDTH,
    _lane_distance_with_heading,
    closest_lane,
    local_coordinates,
    on_lane,
    position,
)
from highway_lc.backends.batched.neighbours import prepare_scene
from highway_lc.backends.batched.phases import END_PHASES, FRAME_PHASES
from highway_lc.backends.batched.traffic import acting_velocity, velocity

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import ab_batched  # noqa: E402
import ab_cold_start  # noqa: E402
import ab_training  # noqa: E402
import batched_runs  # noqa: E402
import profile_batched  # noqa: E402
import thread_wakeup  # noqa: E402


def _state(sim: BatchSimulator) -> list[np.ndarray]:
    s = sim.state
    return [s.x, s.y, s.heading, s.speed, s.lane, s.target_lane, s.timer, s.count, s.order, sim.obs, sim.rewards]


@pytest.mark.parametrize("density", [25.0, 35.0])
def test_phased_decision_is_the_decision(density):
    """Phase by phase over the envs (the profiler's run) ends in the state ``step`` reaches, bit for bit,
    over decisions with lane changes, resets and inflows."""
    phased = profile_batched.new_batch(density, 3, False)
    stepped = profile_batched.new_batch(density, 3, False)
    rng = np.random.default_rng(1)
    seeds = [100, 100]
    changes = 0
    for _ in range(12):
        actions = rng.integers(0, 6, 3)
        profile_batched.phased_step(phased, actions)
        stepped.step(actions)
        for a, b in zip(_state(phased), _state(stepped), strict=True):
            np.testing.assert_array_equal(a, b)
        changes += int((stepped.state.lane != stepped.state.target_lane).sum())
        seeds = [profile_batched.reset_ended(phased, seeds[0]), profile_batched.reset_ended(stepped, seeds[1])]
    assert changes > 0  # traffic changed lanes: MOBIL ran in both


def test_profile_prints_every_phase(capsys, tmp_path):
    result = profile_batched.main(
        ["--num-envs", "2", "--decisions", "2", "--no-threads", "--json", str(tmp_path / "p.json")]
    )
    out = capsys.readouterr().out
    for name in FRAME_PHASES + END_PHASES:
        assert f"| {name} |" in out
    assert "Python around decide" in out and "decisions per CPU-second, one thread" in out
    assert result["phases_total_us"] == pytest.approx(sum(result["phases_us"].values()))
    assert result["step_us"] >= result["decide_us"] > 0
    assert (tmp_path / "p.json").is_file()


def test_profile_thread_scaling_runs_each_thread_count():
    threads = profile_batched.profile_threads(25.0, 2, 1)
    assert set(threads) == {"1", "2"} and all(r["cpu_us"] > 0 and r["wall_us"] > 0 for r in threads.values())


@pytest.mark.parametrize("shield", [[], ["--shield"]], ids=["plain", "shield"])
def test_ab_benchmark_against_itself(capsys, shield):
    """The A/B benchmark with this tree as its own baseline: the same final states, a finite ratio."""
    tree = str(Path(__file__).resolve().parents[1])
    argv = ["--baseline", tree, "--repeats", "1", "--decisions", "1", "--num-envs", "2", *shield]
    result = ab_batched.main(argv)
    assert result["same_state"] and math.isfinite(result["ratios"][0]) and result["ratios"][0] > 0
    assert result["wall_ratios"][0] > 0 and "final states: identical in every run" in capsys.readouterr().out


def test_thread_wakeup_times_each_setting(capsys):
    result = thread_wakeup.main(["--repeats", "5", "--gap-ms", "0.5", "--busy-us", "0", "50"])
    latencies = result["latency_us"]
    assert list(latencies) == ["0.0", "50.0"] and all(len(v) == 5 and min(v) > 0 for v in latencies.values())
    assert capsys.readouterr().out.count("the pool thread starts") == 2


def test_ab_benchmark_refuses_a_baseline_without_the_package(tmp_path):
    with pytest.raises(SystemExit):
        ab_batched.main(["--baseline", str(tmp_path)])


def test_cold_start_ab_refuses_a_baseline_without_the_package(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        ab_cold_start.main(["--baseline", str(tmp_path)])
    assert stop.value.code == 2 and "holds no highway_lc package" in capsys.readouterr().err


def test_training_ab_against_itself(capsys):
    """The training A/B with this tree as its own baseline: the same seeded rollouts in both processes."""
    tree = str(Path(__file__).resolve().parents[1])
    overrides = ["--set", "n_envs=4", "--set", "n_steps=32", "--set", "shield=true"]
    result = ab_training.main(["--baseline", tree, "--repeats", "1", "--rollouts", "1", *overrides])
    assert result["same_rollouts"] and math.isfinite(result["ratios"][0]) and result["ratios"][0] > 0
    assert "the same episodes in every run" in capsys.readouterr().out


def test_training_ab_refuses_a_baseline_without_the_package(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        ab_training.main(["--baseline", str(tmp_path)])
    assert stop.value.code == 2 and "holds no highway_lc package" in capsys.readouterr().err


@pytest.mark.slow(reason="two cold compiles of the batched kernels (minutes)")
def test_cold_start_ab_against_itself(capsys):
    tree = str(Path(__file__).resolve().parents[1])
    assert ab_cold_start.main(["--baseline", tree, "--repeats", "1", "--num-envs", "2"]) == 0
    assert "first observations: identical in every pair" in capsys.readouterr().out


def test_acting_velocity_is_velocity():
    """The IDM's velocities from prepare_scene's cosines and sines are ``velocity``'s, bit for bit."""
    sim = profile_batched.new_batch(25.0, 2, False)
    sim.step(np.array([2, 3]))  # headings off the lane's after a change command
    veh = sim.state.vehicles()
    for e in range(2):
        prepare_scene(sim.road, veh, e, sim.scratch)
        for i in sim.state.order[e, : sim.state.count[e]]:
            assert acting_velocity(veh, sim.scratch, e, int(i)) == velocity(veh, e, int(i))


def _lane_end_points(sim: BatchSimulator, rng: np.random.Generator, per_lane: int) -> list[tuple[float, float]]:
    """Points around every lane's ends and edges (the ramps' included): where the boxes part lanes."""
    kind, p = sim.road[0], sim.road[1]
    points = []
    for k in range(len(kind)):
        for _ in range(per_lane):
            end = rng.choice([0.0, p[k, P_LENGTH]])
            s = end + rng.uniform(-7.0, 7.0)
            r = rng.uniform(-1.0, 1.0) * (p[k, P_WIDTH] / 2 + 2.0)
            points.append(tuple(float(c) for c in position(kind, p, k, s, r)))
    return points


def test_closest_lane_is_the_first_minimum_of_all_lanes():
    """``closest_lane``'s shortcuts (lane boxes, no margin loop below 1 m) give the full scan's first minimum: on
    random points of the road and around it, around every lane's ends (the ramps' included), far off the road."""
    sim = BatchSimulator(1, {"traffic_density": 1.0})
    kind, p, boxes = sim.road[0], sim.road[1], sim.road[12]
    rng = np.random.default_rng(0)
    g = sim.geometry
    points = [
        (rng.uniform(g.x_start - 20.0, g.x_end + 20.0), rng.uniform(-10.0, (g.lanes_count + 3) * g.lane_width + 20.0))
        for _ in range(3000)
    ]
    points += _lane_end_points(sim, rng, 100)
    points += [(-1e6, 0.0), (1e6, 4.0)]
    for x, y in points:
        heading = rng.uniform(-0.5, 0.5)
        distances = [_lane_distance_with_heading(kind, p, k, x, y, heading, np.inf) for k in range(len(kind))]
        assert closest_lane(kind, p, boxes, x, y, heading) == int(np.argmin(distances)), (x, y)
    # a NaN position: no box holds it and the full scan finds no minimum, lane 0
    assert closest_lane(kind, p, boxes, math.nan, 0.0, 0.0) == 0


def test_prepare_scene_lanes_are_every_lane_on_lane():
    """``prepare_scene``'s lanes of each item (its box shortcut) are those of ``on_lane(margin=1)`` over all lanes."""
    sim = profile_batched.new_batch(35.0, 2, False)
    sim.step(np.array([2, 3]))
    veh, kind, p = sim.state.vehicles(), sim.road[0], sim.road[1]
    tested = 0
    for e in range(2):
        n = prepare_scene(sim.road, veh, e, sim.scratch)
        for a in range(n):
            i = sim.scratch[0][e, a]
            for k in range(len(kind)):
                s, r = local_coordinates(kind, p, k, sim.state.x[e, i], sim.state.y[e, i])
                inside = on_lane(p, k, s, r, 1.0)
                assert sim.scratch[3][e, i, k] == inside
                if inside:
                    assert sim.scratch[2][e, i, k] == s
                    tested += 1
    assert tested > 100


def test_timed_decisions_resets_ended_episodes():
    """The benchmarks' shared workload times every decision and resets ended episodes with fresh seeds."""
    sim = batched_runs.new_batch(25.0, 2, False)
    run = batched_runs.timed_decisions(sim, 3)
    assert run.cpu_s > 0 and run.wall_s > 0 and len(run.vehicles) == 3
    sim.state.crashed[0, sim.state.ego_slot[0]] = True  # ends env 0's episode at the next decision
    run = batched_runs.timed_decisions(sim, 1)
    assert run.resets >= 1 and not sim.terminated()[0]

"""The traffic drivers' perturbations in the batched kernels (:mod:`highway_lc.backends.batched.drivers`):
nominal runs unchanged bit for bit, each perturbation against the highway-env backend's trajectory, the
random ones' statistics, and a level per env."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from highway_lc.backends.batched import drivers
from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.backends.batched.fidelity import NO_INFLOW, batch_decision, compare
from highway_lc.backends.batched.state import TIME_WANTED, TRAFFIC
from highway_lc.envs.env import ExitLaneChangeEnv
from tests.conftest import EMPTY_ROAD
from tests.test_batched_shield import compare_decisions

DATA = Path(__file__).with_name("data")
LATENCY = {"traffic_reaction_delay": 0.6}
BRAKE_CHECKS = {"brake_check_rate": 0.1, "brake_check_decel": 6.0, "brake_check_duration": 1.5}
SPREAD = {"idm_spread": 0.2}


def test_nominal_run_ends_in_the_recorded_state():
    # Recorded with the kernels before the perturbations (tests/data/make_batched_nominal.py). Discrete state
    # exactly; floats within 1e-9 (not bit for bit: another machine's libm may round a last bit differently).
    sys.path.insert(0, str(DATA))
    try:
        from make_batched_nominal import run
    finally:
        sys.path.remove(str(DATA))
    recorded = np.load(DATA / "batched_nominal.npz")
    final = run()
    assert not recorded["active"].all()  # an episode ended on the way (the run covers a reset's arrays too)
    for name in recorded.files:
        if np.issubdtype(recorded[name].dtype, np.floating):
            np.testing.assert_allclose(final[name], recorded[name], rtol=0, atol=1e-9, err_msg=name)
        else:
            assert np.array_equal(final[name], recorded[name]), name


@pytest.mark.parametrize("level", [LATENCY, BRAKE_CHECKS, SPREAD, {**LATENCY, **BRAKE_CHECKS, **SPREAD}])
def test_perturbed_scene_follows_the_highway_env_backends_trajectory(level):
    # The same scene and (brake checks, spread) the same perturbation stream: the same trajectories.
    config = {**NO_INFLOW, **level}
    sim = BatchSimulator(1, config)
    for seed in (0, 1):
        result = compare(seed, decisions=20, config=config, sim=sim)
        assert result.same_vehicles and result.first_divergence is None, result
        assert result.max_position_error < 1e-6


@pytest.mark.parametrize("level", [LATENCY, BRAKE_CHECKS, SPREAD])
def test_each_perturbation_changes_the_nominal_trajectories(level):
    sim = BatchSimulator(2, NO_INFLOW, levels=[{}, level])
    sim.reset_envs([0, 1], [3, 3])
    start = sim.state.x[0].copy()
    assert np.array_equal(start, sim.state.x[1])  # the same scene...
    for _ in range(10):
        sim.step(np.zeros(2, dtype=np.int64))
    assert not np.array_equal(sim.state.x[0], sim.state.x[1])  # ...driven otherwise


def test_latency_applies_the_command_of_delay_steps_ago():
    env = ExitLaneChangeEnv(config={**EMPTY_ROAD, **LATENCY})
    env.reset(seed=0)
    env.clear_traffic()
    env.add_vehicle(0, 60.0, 10.0, target_speed=10.0)  # a stopped car ahead of a fast one: it must brake
    env.add_vehicle(0, 20.0, 20.0, target_speed=20.0)
    env.add_vehicle(0, 100.0, 0.0, target_speed=0.0)
    sim = BatchSimulator(1, {**EMPTY_ROAD, **LATENCY})
    sim.load_scene(0, env)
    slot = int(sim.state.order[0, 2])
    applied, commanded = [], []

    def record(_: int) -> None:
        s = sim.state
        latest = (s.command_next[0, slot] - 2) % 7  # written just before the oldest, which it applied
        commanded.append(s.commands[0, slot, latest])
        applied.append(s.acceleration[0, slot])

    for _ in range(6):
        batch_decision(sim, 0, record)
    delay = 6
    assert applied[:delay] == [commanded[0]] * delay  # filled with the first command
    np.testing.assert_array_equal(applied[delay:], commanded[:-delay])
    assert min(commanded) < -1.0  # it did brake, later than it meant to


def test_brake_check_drops_the_speed_by_decel_times_duration():
    config = {**EMPTY_ROAD, "brake_check_rate": 1.0, "brake_check_decel": 6.0, "brake_check_duration": 1.5}
    env = ExitLaneChangeEnv(config=config)
    env.reset(seed=0)
    env.clear_traffic()
    env.add_vehicle(0, 60.0, 20.0, target_speed=20.0)
    sim = BatchSimulator(1, config)
    sim.load_scene(0, env)
    slot = int(sim.state.order[0, 1])
    speeds, left = [sim.state.speed[0, slot]], [0]

    def record(_: int) -> None:
        speeds.append(sim.state.speed[0, slot])
        left.append(int(sim.state.brake_left[0, slot]))

    while sim.state.brake_checks[0] == 0:
        batch_decision(sim, 0, record)
    for _ in range(4):  # past the check's 15 steps
        batch_decision(sim, 0, record)
    start = left.index(14)  # the check's first step
    assert speeds[start - 1] - speeds[start + 14] == pytest.approx(6.0 * 1.5, abs=1e-9)


def test_brake_checks_start_at_the_rate_per_vehicle_second():
    config = {**BRAKE_CHECKS, "brake_check_rate": 0.5}
    sim = BatchSimulator(1, config)
    sim.reset_envs([0], [11])
    p = sim.driver_params[0, drivers.D_BRAKE_PROBABILITY]
    eligible = []

    def record(_: int) -> None:  # the vehicles that may start one at the next step
        s = sim.state
        slots = s.order[0, : s.count[0]]
        ok = (s.kind[0, slots] == TRAFFIC) & ~s.crashed[0, slots] & (s.brake_left[0, slots] == 0)
        eligible.append(int(ok.sum()))

    record(0)
    for _ in range(60):
        batch_decision(sim, 0, record)
        if sim.terminated()[0]:
            break
    trials, s = sum(eligible[:-1]), sim.state
    mean, sd = trials * p, np.sqrt(trials * p * (1 - p))
    assert trials > 5000
    assert abs(s.brake_checks[0] - mean) < 4 * sd, (int(s.brake_checks[0]), mean, sd)


def test_idm_spread_factors_are_lognormal_with_sigma_at_reset_and_arrival():
    sim = BatchSimulator(8, {"idm_spread": 0.2})
    sim.reset_envs(range(8), range(100, 108))
    first = sim.state.next_serial.copy()
    for _ in range(30):
        sim.step(np.zeros(8, dtype=np.int64))
    s = sim.state
    traffic = (s.kind == TRAFFIC) & s.alive
    headway = np.log(s.time_wanted[traffic] / TIME_WANTED)
    acceleration = np.log(s.comfort_acc[traffic] / sim.config["max_acceleration"])
    n = headway.size
    assert n > 500
    for z in (headway, acceleration):
        assert abs(z.mean()) < 4 * 0.2 / np.sqrt(n)
        assert abs(z.std() - 0.2) < 4 * 0.2 / np.sqrt(2 * n)
    assert abs(np.corrcoef(headway, acceleration)[0, 1]) < 4 / np.sqrt(n)
    arrived = traffic & (s.serial >= first[:, None])
    assert arrived.sum() > 20 and (s.time_wanted[arrived] != TIME_WANTED).all()


def test_levels_are_assigned_round_robin_and_draw_only_where_perturbed():
    levels = [{}, LATENCY, BRAKE_CHECKS, SPREAD]
    sim = BatchSimulator(6, NO_INFLOW, levels=levels)
    expected = [levels[e % 4] for e in range(6)]
    for e, level in enumerate(expected):
        assert sim.env_configs[e] == {**sim.config, **level}
        row = sim.state.driver_params[e]
        assert row[drivers.D_DELAY] == (6 if "traffic_reaction_delay" in level else 0)
        assert (row[drivers.D_BRAKE_PROBABILITY] > 0) == ("brake_check_rate" in level)
        assert row[drivers.D_SPREAD] == level.get("idm_spread", 0.0)
    assert sim.state.commands.shape[2] == 7  # the longest latency's ring
    before = [rng.bit_generator.state for rng in sim.driver_rngs]
    sim.reset_envs(range(6), range(6))
    for _ in range(4):
        sim.step(np.zeros(6, dtype=np.int64))
    touched = [rng.bit_generator.state != b for rng, b in zip(sim.driver_rngs, before, strict=True)]
    assert touched == [False, False, True, True, False, False]  # (env 4, 5: nominal and latency)
    assert sim.state.brake_checks[2] > 0 and sim.state.brake_checks[[0, 1, 3]].sum() == 0


def test_grown_batch_keeps_the_drivers_state():
    sim = BatchSimulator(1, {**LATENCY, **BRAKE_CHECKS})
    sim.reset_envs([0], [4])
    for _ in range(3):
        sim.step(np.zeros(1, dtype=np.int64))
    s = sim.state
    saved = (s.commands.copy(), s.command_next.copy(), s.brake_left.copy(), s.time_wanted.copy())
    sim._grow()
    cap = saved[0].shape[1]
    for before, name in zip(saved, ("commands", "command_next", "brake_left", "time_wanted"), strict=True):
        assert np.array_equal(getattr(sim.state, name)[:, :cap], before), name
    assert np.array_equal(sim.state.driver_params, s.driver_params)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"config": {"traffic_politeness": 0.5}}, "'traffic_politeness' = 0.5 is not supported by the batched"),
        ({"levels": [{"idm_sprad": 0.1}]}, "did you mean 'idm_spread'"),
        ({"levels": [{"traffic_density": 30.0}]}, "'traffic_density' cannot differ between the envs"),
        ({"levels": [{"idm_spread": -1.0}]}, "idm_spread"),
        ({"levels": [0.3]}, "level 0 of the envs must be a mapping"),
    ],
)
def test_bad_levels_and_unimplemented_keys_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        BatchSimulator(1, **kwargs)


def test_shield_scores_with_idm_spread_equal_the_object_models():
    # The predictor takes each vehicle's own maximum acceleration (``COMFORT_ACC_MAX``), spread or not.
    seen = compare_decisions({"idm_spread": 0.3}, [0, 1], 12)
    assert seen["catastrophic"] > 0 and seen["decisions"] >= 20

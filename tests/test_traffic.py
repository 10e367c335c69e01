"""The traffic model: density, Poisson inflow, IDM limits, competing exit and ramp traffic."""

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

from highway_lc.road.traffic import MIN_SPACING, TrafficVehicle, equilibrium_speed

ENV_ID = "highway_lc:exit-lane-change-v0"


def test_initial_placement_density_and_spacing():
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=3)
    g = env.geometry
    densities = []
    for lane_id in range(g.lanes_count):
        xs = np.sort(
            [
                v.position[0]
                for v in env.road.vehicles
                if v is not env.vehicle and abs(v.position[1] - g.lane_center(lane_id)) < 0.1
            ]
        )
        assert np.diff(xs).min() >= MIN_SPACING - 1e-9
        densities.append(len(xs) / ((g.x_end - g.x_start) / 1000))
    assert np.mean(densities) == pytest.approx(25.0, rel=0.15)


def test_initial_speeds_respect_each_gap():
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=4)
    for v in env.road.vehicles:
        if isinstance(v, TrafficVehicle):
            front, _ = env.road.neighbour_vehicles(v)
            if front is not None and front.lane_index == v.lane_index:
                gap = front.position[0] - v.position[0]
                assert v.speed <= equilibrium_speed(gap, v.target_speed) + 1e-9


def test_idm_limits_are_the_papers():
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    vehicle = next(v for v in env.road.vehicles if isinstance(v, TrafficVehicle))
    assert vehicle.COMFORT_ACC_MAX == 2.5 and vehicle.ACC_MAX == 4.5
    accelerations = []
    for _ in range(20):
        env.step(0)
        accelerations += [v.action["acceleration"] for v in env.road.vehicles if isinstance(v, TrafficVehicle)]
    assert max(accelerations) <= 2.5 + 1e-9 and min(accelerations) >= -4.5 - 1e-9


def test_density_near_the_ego_stays_dense_for_a_whole_episode():
    """Density within 150 m of an ego that drives with the traffic (keep lane, follow C0), per third
    of the episode, averaged over three seeds: within 20% of the configured 25 veh/km/lane."""
    env = gym.make(ENV_ID).unwrapped
    thirds = []
    for seed in range(3):
        env.reset(seed=seed)
        samples, terminated, truncated = [], False, False
        while not (terminated or truncated):
            _, _, terminated, truncated, _ = env.step(0)
            samples.append(env.traffic.density_around(env.vehicle.position[0], 150.0, exclude=env.vehicle))
        assert terminated and env.vehicle.position[0] >= env.geometry.x_exit  # the whole way to the exit
        thirds.append([np.mean(part) for part in np.array_split(samples, 3)])
    for mean in np.mean(thirds, axis=0):
        assert mean == pytest.approx(25.0, rel=0.2)


def test_poisson_inflow_rates_over_a_long_run():
    """Inflow measured as vehicles actually inserted, with a fixed observer so every source stays open.

    The on-ramp's flow is the default 400 veh/h: at 600 veh/h into a target lane that already carries
    900 veh/h/lane (and the exit traffic), merging vehicles queue at the acceleration lane's end, which
    blocks the ramp's entry; the test measures the inflow, not the merge's capacity. (Before issue 18,
    ramp vehicles crashing into the lane's end cleared that queue.)
    """
    flow, ramp_flow, dt, steps = 900.0, 400.0, 0.1, 3000
    env = gym.make(ENV_ID, config={"traffic_density": 5.0, "upstream_flow": flow, "onramp_flow": ramp_flow}).unwrapped
    env.reset(seed=2)
    env.road.vehicles.remove(env.vehicle)
    observer = SimpleNamespace(position=np.array([150.0, 0.0]), crashed=False)
    for _ in range(steps):
        env.road.act()
        env.road.step(dt)
        env.traffic.step(dt, observer)
    stats, duration = env.traffic.stats, steps * dt
    lanes = env.geometry.lanes_count
    main = sum(stats.inserted[f"lane{i}"] for i in range(lanes))
    assert main / duration * 3600 / lanes == pytest.approx(flow, rel=0.15)
    assert stats.inserted["onramp"] / duration * 3600 == pytest.approx(ramp_flow, rel=0.2)
    assert main >= 0.95 * sum(stats.arrivals[f"lane{i}"] for i in range(lanes))


def test_exit_and_ramp_traffic_change_toward_the_target_lane():
    env = gym.make(ENV_ID, config={"exit_fraction": 1.0}).unwrapped
    env.reset(seed=5)
    g = env.geometry
    exiting = [
        v
        for v in env.road.vehicles
        if isinstance(v, TrafficVehicle)
        and v.position[0] > 0
        and v.position[0] < 300
        and v.lane_index[2] < g.target_lane
    ]
    for _ in range(30):
        env.step(0)
    moved = [
        v
        for v in exiting
        if v in env.road.vehicles and v.lane_index[2] > 0 and v.target_lane_index[2] >= v.lane_index[2]
    ]
    assert len(moved) > 0
    assert sum(v.position[1] for v in exiting if v in env.road.vehicles) > 0  # net motion to the right


def test_traffic_collisions_are_rare():
    env = gym.make(ENV_ID).unwrapped
    vehicle_steps = collisions = 0
    for seed in range(2):
        env.reset(seed=seed)
        for _ in range(60):
            _, _, terminated, truncated, info = env.step(1)
            vehicle_steps += info["vehicles_count"] * 5
            if terminated or truncated:
                break
        collisions += env.traffic.stats.traffic_collisions
    assert collisions / vehicle_steps < 1e-4


def _empty_env(**overrides):
    from conftest import make_empty_env

    return make_empty_env(**overrides)


def _run_traffic(env, steps):
    """Simulation steps of the whole road (ego included); every traffic vehicle's speed and yaw each step."""
    speeds, yaws = [], []
    for _ in range(steps):
        env.road.act()
        env.road.step(0.1)
        for v in env.road.vehicles:
            if isinstance(v, TrafficVehicle):
                speeds.append(v.speed)
                yaws.append(abs(v.heading - v.lane.heading_at(v.lane.local_coordinates(v.position)[0])))
    return np.array(speeds), np.array(yaws)


def test_braking_traffic_stops_and_never_reverses():
    env = _empty_env(ego_initial_speed=0.0)
    env.add_vehicle(0, x=60.0, speed=0.0)  # stopped
    follower = env.add_vehicle(0, x=35.0, speed=12.0, target_speed=12.0)  # must brake hard to a stop
    follower.enable_lane_change = False  # (not around the stopped car)
    speeds, _ = _run_traffic(env, 100)
    assert follower.speed == 0.0 and not follower.crashed
    assert speeds.min() >= 0.0  # highway-env's own clipping let it roll back at -0.25 m/s for a step


def test_dense_traffic_never_reverses():
    env = gym.make(ENV_ID, config={"traffic_density": 60.0}).unwrapped
    env.reset(seed=2)
    speeds, _ = _run_traffic(env, 150)
    assert speeds.min() >= 0.0 and (speeds < 1.0).sum() > 0  # slow traffic was there


def test_slow_mandatory_change_keeps_the_heading_bound():
    env = _empty_env(ego_initial_speed=0.0)
    changer = env.add_vehicle(0, x=30.0, speed=2.0, target_speed=2.0, wants_exit=True)  # must go right, crawling
    _, yaws = _run_traffic(env, 60)
    assert changer.lane_index[2] > 0  # it changed
    assert yaws.max() <= 0.3 + 0.02  # highway-env's controller yawed it to 0.78 rad (pi / 4)


def test_ramp_vehicles_start_able_to_stop_at_the_lane_end():
    env = gym.make(ENV_ID).unwrapped
    for seed in range(6):
        env.reset(seed=seed)
        g = env.geometry
        lane = env.road.network.get_lane(("b", "c", g.ramp_lane))
        end = lane.position(lane.length, 0.0)
        on_lane = [v for v in env.road.vehicles if v.lane_index == ("b", "c", g.ramp_lane)]
        if on_lane:
            front = max(on_lane, key=lambda v: v.position[0])
            room = float(np.linalg.norm(end - front.position)) - 10.0  # IDM's jam distance
            assert front.speed**2 / (2 * 4.5) <= room  # it can brake to a stop before the lane's end
    for seed in range(3):  # and the first ramp vehicles reach the end without crashing into it
        env.reset(seed=40_000_000 + seed)
        for _ in range(80):
            env.road.act()
            env.road.step(0.1)
            assert not any(v.crashed for v in env.road.vehicles if v.lane_index[2] == g.ramp_lane)
            env.traffic.step(0.1, env.vehicle)


@pytest.mark.slow(reason="a statistical bound over 300 whole episodes (about ten minutes)")
def test_traffic_collisions_at_most_one_per_100_episodes():
    """300 episodes of a lane-keeping ego (seeds no evaluation uses): at most 3 traffic-traffic collisions.

    ``python scripts/traffic_collisions.py --policy keep --episodes 300`` runs the same episodes and
    classifies every collision by its cause.
    """
    from highway_lc.experiments.env_factory import make_env

    env = make_env()
    collisions = 0
    for seed in range(40_000_000, 40_000_300):
        env.reset(seed=seed)
        removed, done = 0, False
        while not done:
            _, _, terminated, truncated, info = env.step(0)
            done = terminated or truncated
            new = info["traffic_collisions"] - removed
            collisions += (new + 1) // 2  # a collision removes both vehicles (one, against an object)
            removed = info["traffic_collisions"]
    assert collisions <= 3

"""FastRoad gives exactly the stock Road's results: numeric identities, hand-built scenes, whole episodes.

The default tests are short; ``-m slow`` runs the full differential check (>= 20 seeds x >= 300
simulation steps on every environment).
"""

from __future__ import annotations

import copy
import math
import pickle

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-env's envs)
import numpy as np
import pytest
from highway_env.road.lane import CircularLane, SineLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.objects import Landmark, Obstacle

import highway_lc  # noqa: F401  (registers our env)
from highway_lc.backends.fast_road import FastRoad, _power, accelerate, fast_vehicle_class

# --------------------------------------------------------------------------- numeric identities


def test_scalar_math_matches_numpy_bit_for_bit() -> None:
    """The identities the scalar fast paths rely on hold exactly on this platform."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3000, 2)) * rng.choice([1.0, 10.0, 1000.0], size=(3000, 1))
    b = rng.normal(size=(3000, 2))
    for x, y in zip(a, b):
        assert float(np.dot(x, y)) == float(x[0]) * float(y[0]) + float(x[1]) * float(y[1])
        assert float(np.linalg.norm(x)) == math.sqrt(x[0] * x[0] + x[1] * x[1])
        assert float(np.arctan2(x[1], x[0])) == math.atan2(x[1], x[0])
    xs = rng.normal(size=3000) * 3
    for v in xs:
        f = float(v)
        assert float(np.sin(v)) == math.sin(f) and float(np.cos(v)) == math.cos(f)
        assert float(np.tan(v)) == math.tan(f) and float(np.arctan(v)) == math.atan(f)
        assert float(np.arcsin(np.clip(v, -1, 1))) == math.asin(max(-1.0, min(1.0, f)))
        assert float(((np.float64(v) + np.pi) % (2 * np.pi)) - np.pi) == ((f + np.pi) % (2 * np.pi)) - np.pi
        for e in (2, 2.0, 3.5, 4.0, 4.5, 0.5, -1.0):
            assert _power(abs(f), e) == float(np.power(abs(v), e))
    wrapped = ((xs + np.pi) % (2 * np.pi)) - np.pi  # the array remainder used in batch localisation
    assert all(w == ((float(v) + np.pi) % (2 * np.pi)) - np.pi for w, v in zip(wrapped, xs))


# --------------------------------------------------------------------------- hand-built scenes


def _network() -> RoadNetwork:
    """Two 2-lane straight segments, then 3 lanes (lane-count change), a sine and a circular lane."""
    net = RoadNetwork()
    for lane_id in range(2):
        net.add_lane("a", "b", StraightLane([0, 4.0 * lane_id], [100, 4.0 * lane_id]))
        net.add_lane("b", "c", StraightLane([100, 4.0 * lane_id], [180, 4.0 * lane_id]))
    for lane_id in range(3):
        net.add_lane("c", "d", StraightLane([180, 4.0 * lane_id], [300, 4.0 * lane_id]))
    net.add_lane("b", "c", StraightLane([100, 8.0], [180, 8.0]))  # an extra lane beside b-c
    net.add_lane("x", "a", SineLane([-80, 12.0], [0, 12.0], 2.0, math.pi / 80, math.pi / 2))
    net.add_lane("d", "e", CircularLane([300, 60.0], 60.0, -math.pi / 2, 0.0))
    return net


def _scene(road_class: type, seed: int, connected: bool = True) -> Road:
    """A dense scene with exact ties, vehicles on segment boundaries, an obstacle and a landmark."""
    rng = np.random.default_rng(seed)
    road = road_class(network=_network(), np_random=np.random.RandomState(seed), neighbour_vehicles_connected_lanes=connected)
    xs = list(rng.choice(np.arange(-10.0, 310.0, 2.5), size=40))
    xs += [100.0, 100.0, 180.0, 95.0, 105.0, -5.0, 305.0, 50.0, 50.0]  # boundaries (+- 5 m margin) and ties
    for x in xs:
        y = float(rng.choice([0.0, 4.0, 8.0, 1.9, 2.1, 5.0]))
        road.vehicles.append(IDMVehicle(road, [float(x), y], 0.0, float(rng.uniform(15, 30))))
    road.vehicles.append(IDMVehicle(road, [-40.0, 12.0], 0.0, 20.0))  # on the sine lane
    road.vehicles.append(IDMVehicle(road, [340.0, 20.0], 0.8, 20.0))  # on the circular lane
    road.objects.append(Obstacle(road, [150.0, 4.0]))
    road.objects.append(Obstacle(road, [150.0, 4.0]))  # two objects at the same place: a tie
    road.objects.append(Landmark(road, [60.0, 0.0]))
    return road


def _all_lane_indexes(road: Road) -> list:
    return [(f, t, i) for f, tos in road.network.graph.items() for t, lanes in tos.items() for i in range(len(lanes))]


def _assert_same_neighbours(stock: Road, fast: Road) -> None:
    position = {id(v): k for k, v in enumerate(stock.vehicles + stock.objects)}
    fast_position = {id(v): k for k, v in enumerate(fast.vehicles + fast.objects)}

    def where(v, table):
        return None if v is None else table[id(v)]

    for vs, vf in zip(stock.vehicles, fast.vehicles):
        for lane_index in [None, *_all_lane_indexes(stock)]:
            a = stock.neighbour_vehicles(vs, lane_index)
            b = fast.neighbour_vehicles(vf, lane_index)
            assert [where(x, position) for x in a] == [where(x, fast_position) for x in b], (vs, lane_index)


@pytest.mark.parametrize("connected", [True, False])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_neighbour_vehicles_match_stock_on_hand_built_scenes(seed: int, connected: bool) -> None:
    stock, fast = _scene(Road, seed, connected), _scene(FastRoad, seed, connected)
    _assert_same_neighbours(stock, fast)


def test_neighbours_follow_additions_removals_and_moves_between_steps() -> None:
    stock, fast = _scene(Road, 3), _scene(FastRoad, 3)
    _assert_same_neighbours(stock, fast)
    for road in (stock, fast):
        del road.vehicles[5]
        road.vehicles[10:12] = []
        road.vehicles.append(IDMVehicle(road, [101.0, 4.0], 0.0, 20.0))  # same length as before would not tell
        road.vehicles[0].position[0] += 37.0  # moved in place, outside act()
        road.objects.pop(0)
    _assert_same_neighbours(stock, fast)
    for road in (stock, fast):
        road.vehicles[:] = road.vehicles[::-1]  # same objects, new order: ties break differently
    _assert_same_neighbours(stock, fast)
    for road in (stock, fast):
        road.act()
        road.step(0.1)
    _assert_same_neighbours(stock, fast)


def test_collisions_and_simulation_match_stock() -> None:
    """Overlapping and nearly touching vehicles: same crashes, impacts and states over 60 steps."""
    def scene(road_class):
        road = _scene(road_class, 4)
        for x, y in [(20.0, 0.0), (23.0, 0.5), (26.5, 0.0), (200.0, 4.0), (205.2, 4.0), (148.0, 4.0)]:
            road.vehicles.append(IDMVehicle(road, [x, y], 0.1, 25.0))
        return road

    stock, fast = scene(Road), scene(FastRoad)
    for _ in range(60):
        for road in (stock, fast):
            road.act()
            road.step(0.1)
        for a, b in zip(stock.vehicles, fast.vehicles):
            assert np.array_equal(a.position, b.position) and a.heading == b.heading and a.speed == b.speed
            assert a.crashed == b.crashed and a.lane_index == b.lane_index
            assert (a.impact is None) == (b.impact is None)
    assert any(v.crashed for v in stock.vehicles)


def test_closest_lane_index_and_close_objects_match_stock() -> None:
    stock, fast = _scene(Road, 5), _scene(FastRoad, 5)
    rng = np.random.default_rng(5)
    for _ in range(500):
        position = rng.uniform([-90, -5], [380, 70])
        heading = float(rng.uniform(-4, 4))
        assert fast.closest_lane_index(position, heading) == stock.network.get_closest_lane_index(position, heading)
        assert fast.closest_lane_index(position, None) == stock.network.get_closest_lane_index(position, None)
    fast.localise(fast.vehicles)
    for vs, vf in zip(stock.vehicles, fast.vehicles):
        assert vs.lane_index == vf.lane_index
        for see_behind in (True, False):
            a = stock.close_objects_to(vs, 40.0, count=6, see_behind=see_behind)
            b = fast.close_objects_to(vf, 40.0, count=6, see_behind=see_behind)
            assert [(o.position.tolist(), type(o)) for o in a] == [(o.position.tolist(), type(o)) for o in b]


def test_fast_vehicles_copy_and_pickle_as_their_class() -> None:
    road = _scene(FastRoad, 6)
    road.act()
    vehicle = road.vehicles[0]
    assert type(vehicle) is fast_vehicle_class(IDMVehicle) and isinstance(vehicle, IDMVehicle)
    assert type(copy.deepcopy(vehicle)) is IDMVehicle
    assert type(pickle.loads(pickle.dumps(vehicle))) is IDMVehicle


# --------------------------------------------------------------------------- whole episodes


def _trace(env, actions) -> list:
    """Per decision: vehicle positions, speeds, crashes, episode-end flags, reward, observation."""
    out = []
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        road = env.unwrapped.road
        out.append(
            (
                np.array([v.position for v in road.vehicles]),
                [float(v.speed) for v in road.vehicles],
                [bool(v.crashed) for v in road.vehicles],
                bool(terminated),
                bool(truncated),
                bool(info.get("is_success", False)),
                bool(info.get("crashed", False)),
                float(reward),
                np.asarray(obs).copy(),
            )
        )
        if terminated or truncated:
            break
    return out


def _assert_same_trace(a: list, b: list) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x[0].shape == y[0].shape  # same vehicles (count and order, by position)
        assert np.allclose(x[0], y[0], atol=1e-6, rtol=0) and np.array_equal(x[0], y[0])
        assert np.allclose(x[1], y[1], atol=1e-6, rtol=0)
        assert x[2:8] == y[2:8]
        assert np.allclose(x[8], y[8], atol=1e-6, rtol=0)


def _ours(fast: bool, seed: int, decisions: int, config: dict | None = None) -> list:
    env = gym.make("highway_lc:exit-lane-change-v0", config={"fast_simulation": fast, **(config or {})})
    env.reset(seed=seed)
    assert (type(env.unwrapped.road) is FastRoad) == fast
    actions = np.random.default_rng(1000 + seed).integers(0, 6, size=decisions).tolist()
    return _trace(env, actions)


HIGHWAY_ENVS = {
    "highway-v0": {"vehicles_count": 50},
    "exit-v0": {},
    "merge-v0": {},
}


def _highway(env_id: str, fast: bool, seed: int, decisions: int) -> list:
    """``decisions`` policy steps; an episode that ends early (random actions crash) is followed by a
    reset with a derived seed, so the whole run always simulates ``decisions`` policy steps."""
    env = gym.make(env_id, config=HIGHWAY_ENVS[env_id])
    if fast:
        accelerate(env)
    rng = np.random.default_rng(2000 + seed)
    out, episode = [], 0
    while len(out) < decisions:
        env.reset(seed=seed + 1000 * episode)
        assert (type(env.unwrapped.road) is FastRoad) == fast
        actions = rng.integers(0, env.action_space.n, size=decisions - len(out)).tolist()
        out += _trace(env, actions)
        episode += 1
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_our_env_fast_equals_stock(seed: int) -> None:
    """Differential check: 12 decisions (60 simulation steps), lighter traffic for speed."""
    config = {"traffic_density": 15.0}
    _assert_same_trace(_ours(False, seed, 12, config), _ours(True, seed, 12, config))


@pytest.mark.parametrize("env_id", list(HIGHWAY_ENVS))
def test_accelerated_highway_env_equals_stock(env_id: str) -> None:
    _assert_same_trace(_highway(env_id, False, 0, 5), _highway(env_id, True, 0, 5))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(20))
def test_our_env_fast_equals_stock_long(seed: int) -> None:
    """>= 300 simulation steps (60 decisions) at the default density."""
    _assert_same_trace(_ours(False, seed, 60), _ours(True, seed, 60))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("env_id", list(HIGHWAY_ENVS))
def test_accelerated_highway_env_equals_stock_long(env_id: str, seed: int) -> None:
    """>= 300 simulation steps: highway-v0 and exit-v0 step 15 frames per decision, merge-v0 15."""
    _assert_same_trace(_highway(env_id, False, seed, 20), _highway(env_id, True, seed, 20))


def test_without_opting_in_highway_env_uses_the_stock_road() -> None:
    for env_id in HIGHWAY_ENVS:
        env = gym.make(env_id)
        env.reset(seed=0)
        assert type(env.unwrapped.road) is Road
        accelerate(env)
        env.reset(seed=1)
        assert type(env.unwrapped.road) is FastRoad
        other = gym.make(env_id)  # another instance is not affected
        other.reset(seed=0)
        assert type(other.unwrapped.road) is Road
        assert all(type(v).__name__ == type(v).__mro__[0].__name__ for v in other.unwrapped.road.vehicles)
        assert not any(getattr(type(v), "_is_fast_vehicle", False) for v in other.unwrapped.road.vehicles)
    assert Road.neighbour_vehicles is not FastRoad.neighbour_vehicles and "FastRoad" not in repr(Road.step)

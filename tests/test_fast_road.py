"""FastRoad against the stock Road: numeric identities, hand-built scenes, whole episodes.

What is guaranteed on every CPU NumPy supports (see ``highway_lc/backends/fast_road/``):

- against a stock road whose NumPy computes without fused multiply-add and with the C library's
  functions (``float_reference.use_float_model(..., "plain")``), the same results bit for bit;
- against the stock road as NumPy really computes on this CPU (``"native"``) and against one with
  fused 2-vector dot products (``"fused"``): every continuous quantity within ``TOLERANCE`` at every
  step, and identical discrete events: same vehicles, lanes, lane changes, crashes, episode ends.

The mutation tests at the end show that these checks fail for a fast road that is really wrong. The
default tests are short; ``-m slow`` runs the long differential check (>= 20 seeds x >= 300
simulation steps on every environment, and 5 seeds under each reference float model).
"""

from __future__ import annotations

import copy
import math
import pickle

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-env's envs)
import numpy as np
import pytest
from float_reference import FLOAT_MODELS, fma, fused_dot2, plain_dot2, use_float_model
from highway_env.road.lane import CircularLane, SineLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.objects import Landmark, Obstacle

import highway_lc  # noqa: F401  (registers our env)
from highway_lc.backends import fast_road
from highway_lc.backends.fast_road import FastRoad, _power, accelerate, fast_vehicle_class

#: Largest difference [m, m/s, rad, reward, observation units] allowed between the fast and the stock
#: road at any step when their NumPy rounds differently: last-bit roundings (a few 1e-14 m on the
#: seeds tried) pass with a wide margin; a wrong model parameter or formula moves vehicles by millimetres.
TOLERANCE = 1e-9

# --------------------------------------------------------------------------- numeric identities


def test_numpy_dot_is_one_of_the_two_float_behaviours_the_references_model() -> None:
    """NumPy's 2-vector dot on this CPU is the plain or a fused evaluation; both models differ."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3000, 2)) * rng.choice([1.0, 10.0, 1000.0], size=(3000, 1))
    b = rng.normal(size=(3000, 2))
    differ = 0
    for x, y in zip(a, b, strict=True):
        x0, x1, y0, y1 = map(float, (*x, *y))
        plain, fused = plain_dot2(x0, x1, y0, y1), fused_dot2(x0, x1, y0, y1)
        assert float(np.dot(x, y)) in (plain, fused, fma(x0, y0, x1 * y1))
        assert float(np.linalg.norm(x)) in (
            math.sqrt(plain_dot2(x0, x1, x0, x1)),
            math.sqrt(fused_dot2(x0, x1, x0, x1)),
        )
        differ += plain != fused
    assert differ > 100  # the fused reference really is another float behaviour
    assert fma(0.1, 10.0, -1.0) == 5.551115123125783e-17 and 0.1 * 10.0 - 1.0 == 0.0


def test_scalar_math_agrees_with_numpy_to_rounding() -> None:
    """The C library (FastRoad) and NumPy (stock) agree to a few units in the last place everywhere,
    and exactly for the operations IEEE 754 rounds correctly."""
    rng = np.random.default_rng(0)
    xs = rng.normal(size=3000) * 3

    def close(a: float, b: float) -> bool:
        return abs(a - b) <= 4 * math.ulp(max(abs(a), abs(b)))

    for v in xs:
        f = float(v)
        assert close(float(np.sin(v)), math.sin(f)) and close(float(np.cos(v)), math.cos(f))
        assert close(float(np.tan(v)), math.tan(f)) and close(float(np.arctan(v)), math.atan(f))
        assert close(float(np.arcsin(np.clip(v, -1, 1))), math.asin(max(-1.0, min(1.0, f))))
        assert close(float(np.arctan2(v, 1.5)), math.atan2(f, 1.5))
        assert float(np.sqrt(abs(v))) == math.sqrt(abs(f))
        assert float(((np.float64(v) + np.pi) % (2 * np.pi)) - np.pi) == ((f + np.pi) % (2 * np.pi)) - np.pi
        for e in (2, 2.0, 0.5, -1.0):
            assert _power(abs(f), e) == float(np.power(abs(v), e))
        for e in (3.5, 4.0, 4.5):
            assert close(_power(abs(f), e), float(np.power(abs(v), e)))
    wrapped = ((xs + np.pi) % (2 * np.pi)) - np.pi  # the array remainder used in batch localisation
    assert all(w == ((float(v) + np.pi) % (2 * np.pi)) - np.pi for w, v in zip(wrapped, xs, strict=True))


def test_plain_float_model_is_the_arithmetic_of_the_fast_paths(monkeypatch) -> None:
    """Under the ``plain`` model NumPy's scalar maths is exactly FastRoad's, whatever the CPU."""
    use_float_model(monkeypatch, "plain")
    rng = np.random.default_rng(1)
    for x, y in zip(rng.normal(size=(500, 2)) * 100, rng.normal(size=(500, 2)), strict=True):
        assert float(np.dot(x, y)) == float(x[0]) * float(y[0]) + float(x[1]) * float(y[1])
        assert float(np.linalg.norm(x)) == math.sqrt(x[0] * x[0] + x[1] * x[1])
        v = float(x[1] / 30)
        assert float(np.tan(v)) == math.tan(v) and float(np.arctan(v)) == math.atan(v)
        assert float(np.arctan2(x[1], x[0])) == math.atan2(x[1], x[0])
        for e in (2, 3.5, 4.0, 0.5, -1.0):
            assert _power(abs(v), e) == float(np.power(abs(v), e))
    assert np.sin(np.array([0.0, 1.0])).shape == (2,)  # arrays still reach NumPy
    with pytest.raises(ValueError, match="unknown float model 'x87'"):
        use_float_model(monkeypatch, "x87")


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
    road = road_class(
        network=_network(), np_random=np.random.RandomState(seed), neighbour_vehicles_connected_lanes=connected
    )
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

    for vs, vf in zip(stock.vehicles, fast.vehicles, strict=True):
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


def _collision_scene(road_class: type) -> Road:
    road = _scene(road_class, 4)
    for x, y in [(20.0, 0.0), (23.0, 0.5), (26.5, 0.0), (200.0, 4.0), (205.2, 4.0), (148.0, 4.0)]:
        road.vehicles.append(IDMVehicle(road, [x, y], 0.1, 25.0))
    return road


def _assert_same_simulation(stock: Road, fast: Road, exact: bool, steps: int = 60) -> None:
    """Step both roads; same crashes, impacts and lanes, states equal (``exact``) or within TOLERANCE."""
    for _ in range(steps):
        for road in (stock, fast):
            road.act()
            road.step(0.1)
        assert len(stock.vehicles) == len(fast.vehicles)
        for a, b in zip(stock.vehicles, fast.vehicles, strict=True):
            assert a.crashed == b.crashed and a.lane_index == b.lane_index
            assert a.target_lane_index == b.target_lane_index
            assert (a.impact is None) == (b.impact is None)
            sa = [*a.position, a.heading, a.speed]
            sb = [*b.position, b.heading, b.speed]
            assert sa == sb if exact else np.allclose(sa, sb, atol=TOLERANCE, rtol=0), (sa, sb)


@pytest.mark.parametrize("model", FLOAT_MODELS)
def test_collisions_and_simulation_match_stock(model: str, monkeypatch) -> None:
    """Overlapping and nearly touching vehicles: same crashes, impacts and states over 60 steps."""
    use_float_model(monkeypatch, model)
    stock, fast = _collision_scene(Road), _collision_scene(FastRoad)
    _assert_same_simulation(stock, fast, exact=model == "plain")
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
    for vs, vf in zip(stock.vehicles, fast.vehicles, strict=True):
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
    """Per decision: the continuous state (positions, speeds, headings), the discrete events (vehicle
    classes, lanes, target lanes, crashes, episode-end flags), then reward and observation."""
    out = []
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        vehicles = env.unwrapped.road.vehicles
        continuous = np.array([[*v.position, v.speed, v.heading] for v in vehicles], dtype=float)
        events = (
            [type(v).__mro__[0].__name__ for v in vehicles],
            [v.lane_index for v in vehicles],
            [getattr(v, "target_lane_index", None) for v in vehicles],
            [bool(v.crashed) for v in vehicles],
            bool(terminated),
            bool(truncated),
            bool(info.get("is_success", False)),
            bool(info.get("crashed", False)),
        )
        out.append((continuous, events, float(reward), np.asarray(obs, dtype=float).copy()))
        if terminated or truncated:
            break
    return out


def _assert_same_trace(stock: list, fast: list, exact: bool = False) -> None:
    """Identical discrete events at every decision; continuous values bit-identical (``exact``) or
    within :data:`TOLERANCE`."""
    assert len(stock) == len(fast), "episodes end at different decisions"
    for k, (a, b) in enumerate(zip(stock, fast, strict=True)):
        assert a[1] == b[1], f"decision {k}: different vehicles, lanes, crashes or episode flags"
        for x, y in ((a[0], b[0]), (a[2], b[2]), (a[3], b[3])):
            same = np.array_equal(x, y) if exact else np.allclose(x, y, atol=TOLERANCE, rtol=0)
            assert same, f"decision {k}: largest difference {np.max(np.abs(np.subtract(x, y)))}"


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


def _ours_pair(seed: int, decisions: int, config: dict | None = None) -> tuple[list, list]:
    return _ours(False, seed, decisions, config), _ours(True, seed, decisions, config)


@pytest.mark.parametrize("model, seed", [("native", 0), ("native", 1), ("plain", 0), ("fused", 0)])
def test_our_env_fast_equals_stock(model: str, seed: int, monkeypatch) -> None:
    """Differential check: 12 decisions (60 simulation steps), lighter traffic for speed."""
    use_float_model(monkeypatch, model)
    _assert_same_trace(*_ours_pair(seed, 12, {"traffic_density": 15.0}), exact=model == "plain")


@pytest.mark.parametrize(
    "model, env_id",
    [("native", env_id) for env_id in HIGHWAY_ENVS] + [("plain", "highway-v0"), ("fused", "highway-v0")],
)
def test_accelerated_highway_env_equals_stock(model: str, env_id: str, monkeypatch) -> None:
    use_float_model(monkeypatch, model)
    _assert_same_trace(_highway(env_id, False, 0, 5), _highway(env_id, True, 0, 5), exact=model == "plain")


SLOW_CASES = [("native", seed) for seed in range(20)] + [(m, seed) for m in ("plain", "fused") for seed in range(5)]


@pytest.mark.slow(
    reason="300 simulation steps per seed against stock highway-env (minutes); the fast tests compare shorter runs"
)
@pytest.mark.parametrize("model, seed", SLOW_CASES)
def test_our_env_fast_equals_stock_long(model: str, seed: int, monkeypatch) -> None:
    """>= 300 simulation steps (60 decisions) at the default density."""
    use_float_model(monkeypatch, model)
    _assert_same_trace(*_ours_pair(seed, 60), exact=model == "plain")


@pytest.mark.slow(reason="300 simulation steps per seed and env id against stock highway-env (minutes)")
@pytest.mark.parametrize("model, seed", SLOW_CASES)
@pytest.mark.parametrize("env_id", list(HIGHWAY_ENVS))
def test_accelerated_highway_env_equals_stock_long(env_id: str, model: str, seed: int, monkeypatch) -> None:
    """>= 300 simulation steps: highway-v0 and exit-v0 step 15 frames per decision, merge-v0 15."""
    use_float_model(monkeypatch, model)
    _assert_same_trace(_highway(env_id, False, seed, 20), _highway(env_id, True, seed, 20), exact=model == "plain")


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


# --------------------------------------------------------------------------- mutation tests
# A fast road that is really wrong must fail the checks above. Each mutant changes the fast road only
# (the stock code is untouched) and is undone by monkeypatch at the end of the test.


def _mutate_fast_vehicles(monkeypatch, name: str, mutant) -> None:
    """Give the fast vehicle classes created from now on ``mutant`` as their method ``name``."""
    replacements = [(n, stock, mutant if n == name else fast) for n, stock, fast in fast_road.vehicles._REPLACEMENTS]
    monkeypatch.setattr(fast_road.vehicles, "_REPLACEMENTS", replacements)
    monkeypatch.setattr(fast_road.vehicles, "_FAST_CLASSES", {})


def test_mutant_with_a_perturbed_idm_parameter_fails_the_differential_check(monkeypatch) -> None:
    """IDM's jam distance 1 cm longer in the fast road only: the episodes diverge beyond TOLERANCE."""
    correct = fast_road.vehicles._FastVehicleMixin.desired_gap

    def desired_gap(self, ego_vehicle, front_vehicle=None, projected=True):
        return correct(self, ego_vehicle, front_vehicle, projected) + 0.01

    stock = _ours(False, 0, 12, {"traffic_density": 15.0})
    _mutate_fast_vehicles(monkeypatch, "desired_gap", desired_gap)
    fast = _ours(True, 0, 12, {"traffic_density": 15.0})
    with pytest.raises(AssertionError, match="largest difference"):
        _assert_same_trace(stock, fast)


def test_mutant_with_a_broken_tie_break_fails_the_neighbour_check(monkeypatch) -> None:
    """Among objects at the same s, the first found instead of the stock loop's last (ahead) / first
    (behind): the hand-built scenes' ties expose it."""
    correct = fast_road.road._nearest_on_lane  # the FastRoad's binding

    def nearest_on_lane(order, s_values, offset, start, direction, items, vehicle, earlier):
        # The correct scan on negated indices -(k + 1) (items reversed, so that they still name the
        # same objects): every "largest index" comparison becomes "smallest" and vice versa.
        found, k = correct(
            [-k - 1 for k in order],
            s_values,
            offset,
            start,
            direction,
            items[::-1],
            vehicle,
            [{-j - 1 for j in e} for e in earlier],
        )
        return found, -k - 1 if found is not None else -1

    stock, fast = _scene(Road, 0), _scene(FastRoad, 0)
    _assert_same_neighbours(stock, fast)
    monkeypatch.setattr(fast_road.road, "_nearest_on_lane", nearest_on_lane)
    with pytest.raises(AssertionError):
        _assert_same_neighbours(stock, fast)


def test_mutant_that_skips_vehicle_object_pairs_fails_the_collision_check(monkeypatch) -> None:
    """A broad phase that forgets obstacles: the vehicle driving into one does not crash."""
    correct = FastRoad._collision_candidates

    def candidates(self, dt):
        pairs = correct(self, dt)
        return None if pairs is None else [(i, j) for i, j in pairs if j < len(self.vehicles)]

    monkeypatch.setattr(FastRoad, "_collision_candidates", candidates)
    with pytest.raises(AssertionError):
        _assert_same_simulation(_collision_scene(Road), _collision_scene(FastRoad), exact=False)

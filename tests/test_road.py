"""Geometry of the exit-ramp road network."""

from itertools import pairwise

import numpy as np
import pytest
from highway_env.road.lane import CircularLane, SineLane, StraightLane

from highway_lc.config import default_config
from highway_lc.road.geometry import build_network, geometry_from_config


@pytest.fixture
def network_and_geometry():
    config = default_config()
    geometry = geometry_from_config(config)
    return build_network(geometry, config["speed_limit"]), geometry


def test_lane_width_and_centres(network_and_geometry):
    net, g = network_and_geometry
    for _from, _to, x0, x1 in g.segments():
        for lane_id in range(g.lanes_count):
            lane = net.get_lane((_from, _to, lane_id))
            assert lane.width_at(0.0) == pytest.approx(3.75)
            assert lane.position(0.0, 0.0)[1] == pytest.approx(3.75 * lane_id)
            assert lane.position(0.0, 0.0)[0] == pytest.approx(x0)
            assert lane.position(lane.length, 0.0)[0] == pytest.approx(x1)


def test_distance_to_exit_and_target_lane(network_and_geometry):
    net, g = network_and_geometry
    assert g.x_exit == pytest.approx(800.0)
    assert g.target_lane == 2  # the rightmost lane of 3
    deceleration = net.get_lane(("d", "e", g.ramp_lane))
    assert deceleration.position(0.0, 0.0)[0] == pytest.approx(g.x_exit)
    # The deceleration lane lies right beside the target lane: reachable from it only.
    assert deceleration.position(0.0, 0.0)[1] - g.lane_center(g.target_lane) == pytest.approx(3.75)
    assert deceleration.is_reachable_from(np.array([g.x_exit + 10, g.lane_center(g.target_lane)]))
    assert not deceleration.is_reachable_from(np.array([g.x_exit + 10, g.lane_center(0)]))


def test_main_road_is_continuous(network_and_geometry):
    net, g = network_and_geometry
    segments = g.segments()
    for (f0, t0, _, x1), (f1, _, x0, _) in pairwise(segments):
        assert t0 == f1 and x1 == pytest.approx(x0)
        for lane_id in range(g.lanes_count):
            end = net.get_lane((f0, t0, lane_id)).position(net.get_lane((f0, t0, lane_id)).length, 0)
            start = net.get_lane((t0, segments[[s[0] for s in segments].index(t0)][1], lane_id)).position(0, 0)
            np.testing.assert_allclose(end, start, atol=1e-9)


def test_onramp_connects_into_acceleration_lane(network_and_geometry):
    net, g = network_and_geometry
    approach = net.get_lane(("a", "b1", g.ramp_lane))
    converge = net.get_lane(("b1", "b", g.ramp_lane))
    acceleration = net.get_lane(("b", "c", g.ramp_lane))
    assert isinstance(approach, StraightLane) and isinstance(converge, SineLane)
    np.testing.assert_allclose(approach.position(approach.length, 0), converge.position(0, 0), atol=1e-6)
    np.testing.assert_allclose(converge.position(converge.length, 0), acceleration.position(0, 0), atol=1e-6)
    # The acceleration lane is adjacent to the target lane, where ramp traffic merges.
    assert acceleration.position(0, 0)[1] == pytest.approx(g.lane_center(g.target_lane) + 3.75)
    # The ramp comes from outside the main road (a real ramp, not a lane out of nowhere).
    assert approach.position(0, 0)[1] > acceleration.position(0, 0)[1] + 3.0
    assert net.next_lane(("a", "b1", g.ramp_lane), position=approach.position(approach.length, 0)) == (
        "b1",
        "b",
        g.ramp_lane,
    )


def test_offramp_curves_away(network_and_geometry):
    net, g = network_and_geometry
    deceleration = net.get_lane(("d", "e", g.ramp_lane))
    curve = net.get_lane(("e", "f", g.ramp_lane))
    assert isinstance(curve, CircularLane)
    np.testing.assert_allclose(deceleration.position(deceleration.length, 0), curve.position(0, 0), atol=1e-6)
    end = curve.position(curve.length, 0)
    assert end[1] > deceleration.position(0, 0)[1] + 10.0  # it leaves the highway to the right
    assert net.next_lane(("d", "e", g.ramp_lane), position=deceleration.position(deceleration.length, 0)) == (
        "e",
        "f",
        g.ramp_lane,
    )


def test_lane_counts_and_offsets_follow_config():
    config = {**default_config(), "lanes_count": 4, "start_lane_offset": 2, "lane_width": 3.5}
    g = geometry_from_config(config)
    net = build_network(g, 30.0)
    assert len(net.graph["c"]["d"]) == 4 and len(net.graph["b"]["c"]) == 5
    assert g.target_lane == 3 and g.lane_center(3) == pytest.approx(10.5)
    assert g.lane_of(5.0) == 1 and g.lane_of(-3.0) == 0

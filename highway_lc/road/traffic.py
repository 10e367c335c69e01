"""Traffic of the scenario: IDM/MOBIL vehicles, their placement at reset, Poisson inflows and removal.

The probability model (documented in the README):

- **Initial placement**: on every main lane, vehicles are placed with independent shifted-exponential
  spacings, ``min_spacing + Exp(1000 / traffic_density - min_spacing)`` metres, i.e. a Poisson process
  of the configured density with a hard-core jam distance; the on-ramp gets the density of its flow.
- **Speeds**: each vehicle's desired speed is normal (``desired_speed_mean``, ``desired_speed_std``),
  clipped to [5 m/s, speed limit]; its initial speed is the IDM equilibrium speed of the gap to its
  leader (no vehicle starts inside its leader's braking distance).
- **Inflow**: Poisson arrivals on every main lane (``upstream_flow`` veh/h/lane) at the upstream
  boundary of the simulated zone, and at the start of the on-ramp (``onramp_flow`` veh/h). The zone
  starts at the road's start, or ``cull_distance`` behind the ego once that is further downstream
  (the boundary moves with the ego, so the flow that reaches it from behind never dries up). An
  arrival enters when ``min_insertion_gap`` metres ahead of the entry are free, else it waits (as
  SUMO's insertion queue does).
- **Destinations**: a fraction ``exit_fraction`` of vehicles wants the exit: they change toward the
  target lane as soon as the gap is safe and take the off-ramp; on-ramp vehicles must merge. They
  compete with the ego for the same gaps.
- **Removal**: at the end of the road or the off-ramp, and ``cull_distance`` behind the ego (such a
  vehicle can no longer reach the ego: nothing behind it is simulated). Traffic vehicles that collide
  with each other are removed (SUMO's ``--collision.action remove``) and counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from highway_env import utils
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.objects import Obstacle

from highway_lc.backends.fast_road import steering_angle
from highway_lc.road.geometry import ExitRampGeometry
from highway_lc.road.perturbations import DriverPerturbation, TrafficPerturbations

#: Jam spacing, centre to centre, of the initial placement [m] (vehicle length 5 m + 2 m).
MIN_SPACING = 7.0
#: Below this speed traffic makes no discretionary lane change [m/s].
DISCRETIONARY_MIN_SPEED = 5.0


class TrafficVehicle(IDMVehicle):
    """An IDM/MOBIL vehicle that may have to reach a preferred lane (the exit, or off the on-ramp).

    Lane changes toward the preferred lane are *mandatory*: taken whenever MOBIL's safety criterion
    holds, with no incentive needed. Changes away from it, onto a ramp lane, or off the main road are
    never taken.
    """

    #: IDM maximum acceleration (the paper's 2.5 m/s^2); positive IDM output never exceeds it.
    COMFORT_ACC_MAX = 2.5
    #: IDM comfortable deceleration (the paper's 4.5 m/s^2).
    COMFORT_ACC_MIN = -4.5
    #: Output clipped to [-ACC_MAX, ACC_MAX]: braking limited to -4.5 m/s^2.
    ACC_MAX = 4.5
    #: No reversing (highway-env's default lets IDM push a vehicle stopped at an obstacle backwards).
    MIN_SPEED = 0.0

    geometry: ExitRampGeometry | None = None
    wants_exit: bool = False
    #: The driver's latency and brake checks (``None``: nominal; :mod:`highway_lc.road.perturbations`).
    perturbation: DriverPerturbation | None = None
    #: The acceleration the driver's IDM/MOBIL commanded at the last step, before any perturbation [m/s^2].
    commanded_acceleration: float = 0.0

    def configure_behaviour(self, geometry: ExitRampGeometry, config: dict) -> None:
        """Set the scenario the vehicle drives in, its acceleration and heading limits, the simulation step.

        :param geometry: the scenario's positions
        :param config: the env's configuration (``max_acceleration``, ``max_braking``, ``max_heading``,
            ``simulation_frequency``)
        """
        self.geometry = geometry
        self.dt = 1.0 / config["simulation_frequency"]
        self.max_heading = float(config["max_heading"])
        self.COMFORT_ACC_MAX = float(config["max_acceleration"])
        self.COMFORT_ACC_MIN = -float(config["max_braking"])
        self.ACC_MAX = float(config["max_braking"])

    def clip_actions(self) -> None:
        """highway-env's clipping, then: braking stops the vehicle within the step, never reverses it.

        (highway-env only clips *after* a speed went below ``MIN_SPEED``: braking at 4.5 m/s^2 from
        0.2 m/s gave -0.25 m/s for a step, and the vehicle rolled backwards.)
        """
        # Here, not in ``act``: both roads (the stock and the fast one) step every vehicle through this method
        # once a simulation step, after its command is set.
        self.commanded_acceleration = float(self.action["acceleration"])
        if self.perturbation is not None and not self.crashed:
            self.action["acceleration"] = self.perturbation.apply(self.commanded_acceleration)
        super().clip_actions()
        stop = -self.speed / self.dt
        if self.action["acceleration"] < stop:
            # nextafter toward 0: speed + stop * dt may round to -1e-17; one ulp less braking never does.
            self.action["acceleration"] = stop if self.speed + stop * self.dt >= 0.0 else math.nextafter(stop, 0.0)

    def steering_control(self, target_lane_index: LaneIndex) -> float:
        """highway-env's lane-following steering, its heading command bounded by ``max_heading``.

        highway-env converts the lateral speed command to a heading by ``asin(v_lat / v)``, clipped at
        pi / 4: the slower the vehicle, the more it yaws (0.78 rad at crawling speed), sweeping its
        rectangle across the lane line before its centre, where MOBIL's safety test and the neighbours'
        IDM look, gets there. Bounded as the ego's heading (the same key), a slow change takes longer.
        """
        return steering_angle(self, target_lane_index, self.max_heading)

    def preferred_lane(self) -> int | None:
        """Lane id the vehicle must reach on its current segment, if any."""
        g = self.geometry
        segment, lane_id = self.lane_index[:2], self.lane_index[2]
        if segment == ("b", "c") and lane_id == g.ramp_lane:
            return g.target_lane  # merge off the acceleration lane
        if not self.wants_exit:
            return None
        if segment == ("d", "e"):
            return g.ramp_lane if lane_id >= g.target_lane else None  # too late for the exit otherwise
        if segment in {("a", "b1"), ("b1", "b"), ("b", "c"), ("c", "d")} and lane_id < g.ramp_lane:
            return g.target_lane
        return None

    def allowed_lanes(self) -> list[LaneIndex]:
        """Side lanes this vehicle may change into now."""
        g = self.geometry
        segment, lane_id = self.lane_index[:2], self.lane_index[2]
        preferred = self.preferred_lane()
        lanes = []
        for side in self.road.network.side_lanes(self.lane_index):
            side_id = side[2]
            if side_id == g.ramp_lane or lane_id == g.ramp_lane:
                # Only the merge off the acceleration lane and the exit move into the deceleration lane.
                allowed = (segment == ("b", "c") and lane_id == g.ramp_lane) or (
                    segment == ("d", "e") and preferred == g.ramp_lane and side_id == g.ramp_lane
                )
                if not allowed:
                    continue
            if preferred is not None and abs(side_id - preferred) > abs(lane_id - preferred):
                continue  # never away from the preferred lane
            lanes.append(side)
        return lanes

    def change_lane_policy(self) -> None:
        """MOBIL, restricted to the allowed lanes, with mandatory changes toward the preferred lane."""
        if self.lane_index != self.target_lane_index:
            # Ongoing change. MOBIL checks safety once, when the change starts; a change then takes seconds
            # (more at low speed, with the heading bound) while a faster target-lane follower, which reacts
            # only once this vehicle's centre is in its lane, closes in: cut-ins it could not brake for were
            # a main cause of traffic-traffic collisions. So the check is repeated every step, and the change
            # is abandoned while it fails (then, highway-env's abort-if-contested rule).
            if self.lane_index[:2] == self.target_lane_index[:2] and not self._is_safe_change(self.target_lane_index):
                self.target_lane_index = self.lane_index
                return
            super().change_lane_policy()
            return
        if not utils.do_every(self.LANE_CHANGE_DELAY, self.timer):
            return
        self.timer = 0
        preferred = self.preferred_lane()
        for lane_index in self.allowed_lanes():
            # highway-env's lateral controller sweeps across lanes at crawling speed (its heading
            # command grows as the speed falls): discretionary changes wait for a moving vehicle.
            if self.speed < DISCRETIONARY_MIN_SPEED and preferred is None:
                continue
            if preferred is not None and self._is_safe_change(lane_index):
                self.target_lane_index = lane_index
                return
            if preferred is None and self.mobil(lane_index):
                self.target_lane_index = lane_index
                return

    def _is_safe_change(self, lane_index: LaneIndex) -> bool:
        """MOBIL's safety criterion, for the new follower and for this vehicle."""
        new_preceding, new_following = self.road.neighbour_vehicles(self, lane_index)
        if new_following is not None:
            if self.acceleration(new_following, front_vehicle=self) < -self.LANE_CHANGE_MAX_BRAKING_IMPOSED:
                return False
        if new_preceding is not None:
            if self.acceleration(self, front_vehicle=new_preceding) < -self.LANE_CHANGE_MAX_BRAKING_IMPOSED:
                return False
        return True


@dataclass
class TrafficStats:
    """Counters of the traffic model over an episode."""

    arrivals: dict[str, int] = field(default_factory=dict)
    inserted: dict[str, int] = field(default_factory=dict)
    removed_downstream: int = 0
    removed_behind: int = 0
    traffic_collisions: int = 0


def equilibrium_speed(gap: float, desired_speed: float) -> float:
    """IDM equilibrium speed for a centre-to-centre gap: ``s* = d0 + v T``, capped by the desired speed."""
    d0, tau = IDMVehicle.DISTANCE_WANTED, IDMVehicle.TIME_WANTED
    return float(np.clip((gap - d0) / tau, 0.0, desired_speed))


class TrafficModel:
    """Places traffic at reset and manages inflow and removal during the episode.

    :param road: the road to populate
    :param geometry: the scenario's positions
    :param config: the env's (validated) configuration
    :param rng: the env's random generator (all randomness of the scenario comes from it)
    """

    def __init__(self, road: Road, geometry: ExitRampGeometry, config: dict, rng: np.random.Generator):
        self.road, self.geometry, self.config, self.rng = road, geometry, config, rng
        self.stats = TrafficStats()
        self.perturbations = TrafficPerturbations(config, rng)
        lanes = geometry.lanes_count
        flow = config["upstream_flow"]
        if flow is None:
            # Density x equilibrium speed at the mean spacing: the inflow that keeps the density.
            spacing = 1000.0 / config["traffic_density"]
            flow = config["traffic_density"] * equilibrium_speed(spacing, config["desired_speed_mean"]) * 3.6
        self.upstream_flow = float(flow)
        self.sources: dict[str, tuple[LaneIndex, float]] = {
            f"lane{i}": (("a", "b1", i), self.upstream_flow / 3600.0) for i in range(lanes)
        }
        self.sources["onramp"] = (geometry.onramp_entry, config["onramp_flow"] / 3600.0)
        self.pending = {name: 0 for name in self.sources}
        self.stats.arrivals = {name: 0 for name in self.sources}
        self.stats.inserted = {name: 0 for name in self.sources}

    # --- vehicles
    def make_vehicle(
        self, lane_index: LaneIndex, longitudinal: float, speed: float | None, wants_exit: bool | None = None
    ) -> TrafficVehicle:
        """Create a traffic vehicle on a lane (not yet added to the road)."""
        cfg = self.config
        lane = self.road.network.get_lane(lane_index)
        desired = float(
            np.clip(self.rng.normal(cfg["desired_speed_mean"], cfg["desired_speed_std"]), 5.0, cfg["speed_limit"])
        )
        if wants_exit is None:
            wants_exit = bool(self.rng.random() < cfg["exit_fraction"])
        speed = desired if speed is None else min(speed, desired)
        vehicle = TrafficVehicle(
            self.road, lane.position(longitudinal, 0.0), lane.heading_at(longitudinal), speed, target_speed=desired
        )
        vehicle.configure_behaviour(self.geometry, cfg)
        self.perturbations.configure(vehicle)
        vehicle.wants_exit = wants_exit
        return vehicle

    def _spacings(self, length: float, density: float) -> np.ndarray:
        """Positions along [0, length) of a hard-core Poisson process of ``density`` veh/km."""
        mean = 1000.0 / density
        positions, s = [], self.rng.uniform(0.0, mean)
        while s < length:
            positions.append(s)
            s += MIN_SPACING + self.rng.exponential(max(mean - MIN_SPACING, 0.1))
        return np.array(positions)

    def populate(self, ego_lane: int, ego_x: float, ego_clearance: float) -> None:
        """Place the initial traffic on the main lanes and the on-ramp.

        :param ego_lane: the ego's lane id
        :param ego_x: the ego's longitudinal position
        :param ego_clearance: no vehicle is placed closer than this to the ego in its lane [m]
        """
        g, cfg = self.geometry, self.config
        for lane_id in range(g.lanes_count):
            xs = g.x_start + self._spacings(g.x_end - g.x_start - 10.0, cfg["traffic_density"])
            if lane_id == ego_lane:
                xs = xs[np.abs(xs - ego_x) >= ego_clearance]
            self._place_column([(g.main_lane_index(x, lane_id), x) for x in xs])
        self._populate_onramp()

    def _populate_onramp(self) -> None:
        g, cfg = self.geometry, self.config
        if cfg["onramp_flow"] <= 0:
            return
        density = cfg["onramp_flow"] / (3.6 * cfg["desired_speed_mean"])  # veh/km at free speed
        net = self.road.network
        chain = [("a", "b1", g.ramp_lane), ("b1", "b", g.ramp_lane), ("b", "c", g.ramp_lane)]
        lengths = [net.get_lane(index).length for index in chain]
        total = sum(lengths) - 30.0  # keep clear of the acceleration lane's end
        placed = []
        for s in self._spacings(total, density):
            for index, length in zip(chain, lengths, strict=True):
                if s < length:
                    placed.append((index, s))
                    break
                s -= length
        end = net.get_lane(chain[-1])
        # The acceleration lane ends at an obstacle: its front vehicles start slow enough to stop there
        # (at their desired speed the first one crashed into it within seconds).
        self._place_column(placed, lane_positions=True, stop=end.position(end.length, 0.0))

    def _place_column(
        self, placements: list[tuple[LaneIndex, float]], lane_positions: bool = False, stop: np.ndarray | None = None
    ) -> None:
        """Add vehicles of one lane (or lane chain), front to back, at their gap's equilibrium speed.

        :param placements: (lane index, position) of each vehicle
        :param lane_positions: positions are longitudinal lane coordinates (else x)
        :param stop: where the column ends at a standstill (the first vehicle must be able to stop there)
        """
        if not placements:
            return
        net = self.road.network
        vehicles = []
        for index, s in placements:
            lane = net.get_lane(index)
            longitudinal = s if lane_positions else lane.local_coordinates(np.array([s, 0.0]))[0]
            vehicles.append(self.make_vehicle(index, longitudinal, speed=None))
        vehicles.sort(key=lambda v: v.position[0])
        if stop is not None:
            # The equilibrium speed is for a *moving* leader; at a standstill ahead the first vehicle must be
            # able to stop: braking distance at half the braking limit within the gap minus the jam distance.
            first = vehicles[-1]
            room = max(
                float(np.linalg.norm(np.asarray(stop, dtype=float) - first.position)) - IDMVehicle.DISTANCE_WANTED, 0.0
            )
            first.speed = min(first.speed, math.sqrt(first.ACC_MAX * room))  # v^2 / (2 b/2) <= room
        leader_position, leader_speed = None, np.inf
        for vehicle in reversed(vehicles):
            if leader_position is not None:
                gap = float(np.linalg.norm(leader_position - vehicle.position))
                vehicle.speed = min(vehicle.speed, equilibrium_speed(gap, vehicle.target_speed), leader_speed + 2.0)
            leader_position, leader_speed = vehicle.position, vehicle.speed
        self.road.vehicles.extend(vehicles)

    def add_ramp_end_obstacle(self) -> None:
        """A (non-rendered) obstacle at the acceleration lane's end, as highway-env's merge-v0: ramp
        vehicles that found no gap stop there instead of forcing their way in."""
        lane = self.road.network.get_lane(("b", "c", self.geometry.ramp_lane))
        self.road.objects.append(Obstacle(self.road, lane.position(lane.length, 0.0)))

    # --- dynamics
    def step(self, dt: float, ego) -> None:
        """Remove finished, far-behind and crashed traffic; draw and insert Poisson arrivals.

        :param dt: simulation time step [s]
        :param ego: the ego vehicle
        """
        self._remove(ego)
        for name, (_, rate) in self.sources.items():
            arrivals = int(self.rng.poisson(rate * dt)) if rate > 0 else 0
            self.stats.arrivals[name] += arrivals
            self.pending[name] += arrivals
            if self.pending[name]:
                self._try_insert(name, ego)

    def _remove(self, ego) -> None:
        net = self.road.network
        keep = []
        for vehicle in self.road.vehicles:
            if vehicle is ego:
                keep.append(vehicle)
                continue
            if vehicle.crashed and not ego.crashed:
                self.stats.traffic_collisions += 1
                continue
            if vehicle.position[0] < ego.position[0] - self.config["cull_distance"]:
                self.stats.removed_behind += 1
                continue
            if vehicle.lane_index[:2] == ("e", "f") and net.get_lane(vehicle.lane_index).after_end(vehicle.position):
                self.stats.removed_downstream += 1
                continue
            keep.append(vehicle)
        self.road.vehicles[:] = keep

    def entry_point(self, name: str, ego) -> tuple[LaneIndex, float] | None:
        """Lane and longitudinal position where an arrival of source ``name`` enters now.

        Main-road arrivals enter at the upstream boundary of the *simulated zone*: the road's start
        while it is within ``cull_distance`` of the ego, then the cull line, which moves with the
        ego. So the traffic that reaches the ego from behind keeps the configured flow all episode.
        On-ramp arrivals enter at the ramp's start, or not at all once it is behind the cull line.
        """
        g, cull_x = self.geometry, ego.position[0] - self.config["cull_distance"] + 1.0
        lane_index, _ = self.sources[name]
        if name == "onramp":
            lane = self.road.network.get_lane(lane_index)
            return (lane_index, 0.0) if lane.position(0.0, 0.0)[0] >= cull_x else None
        x = max(g.x_start, cull_x)
        if x > g.x_end - 50.0:
            return None
        index = g.main_lane_index(x, lane_index[2])
        return index, self.road.network.get_lane(index).local_coordinates(np.array([x, 0.0]))[0]

    def _try_insert(self, name: str, ego) -> None:
        entry = self.entry_point(name, ego)
        if entry is None:
            self.pending[name] = 0  # the arrival would be removed at once: it leaves the zone unseen
            return
        lane_index, s0 = entry
        lane = self.road.network.get_lane(lane_index)
        leader, leader_gap, follower_gap = None, np.inf, np.inf
        for vehicle in self.road.vehicles:
            s, lateral = lane.local_coordinates(vehicle.position)
            if abs(lateral) >= lane.width_at(s) / 2 + 1.0:
                continue
            if s0 <= s < s0 + leader_gap:
                leader, leader_gap = vehicle, s - s0
            elif s < s0:
                follower_gap = min(follower_gap, s0 - s)
        if leader_gap < self.config["min_insertion_gap"] or follower_gap < MIN_SPACING:
            return  # entry blocked: the arrival waits
        vehicle = self.make_vehicle(lane_index, s0, None)
        if leader is not None:
            vehicle.speed = min(vehicle.speed, leader.speed, equilibrium_speed(leader_gap, vehicle.target_speed))
        self.road.vehicles.append(vehicle)
        self.pending[name] -= 1
        self.stats.inserted[name] += 1

    def density_around(self, x: float, radius: float, exclude=None) -> float:
        """Measured density on the main lanes within ``radius`` of ``x`` [veh/km/lane].

        :param x: longitudinal position [m]
        :param radius: half-width of the measurement window [m]
        :param exclude: a vehicle not to count (the ego)
        """
        g = self.geometry
        low, high = max(x - radius, g.x_start), min(x + radius, g.x_end)
        count = sum(
            1
            for v in self.road.vehicles
            if v is not exclude
            and low <= v.position[0] < high
            and -g.lane_width / 2 <= v.position[1] < g.lane_center(g.target_lane) + g.lane_width / 2
        )
        return count / ((high - low) / 1000.0 * g.lanes_count)

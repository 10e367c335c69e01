"""Struct-of-arrays state of N envs x M vehicle slots, and the scalar parameters of the kernels.

Every per-vehicle quantity is an ``(N, M)`` array; ``order[e, :count[e]]`` lists env ``e``'s vehicle
slots in the order of highway-env's ``road.vehicles`` (the order its loops, tie-breaking and collision
pairs follow; a removal keeps the order of the others, an insertion appends). Slot 0 of every env is
the ramp-end obstacle (``road.objects``), which is never in ``order``. Per-env ego quantities are
``(N,)`` arrays (the ego also has a vehicle slot, ``ego_slot[e]``).
"""

from __future__ import annotations

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Obstacle

from highway_lc.backends.batched.geometry import LaneTable
from highway_lc.road.geometry import ExitRampGeometry

TRAFFIC, EGO, OBSTACLE = 0, 1, 2
IDLE, CHANGING, ABORTING = 0, 1, 2
MODE_NAMES = ("idle", "changing", "aborting")

# Indices of the parameter vector (``BatchState.cfg``).
(
    C_DT,
    C_ACC,
    C_BRAKE,
    C_SPEED_LIMIT,
    C_CULL,
    C_MIN_GAP,
    C_SPEED_MEAN,
    C_SPEED_STD,
    C_EXIT_FRACTION,
    C_X_START,
    C_X_END,
    C_X_EXIT,
    C_LANE_WIDTH,
    C_EGO_SPEED,
    C_LCD,
    C_MAX_LAT_ACC,
    C_MAX_LAT_JERK,
    C_PERCEPTION,
    C_DISCRETIONARY,
    C_ONRAMP_X0,
    C_MAX_HEADING,
    C_TAN_MAX_HEADING,
) = range(22)
CFG_SIZE = 22
# Indices of the integer road constants (``BatchState.ids``).
I_SEG_BC, I_SEG_DE, I_SEG_EF, I_RAMP_LANE, I_TARGET_LANE, I_LANES, I_ONRAMP_ENTRY = range(7)
IDS_SIZE = 7

#: highway-env's IDM / MOBIL / controller constants, read from its classes (not retyped).
_IDM, _CONTROLLED = IDMVehicle, ControlledVehicle
DISTANCE_WANTED, TIME_WANTED, DELTA = _IDM.DISTANCE_WANTED, _IDM.TIME_WANTED, _IDM.DELTA
LANE_CHANGE_MIN_ACC_GAIN, LANE_CHANGE_MAX_BRAKING_IMPOSED = (
    _IDM.LANE_CHANGE_MIN_ACC_GAIN,
    _IDM.LANE_CHANGE_MAX_BRAKING_IMPOSED,
)
LANE_CHANGE_DELAY = _IDM.LANE_CHANGE_DELAY
# The kernels' MOBIL has no politeness term (highway-env's default, which TrafficVehicle keeps).
assert _IDM.POLITENESS == 0, "the batched backend's MOBIL assumes highway-env's politeness 0"
KP_LATERAL, KP_HEADING, TAU_PURSUIT = _CONTROLLED.KP_LATERAL, _CONTROLLED.KP_HEADING, _CONTROLLED.TAU_PURSUIT
MAX_STEERING_ANGLE, MAX_SPEED, VEHICLE_MIN_SPEED = _CONTROLLED.MAX_STEERING_ANGLE, Vehicle.MAX_SPEED, Vehicle.MIN_SPEED
VEHICLE_LENGTH, VEHICLE_WIDTH = Vehicle.LENGTH, Vehicle.WIDTH
OBSTACLE_LENGTH, OBSTACLE_WIDTH = Obstacle.LENGTH, Obstacle.WIDTH


class BatchState:
    """Arrays of ``num_envs`` scenes with room for ``capacity`` vehicle slots each.

    :param num_envs: number of envs
    :param capacity: vehicle slots per env (slot 0 is the obstacle)
    :param sources: inflow sources per env (main lanes, then the on-ramp)
    :param delay_capacity: length of each vehicle's ring of commanded accelerations (the batch's largest
        latency in steps, plus one)
    """

    FLOAT_FIELDS = (
        "x",
        "y",
        "heading",
        "speed",
        "target_speed",
        "timer",
        "steering",
        "acceleration",
        "impact_x",
        "impact_y",
        "length",
        "width",
        "lateral_speed",
        "time_wanted",  # the IDM's time headway of the vehicle as a driver (TIME_WANTED, or spread: drivers.py)
        "comfort_acc",  # its IDM maximum acceleration (max_acceleration, or spread)
    )
    INT_FIELDS = ("lane", "target_lane", "kind", "serial", "brake_left", "command_next")
    BOOL_FIELDS = ("alive", "wants_exit", "crashed", "has_impact")

    def __init__(self, num_envs: int, capacity: int, sources: int, delay_capacity: int = 1) -> None:
        self.num_envs, self.capacity, self.sources, self.delay_capacity = num_envs, capacity, sources, delay_capacity
        shape = (num_envs, capacity)
        for name in self.FLOAT_FIELDS:
            setattr(self, name, np.zeros(shape))
        for name in self.INT_FIELDS:
            setattr(self, name, np.zeros(shape, dtype=np.int64))
        for name in self.BOOL_FIELDS:
            setattr(self, name, np.zeros(shape, dtype=np.bool_))
        # the drivers' perturbations (drivers.py): per env its level, per slot the ring of commands (brake_left:
        # steps of the running brake check; command_next: 1 + the ring's next write position, 0 before the first step)
        self.commands = np.zeros((*shape, delay_capacity))
        self.driver_params = np.zeros((num_envs, 5))
        self.brake_checks = np.zeros(num_envs, dtype=np.int64)  # started in the episode (statistics, tests)
        self.order = np.zeros(shape, dtype=np.int64)
        self.count = np.zeros(num_envs, dtype=np.int64)
        self.next_serial = np.zeros(num_envs, dtype=np.int64)
        # ego, per env
        self.ego_slot = np.zeros(num_envs, dtype=np.int64)
        self.clock = np.zeros(num_envs)
        self.mode = np.zeros(num_envs, dtype=np.int64)
        self.origin_lane = np.zeros(num_envs, dtype=np.int64)
        self.plan = np.zeros((num_envs, 8))  # t0, duration, c0..c5
        self.longitudinal_command = np.zeros(num_envs, dtype=np.int64)
        self.lateral_acceleration = np.zeros(num_envs)
        self.lateral_jerk = np.zeros(num_envs)
        self.longitudinal_acceleration = np.zeros(num_envs)
        self.longitudinal_jerk = np.zeros(num_envs)
        self.completed_changes = np.zeros(num_envs, dtype=np.int64)
        self.completed_aborts = np.zeros(num_envs, dtype=np.int64)
        self.surroundings = -np.ones((num_envs, 5), dtype=np.int64)  # C0, C1, C2, C3, physical leader
        # traffic model, per env
        self.pending = np.zeros((num_envs, sources), dtype=np.int64)
        self.arrivals = np.zeros((num_envs, sources), dtype=np.int64)
        self.inserted = np.zeros((num_envs, sources), dtype=np.int64)
        self.removed_behind = np.zeros(num_envs, dtype=np.int64)
        self.removed_downstream = np.zeros(num_envs, dtype=np.int64)
        self.traffic_collisions = np.zeros(num_envs, dtype=np.int64)
        self.overflow = np.zeros(num_envs, dtype=np.bool_)

    def vehicles(self) -> tuple:
        """The per-slot arrays, in the order the kernels unpack them."""
        return (
            self.x,
            self.y,
            self.heading,
            self.speed,
            self.target_speed,
            self.timer,
            self.steering,
            self.acceleration,
            self.impact_x,
            self.impact_y,
            self.length,
            self.width,
            self.lateral_speed,
            self.lane,
            self.target_lane,
            self.kind,
            self.serial,
            self.alive,
            self.wants_exit,
            self.crashed,
            self.has_impact,
            self.order,
            self.count,
            self.next_serial,
            self.time_wanted,
            self.comfort_acc,
        )

    def drivers(self) -> tuple:
        """The drivers' perturbation arrays, in the order the kernels unpack them (:mod:`.drivers`)."""
        return (self.driver_params, self.brake_left, self.command_next, self.commands, self.brake_checks)

    def ego(self) -> tuple:
        """The per-env ego arrays, in the order the kernels unpack them."""
        return (
            self.ego_slot,
            self.clock,
            self.mode,
            self.origin_lane,
            self.plan,
            self.longitudinal_command,
            self.lateral_acceleration,
            self.lateral_jerk,
            self.longitudinal_acceleration,
            self.longitudinal_jerk,
            self.completed_changes,
            self.completed_aborts,
            self.surroundings,
        )

    def traffic(self) -> tuple:
        """The per-env traffic-model arrays, in the order the kernels unpack them."""
        return (
            self.pending,
            self.arrivals,
            self.inserted,
            self.removed_behind,
            self.removed_downstream,
            self.traffic_collisions,
            self.overflow,
        )

    # --- import of a highway-env scene
    def clear_env(self, e: int) -> None:
        """Empty env ``e`` (every slot free, counters zero)."""
        for name in self.FLOAT_FIELDS + self.INT_FIELDS + self.BOOL_FIELDS:
            getattr(self, name)[e] = 0
        self.count[e] = self.next_serial[e] = self.brake_checks[e] = 0
        for name in ("pending", "arrivals", "inserted"):
            getattr(self, name)[e] = 0
        for name in ("removed_behind", "removed_downstream", "traffic_collisions", "overflow"):
            getattr(self, name)[e] = 0

    def _set_slot(self, e: int, slot: int, obj, table: LaneTable, kind: int) -> None:
        self.x[e, slot], self.y[e, slot] = float(obj.position[0]), float(obj.position[1])
        self.heading[e, slot], self.speed[e, slot] = float(obj.heading), float(obj.speed)
        self.length[e, slot], self.width[e, slot] = float(obj.LENGTH), float(obj.WIDTH)
        self.kind[e, slot], self.alive[e, slot] = kind, True
        self.crashed[e, slot] = bool(getattr(obj, "crashed", False))
        impact = getattr(obj, "impact", None)
        self.has_impact[e, slot] = impact is not None
        if impact is not None:
            self.impact_x[e, slot], self.impact_y[e, slot] = float(impact[0]), float(impact[1])
        if kind == OBSTACLE:
            return
        self.lane[e, slot] = table.flat(obj.lane_index)
        self.target_lane[e, slot] = table.flat(obj.target_lane_index)
        self.target_speed[e, slot] = float(obj.target_speed)
        action = obj.action
        self.steering[e, slot], self.acceleration[e, slot] = float(action["steering"]), float(action["acceleration"])
        self.time_wanted[e, slot] = float(getattr(obj, "TIME_WANTED", TIME_WANTED))
        self.comfort_acc[e, slot] = float(getattr(obj, "COMFORT_ACC_MAX", 0.0))
        if kind == TRAFFIC:
            self.timer[e, slot] = float(obj.timer)
            self.wants_exit[e, slot] = bool(obj.wants_exit)
            self._set_driver(e, slot, getattr(obj, "perturbation", None))

    def _set_driver(self, e: int, slot: int, perturbation) -> None:
        """A traffic driver's latency ring and running brake check from its ``DriverPerturbation`` (None: nominal)."""
        self.brake_left[e, slot] = self.command_next[e, slot] = 0
        if perturbation is None:
            return
        self.brake_left[e, slot] = perturbation.brake_check_left
        if perturbation.commands:  # after its first step: oldest first, the next write overwrites the oldest
            if len(perturbation.commands) > self.delay_capacity:
                raise ValueError(f"a driver's latency of {len(perturbation.commands) - 1} steps exceeds the batch's")
            self.commands[e, slot, : len(perturbation.commands)] = list(perturbation.commands)
            self.command_next[e, slot] = 1

    def load_env(self, e: int, env, table: LaneTable) -> None:
        """Copy the scene of a highway-env backend env (``ExitLaneChangeEnv``, after reset) into env ``e``.

        :param e: env number
        :param env: the highway-env backend env (unwrapped)
        :param table: the lane table of its network
        :raises ValueError: the scene has more vehicles than the capacity, or objects it cannot hold
        """
        road, ego = env.road, env.vehicle
        if len(road.vehicles) + 1 > self.capacity:
            raise ValueError(f"scene of {len(road.vehicles)} vehicles exceeds the batch capacity {self.capacity}")
        if len(road.objects) != 1 or not isinstance(road.objects[0], Obstacle):
            raise ValueError("the batched backend expects exactly one object on the road: the ramp-end obstacle")
        self.clear_env(e)
        self._set_slot(e, 0, road.objects[0], table, OBSTACLE)
        self.serial[e, 0] = np.iinfo(np.int64).max  # objects come after every vehicle in highway-env's loops
        for n, vehicle in enumerate(road.vehicles):
            slot = n + 1
            self._set_slot(e, slot, vehicle, table, EGO if vehicle is ego else TRAFFIC)
            self.serial[e, slot] = n
            self.order[e, n] = slot
        self.count[e] = self.next_serial[e] = len(road.vehicles)
        slot = road.vehicles.index(ego) + 1
        self.ego_slot[e] = slot
        self.lateral_speed[e, slot] = float(ego.lateral_speed)
        self.clock[e] = ego.clock
        self.mode[e] = MODE_NAMES.index(ego.mode)
        self.origin_lane[e] = ego.origin_lane
        self.plan[e] = (ego.plan.t0, ego.plan.duration, *ego.plan.coefficients)
        self.longitudinal_command[e] = ego.longitudinal_command
        self.lateral_acceleration[e], self.lateral_jerk[e] = ego.lateral_acceleration, ego.lateral_jerk
        self.longitudinal_acceleration[e], self.longitudinal_jerk[e] = (
            ego.longitudinal_acceleration,
            ego.longitudinal_jerk,
        )
        self.completed_changes[e], self.completed_aborts[e] = ego.completed_changes, ego.completed_aborts
        traffic = env.traffic
        for j, name in enumerate(traffic.sources):
            self.pending[e, j] = traffic.pending[name]
            self.arrivals[e, j] = traffic.stats.arrivals[name]
            self.inserted[e, j] = traffic.stats.inserted[name]
        self.removed_behind[e] = traffic.stats.removed_behind
        self.removed_downstream[e] = traffic.stats.removed_downstream
        self.traffic_collisions[e] = traffic.stats.traffic_collisions


def parameters(
    config: dict, geometry: ExitRampGeometry, table: LaneTable, onramp_x0: float
) -> tuple[np.ndarray, np.ndarray]:
    """The kernels' float parameter vector and integer road constants for a (validated) config.

    :param config: the env config
    :param geometry: its scenario positions
    :param table: the lane table of its network
    :param onramp_x0: x of the on-ramp's start (its inflow stops once that is behind the cull line)
    """
    from highway_lc.road.traffic import DISCRETIONARY_MIN_SPEED

    cfg = np.zeros(CFG_SIZE)
    cfg[C_DT] = 1.0 / config["simulation_frequency"]
    cfg[C_ACC], cfg[C_BRAKE] = config["max_acceleration"], config["max_braking"]
    cfg[C_SPEED_LIMIT], cfg[C_CULL], cfg[C_MIN_GAP] = (
        config["speed_limit"],
        config["cull_distance"],
        config["min_insertion_gap"],
    )
    cfg[C_SPEED_MEAN], cfg[C_SPEED_STD] = config["desired_speed_mean"], config["desired_speed_std"]
    cfg[C_EXIT_FRACTION] = config["exit_fraction"]
    cfg[C_X_START], cfg[C_X_END], cfg[C_X_EXIT] = geometry.x_start, geometry.x_end, geometry.x_exit
    cfg[C_LANE_WIDTH] = geometry.lane_width
    cfg[C_EGO_SPEED] = min(config["ego_desired_speed"], config["speed_limit"])
    cfg[C_LCD] = config["lane_change_duration"]
    cfg[C_MAX_LAT_ACC], cfg[C_MAX_LAT_JERK] = config["max_lateral_acceleration"], config["max_lateral_jerk"]
    cfg[C_PERCEPTION] = config["perception_distance"]
    cfg[C_DISCRETIONARY] = DISCRETIONARY_MIN_SPEED
    cfg[C_ONRAMP_X0] = onramp_x0
    cfg[C_MAX_HEADING] = config["max_heading"]
    cfg[C_TAN_MAX_HEADING] = np.tan(config["max_heading"])  # as LaneChangeVehicle computes it
    ids = np.zeros(IDS_SIZE, dtype=np.int64)
    ids[I_SEG_BC], ids[I_SEG_DE], ids[I_SEG_EF] = (
        table.segment_of("b", "c"),
        table.segment_of("d", "e"),
        table.segment_of("e", "f"),
    )
    ids[I_RAMP_LANE], ids[I_TARGET_LANE], ids[I_LANES] = geometry.ramp_lane, geometry.target_lane, geometry.lanes_count
    ids[I_ONRAMP_ENTRY] = table.flat(geometry.onramp_entry)
    return cfg, ids

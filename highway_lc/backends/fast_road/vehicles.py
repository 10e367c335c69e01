"""The fast vehicles: scalar versions of highway-env's vehicle methods (:class:`_FastVehicleMixin`), the
class factory that applies them to a vehicle class (:func:`fast_vehicle_class`), and their pickling
as the original class."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from highway_env.road.lane import AbstractLane
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import RoadObject

from highway_lc.backends.fast_road.geometry_cache import GeometryCacheRoad
from highway_lc.backends.fast_road.lanes import (
    _PI,
    _clip,
    _heading_at,
    _lane_geometry,
    _local,
    _not_zero,
    _power,
    _wrap_to_pi,
)


def _velocity(obj: RoadObject) -> tuple[float, float]:
    """``obj.velocity`` as two floats (scalar math for the stock ``speed * direction``)."""
    t = type(obj)
    if (t.velocity is Vehicle.velocity or t.velocity is RoadObject.velocity) and t.direction is RoadObject.direction:
        h, sp = obj.heading, obj.speed
        return sp * math.cos(h), sp * math.sin(h)
    v = obj.velocity
    return v[0], v[1]


def _direction(obj: RoadObject) -> tuple[float, float]:
    if type(obj).direction is RoadObject.direction:
        h = obj.heading
        return math.cos(h), math.sin(h)
    d = obj.direction
    return d[0], d[1]


def _road_local(road: Road, lane: AbstractLane, position: np.ndarray) -> tuple[float, float]:
    if isinstance(road, GeometryCacheRoad):
        return road.local_coordinates(lane, position)
    return lane.local_coordinates(position)


def steering_angle(vehicle: ControlledVehicle, target_lane_index: LaneIndex, max_heading_command: float) -> float:
    """``ControlledVehicle.steering_control`` with scalar math, its heading command clipped to
    ``+-max_heading_command`` (stock: pi / 4; :class:`~highway_lc.road.traffic.TrafficVehicle` bounds it lower).

    :param vehicle: the vehicle that steers
    :param target_lane_index: index of the lane to follow
    :param max_heading_command: bound on the heading command relative to the lane [rad]
    :return: a steering wheel angle command [rad]
    """
    road = vehicle.road
    target_lane = road.network.get_lane(target_lane_index)
    if isinstance(road, GeometryCacheRoad):
        geom = road._geometry(target_lane)
    else:
        geom = _lane_geometry(target_lane)
    lane_coords = _local(geom, target_lane, vehicle.position)
    lane_next_coords = lane_coords[0] + vehicle.speed * vehicle.TAU_PURSUIT
    lane_future_heading = _heading_at(geom, target_lane, lane_next_coords)
    lateral_speed_command = -vehicle.KP_LATERAL * lane_coords[1]
    heading_command = math.asin(_clip(lateral_speed_command / _not_zero(vehicle.speed), -1, 1))
    heading_ref = lane_future_heading + _clip(heading_command, -max_heading_command, max_heading_command)
    heading_rate_command = vehicle.KP_HEADING * _wrap_to_pi(heading_ref - vehicle.heading)
    slip_angle = math.asin(_clip(vehicle.LENGTH / 2 / _not_zero(vehicle.speed) * heading_rate_command, -1, 1))
    steering = math.atan(2 * math.tan(slip_angle))
    steering = _clip(steering, -vehicle.MAX_STEERING_ANGLE, vehicle.MAX_STEERING_ANGLE)
    return float(steering)


class _FastVehicleMixin:
    """Scalar versions of highway-env's vehicle methods (each the stock one's operations, in order)."""

    _is_fast_vehicle = True

    # Vehicle
    def on_state_update(self) -> None:
        road = self.road
        if road:
            if isinstance(road, GeometryCacheRoad):
                self.lane_index = road.closest_lane_index(self.position, self.heading)
            else:
                self.lane_index = road.network.get_closest_lane_index(self.position, self.heading)
            self.lane = road.network.get_lane(self.lane_index)
            if road.record_history:
                self.history.appendleft(self.create_from(self))

    def _fast_kinematics_step(self, dt: float) -> None:
        """``Vehicle.step`` with scalar math."""
        self.clip_actions()
        delta_f = self.action["steering"]
        beta = math.atan(1 / 2 * math.tan(delta_f))
        heading, speed = self.heading, self.speed
        vx = speed * math.cos(heading + beta)
        vy = speed * math.sin(heading + beta)
        position = self.position  # updated in place, as the stock ``+=``
        position[0] += vx * dt
        position[1] += vy * dt
        if self.impact is not None:
            self.position += self.impact
            self.crashed = True
            self.impact = None
        self.heading = heading + speed * math.sin(beta) / (self.LENGTH / 2) * dt
        self.speed = speed + self.action["acceleration"] * dt
        deferred = getattr(self.road, "_deferred", None)
        if deferred is not None and type(self).on_state_update is _FastVehicleMixin.on_state_update:
            deferred.append(self)
        else:
            self.on_state_update()

    def _fast_vehicle_step(self, dt: float) -> None:
        _FastVehicleMixin._fast_kinematics_step(self, dt)

    def _fast_idm_step(self, dt: float) -> None:
        self.timer += dt
        _FastVehicleMixin._fast_kinematics_step(self, dt)

    # RoadObject
    def lane_distance_to(self, other: RoadObject, lane: AbstractLane = None) -> float:
        if not other:
            return np.nan
        if not lane:
            lane = self.lane
        road = self.road
        return _road_local(road, lane, other.position)[0] - _road_local(road, lane, self.position)[0]

    # ControlledVehicle
    def follow_road(self) -> None:
        network = self.road.network
        lane = network.get_lane(self.target_lane_index)
        if type(lane).after_end is AbstractLane.after_end:
            longitudinal = _road_local(self.road, lane, self.position)[0]
            after = longitudinal > lane.length - lane.VEHICLE_LENGTH / 2
        else:
            after = lane.after_end(self.position)
        if after:
            self.target_lane_index = network.next_lane(
                self.target_lane_index, route=self.route, position=self.position, np_random=self.road.np_random
            )

    def steering_control(self, target_lane_index: LaneIndex) -> float:
        return steering_angle(self, target_lane_index, _PI / 4)

    # IDMVehicle
    def _fast_idm_act(self, action: dict | str = None) -> None:
        if self.crashed:
            return
        action = {}
        self.follow_road()
        if self.enable_lane_change:
            self.change_lane_policy()
        steering = self.steering_control(self.target_lane_index)
        action["steering"] = _clip(steering, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
        front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.lane_index)
        acceleration = self.acceleration(ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle)
        if self.lane_index != self.target_lane_index:
            front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.target_lane_index)
            target_idm_acceleration = self.acceleration(
                ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle
            )
            acceleration = min(acceleration, target_idm_acceleration)
        action["acceleration"] = _clip(acceleration, -self.ACC_MAX, self.ACC_MAX)
        Vehicle.act(self, action)

    def acceleration(
        self, ego_vehicle: ControlledVehicle, front_vehicle: Vehicle = None, rear_vehicle: Vehicle = None
    ) -> float:
        if not ego_vehicle or not isinstance(ego_vehicle, Vehicle):
            return 0
        ego_target_speed = getattr(ego_vehicle, "target_speed", 0)
        if ego_vehicle.lane and ego_vehicle.lane.speed_limit is not None:
            ego_target_speed = _clip(ego_target_speed, 0, ego_vehicle.lane.speed_limit)
        acceleration = self.COMFORT_ACC_MAX * (
            1 - _power(max(ego_vehicle.speed, 0) / abs(_not_zero(ego_target_speed)), self.DELTA)
        )
        if front_vehicle:
            d = ego_vehicle.lane_distance_to(front_vehicle)
            acceleration -= self.COMFORT_ACC_MAX * _power(
                self.desired_gap(ego_vehicle, front_vehicle) / _not_zero(d), 2
            )
        return acceleration

    def desired_gap(self, ego_vehicle: Vehicle, front_vehicle: Vehicle = None, projected: bool = True) -> float:
        d0 = self.DISTANCE_WANTED
        tau = self.TIME_WANTED
        ab = -self.COMFORT_ACC_MAX * self.COMFORT_ACC_MIN
        if projected:
            ex, ey = _velocity(ego_vehicle)
            fx, fy = _velocity(front_vehicle)
            cx, cy = _direction(ego_vehicle)
            dv = (ex - fx) * cx + (ey - fy) * cy  # np.dot of the 2-vectors, without fused multiply-add
        else:
            dv = ego_vehicle.speed - front_vehicle.speed
        return d0 + ego_vehicle.speed * tau + ego_vehicle.speed * dv / (2 * math.sqrt(ab))


#: (name in the class namespace, stock function it replaces, fast function).
_REPLACEMENTS: list[tuple[str, Callable, Callable]] = [
    ("on_state_update", Vehicle.on_state_update, _FastVehicleMixin.on_state_update),
    ("step", Vehicle.step, _FastVehicleMixin._fast_vehicle_step),
    ("step", IDMVehicle.step, _FastVehicleMixin._fast_idm_step),
    ("lane_distance_to", RoadObject.lane_distance_to, _FastVehicleMixin.lane_distance_to),
    ("follow_road", ControlledVehicle.follow_road, _FastVehicleMixin.follow_road),
    ("steering_control", ControlledVehicle.steering_control, _FastVehicleMixin.steering_control),
    ("act", IDMVehicle.act, _FastVehicleMixin._fast_idm_act),
    ("acceleration", IDMVehicle.acceleration, _FastVehicleMixin.acceleration),
    ("desired_gap", IDMVehicle.desired_gap, _FastVehicleMixin.desired_gap),
]


_FAST_CLASSES: dict[type, type] = {}
#: Step functions that may defer their lane localisation to :meth:`FastRoad.localise`.
_DEFERRING_STEPS = (_FastVehicleMixin._fast_vehicle_step, _FastVehicleMixin._fast_idm_step)


def fast_vehicle_class(cls: type) -> type:
    """The fast subclass of a vehicle class: stock methods it inherits unchanged get scalar versions.

    A method the class (or a parent between it and highway-env) overrides is kept, so behaviour
    changes of subclasses are respected; only the stock code paths are replaced.

    :param cls: a subclass of highway-env's ``Vehicle``
    :return: the fast subclass (cached)
    """
    fast = _FAST_CLASSES.get(cls)
    if fast is not None:
        return fast
    if getattr(cls, "_is_fast_vehicle", False):
        return cls
    namespace: dict[str, Any] = {"_is_fast_vehicle": True, "__module__": cls.__module__, "__doc__": cls.__doc__}
    for name, stock, replacement in _REPLACEMENTS:
        if getattr(cls, name, None) is stock:
            namespace[name] = replacement
    fast = type(cls.__name__, (cls,), namespace)
    fast.__qualname__ = cls.__qualname__
    # Pickle / deepcopy by the original class: the fast class is re-applied by the next FastRoad.act.
    fast.__reduce_ex__ = lambda self, protocol, _cls=cls: _reduce_as(self, protocol, _cls)
    _FAST_CLASSES[cls] = fast
    return fast


def _reduce_as(obj: Any, protocol: int, cls: type) -> Any:
    """Reduce a fast vehicle to an instance of its original class, with the same state."""
    return _new_instance, (cls,), obj.__dict__


def _new_instance(cls: type) -> Any:
    return cls.__new__(cls)

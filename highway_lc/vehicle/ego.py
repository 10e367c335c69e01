"""The ego vehicle: an abort-capable lane-changing vehicle driven by a modified IDM.

**Lateral** (the paper's lateral commands). The vehicle is always executing a lateral *plan*, a
jerk-bounded quintic to a lane centre (:mod:`highway_lc.vehicle.lateral`); its mode says which:

======================  ==========================  ==============================  ======================
command \\ mode          idle (centred in a lane)    changing (origin -> target)     aborting (back to origin)
======================  ==========================  ==============================  ======================
0 keep                  stay in lane                continue the change             continue the return
1 change                start a change to the       continue the change             resume the change from
                        target lane (a no-op                                        the current state
                        in the target lane)
2 abort                 no-op (already in lane)     return to the origin lane       continue the return
                                                    from the current state
======================  ==========================  ==============================  ======================

"Current lane" is the origin lane of the manoeuvre until the change completes; "target lane" is the
next lane toward the exit lane (the exit lane itself once the ego is in it). A completed change makes
the target lane the new current lane. A plan that reverses a manoeuvre starts from the current lateral
position, speed and acceleration, so lateral acceleration is continuous and jerk stays bounded.

The lateral motion follows the plan's path exactly (as SUMO's sublane model moves a vehicle
laterally) on a *time-scaled* clock: the plan advances in full where the speed allows it, slower where
its lateral speed would need a heading beyond ``max_heading`` (lateral speed <= v tan(max_heading)), not
at all at standstill (:mod:`highway_lc.vehicle.lateral`, :func:`~highway_lc.vehicle.lateral.time_scaled_step`). The
heading is the velocity's direction, so it stays within the bound; longitudinal motion integrates the
IDM acceleration.

**Longitudinal** (the paper's modified IDM). Command 0 follows C0, the current-lane leader; command 1
follows C1, the target-lane leader, so the ego can slot in behind it before changing. In both cases
the modification is that the vehicle *physically* ahead (the nearest one overlapping the ego's
lateral corridor, whichever lane it is in) is also respected: the acceleration is
``min(IDM(chosen leader), IDM(physical leader))``, clipped to [-4.5, 2.5] m/s^2. So following the
target-lane leader can slow the ego down to make a gap, but never drives it into the car in front.
"""

from __future__ import annotations

import numpy as np
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle

from highway_lc.road.geometry import ExitRampGeometry
from highway_lc.vehicle.lateral import QuinticProfile, plan_lateral
from highway_lc.vehicle.neighbours import Surroundings, find_surroundings

IDLE, CHANGING, ABORTING = "idle", "changing", "aborting"
KEEP, CHANGE, ABORT = 0, 1, 2
FOLLOW_CURRENT, FOLLOW_TARGET = 0, 1


#: IDM parameters of the ego, as the traffic's (centre-to-centre jam distance and time headway).
IDM_DISTANCE_WANTED = 10.0
IDM_TIME_WANTED = 1.5
IDM_DELTA = 4.0


def idm_acceleration(speed, desired_speed, gap, front_speed, max_acceleration: float, max_braking: float):
    """The Intelligent Driver Model (Treiber et al., 2000), unclipped; works on scalars and arrays.

    :param speed: speed of the vehicle [m/s]
    :param desired_speed: its desired speed [m/s]
    :param gap: centre-to-centre distance to the leader [m], or None for a free road
    :param front_speed: the leader's longitudinal speed [m/s]
    :param max_acceleration: IDM ``a`` [m/s^2]
    :param max_braking: IDM comfortable deceleration ``b`` [m/s^2]
    """
    a, b = max_acceleration, max_braking
    acceleration = a * (1.0 - (np.maximum(speed, 0.0) / np.maximum(desired_speed, 1e-3)) ** IDM_DELTA)
    if gap is None:
        return acceleration
    desired_gap = IDM_DISTANCE_WANTED + speed * IDM_TIME_WANTED + speed * (speed - front_speed) / (2 * np.sqrt(a * b))
    return acceleration - a * (desired_gap / np.maximum(gap, 1e-3)) ** 2


class LaneChangeVehicle(ControlledVehicle):
    """Abort-capable lane-changing ego vehicle (see the module docstring for the command table).

    Call :meth:`configure_behaviour` after creating it.
    """

    def configure_behaviour(self, geometry: ExitRampGeometry, config: dict, lane_id: int) -> None:
        """Attach the scenario and the controller parameters; centre the vehicle in ``lane_id``.

        :param geometry: the scenario's positions
        :param config: the env's configuration
        :param lane_id: main lane the vehicle starts in
        """
        self.geometry = geometry
        self.max_acceleration = float(config["max_acceleration"])
        self.max_braking = float(config["max_braking"])
        self.lane_change_duration = float(config["lane_change_duration"])
        self.max_lateral_acceleration = float(config["max_lateral_acceleration"])
        self.max_lateral_jerk = float(config["max_lateral_jerk"])
        self.tan_max_heading = float(np.tan(config["max_heading"]))
        self.perception_distance = float(config["perception_distance"])
        self.target_speed = min(float(config["ego_desired_speed"]), float(config["speed_limit"]))
        self.clock = 0.0  # the plan's clock: it runs slower than time when speed limits lateral motion
        self.mode = IDLE
        self.origin_lane = lane_id
        self.plan = QuinticProfile(0.0, 0.0, (geometry.lane_center(lane_id), 0.0, 0.0, 0.0, 0.0, 0.0))
        self.longitudinal_command = FOLLOW_CURRENT
        self.lateral_speed = self.lateral_acceleration = self.lateral_jerk = 0.0
        self.longitudinal_acceleration = self.longitudinal_jerk = 0.0
        self.completed_changes = self.completed_aborts = 0
        self.surroundings: Surroundings | None = None
        self._sync_lane_indices()

    # --- lanes
    @property
    def target_lane(self) -> int:
        """Next lane toward the exit lane (the exit lane itself once the ego is in it)."""
        return min(self.origin_lane + 1, self.geometry.target_lane)

    @property
    def in_exit_lane(self) -> bool:
        """Whether the ego has completed its change into the exit (target) lane."""
        return self.mode == IDLE and self.origin_lane == self.geometry.target_lane

    def _sync_lane_indices(self) -> None:
        destination = self.target_lane if self.mode == CHANGING else self.origin_lane
        self.target_lane_index = self.geometry.main_lane_index(self.position[0], destination)

    # --- commands
    def command(self, lateral: int, longitudinal: int) -> None:
        """Apply a decision: lateral in {0 keep, 1 change, 2 abort}, longitudinal in {0, 1}.

        :param lateral: lateral command
        :param longitudinal: which leader to follow
        """
        self.longitudinal_command = longitudinal
        if lateral == CHANGE and self.mode in (IDLE, ABORTING) and self.target_lane != self.origin_lane:
            self._replan(self.target_lane)
            self.mode = CHANGING
        elif lateral == ABORT and self.mode == CHANGING:
            self._replan(self.origin_lane)
            self.mode = ABORTING
        self._sync_lane_indices()

    def _replan(self, lane_id: int) -> None:
        # From the physical lateral speed and acceleration (those of the plan where speed allows it): the
        # new plan's rate starts at 1 (|vy| <= v tan(max_heading)), so lateral motion stays continuous, and
        # a slow vehicle brakes its small real lateral speed, not the plan's larger one.
        y, v, a = self.plan.state(self.clock)[0], self.lateral_speed, self.lateral_acceleration
        y1 = self.geometry.lane_center(lane_id)
        # Nominal duration proportional to the distance to cover: a whole lane takes the configured time.
        nominal = max(1.0, self.lane_change_duration * abs(y1 - y) / self.geometry.lane_width)
        self.plan = plan_lateral(self.clock, y, v, a, y1, nominal, self.max_lateral_acceleration, self.max_lateral_jerk)

    # --- longitudinal control
    def idm_acceleration(self, front: Vehicle | None) -> float:
        """IDM acceleration behind ``front`` (free road when None), centre-to-centre gap along x."""
        if front is None:
            return idm_acceleration(self.speed, self.target_speed, None, 0.0, self.max_acceleration, self.max_braking)
        gap = front.position[0] - self.position[0]
        return idm_acceleration(
            self.speed,
            self.target_speed,
            gap,
            front.speed * np.cos(front.heading),
            self.max_acceleration,
            self.max_braking,
        )

    def observe_surroundings(self) -> Surroundings:
        """Find C0..C3 and the physical leader for the current plan."""
        g = self.geometry
        self.surroundings = find_surroundings(
            self.road.vehicles,
            self,
            g.lane_center(self.origin_lane),
            g.lane_center(self.target_lane),
            g.lane_width,
            self.perception_distance,
        )
        return self.surroundings

    def act(self, action: tuple[int, int] | None = None) -> None:
        """Apply a decision if given, then compute this simulation step's acceleration."""
        if action is not None:
            self.command(*action)
        if self.crashed:
            Vehicle.act(self, {"steering": 0.0, "acceleration": -self.speed})
            return
        s = self.observe_surroundings()
        leader = s.current_leader if self.longitudinal_command == FOLLOW_CURRENT else s.target_leader
        acceleration = self.idm_acceleration(leader)
        if s.physical_leader is not None and s.physical_leader is not leader:
            acceleration = min(acceleration, self.idm_acceleration(s.physical_leader))
        acceleration = float(np.clip(acceleration, -self.max_braking, self.max_acceleration))
        Vehicle.act(self, {"steering": 0.0, "acceleration": acceleration})

    # --- dynamics
    def step(self, dt: float) -> None:
        """Integrate one simulation step: longitudinal Euler step, lateral state from the time-scaled plan."""
        if self.crashed or self.impact is not None:
            # highway-env's crash handling, braking to a stop along the heading, without its impact: that
            # translates a vehicle by half the footprints' overlap in one step (seen: 0.2 m sideways at
            # 1.3 m/s), a slide that speed and heading bound do not allow. The impact still makes a crash.
            hit, self.impact = self.impact is not None, None
            Vehicle.step(self, dt)
            self.crashed = self.crashed or hit
            return
        acceleration = max(self.action["acceleration"], -self.speed / dt)  # never reverse
        self.clock, y, vy, ay, jy, self.heading = self.plan.step(
            self.clock, self.speed, dt, self.tan_max_heading, self.lateral_speed, self.lateral_acceleration
        )
        self.position = np.array([self.position[0] + self.speed * dt, y])
        self.longitudinal_jerk = (acceleration - self.longitudinal_acceleration) / dt
        self.longitudinal_acceleration = acceleration
        self.lateral_speed, self.lateral_acceleration, self.lateral_jerk = vy, ay, jy
        self.speed = max(self.speed + acceleration * dt, 0.0)  # (rounding could leave -1e-17)
        if self.mode != IDLE and self.clock >= self.plan.t_end:
            if self.mode == CHANGING:
                self.origin_lane = self.target_lane
                self.completed_changes += 1
            else:
                self.completed_aborts += 1
            self.mode = IDLE
        self.on_state_update()
        self._sync_lane_indices()

    @property
    def velocity(self) -> np.ndarray:
        """Velocity vector: longitudinal speed along x, lateral speed of the plan along y."""
        return np.array([self.speed, getattr(self, "lateral_speed", 0.0)])

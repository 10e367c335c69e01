"""``SumoExitLaneChangeEnv``: the exit-lane-change scenario with SUMO's traffic (a "mirror" co-simulation).

SUMO (through libsumo) simulates the traffic: IDM car following (the paper's 2.5 / 4.5 m/s^2), SUMO's
sublane lane-change model SL2015, Poisson inflows as SUMO flows (``period="exp(rate)"``) at the
upstream end of every main lane and at the on-ramp, 20 % (``exit_fraction``) of them routed to the
off-ramp. highway-env's road stays as a **mirror** of SUMO's state: every simulation step

1. the ego, the unchanged :class:`~highway_lc.vehicle.ego.LaneChangeVehicle`, decides and moves in Python
   exactly as in the highway-env backend (modified IDM on the mirrored traffic, quintic lateral plan);
2. its pose and speed go to SUMO (``moveToXY``, exact lateral position: SUMO's sublane model sees a
   change, an abort or a resume as the continuous motion it is), with SUMO's lane changing and speed
   checks switched off for it, so SUMO's traffic reacts to it;
3. SUMO steps;
4. the traffic's poses, speeds and accelerations are copied into :class:`MirrorVehicle` objects in
   ``road.vehicles``; the ego's collisions are highway-env's footprint test on the mirror (the same
   definition as on the highway-env backend; SUMO's reports of ego collisions are only counted, in
   ``sumo_stats``).

Observation, reward, ``info``, success, :class:`~highway_lc.SafetyShield`, baselines and the GIF
renderer therefore run unchanged. The scene at reset is drawn by the highway-env backend's probability
model (:mod:`highway_lc.road.traffic`: exponential spacings, equilibrium speeds) with the same random
stream, then placed into SUMO: with the same seed, both backends start from the same scene.
``road.act()`` / ``road.step()`` are never called: the traffic's dynamics are SUMO's.

Differences from the highway-env backend, by design: SUMO's lane-change model (SL2015, not MOBIL), its
insertion rules for arrivals (a safe speed, not ``min_insertion_gap``) and the whole upstream road is
simulated (no arrivals at a cull line that moves with the ego). The mirror holds the vehicles that are
ahead of the ego or less than ``cull_distance`` behind it, as the highway-env backend's road does.
``fast_simulation`` has no effect (the mirror runs no highway-env dynamics).
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.graphics import VehicleGraphics
from highway_env.vehicle.kinematics import Vehicle

from highway_lc import config as config_schema
from highway_lc.backends.sumo.require import require_sumo
from highway_lc.envs.env import ExitLaneChangeEnv
from highway_lc.road.geometry import RAMP_CONVERGE_LENGTH, ExitRampGeometry, build_network

#: SUMO-only configuration keys (validated with the scenario's schema).
SUMO_KEYS: dict[str, config_schema.Key] = {
    "sumo_lateral_resolution": config_schema.Key(
        0.75,
        config_schema.Number,
        "m",
        "SUMO's sublane width (--lateral-resolution); the ego's lateral motion needs the sublane model",
        low=0.1,
        high=5.0,
    ),
    "sumo_traffic_max_lateral_speed": config_schema.Key(
        1.5,
        config_schema.Number,
        "m/s",
        "SL2015 maxSpeedLat of SUMO's traffic (a lane change takes about lane_width / this)",
        low=0.1,
        high=5.0,
    ),
    "sumo_car_follow_model": config_schema.Key(
        "IDM",
        str,
        "-",
        "SUMO's car-following model of the traffic (the ego's stays IDM); the others for the stress suite",
        choices=("IDM", "EIDM", "Krauss", "W99"),
    ),
}
#: Lateral speed above which a mirrored vehicle counts as changing lanes [m/s] (SL2015 also drifts slowly within its
#: lane).
CHANGING_LATERAL_SPEED = 0.1


class LaneLocator:
    """highway-env lane indices of SUMO vehicles, from their position (our frame) and SUMO edge.

    :param geometry: positions of the scenario
    """

    def __init__(self, geometry: ExitRampGeometry):
        self.geometry = geometry
        segments = geometry.segments()
        self._ends = [x1 for *_, x1 in segments[:-1]]  # bisect over the segments' ends; the last one is open
        self._segments = [(a, b) for a, b, *_ in segments]
        self._b1 = geometry.x_onramp - RAMP_CONVERGE_LENGTH

    def indices(self, x: float, y: float, lateral_speed: float, edge: str) -> tuple[LaneIndex, LaneIndex]:
        """The vehicle's lane index and the index of the lane it is heading for.

        :param x: centre, longitudinal [m]
        :param y: centre, lateral [m]
        :param lateral_speed: lateral speed, positive to the right [m/s]
        :param edge: SUMO edge id (internal junction lanes start with ``:``)
        """
        g = self.geometry
        if edge == "onramp":
            index = ("a", "b1", g.ramp_lane) if x < self._b1 else ("b1", "b", g.ramp_lane)
            return index, index
        if edge == "offramp":
            index = ("e", "f", g.ramp_lane)
            return index, index
        segment = self._segments[bisect.bisect_right(self._ends, x)]
        top = g.ramp_lane if segment in (("b", "c"), ("d", "e")) else g.target_lane
        band = y / g.lane_width
        current = min(max(int(round(band)), 0), top)
        if lateral_speed > CHANGING_LATERAL_SPEED:
            target = min(max(math.floor(band) + 1, 0), top)
        elif lateral_speed < -CHANGING_LATERAL_SPEED:
            target = min(max(math.ceil(band) - 1, 0), top)
        else:
            target = current
        return (*segment, current), (*segment, target)


class MirrorVehicle(Vehicle):
    """A SUMO vehicle as highway-env's code sees it: pose, speed, acceleration, lanes, IDM limits.

    It is never stepped by highway-env; :meth:`update` copies SUMO's state after each SUMO step.

    :param road: the mirror road
    :param sumo_id: SUMO's vehicle id
    :param max_acceleration: IDM maximum acceleration [m/s^2] (for the shield's predictions)
    :param max_braking: braking limit [m/s^2], positive
    """

    def __init__(self, road: Road, sumo_id: str, max_acceleration: float, max_braking: float):
        super().__init__(None, np.zeros(2), 0.0, 0.0)  # no road yet: skips highway-env's lane search
        self.road = road
        self.sumo_id = sumo_id
        self.COMFORT_ACC_MAX, self.COMFORT_ACC_MIN = max_acceleration, -max_braking
        self.target_speed = 0.0
        self.target_lane_index: LaneIndex | None = None
        self.wants_exit = False
        self._color = None

    @property
    def color(self):
        """highway-env's traffic colour (blue; red once crashed), unless a renderer highlights it."""
        if self._color is not None:
            return self._color
        return None if self.crashed else VehicleGraphics.BLUE

    @color.setter
    def color(self, value) -> None:
        self._color = value

    def update(self, state, locator: LaneLocator) -> None:
        """Copy a :class:`~highway_lc.backends.sumo.scene.VehicleState` (our frame)."""
        self.position = np.array([state.x, state.y])
        self.heading, self.speed = state.heading, state.speed
        self.action = {"steering": 0.0, "acceleration": state.acceleration}
        self.target_speed, self.wants_exit = state.desired_speed, state.wants_exit
        self.lane_index, self.target_lane_index = locator.indices(state.x, state.y, state.lateral_speed, state.edge)
        self.lane = self.road.network.get_lane(self.lane_index)


class SumoExitLaneChangeEnv(ExitLaneChangeEnv):
    """The mandatory exit lane change with SUMO's traffic; spaces, reward and ``info`` as :class:`ExitLaneChangeEnv`.

    libsumo runs one simulation per process: one open env per process (use ``SubprocVecEnv`` for more).

    >>> import gymnasium as gym, highway_lc
    >>> env = gym.make("highway_lc:exit-lane-change-sumo-v0")  # doctest: +SKIP
    >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
    """

    EXTRA_CONFIG_KEYS = SUMO_KEYS

    @classmethod
    def check_simulator(cls) -> None:
        """Raise ``ImportError`` naming the ``sumo`` extra when SUMO's Python packages are missing."""
        require_sumo()

    @classmethod
    def check_backend_config(cls, config: dict) -> None:
        """Refuse the highway-env traffic's stress perturbations: SUMO's traffic is SUMO's (its own stress key:
        ``sumo_car_follow_model``).

        :raises ValueError: naming the first active perturbation key
        """
        for key in config_schema.active_stress_keys(config):
            if key not in ("observation_noise", "ego_action_delay"):  # the ego's wrappers work on any env
                raise ValueError(
                    f"config key {key!r} = {config[key]!r} is not supported by the sumo backend: it perturbs the "
                    "highway-env traffic's drivers (on SUMO, set sumo_car_follow_model)"
                )

    def __init__(self, config: dict | None = None, render_mode: str | None = None) -> None:
        self.check_simulator()  # the clear message, before anything else
        self.simulation = None
        self._closed_log = ""  # warnings of the simulations this env closed
        self.sumo_stats = {"teleports": 0, "ego_collisions_reported": 0}
        self._mirrors: dict[str, MirrorVehicle] = {}
        self._next_id = 0
        super().__init__(config, render_mode)

    # --- scene
    def _make_road(self) -> Road:
        # The mirror runs no highway-env dynamics, so the stock road serves (its queries are by position).
        cfg = self.config
        return Road(
            network=build_network(self.geometry, cfg["speed_limit"]),
            np_random=self.np_random,
            record_history=cfg["show_trajectories"],
            neighbour_vehicles_connected_lanes=cfg["neighbour_vehicles_connected_lanes"],
        )

    def _simulation(self):
        """The SUMO simulation (a new network only when the geometry or the speed limit changes)."""
        from highway_lc.backends.sumo.simulation import SumoSimulation

        sim = self.simulation
        if sim is not None and (sim.geometry != self.geometry or sim.speed_limit != float(self.config["speed_limit"])):
            sim.close()
            self._closed_log += sim.log_text()
            self.simulation = None
        if self.simulation is None:
            self.simulation = SumoSimulation(self.geometry, self.config)
        return self.simulation

    def _reset(self) -> None:
        super()._reset()  # the highway-env backend's scene: same probability model, same random stream
        self.sumo_stats = {"teleports": 0, "ego_collisions_reported": 0}
        self.load_scene()

    def load_scene(self) -> None:
        """(Re)load SUMO with the vehicles now on the mirror road (traffic and ego), then mirror SUMO back.

        Called at reset and by :meth:`clear_traffic` / :meth:`add_vehicle`; also for a scene edited by hand
        on ``road.vehicles`` (positions, speeds, ``target_speed``).
        """
        from highway_lc.backends.sumo.scene import EGO_ID, SceneVehicle

        ego = self.vehicle
        scene = []
        for vehicle in self.road.vehicles:
            if vehicle is ego:
                continue
            vehicle_id = getattr(vehicle, "sumo_id", None)
            if vehicle_id is None:
                vehicle_id, self._next_id = f"v{self._next_id}", self._next_id + 1
            scene.append(
                SceneVehicle(
                    vehicle_id,
                    float(vehicle.position[0]),
                    float(vehicle.position[1]),
                    float(vehicle.heading),
                    float(vehicle.speed),
                    float(getattr(vehicle, "target_speed", vehicle.speed)),
                    bool(getattr(vehicle, "wants_exit", False)),
                )
            )
        ego_scene = SceneVehicle(
            EGO_ID,
            float(ego.position[0]),
            float(ego.position[1]),
            float(ego.heading),
            float(ego.speed),
            float(ego.target_speed),
        )
        sources = {name: rate for name, (_, rate) in self.traffic.sources.items()}
        seed = int(self.np_random.integers(0, 2**31 - 1))
        report = self._simulation().load(scene, ego_scene, sources, seed)
        self._locator = LaneLocator(self.geometry)
        self._mirrors = {}
        self._mirror(report, dt=0.0)
        ego.observe_surroundings()

    def clear_traffic(self) -> None:
        """Remove every vehicle but the ego, in SUMO too (inflows keep running unless their flows are 0)."""
        super().clear_traffic()
        self.load_scene()

    def add_vehicle(
        self, lane_id: int, x: float, speed: float, target_speed: float | None = None, wants_exit: bool = False
    ):
        """:meth:`ExitLaneChangeEnv.add_vehicle <highway_lc.envs.env.ExitLaneChangeEnv.add_vehicle>` (same parameters),
        in SUMO too: the scene is reloaded with the new vehicle; returns its mirror."""
        vehicle = super().add_vehicle(lane_id, x, speed, target_speed, wants_exit)
        vehicle.sumo_id = f"v{self._next_id}"
        self._next_id += 1
        self.load_scene()
        return self._mirrors[vehicle.sumo_id]

    # --- dynamics
    def step(self, action):
        if self.simulation is None:  # closed (or never reset): there is no SUMO simulation to advance
            raise RuntimeError("the SUMO env has no simulation (closed, or never reset): call reset() before step()")
        return super().step(action)

    def _advance(self, dt: float) -> None:
        """The ego moves in Python, SUMO moves the traffic (reacting to the ego), the mirror follows."""
        ego = self.vehicle
        ego.act()
        ego.step(dt)
        self.simulation.move_ego(float(ego.position[0]), float(ego.position[1]), float(ego.heading), float(ego.speed))
        self._mirror(self.simulation.step(), dt)

    def _mirror(self, report, dt: float) -> None:
        """Copy SUMO's traffic into the mirror road and handle collisions.

        :param report: the :class:`~highway_lc.backends.sumo.scene.StepReport` of the last SUMO step
        :param dt: its duration [s] (0 for a freshly loaded scene: no look-ahead in the footprint test)
        """
        from highway_lc.backends.sumo.scene import EGO_ID

        cfg, ego = self.config, self.vehicle
        mirrors = {}
        for vehicle_id, state in report.vehicles.items():
            mirror = self._mirrors.get(vehicle_id) or MirrorVehicle(
                self.road, vehicle_id, cfg["max_acceleration"], cfg["max_braking"]
            )
            mirror.update(state, self._locator)
            mirrors[vehicle_id] = mirror
        self._mirrors = mirrors
        self.sumo_stats["teleports"] += len(report.teleports)
        crashed_traffic = set()
        for collider, victim in report.collisions:
            if EGO_ID in (collider, victim):
                # Counted, not acted on: the ego's collisions are the footprint test below, the highway-env
                # backend's definition. SUMO's own check also reports contacts that the rotated footprints
                # do not have (seen: a yawed ego crawling out of its lane, 1 m beside a car in the next one).
                self.sumo_stats["ego_collisions_reported"] += 1
            else:
                crashed_traffic.update((collider, victim))
        if crashed_traffic and not ego.crashed:
            # As the highway-env backend (and SUMO's --collision.action remove): crashed traffic leaves.
            self.traffic.stats.traffic_collisions += len(crashed_traffic)
            for vehicle_id in crashed_traffic:
                self.simulation.remove(vehicle_id)
                mirrors.pop(vehicle_id, None)
        cull_x = ego.position[0] - cfg["cull_distance"]
        self.road.vehicles[:] = [m for m in mirrors.values() if m.position[0] >= cull_x] + [ego]
        # highway-env's footprint test (rotated rectangles, with its one-step look-ahead) on the close ones.
        reach = ego.diagonal + ego.speed * dt + 1.0
        for other in self.road.vehicles[:-1]:
            if abs(other.position[0] - ego.position[0]) < reach:
                ego.handle_collisions(other, dt)
        for obstacle in self.road.objects:
            ego.handle_collisions(obstacle, dt)

    def sumo_log(self) -> str:
        """SUMO's warnings and errors (its ``--error-log``) of every scene of this env; libsumo writes a
        scene's out at the next reset or at :meth:`close`, so the current episode's may be missing."""
        return self._closed_log + (self.simulation.log_text() if self.simulation is not None else "")

    def close(self) -> None:
        super().close()
        if self.simulation is not None:
            self.simulation.close()
            self._closed_log += self.simulation.log_text()
            self.simulation = None

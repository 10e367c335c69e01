"""One libsumo simulation of the scenario: vehicle types, routes, flows, the ego's pose, stepping.

Everything that crosses this module's interface is in **our** frame (:mod:`highway_lc.road.geometry`): vehicle
*centres*, x along the road, y to the right, headings in radians with y to the right. SUMO's frame
differs in three ways, all handled here: its y points left (:mod:`highway_lc.backends.sumo.network` flips it),
a vehicle's position is its **front bumper**, and angles are compass degrees (0 north, clockwise).

Scene and ordering. A scene (the traffic and the ego at one instant) is loaded by writing it as a route
file of vehicles (``insertionChecks="none"``: they appear exactly where they are, mid-lane-change
included, via ``departPosLat``) plus the Poisson flows, and running one insertion step, after which
SUMO's vehicles stand where the scene put them. Each later :meth:`SumoSimulation.step` first places the
ego (``moveToXY`` with ``keepRoute=2``: the exact pose, lateral offset included, so SUMO's sublane
model sees it straddle two lanes during a change or an abort) and sets its speed, then advances SUMO
by one step. SUMO applies a ``moveToXY`` after the other vehicles have planned their move, so the traffic
reacts to the ego's state at the start of the step, as highway-env's ``road.act()`` / ``road.step()`` do.

Known artefact: in its first move after insertion, a SUMO vehicle brakes as if it might have to stop
at the next node (up to about 1 m/s^2 for one step within 250 m of a node; nothing further away), so
the first step after a reset or a hand-built scene differs by up to 0.1 m/s in such a vehicle's speed.

libsumo runs one simulation per process: this module
refuses to start a second one while another :class:`SumoSimulation` is open.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import weakref
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from highway_env.vehicle.kinematics import Vehicle

from highway_lc.backends.sumo.network import MAIN_EDGES, VCLASS, build_sumo_network
from highway_lc.road.geometry import ExitRampGeometry
from highway_lc.vehicle.ego import IDM_DELTA, IDM_DISTANCE_WANTED, IDM_TIME_WANTED

#: Vehicle length and width [m], as highway-env's.
LENGTH, WIDTH = Vehicle.LENGTH, Vehicle.WIDTH
#: Jam gap, bumper to bumper [m]: SUMO's minGap; our IDM's jam distance is centre to centre.
MIN_GAP = IDM_DISTANCE_WANTED - LENGTH
#: An exit-bound vehicle gets the off-ramp route only with this much road per lane it must cross [m]
#: (highway-env's exit traffic gives up too late a change; a SUMO vehicle would stop at the lane's end).
EXIT_ROOM_PER_LANE = 100.0
#: The ego's emergency braking capability in SUMO (a passenger car's, SUMO's default): its braking is
#: ours, at most ``max_braking`` while driving; only highway-env's stop after a crash exceeds it.
EGO_EMERGENCY_DECEL = 9.0
EGO_ID = "ego"
THROUGH_ROUTE = tuple(name for name, *_ in MAIN_EDGES)
EXIT_ROUTE = THROUGH_ROUTE[:-1] + ("offramp",)
ONRAMP_ROUTES = (("onramp",) + THROUGH_ROUTE[1:], ("onramp",) + EXIT_ROUTE[1:])

_OPEN: list[SumoSimulation] = []


def _check_single() -> None:
    if _OPEN:
        raise RuntimeError(
            "libsumo runs one simulation per process and another SUMO env is open: close it first "
            "(for parallel envs, use one SubprocVecEnv worker per env)"
        )


def _libsumo():
    """libsumo and its constants, or the clear message naming the extra."""
    from highway_lc.backends.sumo import require_sumo

    require_sumo()
    import libsumo
    from libsumo import constants

    return libsumo, constants


# --- frames
def to_sumo(x: float, y: float, heading: float) -> tuple[float, float, float]:
    """Our centre pose -> SUMO front-bumper position and compass angle [deg]."""
    fx, fy = x + LENGTH / 2 * math.cos(heading), y + LENGTH / 2 * math.sin(heading)
    return fx, -fy, 90.0 + math.degrees(heading)


def from_sumo(fx: float, fy: float, angle: float) -> tuple[float, float, float]:
    """SUMO front-bumper position and compass angle [deg] -> our centre pose."""
    heading = math.radians(angle - 90.0)
    return fx - LENGTH / 2 * math.cos(heading), -fy - LENGTH / 2 * math.sin(heading), heading


@dataclass
class SceneVehicle:
    """A vehicle to place when a scene is loaded (our frame).

    :param vehicle_id: SUMO id
    :param x: centre, longitudinal [m]
    :param y: centre, lateral [m]
    :param heading: heading [rad]
    :param speed: speed [m/s]
    :param desired_speed: desired speed [m/s] (the IDM's v0)
    :param wants_exit: heads for the off-ramp
    """

    vehicle_id: str
    x: float
    y: float
    heading: float
    speed: float
    desired_speed: float
    wants_exit: bool = False


@dataclass
class VehicleState:
    """A SUMO vehicle after a step, in our frame.

    :param x: centre, longitudinal [m]
    :param y: centre, lateral [m]
    :param heading: heading [rad]
    :param speed: longitudinal speed [m/s]
    :param lateral_speed: lateral speed, positive to the right [m/s]
    :param acceleration: acceleration of the last step [m/s^2]
    :param edge: SUMO edge (or internal junction lane) id
    :param desired_speed: desired speed [m/s]
    :param wants_exit: its route takes the off-ramp
    """

    x: float
    y: float
    heading: float
    speed: float
    lateral_speed: float
    acceleration: float
    edge: str
    desired_speed: float
    wants_exit: bool


@dataclass
class StepReport:
    """What happened in one SUMO step.

    :param vehicles: state of every vehicle but the ego, by id
    :param collisions: (collider, victim) pairs SUMO detected
    :param teleports: ids of vehicles SUMO started to teleport
    """

    vehicles: dict[str, VehicleState]
    collisions: list[tuple[str, str]]
    teleports: list[str]


class SumoSimulation:
    """The scenario in libsumo: network, vehicle types, flows, scenes and steps.

    The network is built once, for ``geometry`` and the configured speed limit; everything else
    (vehicle types, flows, SUMO's options) is read from ``config`` at each :meth:`load`.

    :param geometry: positions of the scenario
    :param config: the env's (validated) configuration, including the ``sumo_*`` keys
    """

    def __init__(self, geometry: ExitRampGeometry, config: dict):
        self.libsumo, self.tc = _libsumo()
        _check_single()
        self.geometry, self.config = geometry, config
        self.speed_limit = float(config["speed_limit"])
        self.directory = Path(tempfile.mkdtemp(prefix="highway_lc_sumo_"))
        # The generated files go at close(), or at exit for an env that was never closed.
        self._cleanup = weakref.finalize(self, shutil.rmtree, str(self.directory), ignore_errors=True)
        self.net_file = build_sumo_network(geometry, self.speed_limit, self.directory)
        self._scenes = 0  # scenes loaded: each writes its own warnings file (a load truncates the file it reopens)
        self._closed_log = ""
        self._started = False
        self._desired: dict[str, tuple[float, bool]] = {}  # id -> (desired speed, wants the exit)
        self.arrivals_inserted = 0  # flow vehicles SUMO has inserted since the scene was loaded
        self._lanes = self._read_lanes()
        self._variables = [
            self.tc.VAR_POSITION,
            self.tc.VAR_ANGLE,
            self.tc.VAR_SPEED,
            self.tc.VAR_SPEED_LAT,
            self.tc.VAR_ACCELERATION,
            self.tc.VAR_ROAD_ID,
        ]

    def _read_lanes(self) -> list[tuple[str, str, int, object]]:
        """(lane id, edge id, index, sumolib lane) of every non-internal lane, for placing scene vehicles."""
        import sumolib

        net = sumolib.net.readNet(str(self.net_file))
        return [
            (lane.getID(), edge.getID(), lane.getIndex(), lane) for edge in net.getEdges() for lane in edge.getLanes()
        ]

    # --- scene files
    def _vtypes(self, root: ET.Element) -> None:
        cfg = self.config
        limit = cfg["speed_limit"]
        common = {
            "vClass": VCLASS,
            "length": f"{LENGTH}",
            "width": f"{WIDTH}",
            "minGap": f"{MIN_GAP}",
            "carFollowModel": "IDM",
            "accel": f"{cfg['max_acceleration']}",
            "decel": f"{cfg['max_braking']}",
            "tau": f"{IDM_TIME_WANTED}",
            "delta": f"{IDM_DELTA}",
            "maxSpeed": f"{max(limit, 1.0) * 1.5:.3f}",
            "laneChangeModel": "SL2015",
            "latAlignment": "center",
            # highway-env's traffic has no rule against passing on the right; SUMO's default makes a
            # right-lane vehicle brake hard (up to its limit) not to pass a slightly slower one on its left.
            "lcOvertakeRight": "1",
        }
        # Desired speeds normal(mean, std) within [5 m/s, the limit], as the highway-env traffic's
        # (SUMO redraws outside the bounds where highway-env clips to them).
        mean, std = cfg["desired_speed_mean"] / limit, max(cfg["desired_speed_std"], 1e-6) / limit
        speed_factor = f"normc({mean:.5f},{std:.5f},{min(5.0 / limit, 1.0):.5f},1.0)"
        ET.SubElement(
            root,
            "vType",
            id="traffic",
            speedFactor=speed_factor,
            emergencyDecel=f"{cfg['max_braking']}",
            maxSpeedLat=f"{cfg['sumo_traffic_max_lateral_speed']}",
            attrib=common,
        )
        ET.SubElement(
            root,
            "vType",
            id="ego",
            speedFactor="1",
            emergencyDecel=f"{EGO_EMERGENCY_DECEL}",
            color="0,200,50",
            attrib=common,
        )

    def _flows(self, root: ET.Element, sources: dict[str, float]) -> None:
        """Poisson flows: ``period="exp(rate)"`` per main lane at the upstream end, and at the on-ramp.

        Arrivals enter at the lane's average speed, made safe (``departSpeed="avg"``): in dense traffic
        SUMO's IDM admits ``"max"`` only at a crawl behind the last vehicle, and the entry becomes a
        bottleneck (at 25 veh/km/lane, 40 s: 39 insertions with ``"max"``, 34 ``"desired"``, 49
        ``"avg"``; highway-env's model: 45).
        """
        fraction = self.config["exit_fraction"]
        g = self.geometry
        for name, rate in sources.items():
            if rate <= 0:
                continue
            if name == "onramp":
                routes, lane = ONRAMP_ROUTES, "0"
            else:
                routes, lane = (THROUGH_ROUTE, EXIT_ROUTE), str(g.lanes_count - 1 - int(name[len("lane") :]))
            # Independent Poisson flows of rates (1-f) r and f r add up to one of rate r with a fraction f exiting.
            for route, share in zip(routes, (1.0 - fraction, fraction)):
                if share * rate <= 0:
                    continue
                flow = ET.SubElement(
                    root,
                    "flow",
                    id=f"{name}_{'exit' if route[-1] == 'offramp' else 'through'}",
                    type="traffic",
                    begin="0",
                    end="1e9",
                    period=f"exp({share * rate:.8f})",
                    departLane=lane,
                    departPos="base",
                    departSpeed="avg",
                )
                ET.SubElement(flow, "route", edges=" ".join(route))

    def _locate(self, v: SceneVehicle) -> tuple[str, int, float, float]:
        """(edge, SUMO lane index, lane position of the front bumper, lateral offset) of a scene vehicle."""
        fx, fy, _ = to_sumo(v.x, v.y, v.heading)
        best = None
        for _, edge, index, lane in self._lanes:
            pos, dist = lane.getClosestLanePosAndDist((fx, fy))
            if best is None or dist < best[0]:
                best = (dist, edge, index, lane, pos)
        _, edge, index, lane, pos = best
        # Lateral offset of the centre (SUMO inserts a vehicle along its lane), positive to the left.
        from sumolib.geomhelper import positionAtShapeOffset  # SUMO is imported only once a simulation exists

        cx, cy = v.x, -v.y
        centre_pos, distance = lane.getClosestLanePosAndDist((cx, cy))
        (x0, y0), (x1, y1) = (
            positionAtShapeOffset(lane.getShape(), centre_pos),
            positionAtShapeOffset(lane.getShape(), centre_pos + 0.5),
        )
        side = (x1 - x0) * (cy - y0) - (y1 - y0) * (cx - x0)
        offset = math.copysign(distance, side) if distance > 1e-9 else 0.0
        return edge, index, min(max(pos, 0.0), lane.getLength()), offset

    def _route(self, edge: str, lane_index: int, x: float, wants_exit: bool) -> tuple[str, ...]:
        """Route of a scene vehicle from its edge: through, or to the off-ramp if it wants the exit and can make it."""
        g = self.geometry
        if edge == "offramp" or (edge == "main_de" and lane_index == 0):
            return EXIT_ROUTE[EXIT_ROUTE.index(edge) :]
        route = ONRAMP_ROUTES[0] if edge == "onramp" else THROUGH_ROUTE[THROUGH_ROUTE.index(edge) :]
        if wants_exit and edge != "main_ef":
            # Lane changes to the deceleration lane (SUMO lane 0 of main_de), counted from this edge.
            lanes_to_cross = {"onramp": 2, "main_bc": max(lane_index, 1)}.get(edge, lane_index + 1)
            if x < g.x_exit - EXIT_ROOM_PER_LANE * lanes_to_cross:
                route = route[:-1] + ("offramp",)
        return route

    def scene_file(self, vehicles: list[SceneVehicle], ego: SceneVehicle, sources: dict[str, float]) -> Path:
        """Write the route file of a scene: vehicle types, the scene's vehicles (ego included) and the flows.

        :param vehicles: the traffic
        :param ego: the ego
        :param sources: Poisson rates [veh/s] by source (``lane<i>``, ``onramp``), as the highway-env traffic model's
        """
        root = ET.Element("routes")
        self._vtypes(root)
        limit = self.config["speed_limit"]
        self._desired = {}
        for v in [*vehicles, ego]:
            edge, index, pos, offset = self._locate(v)
            is_ego = v.vehicle_id == EGO_ID
            route = self._route(edge, index, v.x, v.wants_exit)
            element = ET.SubElement(
                root,
                "vehicle",
                id=v.vehicle_id,
                type="ego" if is_ego else "traffic",
                depart="0",
                departLane=str(index),
                departPos=f"{pos:.4f}",
                departPosLat=f"{offset:.4f}",
                departSpeed=f"{max(v.speed, 0.0):.4f}",
                speedFactor=f"{v.desired_speed / limit:.9f}",
                insertionChecks="none",
            )
            ET.SubElement(element, "route", edges=" ".join(route))
            self._desired[v.vehicle_id] = (v.desired_speed, route[-1] == "offramp")
        self._flows(root, sources)
        ET.indent(root)
        path = self.directory / "scene.rou.xml"
        ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
        return path

    # --- running
    def arguments(self, routes: Path, seed: int) -> list[str]:
        """SUMO's command line for a scene."""
        return [
            "-n",
            str(self.net_file),
            "-r",
            str(routes),
            "--step-length",
            f"{1.0 / self.config['simulation_frequency']}",
            "--lateral-resolution",
            f"{self.config['sumo_lateral_resolution']}",
            "--seed",
            str(int(seed)),
            # Collisions: we decide (the ego's ends the episode; traffic-traffic ones are removed, as in
            # highway-env); only physical contact counts, not a gap below minGap.
            "--collision.action",
            "warn",
            "--collision.mingap-factor",
            "0",
            "--collision.check-junctions",
            "true",
            # Warnings go to the log file only (they would interleave with progress bars); libsumo
            # writes it out when the simulation is closed or reloaded.
            "--error-log",
            str(self.error_log),
            "--no-warnings",
            "true",
            "--no-step-log",
            "true",
            "--duration-log.disable",
            "true",
        ]

    def load(self, vehicles: list[SceneVehicle], ego: SceneVehicle, sources: dict[str, float], seed: int) -> StepReport:
        """(Re)start SUMO with a scene and run its insertion step.

        :return: the state of the traffic, which stands where the scene placed it
        :raises RuntimeError: another simulation is running in this process, or a vehicle was not inserted
        """
        if not self._started:
            _check_single()
        routes = self.scene_file(vehicles, ego, sources)
        self._scenes += 1
        arguments = self.arguments(routes, seed)
        ls = self.libsumo
        if self._started:
            ls.simulation.load(arguments)
        else:
            ls.start(["sumo", *arguments])  # libsumo ignores the binary's name
            self._started = True
            _OPEN.append(self)
        self.arrivals_inserted = 0
        report = self.step()  # the insertion step: SUMO's vehicles now stand where the scene put them
        missing = [v.vehicle_id for v in vehicles if v.vehicle_id not in report.vehicles]
        if missing or EGO_ID not in ls.vehicle.getIDList():
            raise RuntimeError(f"SUMO did not insert the scene's vehicles {missing or [EGO_ID]}; see {self.error_log}")
        # The ego is ours: no SUMO lane changes, no SUMO speed checks (its speed is what we set).
        ls.vehicle.setLaneChangeMode(EGO_ID, 0)
        ls.vehicle.setSpeedMode(EGO_ID, 0)
        return report

    def move_ego(self, x: float, y: float, heading: float, speed: float) -> None:
        """Place the ego for the next step (our centre pose) with its speed."""
        fx, fy, angle = to_sumo(x, y, heading)
        ls = self.libsumo
        ls.vehicle.moveToXY(EGO_ID, "", -1, fx, fy, angle, keepRoute=2)
        ls.vehicle.setSpeed(EGO_ID, max(speed, 0.0))

    def step(self) -> StepReport:
        """Advance SUMO one step and report the traffic's state in our frame."""
        ls, tc = self.libsumo, self.tc
        ls.simulationStep()
        for vehicle_id in ls.simulation.getDepartedIDList():
            ls.vehicle.subscribe(vehicle_id, self._variables)
            if vehicle_id not in self._desired:  # a flow's vehicle
                self.arrivals_inserted += 1
                desired = ls.vehicle.getSpeedFactor(vehicle_id) * self.config["speed_limit"]
                self._desired[vehicle_id] = (desired, ls.vehicle.getRoute(vehicle_id)[-1] == "offramp")
        for vehicle_id in ls.simulation.getArrivedIDList():
            self._desired.pop(vehicle_id, None)
        states = {}
        unknown = (self.config["desired_speed_mean"], False)
        for vehicle_id, values in ls.vehicle.getAllSubscriptionResults().items():
            if vehicle_id == EGO_ID:
                continue
            fx, fy = values[tc.VAR_POSITION]
            x, y, heading = from_sumo(fx, fy, values[tc.VAR_ANGLE])
            desired, wants_exit = self._desired.get(vehicle_id, unknown)
            states[vehicle_id] = VehicleState(
                x=x,
                y=y,
                heading=heading,
                speed=values[tc.VAR_SPEED],
                lateral_speed=-values[tc.VAR_SPEED_LAT],
                acceleration=values[tc.VAR_ACCELERATION],
                edge=values[tc.VAR_ROAD_ID],
                desired_speed=desired,
                wants_exit=wants_exit,
            )
        collisions = [(c.collider, c.victim) for c in ls.simulation.getCollisions()]
        return StepReport(states, collisions, list(ls.simulation.getStartingTeleportIDList()))

    def arrivals_waiting(self) -> int:
        """Flow vehicles due by now that SUMO could not insert yet (no safe gap at their lane's start)."""
        return len(self.libsumo.simulation.getPendingVehicles())

    def ego_state(self) -> dict:
        """SUMO's view of the ego: lane id, lane index, lateral offset from the lane centre [m] and speed."""
        ls = self.libsumo
        return {
            "lane": ls.vehicle.getLaneID(EGO_ID),
            "lane_index": ls.vehicle.getLaneIndex(EGO_ID),
            "lateral_offset": ls.vehicle.getLateralLanePosition(EGO_ID),
            "speed": ls.vehicle.getSpeed(EGO_ID),
            "position": ls.vehicle.getPosition(EGO_ID),
        }

    def remove(self, vehicle_id: str) -> None:
        """Remove a vehicle (a crashed traffic vehicle, or one cleared from a hand-built scene)."""
        if vehicle_id in self.libsumo.vehicle.getIDList():
            self.libsumo.vehicle.unsubscribe(vehicle_id)  # a removed vehicle's subscription fails the next step
            self.libsumo.vehicle.remove(vehicle_id)
        self._desired.pop(vehicle_id, None)

    @property
    def error_log(self) -> Path:
        """The current scene's warnings file (``--error-log``)."""
        return self.directory / f"warnings-{self._scenes}.log"

    def log_text(self) -> str:
        """SUMO's warnings and errors of every scene so far; the current scene's are complete only
        after the next load or :meth:`close` (libsumo writes the file out then)."""
        if self._closed_log or not self.directory.is_dir():
            return self._closed_log
        files = [self.directory / f"warnings-{k}.log" for k in range(1, self._scenes + 1)]
        return "".join(f.read_text() for f in files if f.is_file())

    def close(self) -> None:
        """Stop SUMO and delete the generated files."""
        if self._started:
            try:
                self.libsumo.close()
            finally:
                self._started = False
                if self in _OPEN:
                    _OPEN.remove(self)
        if self.directory.is_dir():
            self._closed_log = self.log_text()  # complete now; kept after the files are gone
        self._cleanup()

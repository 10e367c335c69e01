"""A scene of the scenario as SUMO takes it and SUMO's vehicles as we read them: the two frames, the
records that cross :class:`~highway_lc.backends.sumo.simulation.SumoSimulation`'s interface and the route
file of a scene.

Everything that crosses the simulation's interface is in **our** frame (:mod:`highway_lc.road.geometry`):
vehicle *centres*, x along the road, y to the right, headings in radians with y to the right. SUMO's frame
differs in three ways, all handled here (:func:`to_sumo`, :func:`from_sumo`): its y points left
(:mod:`highway_lc.backends.sumo.network` flips it), a vehicle's position is its **front bumper**, and
angles are compass degrees (0 north, clockwise).

A scene is loaded by writing it as a route file (:class:`SceneWriter`) of the vehicle types, the scene's
vehicles (``insertionChecks="none"``: they appear exactly where they are, mid-lane-change included, via
``departPosLat``) and the Poisson flows.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from highway_env.vehicle.kinematics import Vehicle

from highway_lc.backends.sumo.network import MAIN_EDGES, VCLASS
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


class SceneWriter:
    """The route files of scenes on the scenario's SUMO network: vehicle types, a scene's vehicles placed on
    SUMO's lanes, and the Poisson flows.

    :param geometry: positions of the scenario
    :param config: the env's (validated) configuration, read at each :meth:`write`
    :param net_file: the SUMO network (:func:`~highway_lc.backends.sumo.network.build_sumo_network`)
    """

    def __init__(self, geometry: ExitRampGeometry, config: dict, net_file: Path):
        self.geometry, self.config = geometry, config
        self._lanes = self._read_lanes(net_file)

    @staticmethod
    def _read_lanes(net_file: Path) -> list[tuple[str, str, int, object]]:
        """(lane id, edge id, index, sumolib lane) of every non-internal lane, for placing scene vehicles."""
        import sumolib  # SUMO is imported only once a simulation exists

        net = sumolib.net.readNet(str(net_file))
        return [
            (lane.getID(), edge.getID(), lane.getIndex(), lane) for edge in net.getEdges() for lane in edge.getLanes()
        ]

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
        # The stress suite's other car-following models; only the IDM family has the exponent delta.
        model = cfg.get("sumo_car_follow_model", "IDM")
        traffic = {**common, "carFollowModel": model}
        if model not in ("IDM", "EIDM"):
            del traffic["delta"]
        ET.SubElement(
            root,
            "vType",
            id="traffic",
            speedFactor=speed_factor,
            emergencyDecel=f"{cfg['max_braking']}",
            maxSpeedLat=f"{cfg['sumo_traffic_max_lateral_speed']}",
            attrib=traffic,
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
            for route, share in zip(routes, (1.0 - fraction, fraction), strict=True):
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

    def write(
        self, path: Path, vehicles: list[SceneVehicle], ego: SceneVehicle, sources: dict[str, float]
    ) -> dict[str, tuple[float, bool]]:
        """Write the route file of a scene: vehicle types, the scene's vehicles (ego included) and the flows.

        :param path: the route file
        :param vehicles: the traffic
        :param ego: the ego
        :param sources: Poisson rates [veh/s] by source (``lane<i>``, ``onramp``), as the highway-env traffic model's
        :return: every scene vehicle's desired speed and whether its route takes the off-ramp, by id
        """
        root = ET.Element("routes")
        self._vtypes(root)
        limit = self.config["speed_limit"]
        desired = {}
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
            desired[v.vehicle_id] = (v.desired_speed, route[-1] == "offramp")
        self._flows(root, sources)
        ET.indent(root)
        ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
        return desired

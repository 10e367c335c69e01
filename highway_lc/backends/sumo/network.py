"""The scenario's road as a SUMO network: plain-XML nodes, edges and connections, built by netconvert.

The network is generated from the same :class:`~highway_lc.road.geometry.ExitRampGeometry` as highway-env's
(:mod:`highway_lc.road.geometry`), in SUMO's coordinates: x the same, y flipped (SUMO's y points left, ours to
the right), so our lane ``i`` is centred at SUMO ``y = -i * lane_width``. SUMO numbers lanes from the
right: main lane ``i`` is SUMO lane ``lanes_count - 1 - i``, shifted by one on the two edges that carry
a ramp lane (SUMO lane 0 there).

Edges (one node per change in the lane count)::

    main_ab (x_start..x_onramp) -> main_bc (+ acceleration lane) -> main_cd -> main_de (+ deceleration lane) -> main_ef
    onramp (straight approach, then the S-curve) -> main_bc lane 0      main_de lane 0 -> offramp (the arc)

As in highway-env, the acceleration lane is a dead end (ramp vehicles must merge; main traffic may
not change into it) and the deceleration lane is reachable only by a lane change from the target lane.
"""

from __future__ import annotations

import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from highway_lc.road.geometry import (
    EXIT_CURVE_ANGLE,
    EXIT_CURVE_RADIUS,
    RAMP_APPROACH_LENGTH,
    RAMP_APPROACH_OFFSET,
    RAMP_CONVERGE_LENGTH,
    ExitRampGeometry,
)

#: Main-road edges in driving order: (id, from node, to node, a ramp lane beside the target lane).
MAIN_EDGES = (
    ("main_ab", "a", "b", False),
    ("main_bc", "b", "c", True),
    ("main_cd", "c", "d", False),
    ("main_de", "d", "e", True),
    ("main_ef", "e", "f", False),
)
#: Points per metre of the ramps' curved shapes.
SHAPE_RESOLUTION = 0.2
#: SUMO vehicle class of every vehicle (the lanes that allow changes only to "ignoring" forbid them to it).
VCLASS = "passenger"


def _shape(points) -> str:
    return " ".join(f"{x:.3f},{y:.3f}" for x, y in points)


def _onramp_shape(g: ExitRampGeometry) -> list[tuple[float, float]]:
    """Centre line of the on-ramp in SUMO coordinates: the straight approach, then highway-env's sine S-curve."""
    y_accel = -g.lane_center(g.ramp_lane)
    b1 = g.x_onramp - RAMP_CONVERGE_LENGTH
    points = [(b1 - RAMP_APPROACH_LENGTH, y_accel - RAMP_APPROACH_OFFSET)]
    n = max(int(RAMP_CONVERGE_LENGTH * SHAPE_RESOLUTION), 4)
    for s in np.linspace(0.0, RAMP_CONVERGE_LENGTH, n + 1):
        # highway-env's SineLane: lateral offset amplitude * sin(pulsation * s + phase), around the midline.
        lateral = RAMP_APPROACH_OFFSET / 2 * np.sin(np.pi * s / RAMP_CONVERGE_LENGTH + np.pi / 2)
        points.append((b1 + s, y_accel - RAMP_APPROACH_OFFSET / 2 - lateral))
    return points


def _offramp_shape(g: ExitRampGeometry) -> list[tuple[float, float]]:
    """Centre line of the off-ramp arc in SUMO coordinates (it turns right: SUMO's y decreases)."""
    y0 = -g.lane_center(g.ramp_lane)
    n = max(int(EXIT_CURVE_RADIUS * EXIT_CURVE_ANGLE * SHAPE_RESOLUTION), 4)
    phases = np.linspace(0.0, EXIT_CURVE_ANGLE, n + 1)
    return [(g.x_ramp_curve + EXIT_CURVE_RADIUS * np.sin(p), y0 - EXIT_CURVE_RADIUS * (1 - np.cos(p))) for p in phases]


def plain_xml(geometry: ExitRampGeometry, speed_limit: float) -> dict[str, ET.Element]:
    """The network as SUMO plain XML: ``{"nod": nodes, "edg": edges, "con": connections}``.

    :param geometry: positions of the scenario
    :param speed_limit: speed limit of every lane [m/s]
    """
    g, w = geometry, geometry.lane_width
    nodes, edges, connections = ET.Element("nodes"), ET.Element("edges"), ET.Element("connections")
    # Main edges are drawn along their left border (spreadType "right"), so lane 0's centre is at y = 0.
    border = w / 2
    main_nodes = {
        "a": g.x_start,
        "b": g.x_onramp,
        "c": g.x_onramp_end,
        "d": g.x_exit,
        "e": g.x_ramp_curve,
        "f": g.x_end,
    }
    for name, x in main_nodes.items():
        # radius 0: no junction area, so every edge starts and ends exactly at the geometry's positions.
        ET.SubElement(nodes, "node", id=name, x=f"{x:.3f}", y=f"{border:.3f}", type="priority", radius="0")
    onramp, offramp = _onramp_shape(g), _offramp_shape(g)
    ET.SubElement(nodes, "node", id="onramp_start", x=f"{onramp[0][0]:.3f}", y=f"{onramp[0][1]:.3f}", type="priority")
    ET.SubElement(
        nodes, "node", id="offramp_end", x=f"{offramp[-1][0]:.3f}", y=f"{offramp[-1][1]:.3f}", type="priority"
    )
    for name, a, b, ramp in MAIN_EDGES:
        lanes = g.lanes_count + int(ramp)
        edge = ET.SubElement(
            edges,
            "edge",
            id=name,
            attrib={"from": a, "to": b},
            numLanes=str(lanes),
            speed=f"{speed_limit:.3f}",
            width=f"{w:.3f}",
            spreadType="right",
        )
        if name == "main_bc":
            # Main traffic never changes onto the acceleration lane (highway-env forbids it too).
            ET.SubElement(edge, "lane", index="1", changeRight="ignoring")
        if name == "main_de":
            # The deceleration lane is left only by the off-ramp.
            ET.SubElement(edge, "lane", index="0", changeLeft="ignoring")
    for name, a, b, shape in (("onramp", "onramp_start", "b", onramp), ("offramp", "e", "offramp_end", offramp)):
        ET.SubElement(
            edges,
            "edge",
            id=name,
            attrib={"from": a, "to": b},
            numLanes="1",
            speed=f"{speed_limit:.3f}",
            width=f"{w:.3f}",
            spreadType="center",
            shape=_shape(shape),
        )
    n = g.lanes_count

    def connect(a: str, b: str, from_lane: int, to_lane: int) -> None:
        ET.SubElement(
            connections, "connection", attrib={"from": a, "to": b, "fromLane": str(from_lane), "toLane": str(to_lane)}
        )

    for i in range(n):
        connect("main_ab", "main_bc", i, i + 1)
        connect("main_bc", "main_cd", i + 1, i)  # the acceleration lane (0) ends
        connect("main_cd", "main_de", i, i + 1)  # the deceleration lane (0) opens beside the target lane
        connect("main_de", "main_ef", i + 1, i)
    connect("onramp", "main_bc", 0, 0)
    connect("main_de", "offramp", 0, 0)
    return {"nod": nodes, "edg": edges, "con": connections}


def netconvert_binary() -> str:
    """Path of SUMO's netconvert (from the eclipse-sumo wheel, else the PATH)."""
    import shutil

    try:
        import sumo

        candidate = Path(sumo.SUMO_HOME) / "bin" / "netconvert"
        if candidate.is_file():
            return str(candidate)
    except ImportError:
        pass
    found = shutil.which("netconvert")
    if found is None:
        from highway_lc.backends.sumo.require import MISSING_SUMO_MESSAGE
        from highway_lc.extras import MissingExtra

        raise MissingExtra(MISSING_SUMO_MESSAGE)
    return found


def build_sumo_network(geometry: ExitRampGeometry, speed_limit: float, directory: str | Path) -> Path:
    """Write the plain XML files and run netconvert; return the ``.net.xml`` file.

    :param geometry: positions of the scenario
    :param speed_limit: speed limit of every lane [m/s]
    :param directory: where the files go
    :raises RuntimeError: netconvert failed (its message included)
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    files = {}
    for suffix, root in plain_xml(geometry, speed_limit).items():
        ET.indent(root)
        files[suffix] = directory / f"exit.{suffix}.xml"
        ET.ElementTree(root).write(files[suffix], encoding="utf-8", xml_declaration=True)
    net = directory / "exit.net.xml"
    command = [
        netconvert_binary(),
        "--node-files",
        str(files["nod"]),
        "--edge-files",
        str(files["edg"]),
        "--connection-files",
        str(files["con"]),
        "--output-file",
        str(net),
        "--offset.disable-normalization",
        "true",  # keep our coordinates
        "--no-turnarounds",
        "true",
        "--default.lanewidth",
        f"{geometry.lane_width:.3f}",
        "--no-warnings",
        "false",
    ]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0 or not net.is_file():
        raise RuntimeError(f"netconvert failed ({result.returncode}): {result.stderr.strip() or result.stdout.strip()}")
    return net

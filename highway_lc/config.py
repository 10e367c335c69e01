"""Configuration schema of the exit-lane-change scenario: every key, its unit, default and allowed range.

highway-env keeps an env's configuration as a plain dict filled by ``default_config()``; we keep that
convention, and add a schema so that a wrong key or value fails at ``gym.make`` / ``configure`` with a
message naming it, instead of deep inside a step.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

Number = (int, float)
#: Bound of the reward weights: any larger is no longer a weighting, and sums over an episode stay finite.
MAX_WEIGHT = 1e6


@dataclass(frozen=True)
class Key:
    """One configuration key.

    :param default: default value
    :param kind: accepted Python types (``bool`` is never accepted where a number is expected)
    :param unit: physical unit, for the docs
    :param doc: one-line description
    :param low: inclusive lower bound (numbers)
    :param high: inclusive upper bound (numbers)
    :param nullable: whether ``None`` is accepted
    :param choices: allowed values (strings)
    """

    default: Any
    kind: tuple
    unit: str
    doc: str
    low: float | None = None
    high: float | None = None
    nullable: bool = False
    choices: tuple | None = None

    def range_text(self) -> str:
        if self.choices:
            return "one of " + ", ".join(map(repr, self.choices))
        if self.low is not None or self.high is not None:
            low = "-inf" if self.low is None else f"{self.low:g}"
            high = "inf" if self.high is None else f"{self.high:g}"
            return f"[{low}, {high}]"
        return "any " + "/".join(t.__name__ for t in self.kind)


def _k(default, kind, unit, doc, low=None, high=None, nullable=False, choices=None) -> Key:
    kind = kind if isinstance(kind, tuple) else (kind,)
    return Key(default, kind, unit, doc, low, high, nullable, choices)


# Scenario, traffic, MDP and reward keys. Grouped as in the README table.
SCENARIO_KEYS: dict[str, Key] = {
    # --- road geometry
    "lanes_count": _k(3, int, "lanes", "main-road lanes; the rightmost one leads to the exit", 2, 6),
    "lane_width": _k(3.75, Number, "m", "lane width (the paper's 3.75 m)", 2.5, 5.0),
    "start_lane_offset": _k(1, int, "lanes", "lanes between the ego's start lane and the target lane", 1, 5),
    "distance_to_exit": _k(800.0, Number, "m", "distance from the ego's start to the exit point", 150.0, 5000.0),
    "upstream_length": _k(250.0, Number, "m", "main road upstream of the ego's start (traffic behind it)", 50.0, 2000.0),
    "downstream_length": _k(250.0, Number, "m", "main road downstream of the exit point", 50.0, 2000.0),
    "onramp_position": _k(250.0, Number, "m", "where the on-ramp's acceleration lane starts, from the ego's start", 0.0, 5000.0),
    "onramp_length": _k(120.0, Number, "m", "length of the on-ramp's acceleration lane", 40.0, 500.0),
    "deceleration_lane_length": _k(80.0, Number, "m", "parallel exit lane after the exit point, before the ramp curve", 20.0, 300.0),
    "speed_limit": _k(30.0, Number, "m/s", "speed limit of the main road", 5.0, 45.0),
    # --- traffic model
    "traffic_density": _k(25.0, Number, "veh/km/lane", "initial density on the main road", 1.0, 80.0),
    "upstream_flow": _k(None, Number, "veh/h/lane", "Poisson inflow at the upstream boundary; null: density x equilibrium speed", 0.0, 3600.0, nullable=True),
    "onramp_flow": _k(400.0, Number, "veh/h", "Poisson inflow at the on-ramp", 0.0, 2400.0),
    "exit_fraction": _k(0.2, Number, "-", "fraction of main-road traffic that wants the exit (and changes toward it)", 0.0, 1.0),
    "desired_speed_mean": _k(25.0, Number, "m/s", "mean desired speed of traffic (normal distribution)", 5.0, 45.0),
    "desired_speed_std": _k(3.0, Number, "m/s", "standard deviation of traffic's desired speed", 0.0, 15.0),
    "max_acceleration": _k(2.5, Number, "m/s^2", "IDM maximum acceleration, all vehicles (paper: 2.5)", 0.5, 6.0),
    "max_braking": _k(4.5, Number, "m/s^2", "braking limit, all vehicles (paper: 4.5, applied as -4.5)", 1.0, 10.0),
    "cull_distance": _k(200.0, Number, "m", "vehicles this far behind the ego are removed (they can no longer reach it)", 60.0, 2000.0),
    "min_insertion_gap": _k(15.0, Number, "m", "free distance needed to insert an arriving vehicle (it waits otherwise)", 8.0, 100.0),
    # --- ego and MDP
    "ego_initial_speed": _k(None, Number, "m/s", "ego speed at reset, capped by the speed from which it can still stop behind its leader (a feasible scene); null: the equilibrium speed of its gap", 0.0, 45.0, nullable=True),
    "ego_desired_speed": _k(25.0, Number, "m/s", "V_desired of the speed reward and of the ego's IDM", 5.0, 45.0),
    "lane_change_duration": _k(4.0, Number, "s", "duration of a full lane change (quintic lateral profile)", 1.0, 10.0),
    "max_lateral_acceleration": _k(3.0, Number, "m/s^2", "bound on lateral acceleration (a normal 4 s change peaks at 1.35; aborts use more)", 0.5, 5.0),
    "max_lateral_jerk": _k(8.0, Number, "m/s^3", "bound on lateral jerk (a normal 4 s change peaks at 3.5)", 0.5, 20.0),
    "max_heading": _k(0.3, Number, "rad", "bound on the heading of the ego (lateral speed <= speed x tan(max_heading): a slow change takes longer, none moves sideways at standstill; a 4 s change is unaffected above 5.7 m/s) and of the steering command of highway-env's traffic", 0.05, 0.6),
    "perception_distance": _k(100.0, Number, "m", "range of the neighbour search and of distance normalisation", 20.0, 300.0),
    "duration": _k(100.0, Number, "s", "time limit (truncation); reaching the exit at 8 m/s takes 100 s", 10.0, 1000.0),
    "terminate_on_success": _k(False, bool, "-", "end the episode when the change into the target lane completes (a training speed-up: afterwards no action changes anything laterally)"),
    "fast_simulation": _k(True, bool, "-", "use the fast road (same results, many times faster)"),
    # --- reward
    "comfort_lateral_weight": _k(0.05, Number, "1/(m/s^3)^2", "alpha: weight of squared lateral jerk", 0.0, MAX_WEIGHT),
    "comfort_longitudinal_weight": _k(0.02, Number, "1/(m/s^3)^2", "beta: weight of squared longitudinal jerk", 0.0, MAX_WEIGHT),
    "time_weight": _k(1.0, Number, "1/s", "w_t: weight of R_time = -dt", 0.0, MAX_WEIGHT),
    "lane_weight": _k(0.2, Number, "1/m", "w_l: weight of R_lane = -|lateral - target lateral|", 0.0, MAX_WEIGHT),
    "speed_weight": _k(0.05, Number, "1/(m/s)", "w_s: weight of R_speed = -|v - V_desired|", 0.0, MAX_WEIGHT),
    "collision_reward": _k(-100.0, Number, "-", "R_collision on a collision", -MAX_WEIGHT, 0.0),
    "near_collision_distance": _k(10.0, Number, "m", "d_s: near-collision penalty applies closer than this", 0.0, 100.0),
    "near_collision_weight": _k(1.0, Number, "-", "weight of the near-collision penalty F", 0.0, MAX_WEIGHT),
}

# highway-env's own keys that our env understands (rendering and simulation rates).
HIGHWAY_ENV_KEYS: dict[str, Key] = {
    "simulation_frequency": _k(10, int, "Hz", "simulation rate (SUMO's default step is 0.1 s)", 1, 100),
    "policy_frequency": _k(2, int, "Hz", "decision rate: 2 Hz gives 8 decisions per 4 s lane change", 1, 100),
    "screen_width": _k(900, int, "px", "render width", 64, 4096),
    "screen_height": _k(200, int, "px", "render height", 32, 4096),
    "centering_position": _k([0.3, 0.5], (list, tuple), "-", "ego position on screen: a pair [x, y] of fractions in [0, 1]"),
    "scaling": _k(6.0, Number, "px/m", "render scale", 0.5, 50.0),
    "show_trajectories": _k(False, bool, "-", "draw vehicle trails"),
    "render_agent": _k(True, bool, "-", "highway-env viewer flag"),
    "offscreen_rendering": _k(None, bool, "-", "null: off-screen unless render_mode='human'", nullable=True),
    "manual_control": _k(False, bool, "-", "highway-env manual control (not supported by our action)"),
    "real_time_rendering": _k(False, bool, "-", "highway-env viewer flag"),
    "neighbour_vehicles_connected_lanes": _k(True, bool, "-", "search leaders across road segments (highway-env >= 1.12)"),
    "observation": _k({"type": "LaneChangeObservation"}, dict, "-", "fixed: the paper's 21 features"),
    "action": _k({"type": "LaneChangeAction"}, dict, "-", "fixed: the paper's 6 actions"),
    "other_vehicles_type": _k("highway_lc.road.traffic.TrafficVehicle", str, "-", "fixed: the traffic model places its own IDM/MOBIL vehicles", choices=("highway_lc.road.traffic.TrafficVehicle", "highway_lc.traffic.TrafficVehicle")),  # the old path: highway_lc._moved
}

ALL_KEYS: dict[str, Key] = {**SCENARIO_KEYS, **HIGHWAY_ENV_KEYS}


def default_config(extra_keys: dict[str, Key] | None = None) -> dict:
    """The default configuration, as a fresh dict.

    :param extra_keys: keys a subclass adds to the schema (their defaults are included)
    """
    import copy

    return {name: copy.deepcopy(key.default) for name, key in {**ALL_KEYS, **(extra_keys or {})}.items()}


def plain_value(value: Any) -> Any:
    """``value`` with numpy scalars (``np.int64``, ``np.float32``, ``np.bool_``) as Python ones, also inside lists.

    Configs built with numpy (e.g. a sweep over ``np.linspace``) are accepted, and stay YAML/JSON-serialisable.
    """
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return type(value)(plain_value(v) for v in value)
    return value


def plain_config(config: dict) -> dict:
    """A copy of ``config`` whose values are :func:`plain_value`."""
    return {name: plain_value(value) for name, value in config.items()}


def _check_value(name: str, key: Key, value: Any) -> None:
    value = plain_value(value)
    if value is None:
        if key.nullable:
            return
        raise ValueError(f"config key {name!r} must not be null; allowed: {key.range_text()}")
    numeric = any(t in (int, float) for t in key.kind)
    if isinstance(value, bool) and bool not in key.kind:
        raise ValueError(f"config key {name!r} must be {key.range_text()}, got the boolean {value!r}")
    if not isinstance(value, key.kind):
        raise ValueError(
            f"config key {name!r} must be of type {'/'.join(t.__name__ for t in key.kind)}, "
            f"got {type(value).__name__} {value!r}"
        )
    if numeric and not isinstance(value, bool):
        if not math.isfinite(value):  # inf passes the range checks of open-ended keys, NaN passes every comparison
            raise ValueError(f"config key {name!r} = {value!r} is not a finite number; allowed: {key.range_text()} {key.unit}")
        if (key.low is not None and value < key.low) or (key.high is not None and value > key.high):
            raise ValueError(
                f"config key {name!r} = {value!r} is out of range; allowed: {key.range_text()} {key.unit}"
            )
    if key.choices and value not in key.choices:
        raise ValueError(f"config key {name!r} = {value!r}; allowed: {key.range_text()}")


Check = Callable[[dict], None]


def _cross_checks(config: dict) -> None:
    """Constraints between keys."""
    lanes, offset = config["lanes_count"], config["start_lane_offset"]
    if offset >= lanes:
        raise ValueError(
            f"config key 'start_lane_offset' = {offset} must be < lanes_count = {lanes}; "
            f"allowed: [1, {lanes - 1}]"
        )
    # A change needs its duration at up to the speed limit, plus room to react: 150 m per lane to cross.
    minimum = 150.0 * offset
    if config["distance_to_exit"] < minimum:
        raise ValueError(
            f"config key 'distance_to_exit' = {config['distance_to_exit']} m is too short to change "
            f"{offset} lane(s); allowed: >= {minimum:g} m (150 m per lane)"
        )
    ramp_end = config["onramp_position"] + config["onramp_length"]
    if ramp_end > config["distance_to_exit"] - 50.0:
        raise ValueError(
            f"config keys 'onramp_position' + 'onramp_length' = {ramp_end:g} m must end at least 50 m "
            f"before the exit ('distance_to_exit' = {config['distance_to_exit']:g} m)"
        )
    if config["simulation_frequency"] % config["policy_frequency"]:
        raise ValueError(
            "config key 'policy_frequency' must divide 'simulation_frequency' "
            f"(got {config['policy_frequency']} and {config['simulation_frequency']})"
        )
    if config["observation"].get("type") != "LaneChangeObservation":
        raise ValueError("config key 'observation' is fixed to {'type': 'LaneChangeObservation'}")
    if config["action"].get("type") != "LaneChangeAction":
        raise ValueError("config key 'action' is fixed to {'type': 'LaneChangeAction'}")
    if config["manual_control"]:
        raise ValueError("config key 'manual_control' is not supported by this environment")
    centering = plain_value(config["centering_position"])
    if len(centering) != 2 or not all(
        isinstance(c, (int, float)) and not isinstance(c, bool) and 0.0 <= c <= 1.0 for c in centering  # NaN fails too
    ):
        raise ValueError(f"config key 'centering_position' must be a pair [x, y] of numbers in [0, 1], got {centering!r}")


def validate_config(config: dict, extra_keys: dict[str, Key] | None = None) -> None:
    """Raise ``ValueError`` naming the first unknown key or invalid value.

    :param config: a full configuration (defaults merged with overrides)
    :param extra_keys: keys a subclass adds to the schema
    """
    keys = {**ALL_KEYS, **(extra_keys or {})}
    for name in config:
        if not isinstance(name, str):
            raise ValueError(f"config key {name!r} must be a string, got {type(name).__name__} (in YAML, quote it)")
        if name not in keys:
            close = difflib.get_close_matches(name, list(keys), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"unknown config key {name!r}{hint}")
    for name, key in keys.items():
        if name in config:
            _check_value(name, key, config[name])
    _cross_checks(config)


#: The YAML configs shipped inside the package (the docs' ``configs/NAME.yaml``).
CONFIGS_DIR = Path(__file__).resolve().parent / "configs"


def resolve_config_path(path) -> Path:
    """``path``, or the shipped ``CONFIGS_DIR / NAME.yaml`` when ``path`` is ``configs/NAME.yaml`` and
    no such file exists: the docs' ``--config configs/ppo_paper.yaml`` works from any directory, also
    from an installed wheel (a local file of that name still takes precedence).

    :param path: a config file path as the user gave it
    """
    file = Path(path)
    if not file.is_file() and file.parent == Path("configs") and (CONFIGS_DIR / file.name).is_file():
        return CONFIGS_DIR / file.name
    return file


class _YamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader, reading numbers as YAML 1.2 (and a user) writes them.

    YAML 1.1's float pattern needs a dot, so PyYAML reads ``3e-4`` and ``1e5`` as strings.
    """


_FLOAT_TAG = "tag:yaml.org,2002:float"
_YamlLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != _FLOAT_TAG]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_YamlLoader.add_implicit_resolver(
    _FLOAT_TAG,
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
        |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def load_yaml(text: str) -> Any:
    """Parse YAML text safely, with numbers as written (``3e-4`` is a float).

    :raises yaml.YAMLError: invalid YAML
    """
    return yaml.load(text, Loader=_YamlLoader)  # noqa: S506 - a SafeLoader subclass


def yaml_error_line(error: yaml.YAMLError) -> str:
    """One line for a YAML error: where (line, column) and what."""
    mark = getattr(error, "problem_mark", None) or getattr(error, "context_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    what = " ".join(str(getattr(error, "problem", None) or error).split())
    return where + what


def read_yaml_mapping(path, what: str = "config") -> dict:
    """The mapping held by a YAML file (an empty file is an empty mapping).

    :param path: the file (``configs/NAME.yaml``: see :func:`resolve_config_path`)
    :param what: what the file holds, for the messages (e.g. ``"training config"``)
    :raises ValueError: missing or unreadable file, not UTF-8, invalid YAML, not a mapping (one line, naming the file)
    """
    file = resolve_config_path(path)
    if not file.is_file():
        raise ValueError(f"{what} file not found: {path}")
    try:
        text = file.read_bytes().decode("utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{what} file {path} is not UTF-8 text (byte {error.start}: {error.reason})") from None
    except OSError as error:
        raise ValueError(f"cannot read {what} file {path}: {error.strerror or error}") from None
    try:
        data = load_yaml(text)
    except yaml.YAMLError as error:
        raise ValueError(f"{what} file {path} is not valid YAML ({yaml_error_line(error)})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"{what} file {path} must hold a mapping of {what} keys")
    return data


def config_table_markdown() -> str:
    """The README's table of config keys."""
    lines = ["| key | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for name, key in ALL_KEYS.items():
        lines.append(f"| `{name}` | `{key.default!r}` | {key.unit} | {key.range_text()} | {key.doc} |")
    return "\n".join(lines)

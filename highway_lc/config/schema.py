"""The env's configuration schema: every key of the exit-lane-change scenario, its unit, default, range and meaning.

highway-env keeps an env's configuration as a plain dict filled by ``default_config()``; we keep that
convention, and add this schema so that a wrong key or value fails at ``gym.make`` / ``configure`` with a
message naming it (:mod:`highway_lc.config.validation`), instead of deep inside a step.
"""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass
from typing import Any

import numpy as np

Number = (int, float)
#: Bound of the reward weights: any larger is no longer a weighting, and sums over an episode stay finite.
MAX_WEIGHT = 1e6


@dataclass(frozen=True)
class Key:
    """One configuration key (of the env's schema here, or of another schema such as the training config's).

    :param default: default value
    :param kind: accepted Python type or types (``bool`` is never accepted where a number is expected)
    :param unit: physical unit, for the docs
    :param doc: one-line description
    :param low: inclusive lower bound (numbers)
    :param high: inclusive upper bound (numbers)
    :param nullable: whether ``None`` is accepted
    :param choices: allowed values (strings)
    """

    default: Any
    kind: Any  # a type or a tuple of types; always a tuple after construction
    unit: str = "-"
    doc: str = ""
    _: KW_ONLY
    low: float | None = None
    high: float | None = None
    nullable: bool = False
    choices: tuple | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.kind, tuple):
            object.__setattr__(self, "kind", (self.kind,))  # frozen: the one normalisation, at construction

    def range_text(self) -> str:
        if self.choices:
            return "one of " + ", ".join(map(repr, self.choices))
        if self.low is not None or self.high is not None:
            return f"[{_bound(self.low, '-inf')}, {_bound(self.high, 'inf')}]"
        return "any " + "/".join(t.__name__ for t in self.kind)

    def type_text(self) -> str:
        """The accepted types, as a message shows them: ``int`` (an integer), ``bool`` (true or false), ..."""
        names = "/".join(t.__name__ for t in self.kind)
        plain = {"int": "an integer", "int/float": "a number", "bool": "true or false"}.get(names)
        return f"{names} ({plain})" if plain else names


def _bound(value: float | None, missing: str) -> str:
    if value is None:
        return missing
    return str(value) if isinstance(value, int) else f"{value:g}"  # integers in full: 10000000000, not 1e+10


# Scenario, traffic, MDP and reward keys. Grouped as in the README table.
SCENARIO_KEYS: dict[str, Key] = {
    # --- road geometry
    "lanes_count": Key(3, int, "lanes", "main-road lanes; the rightmost one leads to the exit", low=2, high=6),
    "lane_width": Key(3.75, Number, "m", "lane width (the paper's 3.75 m)", low=2.5, high=5.0),
    "start_lane_offset": Key(1, int, "lanes", "lanes between the ego's start lane and the target lane", low=1, high=5),
    "distance_to_exit": Key(
        800.0, Number, "m", "distance from the ego's start to the exit point", low=150.0, high=5000.0
    ),
    "upstream_length": Key(
        250.0, Number, "m", "main road upstream of the ego's start (traffic behind it)", low=50.0, high=2000.0
    ),
    "downstream_length": Key(250.0, Number, "m", "main road downstream of the exit point", low=50.0, high=2000.0),
    "onramp_position": Key(
        250.0, Number, "m", "where the on-ramp's acceleration lane starts, from the ego's start", low=0.0, high=5000.0
    ),
    "onramp_length": Key(120.0, Number, "m", "length of the on-ramp's acceleration lane", low=40.0, high=500.0),
    "deceleration_lane_length": Key(
        80.0, Number, "m", "parallel exit lane after the exit point, before the ramp curve", low=20.0, high=300.0
    ),
    "speed_limit": Key(30.0, Number, "m/s", "speed limit of the main road", low=5.0, high=45.0),
    # --- traffic model
    "traffic_density": Key(25.0, Number, "veh/km/lane", "initial density on the main road", low=1.0, high=80.0),
    "upstream_flow": Key(
        None,
        Number,
        "veh/h/lane",
        "Poisson inflow at the upstream boundary; null: density x equilibrium speed",
        low=0.0,
        high=3600.0,
        nullable=True,
    ),
    "onramp_flow": Key(400.0, Number, "veh/h", "Poisson inflow at the on-ramp", low=0.0, high=2400.0),
    "exit_fraction": Key(
        0.2, Number, "-", "fraction of main-road traffic that wants the exit (and changes toward it)", low=0.0, high=1.0
    ),
    "desired_speed_mean": Key(
        25.0, Number, "m/s", "mean desired speed of traffic (normal distribution)", low=5.0, high=45.0
    ),
    "desired_speed_std": Key(3.0, Number, "m/s", "standard deviation of traffic's desired speed", low=0.0, high=15.0),
    "max_acceleration": Key(
        2.5, Number, "m/s^2", "IDM maximum acceleration, all vehicles (paper: 2.5)", low=0.5, high=6.0
    ),
    "max_braking": Key(
        4.5, Number, "m/s^2", "braking limit, all vehicles (paper: 4.5, applied as -4.5)", low=1.0, high=10.0
    ),
    "cull_distance": Key(
        200.0,
        Number,
        "m",
        "vehicles this far behind the ego are removed (they can no longer reach it)",
        low=60.0,
        high=2000.0,
    ),
    "min_insertion_gap": Key(
        15.0,
        Number,
        "m",
        "free distance needed to insert an arriving vehicle (it waits otherwise)",
        low=8.0,
        high=100.0,
    ),
    # --- ego and MDP
    "ego_initial_speed": Key(
        None,
        Number,
        "m/s",
        "ego speed at reset, capped by the speed from which it can still stop behind its leader (a feasible scene); "
        "null: the equilibrium speed of its gap",
        low=0.0,
        high=45.0,
        nullable=True,
    ),
    "ego_desired_speed": Key(
        25.0, Number, "m/s", "V_desired of the speed reward and of the ego's IDM", low=5.0, high=45.0
    ),
    "lane_change_duration": Key(
        4.0, Number, "s", "duration of a full lane change (quintic lateral profile)", low=1.0, high=10.0
    ),
    "max_lateral_acceleration": Key(
        3.0,
        Number,
        "m/s^2",
        "bound on lateral acceleration (a normal 4 s change peaks at 1.35; aborts use more)",
        low=0.5,
        high=5.0,
    ),
    "max_lateral_jerk": Key(
        8.0, Number, "m/s^3", "bound on lateral jerk (a normal 4 s change peaks at 3.5)", low=0.5, high=20.0
    ),
    "max_heading": Key(
        0.3,
        Number,
        "rad",
        "bound on the heading of the ego (lateral speed <= speed x tan(max_heading): a slow change takes longer, "
        "none moves sideways at standstill; a 4 s change is unaffected above 5.7 m/s) and of the steering command "
        "of highway-env's traffic",
        low=0.05,
        high=0.6,
    ),
    "perception_distance": Key(
        100.0, Number, "m", "range of the neighbour search and of distance normalisation", low=20.0, high=300.0
    ),
    "duration": Key(
        100.0, Number, "s", "time limit (truncation); reaching the exit at 8 m/s takes 100 s", low=10.0, high=1000.0
    ),
    "terminate_on_success": Key(
        False,
        bool,
        "-",
        "end the episode when the change into the target lane completes (a training speed-up: afterwards no action "
        "changes anything laterally)",
    ),
    "fast_simulation": Key(True, bool, "-", "use the fast road (same results, many times faster)"),
    # --- reward
    "comfort_lateral_weight": Key(
        0.05, Number, "1/(m/s^3)^2", "alpha: weight of squared lateral jerk", low=0.0, high=MAX_WEIGHT
    ),
    "comfort_longitudinal_weight": Key(
        0.02, Number, "1/(m/s^3)^2", "beta: weight of squared longitudinal jerk", low=0.0, high=MAX_WEIGHT
    ),
    "time_weight": Key(1.0, Number, "1/s", "w_t: weight of R_time = -dt", low=0.0, high=MAX_WEIGHT),
    "lane_weight": Key(
        0.2, Number, "1/m", "w_l: weight of R_lane = -|lateral - target lateral|", low=0.0, high=MAX_WEIGHT
    ),
    "speed_weight": Key(0.05, Number, "1/(m/s)", "w_s: weight of R_speed = -|v - V_desired|", low=0.0, high=MAX_WEIGHT),
    "collision_reward": Key(-100.0, Number, "-", "R_collision on a collision", low=-MAX_WEIGHT, high=0.0),
    "near_collision_distance": Key(
        10.0, Number, "m", "d_s: near-collision penalty applies closer than this", low=0.0, high=100.0
    ),
    "near_collision_weight": Key(1.0, Number, "-", "weight of the near-collision penalty F", low=0.0, high=MAX_WEIGHT),
    # Not in the paper (its 800 m leave time for the change; missing the exit costs only the lane term
    # until the road ends): a level with a short weaving section needs the task's failure to cost more
    # than a risky change, or a learner can skip the exit (configs/levels/harder.yaml says why).
    "missed_exit_reward": Key(
        0.0,
        Number,
        "-",
        "added to the efficiency term when the ego passes the exit point without having reached the target lane"
        " (0: the paper's reward)",
        low=-MAX_WEIGHT,
        high=0.0,
    ),
}

# Stress-test perturbations (``highway-lc stress``, docs/stress.md). Every default is the nominal scenario:
# at it the perturbation draws no random number and changes nothing, so a nominal episode is unchanged.
STRESS_KEYS: dict[str, Key] = {
    "traffic_reaction_delay": Key(
        0.0,
        Number,
        "s",
        "traffic drivers apply the IDM/MOBIL acceleration they computed this long ago (rounded to simulation steps)",
        low=0.0,
        high=2.0,
    ),
    "brake_check_rate": Key(
        0.0, Number, "1/s", "rate of each traffic vehicle's brake checks (a Poisson process)", low=0.0, high=1.0
    ),
    "brake_check_decel": Key(
        6.0, Number, "m/s^2", "a brake check's deceleration: the acceleration is min(IDM, -this)", low=0.5, high=10.0
    ),
    "brake_check_duration": Key(1.5, Number, "s", "how long a brake check lasts", low=0.1, high=10.0),
    "traffic_politeness": Key(
        0.0,
        Number,
        "-",
        "MOBIL politeness of traffic (0: highway-env's, a change ignores the braking it imposes on others)",
        low=0.0,
        high=1.0,
    ),
    "idm_spread": Key(
        0.0,
        Number,
        "-",
        "sigma of each traffic vehicle's lognormal factors on its IDM time headway and maximum acceleration",
        low=0.0,
        high=1.0,
    ),
    "observation_noise": Key(
        0.0,
        Number,
        "-",
        "Gaussian noise on the ego's 21 features, std = this x a per-feature scale "
        "(envs.wrappers; applied by make_env)",
        low=0.0,
        high=10.0,
    ),
    "ego_action_delay": Key(
        0,
        int,
        "decisions",
        "the ego executes the action chosen this many decisions ago (envs.wrappers; applied by make_env)",
        low=0,
        high=20,
    ),
}


def active_stress_keys(config: dict) -> list[str]:
    """The stress keys of a full config that change the scenario (a brake check's depth and duration only with a rate).

    :param config: a full configuration
    """
    active = [name for name, key in STRESS_KEYS.items() if config.get(name, key.default) != key.default]
    if config.get("brake_check_rate", 0.0) == 0.0:
        active = [name for name in active if name not in ("brake_check_decel", "brake_check_duration")]
    return active


# highway-env's own keys that our env understands (rendering and simulation rates).
HIGHWAY_ENV_KEYS: dict[str, Key] = {
    "simulation_frequency": Key(10, int, "Hz", "simulation rate (SUMO's default step is 0.1 s)", low=1, high=100),
    "policy_frequency": Key(2, int, "Hz", "decision rate: 2 Hz gives 8 decisions per 4 s lane change", low=1, high=100),
    "screen_width": Key(900, int, "px", "render width", low=64, high=4096),
    "screen_height": Key(200, int, "px", "render height", low=32, high=4096),
    "centering_position": Key(
        [0.3, 0.5], (list, tuple), "-", "ego position on screen: a pair [x, y] of fractions in [0, 1]"
    ),
    "scaling": Key(6.0, Number, "px/m", "render scale", low=0.5, high=50.0),
    "show_trajectories": Key(False, bool, "-", "draw vehicle trails"),
    "render_agent": Key(True, bool, "-", "highway-env viewer flag"),
    "offscreen_rendering": Key(None, bool, "-", "null: off-screen unless render_mode='human'", nullable=True),
    "manual_control": Key(False, bool, "-", "highway-env manual control (not supported by our action)"),
    "real_time_rendering": Key(False, bool, "-", "highway-env viewer flag"),
    "neighbour_vehicles_connected_lanes": Key(
        True, bool, "-", "search leaders across road segments (highway-env >= 1.12)"
    ),
    "observation": Key({"type": "LaneChangeObservation"}, dict, "-", "fixed: the paper's 21 features"),
    "action": Key({"type": "LaneChangeAction"}, dict, "-", "fixed: the paper's 6 actions"),
    "other_vehicles_type": Key(
        "highway_lc.road.traffic.TrafficVehicle",
        str,
        "-",
        "fixed: the traffic model places its own IDM/MOBIL vehicles",
        choices=("highway_lc.road.traffic.TrafficVehicle", "highway_lc.traffic.TrafficVehicle"),
    ),  # the old path: highway_lc._moved
}

ALL_KEYS: dict[str, Key] = {**SCENARIO_KEYS, **STRESS_KEYS, **HIGHWAY_ENV_KEYS}


def default_config(extra_keys: dict[str, Key] | None = None) -> dict:
    """The default configuration, as a fresh dict.

    :param extra_keys: keys a subclass adds to the schema (their defaults are included)
    """
    import copy

    from highway_lc import quick

    defaults = {name: copy.deepcopy(key.default) for name, key in {**ALL_KEYS, **(extra_keys or {})}.items()}
    return {**defaults, **quick.env_defaults()}  # quick mode's shorter episodes (HIGHWAY_LC_QUICK)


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


def config_table_markdown() -> str:
    """The README's table of config keys."""
    lines = ["| key | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for name, key in ALL_KEYS.items():
        lines.append(f"| `{name}` | `{key.default!r}` | {key.unit} | {key.range_text()} | {key.doc} |")
    return "\n".join(lines)

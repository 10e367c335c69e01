"""The stress suite's severity ladders, as data: each axis a name, what it perturbs, and its levels (config
overrides of the scenario, level 0 the nominal scenario), from mild to severe.

The perturbations are config keys (:data:`highway_lc.config.schema.STRESS_KEYS` and the scenario's own): the
episode log, the batched and SUMO backends' refusals and the docs see them as any other key.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Axis:
    """One severity ladder.

    :param name: the axis's name (``--axes``)
    :param description: what it perturbs, one line
    :param parameter: the varied quantity, as the tables and plots label it
    :param unit: its unit (``-``: none)
    :param values: the quantity at each level (level 0: nominal), for the plots' x axis
    :param levels: the config overrides of each level (level 0: ``{}``)
    :param backends: the backends that run the axis (each runs its axes when ``--axes`` is not given)
    """

    name: str
    description: str
    parameter: str
    unit: str
    values: tuple[float | str, ...]
    levels: tuple[dict, ...]
    backends: tuple[str, ...] = ("highway-env",)


def _ladder(key: str, values: tuple, **fixed) -> tuple[dict, ...]:
    """Level 0 nominal (no override), then ``{key: value, **fixed}`` for each further value."""
    return ({},) + tuple({key: value, **fixed} for value in values[1:])


#: The ego's wrappers work on any env built by make_env.
EGO_BACKENDS = ("highway-env", "sumo")
#: Keys the batched kernels implement too (the scene's traffic model: density, speeds; the traffic drivers'
#: latency, brake checks and IDM spread: backends/batched/drivers.py).
SCENE_BACKENDS = ("highway-env", "batched")

# Why these values:
# - reaction latency: 0.6 s was measured before (96.7 % success behind the shield); human drivers' brake
#   reaction is 0.7-1.5 s (Green 2000), so 0.9 s and 1.2 s reach the slow half of the population.
# - brake checks: 0.05 /s per vehicle was survived 30/30; 0.1 /s is one check every 10 s per vehicle, about one
#   a second among the ego's neighbours. Depth 6 m/s^2 is beyond the 4.5 m/s^2 braking limit of everyone
#   else (an emergency stop), for 1.5 s: a 9 m/s speed drop.
# - politeness: nominal traffic already is the least polite MOBIL (0, highway-env's) and reacts to no turn
#   signal (a follower brakes only for a vehicle within 1 m of its lane), so "non-yielding" has no severer
#   level; this axis is the other way round, toward polite traffic (fewer changes that cut the ego off).
# - density: x1, 1.25, 1.5, 1.75 of the nominal 25 veh/km/lane: 43.75 is near capacity (the IDM's jam at
#   7 m + 1.5 s gives ~50 veh/km/lane at 25 m/s).
# - speed spread: the desired-speed std 3 (nominal), 4.5, 6, 9 m/s: more overtaking and closing speeds.
# - IDM spread: lognormal sigma 0.1-0.3 on headway and acceleration: 0.3 puts a tenth of drivers below 1 s
#   headway, the spread measured between drivers in naturalistic data (Treiber & Kesting, ch. 16).
# - observation noise: 1 is a typical sensor set's error (envs.wrappers.NOISE_SCALE), 2 a degraded one.
# - actuation delay: 1-3 decisions at 2 Hz, 0.5-1.5 s between choosing and doing.
# - SUMO car following: the same traffic with SUMO's other models (not run by default: the extra is optional).
AXES: dict[str, Axis] = {
    axis.name: axis
    for axis in (
        Axis(
            "reaction_latency",
            "traffic drivers apply the acceleration they computed this long ago",
            "traffic_reaction_delay",
            "s",
            (0.0, 0.3, 0.6, 0.9, 1.2),
            _ladder("traffic_reaction_delay", (0.0, 0.3, 0.6, 0.9, 1.2)),
            backends=SCENE_BACKENDS,
        ),
        Axis(
            "brake_checks",
            "each traffic vehicle brakes at 6 m/s^2 for 1.5 s at random times (a Poisson process)",
            "brake_check_rate",
            "1/s",
            (0.0, 0.02, 0.05, 0.1),
            _ladder("brake_check_rate", (0.0, 0.02, 0.05, 0.1), brake_check_decel=6.0, brake_check_duration=1.5),
            backends=SCENE_BACKENDS,
        ),
        Axis(
            "politeness",
            "MOBIL politeness of traffic (nominal 0 is already non-yielding: this axis goes toward polite)",
            "traffic_politeness",
            "-",
            (0.0, 0.25, 0.5, 1.0),
            _ladder("traffic_politeness", (0.0, 0.25, 0.5, 1.0)),
        ),
        Axis(
            "density",
            "initial density and inflow of the main road (x1, 1.25, 1.5, 1.75)",
            "traffic_density",
            "veh/km/lane",
            (25.0, 31.25, 37.5, 43.75),
            _ladder("traffic_density", (25.0, 31.25, 37.5, 43.75)),
            backends=SCENE_BACKENDS,
        ),
        Axis(
            "speed_spread",
            "standard deviation of traffic's desired speeds",
            "desired_speed_std",
            "m/s",
            (3.0, 4.5, 6.0, 9.0),
            _ladder("desired_speed_std", (3.0, 4.5, 6.0, 9.0)),
            backends=SCENE_BACKENDS,
        ),
        Axis(
            "idm_spread",
            "per-vehicle lognormal spread of IDM time headway and maximum acceleration",
            "idm_spread",
            "-",
            (0.0, 0.1, 0.2, 0.3),
            _ladder("idm_spread", (0.0, 0.1, 0.2, 0.3)),
            backends=SCENE_BACKENDS,
        ),
        Axis(
            "obs_noise",
            "Gaussian noise on the ego's 21 features, in multiples of a typical sensor set's error",
            "observation_noise",
            "x scale",
            (0.0, 0.5, 1.0, 2.0),
            _ladder("observation_noise", (0.0, 0.5, 1.0, 2.0)),
            backends=EGO_BACKENDS,
        ),
        Axis(
            "actuation_delay",
            "the ego executes the action it chose this many decisions (0.5 s each) ago",
            "ego_action_delay",
            "decisions",
            (0, 1, 2, 3),
            _ladder("ego_action_delay", (0, 1, 2, 3)),
            backends=EGO_BACKENDS,
        ),
        Axis(
            "sumo_car_follow",
            "SUMO's traffic with another car-following model",
            "sumo_car_follow_model",
            "-",
            ("IDM", "EIDM", "Krauss", "W99"),
            _ladder("sumo_car_follow_model", ("IDM", "EIDM", "Krauss", "W99")),
            backends=("sumo",),
        ),
    )
}


def default_axes(backend: str = "highway-env") -> list[str]:
    """The axes run when ``--axes`` is not given: those ``backend`` runs."""
    return [name for name, axis in AXES.items() if backend in axis.backends]


def ladder_table_markdown() -> str:
    """The docs' table of the axes and their levels."""
    lines = ["| axis | perturbs | parameter | levels (0: nominal) | backends |", "|---|---|---|---|---|"]
    for axis in AXES.values():
        unit = f" {axis.unit}" if axis.unit != "-" else ""
        values = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in axis.values)
        backends = ", ".join(axis.backends)
        lines.append(f"| `{axis.name}` | {axis.description} | `{axis.parameter}` | {values}{unit} | {backends} |")
    return "\n".join(lines)

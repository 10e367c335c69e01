"""Quick mode: ``HIGHWAY_LC_QUICK=1`` caps the sizes of a command so that every documented command runs in seconds.

The documentation's code blocks and the example scripts are run by the test suite exactly as printed; their
budgets (timesteps, episodes, experiment sizes) are those a reader would use, and quick mode shrinks them
at the place the command line reads them. It also shortens the scenario's default episode (:data:`ENV_DEFAULTS`:
every backend's env reads it, in :func:`highway_lc.config.schema.default_config`), since the episodes' simulated
seconds are most of a documented command's time. It is off unless the variable is set to a non-empty value other
than ``0``, and it says so in one line on stderr whenever it changes a number.
"""

from __future__ import annotations

import os
import sys
from typing import Any

#: The variable that turns quick mode on.
ENV_VAR = "HIGHWAY_LC_QUICK"
#: Upper bounds of quick mode, by argument name.
CAPS: dict[str, int] = {
    "timesteps": 512,
    "episodes": 2,
    "num_samples": 1,  # Ray Tune trials
    "max_seconds": 5,  # seconds of simulated time in a GIF
    "n_envs": 2,
    "n_steps": 128,  # PPO steps per env per update (example scripts)
    "thresholds": 2,  # thresholds of a baseline sweep
}
#: Training-config values quick mode sets unless the command sets them itself (``--set KEY=VALUE``).
TRAIN_SETS: dict[str, int] = {"n_steps": 128, "batch_size": 64, "eval_freq": 256, "eval_episodes": 1}
#: Scenario defaults quick mode lowers; a key that a config or ``--set`` gives keeps its value. An episode of 20 s
#: instead of 100 (truncated): the ego starts its change in the first seconds but seldom reaches the exit.
ENV_DEFAULTS: dict[str, float] = {"duration": 20.0}


def enabled() -> bool:
    """Whether ``HIGHWAY_LC_QUICK`` asks for quick mode."""
    return os.environ.get(ENV_VAR, "") not in ("", "0")


def env_defaults() -> dict[str, float]:
    """The scenario defaults quick mode sets (:data:`ENV_DEFAULTS`), or ``{}`` when it is off."""
    return dict(ENV_DEFAULTS) if enabled() else {}


def cap(name: str, value: Any, changes: list[str] | None = None) -> Any:
    """``value`` capped to quick mode's bound for ``name`` (``None``: the bound); unchanged outside quick mode.

    :param name: a key of :data:`CAPS`
    :param value: the number the user asked for, or ``None`` for the command's default
    :param changes: where to note the change (said by the caller); ``None``: say it here, in one line
    """
    if not enabled():
        return value
    bound = CAPS[name]
    if value is not None and value <= bound:
        return value
    change = f"{name} {'default' if value is None else value} -> {bound}"
    if changes is None:
        _say([change])
    else:
        changes.append(change)
    return bound


def apply(args: Any) -> Any:
    """Cap the sizes of parsed ``highway-lc`` arguments in place (quick mode only); return ``args``.

    :param args: an ``argparse.Namespace`` of ``highway-lc``
    """
    if not enabled():
        return args
    changes: list[str] = []
    for name in ("timesteps", "episodes", "num_samples", "max_seconds"):
        # train's --timesteps defaults to the config's total (None): capped too
        if getattr(args, name, None) is not None or (name == "timesteps" and hasattr(args, name)):
            setattr(args, name, cap(name, getattr(args, name), changes))
    if len(getattr(args, "thresholds", None) or []) > CAPS["thresholds"]:
        changes.append(f"thresholds {len(args.thresholds)} -> {CAPS['thresholds']}")
        args.thresholds = list(args.thresholds)[: CAPS["thresholds"]]
    if getattr(args, "command", None) == "train":
        args.n_envs = cap("n_envs", args.n_envs, changes)
        args.set = _with_train_sets(args.set or [], changes)
    changes.extend(f"env {key} default -> {value:g}" for key, value in ENV_DEFAULTS.items())
    _say(changes)
    return args


def cap_spec(spec: Any, levels: list[str] | None = None) -> Any:
    """Shrink an experiment spec (:class:`~highway_lc.experiments.campaigns.spec.Spec`) in place (quick mode only).

    One level (the first), one seed a group, one threshold a rule, ``timesteps`` and every evaluation's
    episodes capped: each level repeats the whole pipeline, and one runs every stage of it.

    :param spec: the spec, changed in place
    :param levels: the levels the command runs (``--levels``): those are kept instead of the first
    """
    if not enabled():
        return spec
    changes: list[str] = []
    if not levels and len(spec.levels) > 1:
        changes.append(f"levels {len(spec.levels)} -> 1")
        spec.levels = dict(list(spec.levels.items())[:1])
    spec.timesteps = cap("timesteps", spec.timesteps, changes)
    spec.n_envs = cap("n_envs", spec.n_envs, changes)
    for group in spec.groups.values():
        group["seeds"] = list(group["seeds"])[:1]
    for evaluation in (spec.validation, spec.test, *spec.reference):
        evaluation.episodes = cap("episodes", evaluation.episodes, changes)
    spec.tuning["episodes"] = cap("episodes", spec.tuning["episodes"], changes)
    for rule in ("ttc", "gap"):
        spec.tuning[rule] = list(spec.tuning[rule])[:1]
    spec.train_set = _with_train_sets(spec.train_set, changes)
    spec.bootstrap_reps = min(spec.bootstrap_reps, 200)
    _say([*changes, "one seed a group, one threshold a rule"])
    return spec


def _with_train_sets(sets: list[str], changes: list[str]) -> list[str]:
    """``sets`` (``KEY=VALUE`` items) with :data:`TRAIN_SETS` for the keys they do not set."""
    given = {item.split("=", 1)[0] for item in sets}
    added = [f"{k}={v}" for k, v in TRAIN_SETS.items() if k not in given]
    if added:
        changes.append("--set " + " ".join(added))
    return [*sets, *added]


def _say(changes: list[str]) -> None:
    if changes:
        print(f"highway-lc: quick mode ({ENV_VAR}): " + ", ".join(changes), file=sys.stderr)

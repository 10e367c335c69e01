"""An experiment's YAML spec: :func:`load_spec` checks every key into a :class:`Spec`; a bad one is an
:class:`ExperimentError` naming it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from highway_lc.experiments.seeds import FINAL_EVAL_SEED, TUNING_SEED, VALIDATION_SEED

#: The rule-based baselines tuned per level (``sweep-baseline`` names).
RULES = ("ttc", "gap")
#: Reference evaluations of each backend: (file stem, policy, shield at test); ``RULE`` takes its tuned threshold.
REFERENCE_POLICIES = (
    ("safe_ppo_shield", "safe_ppo.zip", True),
    ("safe_ppo", "safe_ppo.zip", False),
    ("ttc", "ttc", False),
    ("gap", "gap", False),
)


class ExperimentError(ValueError):
    """A bad spec or a failed step: one line naming the key or the step (and its log)."""


@dataclass
class Evaluation:
    """Episodes of one kind of evaluation: backend, count, first seed."""

    backend: str
    episodes: int
    seed: int


@dataclass
class Spec:
    """An experiment (:func:`load_spec` checks every key; defaults are the small version's)."""

    levels: dict[str, str]
    groups: dict[str, dict]  # {name: {"shield": bool, "seeds": [int], optionally init_from, shield_penalty, train_set}}
    train_config: str = "configs/ppo_paper.yaml"
    train_backend: str = "highway-env"
    timesteps: int = 2048
    n_envs: int | None = None
    shield_penalty: float = -1.0  # R_p of the shielded groups (a lever: issue 17)
    train_set: list[str] = field(default_factory=list)
    shipped_group: str = "shield"
    tuning: dict = field(
        default_factory=lambda: {
            "backend": "highway-env",
            "episodes": 20,
            "seed": TUNING_SEED,
            "ttc": [2.0],
            "gap": [5.0],
        }
    )
    validation: Evaluation = field(default_factory=lambda: Evaluation("highway-env", 10, VALIDATION_SEED))
    test: Evaluation = field(default_factory=lambda: Evaluation("highway-env", 20, FINAL_EVAL_SEED))
    reference: list[Evaluation] = field(default_factory=lambda: [Evaluation("highway-env", 20, FINAL_EVAL_SEED)])
    jobs: int = 1
    train_jobs: int = 1  # trainings run side by side (a curriculum stage waits for the run it starts from)
    bootstrap_reps: int = 10_000


_KEYS = {
    "levels",
    "groups",
    "train_config",
    "train_backend",
    "timesteps",
    "n_envs",
    "shield_penalty",
    "train_set",
    "shipped_group",
    "tuning",
    "validation",
    "test",
    "reference",
    "jobs",
    "train_jobs",
    "bootstrap_reps",
}


def checked_int(value: Any, what: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ExperimentError(f"{what} must be an integer in [{low:,}, {high:,}], got {value!r}")
    return value


def _evaluation(data: Any, what: str) -> Evaluation:
    from highway_lc.envs.registration import BACKEND_IDS

    if not isinstance(data, dict) or set(data) != {"backend", "episodes", "seed"}:
        raise ExperimentError(f"{what} must be a mapping with exactly backend, episodes and seed, got {data!r}")
    if data["backend"] not in BACKEND_IDS:
        raise ExperimentError(
            f"{what}.backend {data['backend']!r} is not a backend of this version (choose {', '.join(BACKEND_IDS)})"
        )
    return Evaluation(
        data["backend"],
        checked_int(data["episodes"], f"{what}.episodes", 1, 10**6),
        checked_int(data["seed"], f"{what}.seed", 0, 2**62),
    )


#: Keys of a training group: ``shield`` and ``seeds`` always; the rest make it a curriculum stage.
GROUP_KEYS = {"shield", "seeds", "init_from", "shield_penalty", "train_set"}
#: ``init_from``'s name of the shipped model (``train --init-model pretrained``).
PRETRAINED = "pretrained"


def _group(name: Any, group: Any, earlier: dict[str, dict], path: str | Path) -> dict:
    """One training group of a spec, checked: ``{shield, seeds}`` and optionally ``init_from`` (an earlier
    group: run seed S starts from that group's seed-S final model; or ``pretrained``: every run starts from
    the shipped model), its own ``shield_penalty`` and ``train_set`` items (after the spec's)."""
    if not isinstance(name, str) or not name.isidentifier() or name == PRETRAINED:
        raise ExperimentError(
            f"{path}: group name {name!r} must be a word (letters, digits, _) other than {PRETRAINED!r} "
            "(init_from's name of the shipped model)"
        )
    if (
        not isinstance(group, dict)
        or not {"shield", "seeds"} <= set(group) <= GROUP_KEYS
        or not isinstance(group["shield"], bool)
    ):
        raise ExperimentError(
            f"{path}: group {name} must be {{shield: true|false, seeds: [...]}} with optionally "
            f"init_from, shield_penalty and train_set, got {group!r}"
        )
    seeds = group["seeds"]
    if not isinstance(seeds, list) or not seeds or len(set(seeds)) != len(seeds):
        raise ExperimentError(f"{path}: group {name}: seeds must be a non-empty list of distinct run seeds")
    run_seeds = [checked_int(s, f"group {name} seed", 0, 999) for s in seeds]
    checked: dict[str, Any] = {"shield": group["shield"], "seeds": run_seeds}
    if "init_from" in group:
        source = group["init_from"]
        if source not in earlier and source != PRETRAINED:
            raise ExperimentError(
                f"{path}: group {name}: init_from {source!r} must name a group listed before it "
                f"({', '.join(earlier) or 'none'}) or be {PRETRAINED!r}"
            )
        missing = sorted(set(run_seeds) - set(earlier[source]["seeds"])) if source != PRETRAINED else []
        if missing:
            raise ExperimentError(f"{path}: group {name}: init_from {source} has no run of seed {missing[0]}")
        checked["init_from"] = source
    if "shield_penalty" in group:
        checked["shield_penalty"] = _shield_penalty(group["shield_penalty"], f"{path}: group {name}: shield_penalty")
    if "train_set" in group:
        checked["train_set"] = _train_set(group["train_set"], f"{path}: group {name}: train_set")
    return checked


def _shield_penalty(value: Any, what: str) -> float:
    """R_p of a spec, checked as ``train`` checks its ``shield_penalty`` key (the message names ``what``)."""
    from highway_lc.experiments.evaluation.rollouts import check_shield_penalty

    try:
        return check_shield_penalty(value)
    except ValueError:
        raise ExperimentError(f"{what} (R_p) must be a number in [-1e6, 0], got {value!r}") from None


def _train_set(value: Any, what: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(s, str) and "=" in s for s in value):
        raise ExperimentError(f"{what} must be a list of KEY=VALUE strings")
    return list(value)


def load_spec(path: str | Path) -> Spec:
    """The experiment spec in a YAML file (``configs/experiments/NAME.yaml`` names a shipped one).

    :raises ExperimentError: a missing file, an unknown key, a bad value (one line naming it)
    """
    from highway_lc.config import read_yaml_mapping, resolve_config_path
    from highway_lc.envs.registration import BACKEND_IDS

    try:
        data = read_yaml_mapping(path, "experiment spec")
    except ValueError as error:
        raise ExperimentError(str(error)) from None
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ExperimentError(f"{path}: unknown key {unknown[0]!r} (known: {', '.join(sorted(_KEYS))})")
    for key in ("levels", "groups"):
        if not isinstance(data.get(key), dict) or not data[key]:
            raise ExperimentError(f"{path}: {key} must be a non-empty mapping")
    spec = Spec(levels={}, groups={})
    for name, config in data["levels"].items():
        if not isinstance(name, str) or not name.isidentifier():
            raise ExperimentError(f"{path}: level name {name!r} must be a word (letters, digits, _)")
        if not resolve_config_path(config).is_file():
            raise ExperimentError(f"{path}: level {name}: config file not found: {config}")
        spec.levels[name] = str(config)
    for name, group in data["groups"].items():
        spec.groups[name] = _group(name, group, spec.groups, path)
    if "train_config" in data:
        if not resolve_config_path(data["train_config"]).is_file():
            raise ExperimentError(f"{path}: train_config file not found: {data['train_config']}")
        spec.train_config = str(data["train_config"])
    if "train_backend" in data:
        if data["train_backend"] not in BACKEND_IDS:
            raise ExperimentError(
                f"{path}: train_backend {data['train_backend']!r} is not a backend of this version (choose "
                f"{', '.join(BACKEND_IDS)})"
            )
        spec.train_backend = data["train_backend"]
    if "timesteps" in data:
        spec.timesteps = checked_int(data["timesteps"], "timesteps", 1, 10**10)
    if data.get("n_envs") is not None:
        spec.n_envs = checked_int(data["n_envs"], "n_envs", 1, 100)
    if "shield_penalty" in data:
        spec.shield_penalty = _shield_penalty(data["shield_penalty"], f"{path}: shield_penalty")
    if "train_set" in data:
        spec.train_set = _train_set(data["train_set"], f"{path}: train_set")
    spec.shipped_group = data.get("shipped_group", spec.shipped_group)
    if spec.shipped_group not in spec.groups:
        raise ExperimentError(f"{path}: shipped_group {spec.shipped_group!r} is not one of the groups")
    if "tuning" in data:
        tuning = data["tuning"]
        if not isinstance(tuning, dict) or not {"episodes", "seed", *RULES} <= set(tuning) <= {
            "backend",
            "episodes",
            "seed",
            *RULES,
        }:
            raise ExperimentError(
                f"{path}: tuning must have exactly episodes, seed, ttc and gap (threshold lists), and optionally "
                "backend"
            )
        backend = tuning.get("backend", "highway-env")
        if backend not in BACKEND_IDS:
            raise ExperimentError(
                f"{path}: tuning.backend {backend!r} is not a backend of this version (choose {', '.join(BACKEND_IDS)})"
            )
        for rule in RULES:
            values = tuning[rule]
            if (
                not isinstance(values, list)
                or not values
                or not all(isinstance(v, (int, float)) and v > 0 for v in values)
            ):
                raise ExperimentError(f"{path}: tuning.{rule} must be a non-empty list of thresholds > 0")
        spec.tuning = {
            "backend": backend,
            "episodes": checked_int(tuning["episodes"], "tuning.episodes", 1, 10**6),
            "seed": checked_int(tuning["seed"], "tuning.seed", 0, 2**62),
            **{rule: [float(v) for v in tuning[rule]] for rule in RULES},
        }
    for key in ("validation", "test"):
        if key in data:
            setattr(spec, key, _evaluation(data[key], key))
    if "reference" in data:
        if not isinstance(data["reference"], list) or not data["reference"]:
            raise ExperimentError(f"{path}: reference must be a non-empty list of evaluations")
        spec.reference = [_evaluation(item, f"reference[{i}]") for i, item in enumerate(data["reference"])]
        backends = [r.backend for r in spec.reference]
        if len(set(backends)) != len(backends):
            raise ExperimentError(f"{path}: reference lists a backend twice")
    if "jobs" in data:
        spec.jobs = checked_int(data["jobs"], "jobs", 0, 256)
    if "train_jobs" in data:
        spec.train_jobs = checked_int(data["train_jobs"], "train_jobs", 1, 64)
    if "bootstrap_reps" in data:
        spec.bootstrap_reps = checked_int(data["bootstrap_reps"], "bootstrap_reps", 100, 10**6)
    if spec.validation.seed < FINAL_EVAL_SEED <= spec.validation.seed + spec.validation.episodes - 1:
        raise ExperimentError(f"{path}: validation seeds reach the final-evaluation seeds ({FINAL_EVAL_SEED:,}+)")
    return spec

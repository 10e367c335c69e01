"""The whole multi-seed experiment of issue 17 as one resumable command, ``highway-lc experiment``.

A YAML spec (``highway_lc/configs/experiments/``: ``paper.yaml`` for the paper-scale run, ``small.yaml``
for tiny budgets) names the levels (scenario configs), the training groups (with / without the shield, their
seeds), the budget and the evaluations. For each level, in ``OUT/LEVEL/``:

1. ``tuning/``: ``sweep-baseline ttc`` and ``gap`` on the tuning seeds; the best thresholds are the tuned rules;
2. ``runs/GROUP_seedS/``: ``highway-lc train`` per group and seed (skipped when finished, ``--resume``
   when interrupted, ``--overwrite`` when killed before its first checkpoint);
3. ``validation/`` and ``test/``: ``evaluate`` of every final model on the validation seeds and the test seeds
   (a shielded group's models on the test seeds also without the shield at test);
4. ``chosen.json`` and ``safe_ppo.zip``: the shipped group's run with the best validation score
   (success minus collision rate, then return), not the best test score;
5. ``reference/BACKEND/``: the chosen model with and without the shield at test and the tuned rules, on
   the same test seeds of each reference backend;
6. the reports: ``table2_BACKEND.md`` (Table II), ``actions_BACKEND.md`` (the actions taken and the aborts
   started by the policy and by the shield), ``paired_BACKEND.md`` (Safe PPO minus each tuned rule, paired by seed), ``across_seeds.md`` (IQM over the runs' test scores) and ``curves/`` (Figs. 5, 6 over seeds);

and ``OUT/summary.md`` with every level's tables. Every step is a ``highway-lc`` command run in a
subprocess, in ``OUT/LEVEL`` (so labels are short relative paths), logged to ``OUT/LEVEL/logs/`` and
appended to ``OUT/commands.sh``; a step whose outputs are complete (the same episodes, env config and, by its
recorded SHA-256, model) is skipped, so
rerunning the command after an interruption continues where it stopped.
"""

from __future__ import annotations

import json
import logging
import os
import shlex
import shutil
import subprocess
import sys
import threading
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from highway_lc.experiments.seeds import FINAL_EVAL_SEED, TUNING_SEED, VALIDATION_SEED
from highway_lc.outputs import file_sha256

logger = logging.getLogger(__name__)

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


# ------------------------------------------------------------------------------------------------ spec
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


def _int(value: Any, what: str, low: int, high: int) -> int:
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
        _int(data["episodes"], f"{what}.episodes", 1, 10**6),
        _int(data["seed"], f"{what}.seed", 0, 2**62),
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
    run_seeds = [_int(s, f"group {name} seed", 0, 999) for s in seeds]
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
    from highway_lc.experiments.rollouts import check_shield_penalty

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
                f"{path}: train_backend {data['train_backend']!r} is not a backend of this version (choose {', '.join(BACKEND_IDS)})"
            )
        spec.train_backend = data["train_backend"]
    if "timesteps" in data:
        spec.timesteps = _int(data["timesteps"], "timesteps", 1, 10**10)
    if data.get("n_envs") is not None:
        spec.n_envs = _int(data["n_envs"], "n_envs", 1, 100)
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
                f"{path}: tuning must have exactly episodes, seed, ttc and gap (threshold lists), and optionally backend"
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
            "episodes": _int(tuning["episodes"], "tuning.episodes", 1, 10**6),
            "seed": _int(tuning["seed"], "tuning.seed", 0, 2**62),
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
        spec.jobs = _int(data["jobs"], "jobs", 0, 256)
    if "train_jobs" in data:
        spec.train_jobs = _int(data["train_jobs"], "train_jobs", 1, 64)
    if "bootstrap_reps" in data:
        spec.bootstrap_reps = _int(data["bootstrap_reps"], "bootstrap_reps", 100, 10**6)
    if spec.validation.seed < FINAL_EVAL_SEED <= spec.validation.seed + spec.validation.episodes - 1:
        raise ExperimentError(f"{path}: validation seeds reach the final-evaluation seeds ({FINAL_EVAL_SEED:,}+)")
    return spec


# ------------------------------------------------------------------------------------------------ steps
#: Runs one ``highway-lc`` command: ``(argv, cwd, log file, extra environment variables) -> exit code``.
Executor = Callable[[list[str], Path, Path, dict[str, str]], int]


def subprocess_executor(argv: list[str], cwd: Path, log: Path, env: dict[str, str] | None = None) -> int:
    """``python -m highway_lc.cli ARGV`` in ``cwd``, stdout and stderr into ``log``, ``env`` added to ours."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as file:
        return subprocess.run(
            [sys.executable, "-m", "highway_lc.cli", *argv],
            cwd=cwd,
            stdout=file,
            stderr=subprocess.STDOUT,
            env={**os.environ, **env} if env else None,
        ).returncode


def train_job_threads(train_jobs: int, cores: int | None = None) -> dict[str, str]:
    """The environment of one of ``train_jobs`` trainings run side by side: Numba's threads (the batched
    backend's) shared out so that the runs do not oversubscribe the cores; a user's own setting wins."""
    if train_jobs <= 1 or "NUMBA_NUM_THREADS" in os.environ:
        return {}
    return {"NUMBA_NUM_THREADS": str(max(1, (cores or os.cpu_count() or 1) // train_jobs))}


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _newer(path: Path, *inputs: Path) -> bool:
    """``path`` exists and was written after every existing input."""
    if not path.is_file():
        return False
    mtime = path.stat().st_mtime
    return all(not i.exists() or i.stat().st_mtime <= mtime for i in inputs)


def _same_model(data: dict, path: Path, model: Path | None) -> bool:
    """The evaluation in ``path`` (``data``) is of the current bytes of ``model``: by the digest it records,
    or, for a file saved before the digest was recorded, by being newer than the model (a retrained model
    invalidates it). A copy of an experiment (a fresh clone, ``cp``) keeps its evaluations either way."""
    if model is None:
        return True
    digest = data.get("policy_sha256")
    if digest is not None:
        return model.is_file() and file_sha256(model) == digest
    return _newer(path, model)


def evaluation_complete(
    path: Path, evaluation: Evaluation, policy_label: str, config: dict, model: Path | None = None
) -> bool:
    """A saved ``evaluate --json`` of exactly these episodes, policy and env config, not interrupted, of the
    current ``model`` (see :func:`_same_model`)."""
    data = _read_json(path)
    return (
        isinstance(data, dict)
        and not data.get("interrupted")
        and data.get("policy") == policy_label
        and data.get("config") == config
        and data.get("episodes") == evaluation.episodes
        and data.get("seed") == evaluation.seed
        and data.get("backend", "highway-env") == evaluation.backend
        and _same_model(data, path, model)
    )


def sweep_complete(path: Path, tuning: dict, rule: str, config: dict) -> bool:
    """A saved ``sweep-baseline --json`` of these thresholds, episodes and env config."""
    data = _read_json(path)
    return (
        isinstance(data, dict)
        and data.get("policy") == rule
        and data.get("config") == config
        and data.get("episodes") == tuning["episodes"]
        and data.get("seed") == tuning["seed"]
        and data.get("backend", "highway-env") == tuning["backend"]  # sweeps saved before --backend: highway-env
        and sorted(float(t) for t in data.get("thresholds", {})) == sorted(tuning[rule])
    )


def _jobs_option(jobs: int, backend: str) -> list[str]:
    """``--jobs`` of an evaluation step: none on the batched backend (one process, which refuses --jobs other than 1)."""
    return ["--jobs", str(jobs)] if backend != "batched" else []


def train_action(run_dir: Path, timesteps: int, source: Path | None = None) -> str:
    """What a training step does with its run directory.

    :param source: the model a curriculum stage starts from (its ``--init-model``)
    :return: ``skip`` (finished with at least ``timesteps``), ``resume`` (a checkpoint to continue, also
        a finished run given more timesteps), ``overwrite`` (outputs but no checkpoint: killed before the
        first one; or a stage that started from other bytes than ``source`` has now, e.g. a retrained
        stage 1) or ``fresh``
    """
    from highway_lc.experiments.training.run_files import INIT_MODEL_FILE, checkpoint_exists, existing_outputs

    started_from = _read_json(run_dir / INIT_MODEL_FILE)
    if source is not None and source.is_file() and isinstance(started_from, dict):
        if started_from.get("sha256") != file_sha256(source):
            return "overwrite"
    metrics = _read_json(run_dir / "metrics.json")
    if isinstance(metrics, dict) and metrics.get("finished") and metrics.get("timesteps", 0) >= timesteps:
        if (run_dir / "final_model.zip").is_file():
            return "skip"
    if checkpoint_exists(run_dir):
        return "resume"
    return "overwrite" if existing_outputs(run_dir) else "fresh"


def check_trained_settings(run_dir: Path, sets: list[str], shield: bool, what: str) -> None:
    """Refuse to reuse a run (skip or resume it) that was trained with other settings than its step's.

    Compared with the run's ``config.yaml``: the shield, and every key the step's ``--set`` items give
    (``shield_penalty``, ``env.KEY`` and the level's ``env={...}``); other keys are not compared. A run
    without a readable ``config.yaml`` is not checked (``train`` itself checks what a resume may change).

    :param sets: the step's ``--set`` items
    :param what: the step, for the message
    :raises ExperimentError: a setting differs (the message names it): a level file or a spec changed after
        the run trained; retraining it would discard it, so that is left to the user
    """
    from highway_lc.config import read_yaml_mapping
    from highway_lc.experiments.training.train_config import parse_override

    try:
        trained = read_yaml_mapping(run_dir / "config.yaml", "run config")
    except ValueError:
        return
    expected: dict[str, Any] = {"shield": shield}
    expected_env: dict[str, Any] = {}
    for item in sets:
        override = parse_override(item)
        expected_env.update(override.pop("env", None) or {})
        expected.update(override)
    trained_env = trained.get("env") or {}
    for key, value, recorded in [
        *((k, v, trained.get(k)) for k, v in expected.items()),
        *((f"env.{k}", v, trained_env.get(k)) for k, v in expected_env.items()),
    ]:
        if recorded != value:
            raise ExperimentError(
                f"{what}: {run_dir} was trained with {key} = {recorded!r}, the spec now gives {value!r} "
                "(a changed level or spec): move that run directory away, or use another --out, to train it again"
            )


def _flat_env(config_path: Path) -> dict:
    from highway_lc.cli import CliError, load_env_config

    try:
        return load_env_config(str(config_path))
    except CliError as error:
        raise ExperimentError(str(error)) from None


def validation_score(metrics: dict) -> tuple[float, float]:
    """How the shipped model is chosen: success minus collision rate, then the average return."""
    return metrics["success_rate"] - metrics["collision_rate"], metrics["average_return"]


class Experiment:
    """One experiment run into ``out`` (see the module's docstring).

    :param spec: the experiment
    :param out: its output directory
    :param executor: runs a ``highway-lc`` command (default :func:`subprocess_executor`; tests pass a fake)
    """

    def __init__(self, spec: Spec, out: str | Path, executor: Executor | None = None):
        from highway_lc.config import resolve_config_path

        self.spec, self.out = spec, Path(out).resolve()
        self.execute = executor or subprocess_executor
        self.train_config = resolve_config_path(spec.train_config).resolve()
        self.level_configs = {name: resolve_config_path(p).resolve() for name, p in spec.levels.items()}
        self.log: list[dict] = []  # one row per step: level, name, action, command
        self._lock = threading.Lock()

    # --- helpers
    def _step(
        self, level: str, name: str, argv: list[str], done: bool, action: str = "run", env: dict | None = None
    ) -> None:
        """Run one command in ``OUT/LEVEL`` unless ``done``; a failure raises :class:`ExperimentError`.

        Safe to call from several threads (the trainings run side by side with ``train_jobs``)."""
        cwd = self.out / level
        cwd.mkdir(parents=True, exist_ok=True)
        command = "highway-lc " + shlex.join(argv)
        with self._lock:
            self.log.append({"level": level, "step": name, "action": "skip" if done else action, "command": command})
            if done:
                logger.info(f"[{level}] {name}: done, skipped")
                return
            with open(self.out / "commands.sh", "a") as file:
                file.write(f"(cd {shlex.quote(str(cwd))} && {command})\n")
        log = cwd / "logs" / f"{name.replace(' ', '_').replace('/', '_')}.log"
        logger.info(f"[{level}] {name}: {action}: {command}")
        code = self.execute(argv, cwd, log, env or {})
        if code != 0:
            raise ExperimentError(f"[{level}] {name} failed (exit code {code}): see {log}")

    def _evaluate(
        self,
        level: str,
        name: str,
        policy: str,
        shield: bool,
        evaluation: Evaluation,
        json_file: str,
        threshold: float | None = None,
        model: Path | None = None,
    ) -> Path:
        from highway_lc.policies.loading import policy_label

        path = self.out / level / json_file
        label = policy_label(policy, threshold, shield)
        argv = ["evaluate", "--policy", policy, "--config", str(self.level_configs[level])]
        argv += ["--threshold", f"{threshold:g}"] if threshold is not None else []
        argv += ["--shield"] if shield else []
        argv += [
            "--episodes",
            str(evaluation.episodes),
            "--seed",
            str(evaluation.seed),
            "--backend",
            evaluation.backend,
        ]
        argv += _jobs_option(self.spec.jobs, evaluation.backend)
        argv += ["--no-progress", "--json", json_file]
        done = evaluation_complete(path, evaluation, label, self.env_config(level, evaluation.backend), model)
        self._step(level, name, argv, done)
        return path

    def env_config(self, level: str, backend: str) -> dict:
        """The level's env config as ``evaluate`` / ``sweep-baseline`` on ``backend`` record it in their JSON."""
        from highway_lc.config import validate_overrides

        try:
            return validate_overrides(_flat_env(self.level_configs[level]), backend)
        except ValueError as error:
            raise ExperimentError(f"[{level}] {self.level_configs[level]}: {error}") from None

    def run_dirs(self, level: str) -> dict[str, dict[int, Path]]:
        """``{group: {seed: run directory}}`` of a level."""
        return {
            group: {seed: self.out / level / "runs" / f"{group}_seed{seed}" for seed in g["seeds"]}
            for group, g in self.spec.groups.items()
        }

    # --- the stages of one level
    def tune(self, level: str) -> dict[str, float]:
        """The tuned thresholds of the rules (``sweep-baseline`` on the tuning seeds)."""
        tuning, best = self.spec.tuning, {}
        for rule in RULES:
            path = self.out / level / "tuning" / f"{rule}.json"
            argv = ["sweep-baseline", rule, "--thresholds", *(f"{t:g}" for t in tuning[rule])]
            argv += ["--config", str(self.level_configs[level]), "--episodes", str(tuning["episodes"])]
            argv += ["--seed", str(tuning["seed"]), "--backend", tuning["backend"], "--no-progress"]
            argv += _jobs_option(self.spec.jobs, tuning["backend"])
            argv += ["--json", str(path.relative_to(self.out / level))]
            done = sweep_complete(path, tuning, rule, self.env_config(level, tuning["backend"]))
            self._step(level, f"tune {rule}", argv, done)
            data = _read_json(path)
            if not isinstance(data, dict) or "best_threshold" not in data:
                raise ExperimentError(f"[{level}] tune {rule}: {path} holds no best_threshold")
            best[rule] = float(data["best_threshold"])
        return best

    def train(self, level: str) -> None:
        """Every group's runs: ``highway-lc train`` (skipped, resumed or started afresh, see :func:`train_action`)."""
        spec = self.spec
        # The level's env keys in one override: validated together (one at a time, 300 m to the exit
        # with the default on-ramp at 250 m would be refused before the ramp's own key arrives).
        level_env = _flat_env(self.level_configs[level])
        env_sets = [f"env={json.dumps(level_env)}"] if level_env else []
        steps: list[tuple[str, list[str], str, str | None]] = []  # (name, argv, action, the step it waits for)
        run_dirs = self.run_dirs(level)
        for group, runs in run_dirs.items():
            g = spec.groups[group]
            for seed, run_dir in runs.items():
                source = self._init_source(g, run_dirs, seed)
                action = train_action(run_dir, spec.timesteps, source)
                argv = [
                    "train",
                    "--config",
                    str(self.train_config),
                    "--out",
                    str(run_dir.relative_to(self.out / level)),
                ]
                argv += ["--seed", str(seed), "--timesteps", str(spec.timesteps), "--backend", spec.train_backend]
                argv += ["--n-envs", str(spec.n_envs)] if spec.n_envs else []
                argv += [] if g["shield"] else ["--no-shield"]
                if g.get("init_from") == PRETRAINED:
                    argv += ["--init-model", PRETRAINED]
                elif source is not None:  # a curriculum stage: seed S continues the earlier group's seed-S model
                    argv += ["--init-model", str(source.relative_to(self.out / level))]
                penalty = g.get("shield_penalty", spec.shield_penalty)
                sets = [f"shield_penalty={penalty}", *spec.train_set, *g.get("train_set", []), *env_sets]
                for item in sets:
                    argv += ["--set", item]
                if action in ("skip", "resume"):
                    check_trained_settings(run_dir, sets, g["shield"], f"[{level}] train {group} seed {seed}")
                argv += ["--no-progress"]
                argv += {"resume": ["--resume"], "overwrite": ["--overwrite"]}.get(action, [])
                source_group = g.get("init_from")
                after = f"train {source_group} seed {seed}" if source_group not in (None, PRETRAINED) else None
                steps.append((f"train {group} seed {seed}", argv, action, after))
        self._run_side_by_side(level, steps, spec.train_jobs)

    @staticmethod
    def _init_source(group: dict, run_dirs: dict[str, dict[int, Path]], seed: int) -> Path | None:
        """The model a run of ``group`` starts from: the shipped one, an earlier group's, or None (from scratch)."""
        from highway_lc.policies.loading import PRETRAINED_MODEL

        source = group.get("init_from")
        if source is None:
            return None
        return PRETRAINED_MODEL if source == PRETRAINED else run_dirs[source][seed] / "final_model.zip"

    def _run_side_by_side(self, level: str, steps: list[tuple[str, list[str], str, str | None]], jobs: int) -> None:
        """Run ``steps`` (name, argv, action, the step it waits for) in order, up to ``jobs`` at a time.

        A step starts once the step it waits for has finished; after a failure no new step starts, the
        running ones finish, and the first failure is raised."""
        env = train_job_threads(jobs)
        pending, failure = list(steps), None
        running: dict[Future, str] = {}
        finished = {name for name, _, action, _ in steps if action == "skip"}
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            while pending or running:
                ready = [s for s in pending if s[3] is None or s[3] in finished] if failure is None else []
                for step in ready[: jobs - len(running)]:
                    pending.remove(step)
                    name, argv, action, _ = step
                    future: Future = pool.submit(self._step, level, name, argv, action == "skip", action, env)
                    running[future] = name
                if not running:
                    if (
                        failure is None and pending
                    ):  # cannot happen for a checked spec: init_from names an earlier group
                        raise ExperimentError(f"[{level}] {pending[0][0]} waits for a step that never runs")
                    break
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    name = running.pop(future)
                    if future.exception() is not None:
                        failure = failure or future.exception()
                    else:
                        finished.add(name)
        if failure is not None:
            raise failure

    def evaluate_runs(self, level: str) -> dict[str, dict[str, dict[int, dict]]]:
        """Validation and test evaluations of every final model: ``{"validation"|"test": {group: {seed: metrics}}}``.

        The test evaluations of a shielded group are also run without the shield at test, as the group
        ``GROUP_no_shield_at_test``: the across-seeds table then shows what the policies do by themselves.
        """
        out: dict = {"validation": {}, "test": {}}
        for group, runs in self.run_dirs(level).items():
            shield = self.spec.groups[group]["shield"]
            # (kind, key in out[kind], shield at test, file suffix, step name suffix)
            passes = [("validation", group, shield, "", ""), ("test", group, shield, "", "")]
            if shield:  # the same final models without the shield at test: what each policy learned by itself
                passes.append(("test", f"{group}_no_shield_at_test", False, "_noshield_at_test", " no shield at test"))
            for kind, key, at_test, suffix, step_suffix in passes:
                out[kind][key] = {}
                for seed, run_dir in runs.items():
                    model = run_dir / "final_model.zip"
                    rel = str(model.relative_to(self.out / level))
                    path = self._evaluate(
                        level, f"{kind} {group} seed {seed}{step_suffix}", rel, at_test, getattr(self.spec, kind),
                        f"{kind}/{group}_seed{seed}{suffix}.json", model=model,
                    )  # fmt: skip
                    out[kind][key][seed] = _read_json(path)
        return out

    def choose(self, level: str, validation: dict[str, dict[int, dict]]) -> dict:
        """The shipped model: the shipped group's run with the best validation score, copied to ``safe_ppo.zip``."""
        group = self.spec.shipped_group
        scores = {seed: validation_score(m) for seed, m in validation[group].items()}
        seed = max(scores, key=lambda s: (*scores[s], -s))  # ties: the smaller seed
        source = self.run_dirs(level)[group][seed] / "final_model.zip"
        target = self.out / level / "safe_ppo.zip"
        if not target.is_file() or target.read_bytes() != source.read_bytes():
            shutil.copyfile(source, target)  # a new choice: the reference evaluations below are then stale
        chosen = {
            "group": group,
            "seed": seed,
            "model": str(source.relative_to(self.out / level)),
            "rule": "highest validation success rate minus collision rate, then average return, then smaller seed",
            "validation": {
                str(s): {k: m[k] for k in ("success_rate", "collision_rate", "average_return")}
                for s, m in validation[group].items()
            },
        }
        (self.out / level / "chosen.json").write_text(json.dumps(chosen, indent=1) + "\n")
        return chosen

    def reference(self, level: str, thresholds: dict[str, float]) -> dict[str, dict[str, Path]]:
        """The chosen model (with and without the shield at test) and the tuned rules on each reference backend."""
        model = self.out / level / "safe_ppo.zip"
        files: dict[str, dict[str, Path]] = {}
        for evaluation in self.spec.reference:
            files[evaluation.backend] = {}
            for stem, policy, shield in REFERENCE_POLICIES:
                threshold = thresholds.get(policy)
                files[evaluation.backend][stem] = self._evaluate(
                    level, f"reference {evaluation.backend} {stem}", policy, shield, evaluation,
                    f"reference/{evaluation.backend}/{stem}.json", threshold, model=model if threshold is None else None,
                )  # fmt: skip
        return files

    def report(self, level: str, runs: dict, chosen: dict, thresholds: dict, files: dict) -> str:
        """The level's tables and curves (files in ``OUT/LEVEL``); returns its Markdown section."""
        from highway_lc.experiments import across_seeds, comparison, paired
        from highway_lc.experiments.reports import action_markdown
        from highway_lc.outputs import json_text, write_outputs

        directory = self.out / level
        section = [f"## Level {level} (`{self.spec.levels[level]}`)", ""]
        section += [
            f"Tuned rules (sweep on {self.spec.tuning['episodes']} {self.spec.tuning['backend']} episodes, "
            f"seeds {self.spec.tuning['seed']}+): "
            + ", ".join(f"{rule} {t:g}" for rule, t in thresholds.items())
            + f". Shipped model: group {chosen['group']}, training seed {chosen['seed']} (best validation score of "
            + ", ".join(
                f"seed {s}: {100 * v['success_rate']:.1f}% / {100 * v['collision_rate']:.1f}% / {v['average_return']:.2f}"
                for s, v in chosen["validation"].items()
            )
            + "; success / collisions / return).",
            "",
        ]
        outputs: dict[Path, str] = {}
        summary: dict = {"thresholds": thresholds, "chosen": chosen, "table2": {}, "paired": {}}
        for backend, stems in files.items():
            results, _, episodes, seed, _ = comparison.saved_evaluations([str(p) for p in stems.values()])
            markdown, table_files = comparison.table_two(results, directory, episodes, seed, backend)
            for path, text in table_files.items():
                outputs[path.with_name(f"{path.stem}_{backend}{path.suffix}")] = text
            rows = []
            for stem in ("safe_ppo_shield", "safe_ppo"):
                policy, others = paired.read_paired_inputs(stems[stem], [stems[rule] for rule in RULES])
                rows += paired.paired_rows(policy, others, self.spec.bootstrap_reps)
            paired_md = paired.paired_markdown(rows)
            outputs[directory / f"paired_{backend}.md"] = paired_md + "\n"
            outputs[directory / f"paired_{backend}.json"] = json_text({"rows": rows})
            summary["table2"][backend], summary["paired"][backend] = results, rows
            section += [
                f"### Table II on {backend} ({episodes} episodes, seeds {seed}..{seed + episodes - 1})",
                "",
                markdown,
                "",
                "Paired by seed (policy minus the tuned rule):",
                "",
                paired_md,
                "",
                f"Actions and aborts (`actions_{backend}.md`: {comparison.ACTIONS_NOTE})",
                "",
                action_markdown(results),
                "",
            ]
        tests = {group: [runs["test"][group][s] for s in sorted(runs["test"][group])] for group in runs["test"]}
        names = {group: [f"seed {s}" for s in sorted(runs["test"][group])] for group in runs["test"]}
        aggregates = across_seeds.aggregate_final_scores(tests, self.spec.bootstrap_reps)
        seeds_md = across_seeds.aggregate_markdown(aggregates, names)
        outputs[directory / "across_seeds.md"] = seeds_md + "\n"
        outputs[directory / "across_seeds.json"] = json_text(aggregates)
        summary["across_seeds"] = aggregates
        metrics = {
            group: [across_seeds.read_run_metrics(d) for _, d in sorted(dirs.items())]
            for group, dirs in self.run_dirs(level).items()
        }
        curves = across_seeds.learning_curves(metrics)
        outputs[directory / "curves" / "curves.json"] = json_text(curves)
        (directory / "curves").mkdir(exist_ok=True)
        write_outputs(outputs, summary)
        across_seeds.plot_curves(curves, directory / "curves")
        test = self.spec.test
        section += [
            f"### Across training seeds: every final model on {test.episodes} test episodes ({test.backend}, seeds {test.seed}+)",
            "",
            seeds_md,
            "",
            f"Learning curves (mean, shaded min..max over the runs): `{level}/curves/rewards.png`, `{level}/curves/training.png`.",
            "",
        ]
        (directory / "summary.json").write_text(json_text(summary))
        return "\n".join(section)

    # --- all of it
    def check_simulators(self) -> None:
        """Every backend the spec uses can run here (e.g. SUMO installed), before hours of training.

        :raises ExperimentError: naming the backend and how to install it
        """
        from highway_lc.envs.registration import env_class_for

        spec = self.spec
        for backend in sorted(
            {spec.train_backend, spec.validation.backend, spec.test.backend, *(r.backend for r in spec.reference)}
        ):
            try:
                env_class_for(backend).check_simulator()
            except (ImportError, ValueError) as error:
                raise ExperimentError(f"the spec uses the {backend} backend, which cannot run here: {error}") from None

    def run(self, levels: list[str] | None = None) -> Path:
        """Every stage of every level (or of ``levels``), then ``OUT/summary.md``; returns its path."""
        unknown = [name for name in levels or [] if name not in self.spec.levels]
        if unknown:
            raise ExperimentError(f"unknown level {unknown[0]!r} (the spec's: {', '.join(self.spec.levels)})")
        self.check_simulators()
        self.out.mkdir(parents=True, exist_ok=True)
        sections = []
        for level in levels or list(self.spec.levels):
            thresholds = self.tune(level)
            self.train(level)
            runs = self.evaluate_runs(level)
            chosen = self.choose(level, runs["validation"])
            files = self.reference(level, thresholds)
            sections.append(self.report(level, runs, chosen, thresholds, files))
        spec = self.spec
        head = [
            "# Experiment summary",
            "",
            f"Training: {spec.timesteps:,} timesteps per run on {spec.train_backend} (`{spec.train_config}`, "
            f"shield penalty R_p = {spec.shield_penalty:g}"
            + (f", {' '.join(spec.train_set)}" if spec.train_set else "")
            + "); groups "
            + ", ".join(f"{g} ({_group_text(v)})" for g, v in spec.groups.items())
            + f". Validation: {spec.validation.episodes} episodes on {spec.validation.backend} (seeds {spec.validation.seed}+).",
            "",
        ]
        summary = self.out / "summary.md"
        summary.write_text("\n".join(head + sections) + "\n")
        (self.out / "steps.json").write_text(json.dumps(self.log, indent=1) + "\n")
        return summary


def _group_text(group: dict) -> str:
    """A group in words, for the summary: shield, seeds and what makes it a curriculum stage."""
    parts = [f"shield {'on' if group['shield'] else 'off'}", f"seeds {group['seeds']}"]
    if group.get("init_from") == PRETRAINED:
        parts.append("each seed started from the shipped model (pretrained)")
    elif "init_from" in group:
        parts.append(f"each seed started from group {group['init_from']}'s model of that seed")
    if "shield_penalty" in group:
        parts.append(f"R_p = {group['shield_penalty']:g}")
    if group.get("train_set"):
        parts.append(" ".join(group["train_set"]))
    return ", ".join(parts)


# ------------------------------------------------------------------------------------------------ CLI
def add_experiment_command(sub) -> None:
    """``highway-lc experiment``: the whole experiment of a spec, resumable."""
    experiment = sub.add_parser(
        "experiment",
        help="the multi-seed experiment of a spec (tune, train, validate, test, tables, curves); rerun to resume",
    )
    experiment.add_argument(
        "--spec",
        required=True,
        help="experiment YAML: configs/experiments/small.yaml (tiny budgets) or configs/experiments/paper.yaml",
    )
    experiment.add_argument("--out", help="output directory (default results/experiment_SPECNAME)")
    experiment.add_argument("--levels", nargs="+", metavar="LEVEL", help="only these levels of the spec (default: all)")
    experiment.add_argument(
        "--train-jobs",
        type=int,
        metavar="N",
        help="trainings run side by side (default: the spec's train_jobs, else 1); Numba's threads are shared out",
    )
    experiment.set_defaults(func=cmd_experiment)


def cmd_experiment(args) -> int:
    """Run (or continue) the experiment of ``--spec``; print where the summary is."""
    from highway_lc.cli import CliError

    try:
        spec = load_spec(args.spec)
        if args.train_jobs is not None:
            spec.train_jobs = _int(args.train_jobs, "--train-jobs", 1, 64)
        out = Path(args.out or f"results/experiment_{Path(args.spec).stem}")
        if out.exists() and not out.is_dir():
            raise ExperimentError(f"--out must be a directory, got the file {out}")
        summary = Experiment(spec, out).run(args.levels)
    except ExperimentError as error:
        raise CliError(str(error)) from None
    print(summary.read_text())
    logger.info(f"summary in {summary}")
    return 0

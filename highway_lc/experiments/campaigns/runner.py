"""The stages of an experiment's level, run as ``highway-lc`` commands: tune the rules, train the groups
side by side, validate and test every final model, choose the shipped one and evaluate the references."""

from __future__ import annotations

import json
import logging
import shlex
import shutil
import threading
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from pathlib import Path

from highway_lc.experiments.campaigns.report import level_report, summary_head
from highway_lc.experiments.campaigns.spec import (
    PRETRAINED,
    REFERENCE_POLICIES,
    RULES,
    Evaluation,
    ExperimentError,
    Spec,
)
from highway_lc.experiments.campaigns.steps import (
    Executor,
    check_trained_settings,
    evaluation_complete,
    jobs_option,
    level_env_config,
    read_json,
    subprocess_executor,
    sweep_complete,
    train_action,
    train_job_threads,
)

logger = logging.getLogger(__name__)


def validation_score(metrics: dict) -> tuple[float, float]:
    """How the shipped model is chosen: success minus collision rate, then the average return."""
    return metrics["success_rate"] - metrics["collision_rate"], metrics["average_return"]


class Experiment:
    """One experiment run into ``out`` (see :mod:`highway_lc.experiments.campaigns`).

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
        argv += jobs_option(self.spec.jobs, evaluation.backend)
        argv += ["--no-progress", "--json", json_file]
        done = evaluation_complete(path, evaluation, label, self.env_config(level, evaluation.backend), model)
        self._step(level, name, argv, done)
        return path

    def env_config(self, level: str, backend: str) -> dict:
        """The level's env config as ``evaluate`` / ``sweep-baseline`` on ``backend`` record it in their JSON."""
        from highway_lc.envs.backend_config import validate_overrides

        try:
            return validate_overrides(level_env_config(self.level_configs[level]), backend)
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
            argv += jobs_option(self.spec.jobs, tuning["backend"])
            argv += ["--json", str(path.relative_to(self.out / level))]
            done = sweep_complete(path, tuning, rule, self.env_config(level, tuning["backend"]))
            self._step(level, f"tune {rule}", argv, done)
            data = read_json(path)
            if not isinstance(data, dict) or "best_threshold" not in data:
                raise ExperimentError(f"[{level}] tune {rule}: {path} holds no best_threshold")
            best[rule] = float(data["best_threshold"])
        return best

    def train(self, level: str) -> None:
        """Every group's runs: ``highway-lc train`` (skipped, resumed or started afresh, see :func:`train_action`)."""
        spec = self.spec
        # The level's env keys in one override: validated together (one at a time, 300 m to the exit
        # with the default on-ramp at 250 m would be refused before the ramp's own key arrives).
        level_env = level_env_config(self.level_configs[level])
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
                    out[kind][key][seed] = read_json(path)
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
                    f"reference/{evaluation.backend}/{stem}.json", threshold,
                    model=model if threshold is None else None,
                )  # fmt: skip
        return files

    def report(self, level: str, runs: dict, chosen: dict, thresholds: dict, files: dict) -> str:
        """The level's tables and curves (files in ``OUT/LEVEL``); returns its Markdown section."""
        return level_report(self.spec, level, self.out / level, self.run_dirs(level), runs, chosen, thresholds, files)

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
        head = summary_head(self.spec)
        summary = self.out / "summary.md"
        summary.write_text("\n".join(head + sections) + "\n")
        (self.out / "steps.json").write_text(json.dumps(self.log, indent=1) + "\n")
        return summary

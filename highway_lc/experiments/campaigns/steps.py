"""The steps of an experiment: one ``highway-lc`` command run in a subprocess, and the checks that its
outputs are already complete (same episodes, env config and model), so that a rerun skips it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from highway_lc.experiments.campaigns.spec import Evaluation, ExperimentError
from highway_lc.outputs import file_sha256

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


def read_json(path: Path) -> Any:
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
    data = read_json(path)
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
    data = read_json(path)
    return (
        isinstance(data, dict)
        and data.get("policy") == rule
        and data.get("config") == config
        and data.get("episodes") == tuning["episodes"]
        and data.get("seed") == tuning["seed"]
        and data.get("backend", "highway-env") == tuning["backend"]  # sweeps saved before --backend: highway-env
        and sorted(float(t) for t in data.get("thresholds", {})) == sorted(tuning[rule])
    )


def jobs_option(jobs: int, backend: str) -> list[str]:
    """``--jobs`` of an evaluation step: none on the batched backend (one process, which refuses --jobs other than
    1)."""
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

    started_from = read_json(run_dir / INIT_MODEL_FILE)
    if source is not None and source.is_file() and isinstance(started_from, dict):
        if started_from.get("sha256") != file_sha256(source):
            return "overwrite"
    metrics = read_json(run_dir / "metrics.json")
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


def level_env_config(config_path: Path) -> dict:
    from highway_lc.config.loading import load_env_config
    from highway_lc.errors import UserError

    try:
        return load_env_config(str(config_path))
    except UserError as error:
        raise ExperimentError(str(error)) from None

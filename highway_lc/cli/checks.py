"""The shared options of the evaluation commands, read and checked before anything runs: bad input is a
:class:`~highway_lc.errors.UserError` (one line, exit 2), never a failure in the first episode."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

from highway_lc.cli.files import command_inputs
from highway_lc.config.loading import load_env_config, read_yaml_mapping
from highway_lc.errors import UserError
from highway_lc.outputs import check_output_file, json_text, write_outputs

logger = logging.getLogger(__name__)


def make_env(config: dict, render_mode: str | None = None, backend: str = "highway-env"):
    """The scenario with ``config`` overrides on a backend; config errors and a missing SUMO become
    :class:`UserError`."""
    from highway_lc.experiments.env_factory import make_env as make_scenario

    try:
        return make_scenario(backend, config, render_mode=render_mode)
    except (ValueError, ImportError) as error:
        raise UserError(str(error)) from None


def episodes(args: argparse.Namespace) -> int:
    """``--episodes``, checked with ``--seed`` and ``--jobs`` (when the command has them)."""
    from highway_lc.experiments.evaluation.rollouts import check_evaluation_size

    count = getattr(args, "episodes", 1)
    try:
        check_evaluation_size(count, args.seed, getattr(args, "jobs", 1))
    except ValueError as error:
        raise UserError(f"--{error}") from None
    cores = os.cpu_count() or 1
    if getattr(args, "jobs", 0) > cores and getattr(args, "executor", "process") == "process":
        # More workers than cores only share them, each with its own memory (64 workers: 8.8 GB on 2 cores).
        logger.warning(f"--jobs {args.jobs} is more than the {cores} cores here: running {cores} workers")
        args.jobs = cores
    return count


def check_batched(args: argparse.Namespace) -> None:
    """``--num-envs`` with ``--backend``, ``--jobs`` and ``--executor`` (when the command has it), checked before
    anything runs."""
    from highway_lc.experiments.evaluation.rollouts import check_batched_options

    try:
        check_batched_options(
            args.backend, args.num_envs, args.jobs, getattr(args, "executor", "process"), args.episodes
        )
    except ValueError as error:
        message = str(error)
        for name, flag in (("num_envs", "--num-envs"), ("jobs ", "--jobs "), ("executor ", "--executor ")):
            message = message.replace(name, flag)  # the API's parameter names as the command's options
        raise UserError(message) from None


def executor(args: argparse.Namespace) -> dict:
    """``executor`` of ``evaluate_policy``: with Ray, a connected :class:`RayExecutor` (before any episode)."""
    if args.executor != "ray":
        if args.address:
            raise UserError("--address needs --executor ray")
        return {}
    from highway_lc.integrations.ray_executor import RayExecutor, connect

    try:
        connect(args.address)
    except (ImportError, ConnectionError) as error:
        raise UserError(str(error)) from None
    return {"executor": RayExecutor(args.address)}


def resolve(spec: str, threshold: float | None, env_config: dict):
    """The policy of ``--policy`` (and ``--threshold``); a bad one is a :class:`UserError`."""
    from highway_lc.policies.loading import EvaluationError, resolve_policy

    try:
        return resolve_policy(spec, threshold, env_config)
    except EvaluationError as error:
        raise UserError(str(error)) from None


def validated_config(path: str | None, backend: str = "highway-env") -> dict:
    """Config overrides from ``--config``, validated now (not in the first episode) on the backend."""
    from highway_lc.envs.backend_config import validate_overrides
    from highway_lc.envs.registration import env_class_for

    config = load_env_config(path)
    try:
        env_class_for(backend).check_simulator()
        return validate_overrides(config, backend)  # by the schema: no env is built
    except (ValueError, ImportError) as error:
        raise UserError(str(error)) from None


def shield_penalty(args: argparse.Namespace, shielded: bool | str, models: list[str] = ()) -> float:
    """R_p of the shield at test: ``--shield-penalty``, else the ``--config`` file's ``shield_penalty`` (a
    training config such as a run's ``config.yaml``), else ``train``'s default.

    :param args: the command's arguments
    :param shielded: whether any of its policies runs behind the shield
    :param models: the model files evaluated: a warning names a value their run's ``config.yaml`` trained
        with that differs from the one used
    :raises UserError: a bad value, or ``--shield-penalty`` without the shield
    """
    from highway_lc.experiments.evaluation.rollouts import check_shield_penalty
    from highway_lc.experiments.training.train_config import TrainConfig

    value, source = args.shield_penalty, "--shield-penalty"
    if value is not None and not shielded:
        raise UserError("--shield-penalty sets the penalty of the shield: give --shield (compare: NAME+shield)")
    if value is None and args.config:
        data = read_yaml_mapping(args.config)  # already read (and checked) by load_env_config
        if isinstance(data.get("env"), dict) and "shield_penalty" in data:
            value, source = data["shield_penalty"], f"{args.config}: key 'shield_penalty'"
    if value is None:
        value, source = TrainConfig.shield_penalty, "train's default"
    try:
        value = check_shield_penalty(value, source)
    except ValueError as error:
        raise UserError(str(error)) from None
    for model in models if shielded else ():
        if not Path(model).is_file():  # a rule or the shipped model: no training run next to it
            continue
        trained = trained_shield_penalty(Path(model).parent / "config.yaml")
        if trained is not None and trained != value:
            logger.warning(
                f"{model} was trained with shield_penalty={trained:g} ({Path(model).parent / 'config.yaml'}); "
                f"the shield at test uses {value:g} ({source}): give --shield-penalty or --config to change it"
            )
    return value


def trained_shield_penalty(path: Path) -> float | None:
    """The ``shield_penalty`` of a run's ``config.yaml`` (``None``: not a readable run config with one)."""
    try:
        data = read_yaml_mapping(path, "run config")
    except ValueError:  # missing, unreadable, not YAML or not a mapping
        return None
    value = data.get("shield_penalty")
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def write_json(file: Path | None, data: dict, stdout: bool = False) -> None:
    """``data`` into ``file`` (``None``: nowhere), or onto stdout (``--json -``: nothing else is printed there)."""
    if stdout:
        sys.stdout.write(json_text(data))
    elif file is not None:
        write_outputs({file: json_text(data)}, data)


def json_file(args: argparse.Namespace) -> Path | None:
    """``--json``'s file, checked now (``None``: no ``--json``, or ``-``: stdout)."""
    if not args.json or args.json == "-":
        return None
    return check_output_file(args.json, "--json file", command_inputs(args))

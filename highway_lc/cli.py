"""The ``highway-lc`` command line.

Each subcommand is a function ``cmd_<name>(args) -> int``; bad input raises :class:`CliError`, which
``main`` prints as one line and turns into exit code 2 (never a traceback from deep inside). Results
(tables, JSON) go to stdout; the library's log messages (``logging``, logger ``highway_lc``) go to
stderr as ``highway-lc: message``, from INFO up.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from pathlib import Path

from highway_lc import quick
from highway_lc.experiments.seeds import FINAL_EVAL_SEED
from highway_lc.output_lock import hold_outputs
from highway_lc.outputs import (
    OutputError,
    check_not_input,
    check_output_dir,
    check_output_file,
    file_sha256,
    json_text,
    os_error_line,
    write_outputs,
)

logger = logging.getLogger("highway_lc.cli")  # also under `python -m highway_lc.cli` (__name__: __main__)
#: Training speed of a backend, as ``train --help`` states it, measured on the idle 2-core machine (batched with the
#: shield: results/bench/training_idle_n_envs_64_shield_true.json; highway-env: the README's 19.6 steps/s run).
TRAIN_SPEEDS = {"batched": "~2,100 steps/s on 2 idle cores", "highway-env": "~20 steps/s"}
#: ``--config`` of the evaluation commands.
CONFIG_HELP = "YAML file of env config overrides (default: none, the env's defaults)"


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def load_env_config(path: str | None) -> dict:
    """Env config overrides from a YAML file (``None``: defaults).

    The file is either a flat mapping of env keys or has them under ``env:``.
    """
    if path is None:
        return {}
    from highway_lc.config import read_yaml_mapping

    try:
        data = read_yaml_mapping(path)
    except ValueError as error:
        raise CliError(str(error)) from None
    data = data.get("env", data)
    if not isinstance(data, dict):
        raise CliError(f"config file {path}: 'env' must be a mapping of config keys")
    return data


def make_env(config: dict, render_mode: str | None = None, backend: str = "highway-env"):
    """The scenario with ``config`` overrides on a backend; config errors and a missing SUMO become :class:`CliError`."""
    from highway_lc.experiments.env_factory import make_env as make_scenario

    try:
        return make_scenario(backend, config, render_mode=render_mode)
    except (ValueError, ImportError) as error:
        raise CliError(str(error)) from None


def cmd_run(args: argparse.Namespace) -> int:
    """Run one episode of a constant action and print its metrics as JSON."""
    _episodes(args)  # the seed
    from highway_lc.experiments.evaluation.rollouts import run_constant_action

    env = make_env(load_env_config(args.config))
    try:
        print(json.dumps(run_constant_action(env, args.action, args.seed)))
    finally:
        env.close()
    return 0


# --- evaluation, comparison, sweeps and rendering (highway_lc.experiments; output files: highway_lc.outputs)
def command_inputs(args: argparse.Namespace) -> dict[str, str]:
    """The files a command reads (``--config``, model files, saved evaluations), ``{description: path}``."""
    inputs = {}
    if getattr(args, "config", None):
        inputs["--config file"] = args.config
    from highway_lc.experiments.comparisons.comparison import parse_policy_entry

    try:
        candidates = [getattr(args, "policy", None)] + [
            parse_policy_entry(e)[0] for e in getattr(args, "policies", None) or []
        ]
    except ValueError as error:  # a bad entry: the same one-line error as when the comparison plans it
        raise CliError(str(error)) from None
    from highway_lc.policies.loading import model_file

    for name in candidates + [getattr(args, "init_model", None)]:
        if name is not None and model_file(name).is_file():  # 'pretrained': the shipped model's file
            inputs[f"model {name}"] = str(model_file(name))
    for option in ("from_json", "highway_env", "sumo", "batched", "first", "second"):
        for name in getattr(args, option, None) or []:
            inputs[f"input file {name}"] = name
    return inputs


def command_outputs(args: argparse.Namespace) -> dict[str, tuple[str, bool]]:
    """The folders and files a command writes, ``{description: (path, is_dir)}``: each is locked while it runs."""
    outputs = {}
    if getattr(args, "json", None):
        outputs["--json"] = (args.json, False)
    out = getattr(args, "out", None)
    if args.command == "experiment":
        from highway_lc.experiments.campaigns.command import experiment_out

        out = str(experiment_out(args))
    if out:
        outputs["--out"] = (out, args.command != "render")  # render's --out is its GIF
    inputs = command_inputs(args)
    for what, (path, _) in outputs.items():  # before a lock is made next to it (e.g. in the package's models)
        check_not_input(Path(path), inputs, what)
    return outputs


def _episodes(args: argparse.Namespace) -> int:
    """``--episodes``, checked with ``--seed`` and ``--jobs`` (when the command has them)."""
    from highway_lc.experiments.evaluation.rollouts import check_evaluation_size

    episodes = getattr(args, "episodes", 1)
    try:
        check_evaluation_size(episodes, args.seed, getattr(args, "jobs", 1))
    except ValueError as error:
        raise CliError(f"--{error}") from None
    cores = os.cpu_count() or 1
    if getattr(args, "jobs", 0) > cores and getattr(args, "executor", "process") == "process":
        # More workers than cores only share them, each with its own memory (64 workers: 8.8 GB on 2 cores).
        logger.warning(f"--jobs {args.jobs} is more than the {cores} cores here: running {cores} workers")
        args.jobs = cores
    return episodes


def _check_batched(args: argparse.Namespace) -> None:
    """``--num-envs`` with ``--backend``, ``--jobs`` and ``--executor`` (when the command has it), checked before anything runs."""
    from highway_lc.experiments.evaluation.rollouts import check_batched_options

    try:
        check_batched_options(
            args.backend, args.num_envs, args.jobs, getattr(args, "executor", "process"), args.episodes
        )
    except ValueError as error:
        message = str(error)
        for name, flag in (("num_envs", "--num-envs"), ("jobs ", "--jobs "), ("executor ", "--executor ")):
            message = message.replace(name, flag)  # the API's parameter names as the command's options
        raise CliError(message) from None


def _executor(args: argparse.Namespace) -> dict:
    """``executor`` of ``evaluate_policy``: with Ray, a :class:`RayExecutor` connected now (before any episode)."""
    if args.executor != "ray":
        if args.address:
            raise CliError("--address needs --executor ray")
        return {}
    from highway_lc.integrations.ray_executor import RayExecutor, connect

    try:
        connect(args.address)
    except (ImportError, ConnectionError) as error:
        raise CliError(str(error)) from None
    return {"executor": RayExecutor(args.address)}


def _resolve(spec: str, threshold: float | None, env_config: dict):
    from highway_lc.policies.loading import EvaluationError, resolve_policy

    try:
        return resolve_policy(spec, threshold, env_config)
    except EvaluationError as error:
        raise CliError(str(error)) from None


def _validated_config(path: str | None, backend: str = "highway-env") -> dict:
    """Config overrides from ``--config``, validated now (not in the first episode) on the backend."""
    from highway_lc.config import validate_overrides
    from highway_lc.envs.registration import env_class_for

    config = load_env_config(path)
    try:
        env_class_for(backend).check_simulator()
        return validate_overrides(config, backend)  # by the schema: no env is built
    except (ValueError, ImportError) as error:
        raise CliError(str(error)) from None


def _shield_penalty(args: argparse.Namespace, shielded: bool, models: list[str] = ()) -> float:
    """R_p of the shield at test: ``--shield-penalty``, else the ``--config`` file's ``shield_penalty`` (a
    training config such as a run's ``config.yaml``), else ``train``'s default.

    :param args: the command's arguments
    :param shielded: whether any of its policies runs behind the shield
    :param models: the model files evaluated: a warning names a value their run's ``config.yaml`` trained
        with that differs from the one used
    :raises CliError: a bad value, or ``--shield-penalty`` without the shield
    """
    from highway_lc.config import read_yaml_mapping
    from highway_lc.experiments.evaluation.rollouts import check_shield_penalty
    from highway_lc.experiments.training.train_config import TrainConfig

    value, source = args.shield_penalty, "--shield-penalty"
    if value is not None and not shielded:
        raise CliError("--shield-penalty sets the penalty of the shield: give --shield (compare: NAME+shield)")
    if value is None and args.config:
        data = read_yaml_mapping(args.config)  # already read (and checked) by load_env_config
        if isinstance(data.get("env"), dict) and "shield_penalty" in data:
            value, source = data["shield_penalty"], f"{args.config}: key 'shield_penalty'"
    if value is None:
        value, source = TrainConfig.shield_penalty, "train's default"
    try:
        value = check_shield_penalty(value, source)
    except ValueError as error:
        raise CliError(str(error)) from None
    for model in models if shielded else ():
        if not Path(model).is_file():  # a rule or the shipped model: no training run next to it
            continue
        trained = _trained_shield_penalty(Path(model).parent / "config.yaml")
        if trained is not None and trained != value:
            logger.warning(
                f"{model} was trained with shield_penalty={trained:g} ({Path(model).parent / 'config.yaml'}); "
                f"the shield at test uses {value:g} ({source}): give --shield-penalty or --config to change it"
            )
    return value


def _trained_shield_penalty(path: Path) -> float | None:
    """The ``shield_penalty`` of a run's ``config.yaml`` (``None``: not a readable run config with one)."""
    from highway_lc.config import read_yaml_mapping

    try:
        data = read_yaml_mapping(path, "run config")
    except ValueError:  # missing, unreadable, not YAML or not a mapping
        return None
    value = data.get("shield_penalty")
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _write_json(file: Path | None, data: dict, stdout: bool = False) -> None:
    """``data`` into ``file`` (``None``: nowhere), or onto stdout (``--json -``: nothing else is printed there)."""
    if stdout:
        sys.stdout.write(json_text(data))
    elif file is not None:
        write_outputs({file: json_text(data)}, data)


def _json_file(args: argparse.Namespace) -> Path | None:
    """``--json``'s file, checked now (``None``: no ``--json``, or ``-``: stdout)."""
    if not args.json or args.json == "-":
        return None
    return check_output_file(args.json, "--json file", command_inputs(args))


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Evaluate one policy on seeded episodes; print a table, optionally write JSON."""
    from highway_lc.experiments.analysis.reports import format_summary
    from highway_lc.experiments.evaluation.rollouts import EvaluationInterrupted, evaluate_policy
    from highway_lc.policies.loading import policy_label

    episodes = _episodes(args)
    _check_batched(args)
    json_file = _json_file(args)
    config = _validated_config(args.config, args.backend)
    shield_penalty = _shield_penalty(args, args.shield, [args.policy])
    policy = _resolve(args.policy, args.threshold, config)
    label = policy_label(args.policy, getattr(policy, "threshold", None), args.shield)
    executor = _executor(args)
    # A model file's digest: what `experiment` compares to decide that an evaluation is still up to date.
    digest = {"policy_sha256": file_sha256(args.policy)} if Path(args.policy).is_file() else {}
    log, finished = _open_episode_log(json_file, args, episodes, label, digest, config, shield_penalty)
    code = 0
    try:
        metrics = evaluate_policy(
            policy,
            config,
            episodes,
            args.seed,
            args.shield,
            shield_penalty,
            progress=not args.no_progress,
            description=label,
            jobs=args.jobs,
            backend=args.backend,
            num_envs=args.num_envs,
            finished=finished,
            on_episode=log.append if log is not None else None,
            **executor,
        )
    except ValueError as error:  # what the backend refuses when it is built (e.g. the batched shield)
        if log is not None and not finished:  # refused before any episode ran: nothing to resume
            log.remove()
        raise CliError(str(error)) from None
    except EvaluationInterrupted as stop:
        metrics, code = stop.metrics, 130
        logger.warning(
            f"interrupted after {metrics['episodes']} of {episodes} episodes"
            + (f": writing those; the same command resumes from {log.path}" if log is not None else "")
        )
    finally:
        if log is not None:
            log.close()
    # With --json -, stdout holds the JSON alone: the table goes to stderr.
    print(format_summary(label, metrics), file=sys.stderr if args.json == "-" else sys.stdout)
    _write_json(json_file, {"policy": label, **digest, "config": config, **metrics}, stdout=args.json == "-")
    if log is not None and code == 0:
        log.remove()
    return code


def _open_episode_log(
    json_file, args, episodes: int, label: str, digest: dict, config: dict | None, shield_penalty: float
):
    """The open :class:`~highway_lc.experiments.evaluation.episode_log.EpisodeLog` next to ``--json`` and the episodes
    it already has (``(None, {})`` without ``--json``, when ``--json`` is not a regular file, e.g.
    ``/dev/stdout``, or when the log cannot be created: a warning).

    Its identity is what decides the episodes: the policy (a model file by its digest, the shipped model
    by its file's), the env config, R_p, the backend and highway-lc's version. Not the seed, the number of
    episodes, ``--jobs`` or ``--num-envs``: every episode is keyed by its own seed and does not depend on them.
    """
    if json_file is None or (json_file.exists() and not json_file.is_file()):  # none next to /dev/stdout
        return None, {}
    from highway_lc import __version__
    from highway_lc.experiments.evaluation.episode_log import EpisodeLog
    from highway_lc.policies.loading import model_file

    if not digest and model_file(args.policy).is_file():  # the shipped model: the JSON does not name its digest
        digest = {"policy_sha256": file_sha256(model_file(args.policy))}
    identity = {
        "highway_lc": __version__,
        "policy": label,
        **digest,
        "config": config,
        "shield_penalty": shield_penalty if args.shield else None,
        "backend": args.backend,
    }
    log = EpisodeLog.next_to(json_file, identity)
    check_output_file(str(log.path), "episode log", command_inputs(args))  # never a symlink, nor an input
    try:
        finished = log.open()
    except OSError as error:  # e.g. a read-only directory: --json's own write reports that at the end
        logger.warning(f"cannot keep the episode log {log.path} ({error.strerror or error}): no resume")
        return None, {}
    if finished:
        kept = sum(s in finished for s in range(args.seed, args.seed + episodes))
        logger.warning(f"resuming: {kept} of {episodes} episodes are in {log.path}")
    elif log.replaced:
        logger.warning(f"{log.path} was of another evaluation: starting afresh")
    return log, finished


def cmd_compare(args: argparse.Namespace) -> int:
    """Evaluate several policies on the same seeds (or read saved evaluations); write Table II as Markdown and CSV."""
    from highway_lc.experiments.comparisons import comparison

    out = check_output_dir(args.out, comparison.COMPARE_FILES, command_inputs(args))
    interrupted = False
    try:
        if args.from_json:
            results, config, episodes, seed, backend = comparison.saved_evaluations(args.from_json)
        else:
            if not args.policies:
                raise CliError("give --policies ENTRY ... (or --from-json FILE ...)")
            episodes, seed, backend = _episodes(args), args.seed, args.backend
            _check_batched(args)
            config = _validated_config(args.config, backend)
            shield_for = {name for item in (args.shield_for or []) for name in item.split(",") if name}
            planned = comparison.plan_comparison(args.policies, config, shield_for)
            entries = [comparison.parse_policy_entry(entry) for entry in args.policies]
            shielded = [name for name, _, shield in entries if shield or name in shield_for]
            shield_penalty = _shield_penalty(args, bool(shielded), shielded)
            results, interrupted = comparison.run_comparison(
                planned,
                config,
                episodes,
                seed,
                args.jobs,
                backend,
                shield_penalty=shield_penalty,
                progress=not args.no_progress,
                num_envs=args.num_envs,
                **_executor(args),
            )
    except ValueError as error:  # EvaluationError: a bad entry, policy or saved file
        raise CliError(str(error)) from None
    data = {"config": config, "backend": backend, "results": results}
    markdown, files = comparison.table_two(results, out, episodes, seed, backend, interrupted)
    files[out / "results.json"] = json_text(data)
    write_outputs(files, data)
    print(markdown)
    return 130 if interrupted else 0  # the shell's code for Ctrl-C: the table holds the finished episodes


def cmd_sim_to_sim(args: argparse.Namespace) -> int:
    """The cross-simulator table: policies evaluated on two backends, paired by seed."""
    from highway_lc.config import backend_keys
    from highway_lc.experiments.comparisons.crosssim import (
        BACKENDS,
        backend_key,
        check_same_scenario,
        merge_results,
        results_backend,
        sim_to_sim_markdown,
        sim_to_sim_rows,
    )

    named = [
        (backend, getattr(args, backend_key(backend))) for backend in BACKENDS if getattr(args, backend_key(backend))
    ]
    if args.first or args.second:
        if named or not (args.first and args.second):
            raise CliError("give --first FILE ... and --second FILE ... (or two of --highway-env, --sumo, --batched)")
        sources = [(None, args.first), (None, args.second)]
    elif len(named) != 2:
        raise CliError(
            "give the result files of two backends: two of --highway-env, --sumo, --batched (or --first and --second)"
        )
    else:
        sources = named
    out = check_output_dir(args.out, ("sim_to_sim.md", "sim_to_sim.json"), command_inputs(args)) if args.out else None
    try:
        backends = [backend or results_backend(paths) for backend, paths in sources]
        (first_config, first), (second_config, second) = (
            merge_results(paths, backend) for backend, (_, paths) in zip(backends, sources)
        )
        if backends[0] == backends[1]:
            raise ValueError(f"both runs are {backends[0]} runs: sim-to-sim compares two backends")
        check_same_scenario(
            first_config, second_config, set(backend_keys(backends[0])) | set(backend_keys(backends[1]))
        )
    except ValueError as error:
        raise CliError(str(error)) from None
    rows = sim_to_sim_rows(first, second, (backends[0], backends[1]))
    if not rows:
        raise CliError(
            "no policy was evaluated on common seeds on both backends (labels must match, e.g. pretrained+shield)"
        )
    markdown = sim_to_sim_markdown(rows)
    print(markdown)
    if out is not None:
        data = {**{backend_key(b): paths for b, (_, paths) in zip(backends, sources)}, "rows": rows}
        write_outputs({out / "sim_to_sim.md": markdown + "\n", out / "sim_to_sim.json": json_text(data)}, data)
    return 0


def cmd_sweep_baseline(args: argparse.Namespace) -> int:
    """Evaluate a rule-based baseline at several thresholds and report the best."""
    from highway_lc.experiments.evaluation.sweeps import sweep_baseline, sweep_table

    episodes = _episodes(args)
    _check_batched(args)
    json_file = _json_file(args)
    config = _validated_config(args.config, args.backend)
    shield_penalty = _shield_penalty(args, args.shield)
    for threshold in args.thresholds:
        _resolve(args.baseline, threshold, config)  # a bad threshold fails before any episode
    sweep = sweep_baseline(
        args.baseline,
        args.thresholds,
        config,
        episodes,
        args.seed,
        args.shield,
        shield_penalty=shield_penalty,
        progress=not args.no_progress,
        jobs=args.jobs,
        backend=args.backend,
        num_envs=args.num_envs,
    )
    print(sweep_table(sweep), file=sys.stderr if args.json == "-" else sys.stdout)
    _write_json(json_file, {"config": config, **sweep}, stdout=args.json == "-")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    """Render one episode off-screen to an annotated GIF; with ``--find``, the first seed from ``--seed`` on
    whose episode is of that kind (searched on the batched backend, then checked on the one rendered)."""
    from highway_lc.experiments.evaluation.rollouts import check_evaluation_size
    from highway_lc.experiments.rendering.gif import FIND_EPISODES, find_episode, record_episode, save_gif

    if not args.out.lower().endswith(".gif"):
        raise CliError(f"--out must be a .gif file, got {args.out}")
    if args.max_seconds is not None and not (math.isfinite(args.max_seconds) and args.max_seconds > 0):
        raise CliError(f"--max-seconds must be a finite number > 0, got {args.max_seconds}")
    if args.find is None and args.find_limit is not None:
        raise CliError("--find-limit needs --find KIND")
    limit = 1000 if args.find_limit is None else args.find_limit
    try:
        check_evaluation_size(limit if args.find else 1, args.seed)
    except ValueError as error:
        raise CliError("--" + str(error).replace("episodes", "find-limit", 1)) from None
    out = check_output_file(args.out, "--out file", command_inputs(args))
    config = _validated_config(args.config, args.backend)
    policy = _resolve(args.policy, args.threshold, config)

    def record(seed: int):
        return record_episode(policy, config, seed, args.shield, args.max_seconds, backend=args.backend)

    seed, rendered = args.seed, None
    if args.find:

        def accept(candidate: int) -> bool:
            nonlocal rendered
            rendered = record(candidate)
            if FIND_EPISODES[args.find](rendered[1]):
                return True
            logger.info(
                f"seed {candidate}: {args.find} on the search's backend, not in the {args.backend} episode rendered"
            )
            return False

        try:
            found = find_episode(policy, args.find, config, args.seed, args.shield, limit, accept=accept)
        except ValueError as error:  # what the batched backend refuses (a config it does not run)
            raise CliError(f"--find searches on the batched backend: {error}") from None
        if found is None:
            raise CliError(
                f"no episode with {args.find} in seeds {args.seed}..{args.seed + limit - 1} (raise --find-limit)"
            )
        seed = found[0]
    frames, summary = rendered if rendered is not None else record(seed)
    save_gif(frames, out, summary["fps"])
    print(json.dumps({"out": str(out), "seed": seed, **summary}))
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """Train Safe PPO (SB3) with the paper's hyperparameters, or continue a run (``--resume``).

    Precedence: defaults (``configs/ppo_paper.yaml``) or the resumed run's saved config < ``--config``
    < ``--set KEY=VALUE`` < the named flags.
    """
    from highway_lc.experiments.training import (
        TrainConfigError,
        check_run_outputs,
        load_config_file,
        parse_override,
        resolve_run_config,
        train,
    )

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out must be a directory, got the file {args.out}")
    check_run_outputs(out, {"--config": args.config, "--init-model": args.init_model})
    flags = {
        "total_timesteps": args.timesteps,
        "seed": args.seed,
        "n_envs": args.n_envs,
        "shield": False if args.no_shield else None,
        "backend": args.backend,
        "algo": args.algo,
        "init_model": args.init_model,
        "progress_bar": False if args.no_progress else None,
    }
    try:
        overrides = [load_config_file(args.config)] if args.config else []
        overrides += [parse_override(text) for text in args.set or []]
        overrides.append(
            {k: v for k, v in flags.items() if v is not None}
        )  # only what was given (resume keeps the rest)
        cfg, changed = resolve_run_config(out, args.resume, overrides, args.overwrite)
        if changed:
            logger.info(f"resuming with changed settings: {', '.join(changed)}")
        train(cfg, out, resume=args.resume, overwrite=args.overwrite)
    except TrainConfigError as error:
        raise CliError(str(error)) from None
    return 0


class DefaultsFormatter(argparse.HelpFormatter):
    """Help that states each option's default: ``(default: X)`` appended unless the text already says it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text.lower() or action.default in (None, False, argparse.SUPPRESS) or action.required:
            return text
        return f"{text} (default: %(default)s)"


class _Parser(argparse.ArgumentParser):
    """Every (sub)command's parser: help with the defaults (:class:`DefaultsFormatter`)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    from highway_lc.envs.registration import BACKEND_IDS
    from highway_lc.experiments.training.algorithms import ALGORITHMS
    from highway_lc.integrations.ray_executor import EXECUTORS

    parser = _Parser(
        prog="highway-lc",
        description="Mandatory exit lane change with abort (Ye et al., IEEE IV 2020) on highway-env.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser("run", help="run one episode of a constant action and print its metrics")
    run.add_argument("--action", type=int, default=2, choices=range(6), help="action 0..5 (default 2: change lane)")
    run.add_argument("--seed", type=int, default=0, help="seed of the episode (default 0)")
    run.add_argument("--config", help=CONFIG_HELP)
    run.set_defaults(func=cmd_run)

    policy_help = "keep, change, masked-change (change whenever the shield allows; needs --shield), gap, ttc, pretrained (the shipped model) or a PATH.zip of an SB3 PPO model"

    def common(p: argparse.ArgumentParser, episodes: bool = True) -> None:
        p.add_argument("--config", help=CONFIG_HELP)
        p.add_argument(
            "--seed",
            type=int,
            default=FINAL_EVAL_SEED,
            help=f"seed of the first episode (then seed+1, ...); default {FINAL_EVAL_SEED:,}: seeds >= it are never used in training",
        )
        if episodes:
            p.add_argument("--episodes", type=int, default=50, help="number of episodes (default 50, as the paper)")
            p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
            p.add_argument(
                "--jobs",
                type=int,
                default=1,
                help="worker processes (default 1; 0: one per core); results do not depend on it",
            )

    def backend_option(p: argparse.ArgumentParser, num_envs: bool = True) -> None:
        p.add_argument(
            "--backend",
            choices=tuple(BACKEND_IDS),
            default="highway-env",
            help='simulation backend (default highway-env; sumo needs: pip install "highway-lc[sumo]"; '
            "batched: many envs in one compiled batch)",
        )
        if num_envs:
            p.add_argument(
                "--num-envs",
                type=int,
                help="--backend batched: envs of the batch that runs the episodes (default min(episodes, 64)); "
                "results do not depend on it",
            )

    def shield_penalty_option(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--shield-penalty",
            type=float,
            metavar="R_P",
            help="the shield's penalty R_p in [-1e6, 0], added to the return at each intervention (default: the "
            "--config file's shield_penalty, e.g. a run's config.yaml, else train's default -1)",
        )

    def executor_options(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--executor",
            choices=EXECUTORS,
            default="process",
            help='process: --jobs worker processes here (default); ray: Ray tasks over the cluster\'s CPUs (pip install "highway-lc[ray]")',
        )
        p.add_argument(
            "--address",
            help="with --executor ray: the Ray cluster (e.g. ray://HEAD:10001, or auto); default: a new local Ray",
        )

    evaluate = sub.add_parser("evaluate", help="evaluate a policy: success / collision rates with 95%% CIs")
    evaluate.add_argument("--policy", required=True, help=policy_help)
    evaluate.add_argument("--shield", action="store_true", help="wrap the env in the safety shield")
    shield_penalty_option(evaluate)
    evaluate.add_argument("--threshold", type=float, help="threshold of gap [m] / ttc [s] (defaults 10 m / 3 s)")
    evaluate.add_argument(
        "--json", help="write the metrics (and per-episode results) to this JSON file; - for stdout (default: none)"
    )
    common(evaluate)
    backend_option(evaluate)
    executor_options(evaluate)
    evaluate.set_defaults(func=cmd_evaluate)

    compare = sub.add_parser("compare", help="evaluate several policies on the same seeds (the paper's Table II)")
    sources = compare.add_mutually_exclusive_group(required=True)
    sources.add_argument(
        "--policies",
        nargs="+",
        metavar="ENTRY",
        help="NAME[:THRESHOLD][+shield], e.g. gap:10 ttc:3 pretrained+shield model.zip (default: none; this or --from-json)",
    )
    sources.add_argument(
        "--from-json",
        nargs="+",
        metavar="FILE",
        help="build the table from saved `evaluate --json` files of the same episodes instead of running them (default: none)",
    )
    compare.add_argument(
        "--shield-for",
        action="append",
        metavar="NAMES",
        help="comma-separated names to run with the shield (same as NAME+shield; default: none)",
    )
    shield_penalty_option(compare)
    compare.add_argument("--out", required=True, help="directory for table2.md, table2.csv and results.json")
    common(compare)
    backend_option(compare)
    executor_options(compare)
    compare.set_defaults(func=cmd_compare)

    sweep = sub.add_parser("sweep-baseline", help="evaluate gap / ttc at several thresholds and pick the best")
    sweep.add_argument("baseline", choices=("gap", "ttc"))
    sweep.add_argument("--thresholds", type=float, nargs="+", required=True, help="thresholds (gap: m, ttc: s)")
    sweep.add_argument("--shield", action="store_true", help="wrap the env in the safety shield")
    shield_penalty_option(sweep)
    sweep.add_argument("--json", help="write the sweep to this JSON file; - for stdout (default: none)")
    common(sweep)
    backend_option(sweep)
    sweep.set_defaults(func=cmd_sweep_baseline)

    crosssim = sub.add_parser(
        "sim-to-sim", help="the cross-simulator table: the same policies and seeds on two backends"
    )
    for backend, label in (("highway-env", "highway-env"), ("sumo", "SUMO (--backend sumo)"), ("batched", "batched")):
        crosssim.add_argument(
            f"--{backend}",
            nargs="+",
            metavar="FILE",
            help=f"compare results.json / evaluate --json files of the {label} backend (default: none)",
        )
    crosssim.add_argument(
        "--first",
        nargs="+",
        metavar="FILE",
        help="result files of one backend (any; read from the files; default: none)",
    )
    crosssim.add_argument(
        "--second",
        nargs="+",
        metavar="FILE",
        help="result files of another backend: the gaps are second minus first (default: none)",
    )
    crosssim.add_argument("--out", help="directory for sim_to_sim.md and sim_to_sim.json (default: none, stdout only)")
    crosssim.set_defaults(func=cmd_sim_to_sim)

    render = sub.add_parser("render", help="render one episode off-screen to an annotated GIF (10 frames/s)")
    render.add_argument("--policy", required=True, help=policy_help)
    render.add_argument("--shield", action="store_true", help="wrap the env in the safety shield")
    render.add_argument("--threshold", type=float, help="threshold of gap [m] / ttc [s] (defaults 10 m / 3 s)")
    render.add_argument("--out", required=True, help="output .gif file")
    render.add_argument(
        "--max-seconds", type=float, help="stop after this much simulated time (default: whole episode)"
    )
    render.add_argument(
        "--find",
        choices=("policy-abort", "shield-abort", "collision"),
        help="render the first episode from --seed on of this kind (policy-abort: the policy itself started an "
        "abort); searched on the batched backend, checked on --backend (default: none, the episode of --seed)",
    )
    render.add_argument("--find-limit", type=int, help="with --find: seeds searched at most (default 1000)")
    common(render, episodes=False)
    backend_option(render, num_envs=False)
    render.set_defaults(func=cmd_render)

    train = sub.add_parser(
        "train", help="train Safe PPO (paper hyperparameters); resumable, with evaluation, checkpoints, plots"
    )
    train.add_argument(
        "--config",
        help="training YAML (like configs/ppo_paper.yaml; env overrides under env:; default: none, its values)",
    )
    train.add_argument(
        "--timesteps", type=int, help="total timesteps of the run (default 500,000; resume: the new total)"
    )
    train.add_argument(
        "--seed", type=int, help="run seed 0..999 (default 0; training env seeds: seed*10000 + segment*100 + worker)"
    )
    train.add_argument(
        "--n-envs",
        type=int,
        help="parallel envs (default: on batched 64 envs of one batch in this process; on highway-env and sumo "
        "os.cpu_count() env processes)",
    )
    train.add_argument("--out", default="runs/safe_ppo", help="run directory (default runs/safe_ppo)")
    train.add_argument("--no-shield", action="store_true", help="train without the safety shield (ablation)")
    train.add_argument(
        "--backend",
        choices=tuple(BACKEND_IDS),
        help="simulation backend of training and its evaluations (default batched: one compiled batch, "
        f"{TRAIN_SPEEDS['batched']}; highway-env: {TRAIN_SPEEDS['highway-env']}, the paper's config takes 6-10 h; "
        "sumo: SUMO's traffic, the highway-lc[sumo] extra)",
    )
    train.add_argument(
        "--algo",
        choices=tuple(ALGORITHMS),
        help="ppo (default: the shield replaces catastrophic actions) or maskable-ppo (sb3-contrib: the shield's masks remove them)",
    )
    train.add_argument(
        "--init-model",
        metavar="PATH.zip",
        help="start a new run from a saved model's networks (a curriculum, e.g. another shield penalty; "
        "'pretrained': the shipped model's); fresh optimizer (default: none, random networks)",
    )
    train.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    train.add_argument(
        "--overwrite", action="store_true", help="start afresh in --out, first removing an earlier run's outputs there"
    )
    train.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override any config key (YAML value), e.g. n_steps=256 or env.traffic_density=10 (default: none)",
    )
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.set_defaults(func=cmd_train)

    from highway_lc.integrations.ray_tune import add_tune_command

    add_tune_command(sub)
    from highway_lc.experiments.analysis.paired import add_paired_command
    from highway_lc.experiments.campaigns.command import add_experiment_command

    add_paired_command(sub)
    add_experiment_command(sub)
    return parser


class _StderrHandler(logging.StreamHandler):
    """A handler writing to the *current* ``sys.stderr`` (redirections and pytest's capture replace it)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


_HANDLER = _StderrHandler()
_HANDLER.setFormatter(logging.Formatter("highway-lc: %(message)s"))


def configure_logging(level: int = logging.INFO) -> None:
    """What a user of the command sees of the library's logging: ``level`` and up on stderr (idempotent)."""
    package = logging.getLogger("highway_lc")
    package.setLevel(level)
    # The command owns how the package's messages look: a handler that a library puts on the root logger
    # (absl's, once rliable has logged) must not print each of them a second time.
    package.propagate = False
    if _HANDLER not in package.handlers:
        package.addHandler(_HANDLER)


def main(argv: list[str] | None = None) -> int:
    from highway_lc import interrupts
    from highway_lc.extras import MissingExtra

    configure_logging()
    with interrupts.recording():
        outputs: dict[str, tuple[str, bool]] = {}
        try:
            parser = build_parser()
            args = quick.apply(parser.parse_args(argv))  # HIGHWAY_LC_QUICK=1: the docs' commands, small
            if not getattr(args, "func", None):
                parser.print_help()
                return 0
            outputs = command_outputs(args)
            with hold_outputs(outputs):  # one writer per output: released on any exit
                return int(args.func(args) or 0)
        except (CliError, OutputError, MissingExtra) as error:
            print(f"highway-lc: error: {error}", file=sys.stderr)
            return 2
        except OSError as error:  # a user-given path the command could not use: one line, not a traceback
            print(f"highway-lc: {os_error_line(error, [Path(p) for p, _ in outputs.values()])}", file=sys.stderr)
            return 2
        except BaseException as error:  # Ctrl-C, also when it surfaced as another error (numba compiling)
            signum = interrupts.interrupt_signal(error)
            if signum is None:
                raise
            print("highway-lc: interrupted", file=sys.stderr)
            return 128 + signum  # the shell's convention: 130 for Ctrl-C, 143 for SIGTERM


if __name__ == "__main__":
    sys.exit(main())

"""``highway-lc evaluate``: one policy on seeded episodes, resumable through its episode log."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from highway_lc.cli import checks
from highway_lc.cli.files import command_inputs
from highway_lc.cli.options import add_backend, add_episodes, add_executor, add_policy, add_shield_penalty
from highway_lc.errors import UserError
from highway_lc.outputs import check_output_file, file_sha256

logger = logging.getLogger(__name__)


def add_parser(sub) -> None:
    """The ``evaluate`` subcommand."""
    evaluate = sub.add_parser("evaluate", help="evaluate a policy: success / collision rates with 95%% CIs")
    add_policy(evaluate)
    add_shield_penalty(evaluate)
    evaluate.add_argument(
        "--json", help="write the metrics (and per-episode results) to this JSON file; - for stdout (default: none)"
    )
    add_episodes(evaluate)
    add_backend(evaluate)
    add_executor(evaluate)
    evaluate.set_defaults(func=cmd_evaluate)


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Evaluate one policy on seeded episodes; print a table, optionally write JSON."""
    from highway_lc.experiments.analysis.reports import format_summary
    from highway_lc.experiments.evaluation.rollouts import EvaluationInterrupted, evaluate_policy
    from highway_lc.policies.loading import policy_label

    episodes = checks.episodes(args)
    checks.check_batched(args)
    json_file = checks.json_file(args)
    config = checks.validated_config(args.config, args.backend)
    shield_penalty = checks.shield_penalty(args, args.shield, [args.policy])
    policy = checks.resolve(args.policy, args.threshold, config)
    label = policy_label(args.policy, getattr(policy, "threshold", None), args.shield)
    executor = checks.executor(args)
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
        raise UserError(str(error)) from None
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
    checks.write_json(json_file, {"policy": label, **digest, "config": config, **metrics}, stdout=args.json == "-")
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

"""``highway-lc render``: one episode off-screen to an annotated GIF (``--find``: the first of a kind)."""

from __future__ import annotations

import argparse
import json
import logging
import math

from highway_lc.cli import checks
from highway_lc.cli.files import command_inputs
from highway_lc.cli.options import add_backend, add_episodes, add_policy
from highway_lc.errors import UserError
from highway_lc.outputs import check_output_file

logger = logging.getLogger(__name__)


def add_parser(sub) -> None:
    """The ``render`` subcommand."""
    render = sub.add_parser("render", help="render one episode off-screen to an annotated GIF (10 frames/s)")
    add_policy(render)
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
    add_episodes(render, episodes=False)
    add_backend(render, num_envs=False)
    render.set_defaults(func=cmd_render)


def cmd_render(args: argparse.Namespace) -> int:
    """Render one episode off-screen to an annotated GIF; with ``--find``, the first seed from ``--seed`` on
    whose episode is of that kind (searched on the batched backend, then checked on the one rendered)."""
    from highway_lc.experiments.evaluation.rollouts import check_evaluation_size
    from highway_lc.experiments.rendering.gif import FIND_EPISODES, find_episode, record_episode, save_gif

    if not args.out.lower().endswith(".gif"):
        raise UserError(f"--out must be a .gif file, got {args.out}")
    if args.max_seconds is not None and not (math.isfinite(args.max_seconds) and args.max_seconds > 0):
        raise UserError(f"--max-seconds must be a finite number > 0, got {args.max_seconds}")
    if args.find is None and args.find_limit is not None:
        raise UserError("--find-limit needs --find KIND")
    limit = 1000 if args.find_limit is None else args.find_limit
    try:
        check_evaluation_size(limit if args.find else 1, args.seed)
    except ValueError as error:
        raise UserError("--" + str(error).replace("episodes", "find-limit", 1)) from None
    out = check_output_file(args.out, "--out file", command_inputs(args))
    config = checks.validated_config(args.config, args.backend)
    policy = checks.resolve(args.policy, args.threshold, config)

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
            raise UserError(f"--find searches on the batched backend: {error}") from None
        if found is None:
            raise UserError(
                f"no episode with {args.find} in seeds {args.seed}..{args.seed + limit - 1} (raise --find-limit)"
            )
        seed = found[0]
    frames, summary = rendered if rendered is not None else record(seed)
    save_gif(frames, out, summary["fps"])
    print(json.dumps({"out": str(out), "seed": seed, **summary}))
    return 0

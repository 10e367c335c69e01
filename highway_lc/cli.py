"""The ``highway-lc`` command line.

Each subcommand is a function ``cmd_<name>(args) -> int``; bad input raises :class:`CliError`, which
``main`` prints as one line and turns into exit code 2 (never a traceback from deep inside).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def load_env_config(path: str | None) -> dict:
    """Env config overrides from a YAML file (``None``: defaults).

    The file is either a flat mapping of env keys or has them under ``env:``.
    """
    if path is None:
        return {}
    file = Path(path)
    if not file.is_file():
        raise CliError(f"config file not found: {path}")
    try:
        data = yaml.safe_load(file.read_text()) or {}
    except yaml.YAMLError as error:
        raise CliError(f"config file {path} is not valid YAML: {error}") from None
    if not isinstance(data, dict):
        raise CliError(f"config file {path} must hold a mapping of config keys")
    data = data.get("env", data)
    if not isinstance(data, dict):
        raise CliError(f"config file {path}: 'env' must be a mapping of config keys")
    return data


def make_env(config: dict, render_mode: str | None = None):
    """The scenario with ``config`` overrides; config errors become :class:`CliError`."""
    import gymnasium as gym

    import highway_lc  # noqa: F401  (registers the ids)

    try:
        return gym.make("highway_lc:exit-lane-change-v0", config=config, render_mode=render_mode)
    except ValueError as error:
        raise CliError(str(error)) from None


def cmd_run(args: argparse.Namespace) -> int:
    """Run one episode of a constant action and print its metrics as JSON."""
    env = make_env(load_env_config(args.config))
    obs, info = env.reset(seed=args.seed)
    total, steps = 0.0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(args.action)
        total += reward
        steps += 1
    metrics = {
        "seed": args.seed,
        "action": args.action,
        "steps": steps,
        "return": round(total, 3),
        "is_success": info["is_success"],
        "crashed": info["crashed"],
        "distance_to_exit": round(info["distance_to_exit"], 2),
        "episode_time": round(env.unwrapped.time, 2),
    }
    print(json.dumps(metrics))
    env.close()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="highway-lc",
        description="Mandatory exit lane change with abort (Ye et al., IEEE IV 2020) on highway-env.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser("run", help="run one episode of a constant action and print its metrics")
    run.add_argument("--action", type=int, default=2, choices=range(6), help="action 0..5 (default 2: change lane)")
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--config", help="YAML file of env config overrides")
    run.set_defaults(func=cmd_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except CliError as error:
        print(f"highway-lc: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("highway-lc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

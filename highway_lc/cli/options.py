"""The options several subcommands share, defined once, and the help formatter that states their defaults."""

from __future__ import annotations

import argparse

from highway_lc.experiments.seeds import FINAL_EVAL_SEED

#: ``--config`` of the evaluation commands.
CONFIG_HELP = "YAML file of env config overrides (default: none, the env's defaults)"
#: ``--policy`` of ``evaluate`` and ``render``.
POLICY_HELP = (
    "keep, change, masked-change (change whenever the shield allows; needs --shield), gap, ttc, pretrained "
    "(the shipped model), pretrained-robust (the shipped robust model) or a PATH.zip of an SB3 PPO model"
)


class DefaultsFormatter(argparse.HelpFormatter):
    """Help that states each option's default: ``(default: X)`` appended unless the text already says it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text.lower() or action.default in (None, False, argparse.SUPPRESS) or action.required:
            return text
        return f"{text} (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """Every (sub)command's parser: help with the defaults (:class:`DefaultsFormatter`)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)


def add_config(p: argparse.ArgumentParser) -> None:
    """``--config``: a YAML file of env config overrides."""
    p.add_argument("--config", help=CONFIG_HELP)


def add_policy(p: argparse.ArgumentParser) -> None:
    """``--policy``, ``--shield`` and ``--threshold``: the policy a command runs."""
    p.add_argument("--policy", required=True, help=POLICY_HELP)
    p.add_argument(
        "--shield",
        nargs="?",
        const="model",
        default=False,
        choices=("model", "worst-case"),
        metavar="MODE",
        help="wrap the env in the safety shield; MODE model (the default: traffic predicted by its own models) "
        "or worst-case (every behaviour within the traffic's bounds)",
    )
    p.add_argument("--threshold", type=float, help="threshold of gap [m] / ttc [s] (defaults 10 m / 3 s)")


def add_episodes(p: argparse.ArgumentParser, episodes: bool = True) -> None:
    """``--config`` and ``--seed``; with ``episodes``, also ``--episodes``, ``--no-progress`` and ``--jobs``."""
    add_config(p)
    p.add_argument(
        "--seed",
        type=int,
        default=FINAL_EVAL_SEED,
        help=f"seed of the first episode (then seed+1, ...); default {FINAL_EVAL_SEED:,}: seeds >= it are never used "
        "in training",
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


def add_backend(p: argparse.ArgumentParser, num_envs: bool = True) -> None:
    """``--backend``; with ``num_envs``, also ``--num-envs`` (of the batched backend)."""
    from highway_lc.envs.registration import BACKEND_IDS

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


def add_shield_penalty(p: argparse.ArgumentParser) -> None:
    """``--shield-penalty``: R_p of the shield at test."""
    p.add_argument(
        "--shield-penalty",
        type=float,
        metavar="R_P",
        help="the shield's penalty R_p in [-1e6, 0], added to the return at each intervention (default: the "
        "--config file's shield_penalty, e.g. a run's config.yaml, else train's default -1)",
    )


def add_executor(p: argparse.ArgumentParser) -> None:
    """``--executor`` and ``--address``: where the episodes run."""
    from highway_lc.integrations.ray_executor import EXECUTORS

    p.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="process",
        help="process: --jobs worker processes here (default); ray: Ray tasks over the cluster's CPUs "
        '(pip install "highway-lc[ray]")',
    )
    p.add_argument(
        "--address",
        help="with --executor ray: the Ray cluster (e.g. ray://HEAD:10001, or auto); default: a new local Ray",
    )

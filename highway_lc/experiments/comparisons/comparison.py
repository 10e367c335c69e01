"""Comparisons of policies on the same episodes: the paper's Table II, from a run or from saved
evaluations. The command line's ``compare`` only parses its arguments and calls these.

Errors are :class:`~highway_lc.policies.loading.EvaluationError` (a ``ValueError``) naming the
entry or file at fault.
"""

from __future__ import annotations

import logging
from pathlib import Path

from highway_lc.experiments.analysis.reports import (
    action_markdown,
    action_rows,
    read_evaluation_json,
    rows_csv,
    table_csv,
    table_markdown,
)
from highway_lc.experiments.evaluation.rollouts import EpisodeExecutor, EvaluationInterrupted, evaluate_policy
from highway_lc.policies.loading import EvaluationError, policy_label, resolve_policy

logger = logging.getLogger(__name__)

#: The files ``compare`` writes in its output directory.
COMPARE_FILES = ("table2.md", "table2.csv", "actions.md", "actions.csv", "results.json")
#: What saved evaluations must share to sit in one table: the same episodes of the same scenario.
SAME_EPISODES = ("config", "seed", "episodes", "backend")
#: What the action table's columns are.
ACTIONS_NOTE = (
    "The policy's choices (% of decisions, by action: lateral command and the leader followed), the decisions "
    "the shield replaced (%), the episodes with an abort started by the policy / by the shield (%), the aborts "
    "and lane changes (resumes included) started per episode, and the mean time [s] and distance to the exit [m] "
    "of the first change started; `-`: not recorded (an evaluation saved before the action statistics)."
)


#: An entry's shield suffix and the shield it asks for (``evaluate_policy``'s ``shield``).
SHIELD_SUFFIXES = {"+shield": True, "+worst-case": "worst-case"}


def parse_policy_entry(entry: str) -> tuple[str, float | None, bool | str]:
    """``NAME[:THRESHOLD][+shield|+worst-case]`` -> (name, threshold, shield); e.g. ``gap:15``,
    ``pretrained+shield`` (the model shield), ``pretrained+worst-case`` (``shield="worst-case"``).

    :raises EvaluationError: an empty name or a threshold that is not a number
    """
    name, shield = entry, False
    for suffix, mode in SHIELD_SUFFIXES.items():
        if entry.endswith(suffix):
            name, shield = entry[: -len(suffix)], mode
    threshold = None
    head, sep, tail = name.rpartition(":")
    if sep and head in ("gap", "ttc"):
        try:
            threshold = float(tail)
        except ValueError:
            raise EvaluationError(f"bad threshold in policy entry {entry!r}: {tail!r} is not a number") from None
        name = head
    if not name:
        raise EvaluationError(f"empty policy entry {entry!r}")
    return name, threshold, shield


def plan_comparison(entries: list[str], env_config: dict, shield_for: set[str] = frozenset()) -> dict:
    """``{label: (policy, shield)}`` of policy entries, every model loaded before the first episode runs.

    :param entries: ``NAME[:THRESHOLD][+shield|+worst-case]`` entries
    :param env_config: the evaluation env's config overrides (rule-based agents de-normalise with it)
    :param shield_for: names that run with the shield even without ``+shield``
    :raises EvaluationError: a bad entry or policy, or a policy listed twice
    """
    planned = {}
    for entry in entries:
        name, threshold, shield = parse_policy_entry(entry)
        shield = shield or name in shield_for
        policy = resolve_policy(name, threshold, env_config)
        label = policy_label(name, getattr(policy, "threshold", None), shield)
        if label in planned:
            raise EvaluationError(f"policy {label} is listed twice")
        planned[label] = (policy, shield)
    return planned


def run_comparison(
    planned: dict,
    env_config: dict,
    episodes: int,
    seed: int,
    jobs: int = 1,
    backend: str = "highway-env",
    progress: bool = False,
    executor: str | EpisodeExecutor = "process",
    num_envs: int | None = None,
    shield_penalty: float = -1.0,
) -> tuple[dict, bool]:
    """``{label: metrics}``: every planned policy on the same episodes (:func:`evaluate_policy`'s arguments).

    :return: the results and whether Ctrl-C stopped the comparison (then the policies that finished and
        the interrupted one's finished episodes)
    """
    results = {}
    for label, (policy, shield) in planned.items():
        try:
            results[label] = evaluate_policy(
                policy,
                env_config,
                episodes,
                seed,
                shield,
                shield_penalty,
                progress=progress,
                description=label,
                jobs=jobs,
                backend=backend,
                executor=executor,
                num_envs=num_envs,
            )
        except EvaluationInterrupted as stop:
            results[label] = stop.metrics
            logger.warning(
                f"interrupted in {label} after {stop.metrics['episodes']} of {episodes} episodes: writing the "
                "finished ones"
            )
            return results, True
    return results, False


def saved_evaluations(files: list[str]) -> tuple[dict, dict, int, int, str]:
    """``{label: metrics}`` from ``evaluate --json`` files, which must cover the same episodes.

    :return: the results, and the env config, episodes, first seed and backend they share
    :raises EvaluationError: a missing or foreign file, files of different episodes, a policy in two files
    """
    results, first = {}, None
    for name in files:
        data = read_evaluation_json(name)
        missing = [
            k
            for k in ("policy", *SAME_EPISODES[:3], "success_rate", "collision_rate")
            if not isinstance(data, dict) or k not in data
        ]
        if missing:
            raise EvaluationError(f"{name} is not an evaluate --json file (missing {', '.join(missing)})")
        if not data["episodes"]:  # an evaluation interrupted before its first episode: rates of nothing
            raise EvaluationError(f"{name} holds 0 episodes: nothing to tabulate")
        data.setdefault("backend", "highway-env")  # files written before there was a SUMO backend
        if first is None:
            first = (name, data)
        for key in SAME_EPISODES:
            if data[key] != first[1][key]:
                raise EvaluationError(
                    f"{name} and {first[0]} cover different episodes: {key} {data[key]!r} != {first[1][key]!r}"
                )
        if data["policy"] in results:
            raise EvaluationError(f"policy {data['policy']} is in two files")
        results[data["policy"]] = {k: v for k, v in data.items() if k not in ("policy", "config")}
    _, data = first
    return results, data["config"], int(data["episodes"]), int(data["seed"]), data["backend"]


def table_two(
    results: dict, out_dir: Path, episodes: int, seed: int, backend: str, interrupted: bool = False
) -> tuple[str, dict[Path, str]]:
    """The paper's Table II as Markdown, and the texts of ``table2.md`` (saying which episodes) and ``table2.csv``,
    and of the action table next to it (``actions.md``, ``actions.csv``:
    :func:`~highway_lc.experiments.analysis.reports.action_rows`).

    :return: the Markdown table and ``{path in out_dir: text}`` (written by the caller)
    """
    markdown = table_markdown(results)
    note = " (interrupted: the last policy has fewer episodes)" if interrupted else ""
    episodes_text = f"Evaluation on {episodes} episodes, seeds {seed}..{seed + episodes - 1}, backend {backend}"
    files = {
        out_dir / "table2.md": f"{episodes_text}; 95% Wilson confidence intervals{note}.\n\n" + markdown + "\n",
        out_dir / "table2.csv": table_csv(results),
        out_dir / "actions.md": f"{episodes_text}{note}. {ACTIONS_NOTE}\n\n" + action_markdown(results) + "\n",
        out_dir / "actions.csv": rows_csv(action_rows(results)),
    }
    return markdown, files

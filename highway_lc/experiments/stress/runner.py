"""Running the stress suite: every (axis, level, policy) cell is one :func:`evaluate_policy` on the same seeds,
with its own resumable episode log, so an interrupted suite resumes where it stopped and a finished cell is
never run again.

A cell's files, under the output folder: ``cells/AXIS/LLEVEL/POLICY.json`` once finished (its identity, its
seeds, its metrics and its episodes; level 0, the nominal scenario of every axis, is one cell:
``cells/nominal/L0/POLICY.json``), ``POLICY.json.partial.jsonl`` while it runs
(:class:`~highway_lc.experiments.evaluation.episode_log.EpisodeLog`). A cell whose identity changed (another
config, model, R_p, backend or version) is run again from scratch; one asked for other seeds (``--seed``,
``--episodes``) keeps the episodes it has of them and runs the others.
"""

from __future__ import annotations

import json
import logging
import re
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from highway_lc.experiments.evaluation.episode_log import EpisodeLog
from highway_lc.experiments.evaluation.rollouts import EvaluationInterrupted, evaluate_policy
from highway_lc.experiments.evaluation.statistics import EpisodeResult, wilson_interval
from highway_lc.experiments.seeds import EVAL_SEED, FINAL_EVAL_SEED
from highway_lc.experiments.stress.ladders import AXES, Axis
from highway_lc.outputs import file_sha256, json_text, write_atomic
from highway_lc.policies.loading import model_file

logger = logging.getLogger(__name__)

#: First seed of the suite: in the final evaluations' range (never used by training, validation or tuning), 5
#: million above Table II's, so the suite's episodes are not those the README's numbers were measured on. Every
#: level and policy runs the same seeds (paired comparisons, common random numbers).
STRESS_SEED = FINAL_EVAL_SEED + 5_000_000
#: Episodes per cell by default: a rate's 95% Wilson interval is then at most +-5.6 points wide.
STRESS_EPISODES = 300


def ego_at_fault(record: dict) -> bool:
    """Whether an episode record's collision is the ego's fault.

    An episode recorded without the responsibility rule's verdict (``ego_at_fault`` missing or None: an episode log
    from before the rule) counts its collision as the ego's (conservative).

    :param record: one of :func:`~highway_lc.experiments.evaluation.statistics.summarize`'s ``per_episode``
    """
    verdict = record.get("ego_at_fault")
    return bool(record["collision"]) if verdict is None else bool(verdict)


def check_seed(seed: int) -> int:
    """``--seed``, held out from training.

    :raises ValueError: a seed in the training or periodic-evaluation range
    """
    if seed < FINAL_EVAL_SEED:
        kind = "training" if seed < EVAL_SEED else "periodic-evaluation"
        raise ValueError(f"seed {seed:,} is a {kind} seed: the stress suite needs seeds >= {FINAL_EVAL_SEED:,}")
    return seed


def rate(count: int, episodes: int) -> dict:
    """A rate and its 95% Wilson interval."""
    return {"rate": count / episodes if episodes else 0.0, "ci95": list(wilson_interval(count, episodes))}


def cell_metrics(metrics: dict) -> dict:
    """The suite's numbers of one cell, from :func:`evaluate_policy`'s metrics."""
    records = metrics["per_episode"]
    n = len(records)
    return {
        "episodes": n,
        "success": rate(sum(bool(r["success"]) for r in records), n),
        "collision": rate(sum(bool(r["collision"]) for r in records), n),
        "ego_at_fault": rate(sum(ego_at_fault(r) for r in records), n),
        "shield_intervention_rate": metrics["shield_intervention_rate"],
        "mean_episode_time": metrics["mean_episode_time"],
    }


def cell_file(out: Path, axis: Axis, level: int, label: str) -> Path:
    """Where a finished cell is kept (the label made a file name: ``ttc:3`` -> ``ttc_3``). Level 0 of every
    axis is the same nominal scenario: one cell, ``cells/nominal/L0``, run once for all axes."""
    folder = ("nominal", 0) if not axis.levels[level] else (axis.name, level)
    return out / "cells" / folder[0] / f"L{folder[1]}" / (re.sub(r"[^A-Za-z0-9+._-]", "_", label) + ".json")


def policy_digest(entry_name: str) -> dict:
    """``{"policy_sha256": ...}`` of a model file (the shipped model's too), else ``{}``."""
    path = Path(entry_name) if Path(entry_name).is_file() else model_file(entry_name)
    return {"policy_sha256": file_sha256(path)} if path.is_file() else {}


class StressRun:
    """The suite's cells over the same seeds, each resumable.

    :param out: the output folder
    :param planned: ``{label: (policy, shield, digest)}`` (policies resolved before anything runs)
    :param base_config: the config overrides every level starts from (``--config``)
    :param episodes: episodes per cell
    :param seed: first seed
    :param jobs: worker processes of each cell's evaluation
    :param backend: ``highway-env``, ``sumo`` or ``batched`` (whose episodes record every collision as at fault)
    :param shield_penalty: R_p of the shielded policies
    :param progress: progress bars on stderr
    """

    def __init__(
        self,
        out: Path,
        planned: dict[str, tuple[Any, bool, dict]],
        base_config: dict,
        episodes: int,
        seed: int,
        jobs: int = 1,
        backend: str = "highway-env",
        shield_penalty: float = -1.0,
        progress: bool = False,
    ) -> None:
        self.out, self.planned, self.base_config = out, planned, base_config
        self.episodes, self.seed, self.jobs, self.backend = episodes, seed, jobs, backend
        self.shield_penalty, self.progress = shield_penalty, progress
        self.ran_episodes = 0  # episodes this run simulated (not those of finished cells or logs)

    def identity(self, config: dict, label: str) -> dict:
        """What makes a cell's episodes, compared as JSON (so tuples and lists agree). Not the seeds: the episode
        log keys every episode by its own, so a cell run again with more episodes keeps those it has."""
        from highway_lc.version import __version__

        _, shield, digest = self.planned[label]
        identity = {
            "highway_lc": __version__,
            "policy": label,
            **digest,
            "config": config,
            "shield_penalty": self.shield_penalty if shield else None,
            "backend": self.backend,
        }
        return json.loads(json.dumps(identity, sort_keys=True))

    def run_cell(self, axis: Axis, level: int, label: str) -> dict:
        """The metrics of one cell: read when it finished before, else run (resuming its log).

        :raises EvaluationInterrupted: on Ctrl-C (the log keeps the finished episodes)
        """
        config = {**self.base_config, **axis.levels[level]}
        identity = self.identity(config, label)
        file = cell_file(self.out, axis, level, label)
        saved = _read_json(file)
        if self._is_finished(saved, identity):
            assert saved is not None
            return saved["metrics"]
        policy, shield, _ = self.planned[label]
        file.parent.mkdir(parents=True, exist_ok=True)
        log = EpisodeLog.next_to(file, identity)
        finished = log.open()
        if saved is not None and saved.get("identity") == identity:  # the same cell, other seeds: keep its episodes
            for record in saved.get("per_episode", []):
                if record["seed"] not in finished:
                    finished[record["seed"]] = EpisodeResult(**record)
                    log.append(finished[record["seed"]])
        start = time.perf_counter()
        try:
            metrics = evaluate_policy(
                policy,
                config,
                self.episodes,
                self.seed,
                shield,
                self.shield_penalty,
                progress=self.progress,
                description=f"{axis.name} L{level} {label}",
                jobs=self.jobs,
                backend=self.backend,
                finished=finished,
                on_episode=log.append,
            )
        finally:
            log.close()
        seconds = time.perf_counter() - start
        ran = sum(s not in finished for s in range(self.seed, self.seed + self.episodes))
        self.ran_episodes += ran
        # Every episode known of the cell is kept (also those of seeds not asked for now): a rerun with other
        # seeds reuses them. The metrics are of the seeds asked for.
        known = {record["seed"]: record for record in (asdict(r) for r in finished.values())}
        known.update({record["seed"]: record for record in metrics["per_episode"]})
        kept = [known[seed] for seed in sorted(known)]
        result = {
            **cell_metrics(metrics),
            "seconds_per_episode": seconds / ran if ran else None,  # of this run's episodes, at --jobs
        }
        write_atomic(
            file,
            json_text({"identity": identity, "seeds": self._seeds, "metrics": result, "per_episode": kept}).encode(),
        )
        log.remove()
        return result

    def cells(self, axes: list[str], levels: list[int] | None) -> list[tuple[Axis, int, str]]:
        """The ``(axis, level, label)`` cells that :meth:`run` runs, in its order (level 0 once: it is shared)."""
        cells, files = [], set()
        for name in axes:
            axis = AXES[name]
            for level in levels if levels is not None else range(len(axis.levels)):
                for label in self.planned:
                    file = cell_file(self.out, axis, level, label)
                    if file not in files:
                        files.add(file)
                        cells.append((axis, level, label))
        return cells

    @property
    def _seeds(self) -> dict:
        """The seeds of every cell of this run, as its saved files record them."""
        return {"seed": self.seed, "episodes": self.episodes}

    def _is_finished(self, saved: dict | None, identity: dict) -> bool:
        """Whether a cell's saved file is of this run's identity and seeds (then it is read, not run)."""
        return saved is not None and saved.get("identity") == identity and saved.get("seeds") == self._seeds

    def finished(self, axis: Axis, level: int, label: str) -> bool:
        """Whether a cell is finished with this run's identity and seeds (it will be read, not run)."""
        identity = self.identity({**self.base_config, **axis.levels[level]}, label)
        return self._is_finished(_read_json(cell_file(self.out, axis, level, label)), identity)

    def plan(self, axes: list[str], levels: list[int] | None) -> str:
        """One line: the cells and episodes :meth:`run` has to simulate, and how many are finished already."""
        cells = self.cells(axes, levels)
        done = sum(self.finished(*cell) for cell in cells)
        todo = (len(cells) - done) * self.episodes
        return (
            f"{len(cells)} cells ({len(axes)} axes x levels x {len(self.planned)} policies; level 0 shared) of "
            f"{self.episodes} episodes: {done} finished, up to {todo:,} episodes to run with --jobs {self.jobs} "
            "(cut it with --axes, --levels, --policies or --episodes)"
        )

    def run(
        self, axes: list[str], levels: list[int] | None, on_cell: Callable[[str, int, str, dict], None] | None = None
    ) -> tuple[dict, bool]:
        """Every cell of ``axes`` at ``levels`` (default: all), policy by policy within a level.

        :return: ``{axis: [{"level", "value", "overrides", "policies": {label: metrics}}]}`` and whether Ctrl-C
            stopped the suite (then the cells that finished)
        """
        results: dict[str, list[dict]] = {}
        for name in axes:
            axis = AXES[name]
            rows = results.setdefault(name, [])
            for level in levels if levels is not None else range(len(axis.levels)):
                row = {"level": level, "value": axis.values[level], "overrides": axis.levels[level], "policies": {}}
                rows.append(row)
                for label in self.planned:
                    try:
                        row["policies"][label] = self.run_cell(axis, level, label)
                    except EvaluationInterrupted:
                        logger.warning(f"interrupted in {name} level {level} {label}: the same command resumes it")
                        return results, True
                    if on_cell is not None:
                        on_cell(name, level, label, row["policies"][label])
        return results, False


def _read_json(file: Path) -> dict | None:
    try:
        data = json.loads(file.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None

"""``highway-lc tune``: Ray Tune over training seeds x a grid of training config keys.

Every trial is one ``highway-lc train`` run (:func:`highway_lc.experiments.training.train`) with its
outputs (models, checkpoints, metrics, plots, TensorBoard logs) in ``<trial dir>/run``; the trial
reports its final periodic evaluation to Tune. At the end ``summary.md`` / ``.csv`` / ``.json`` in the
experiment directory list every trial and, per grid point, the mean and standard deviation over seeds.

Resuming (``--resume``) is Tune's own restore of the experiment directory: finished trials are kept,
unfinished and errored ones run again, and a trial whose run directory holds a training checkpoint
continues it (``train --resume``) instead of starting over.

Ray: a new local Ray by default, a cluster with ``--address``; every node needs highway-lc with its
``ray`` extra in the same Python, and the experiment directory must be on storage every node sees (a
shared file system) or Tune's ``storage_path`` syncing (see the README).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from pathlib import Path
from typing import Any

#: The final-evaluation metrics each trial reports (and the summary aggregates).
METRICS = ("success_rate", "collision_rate", "average_return")
#: What a resume needs besides Tune's state: the trials' overrides, seeds, grid and resources.
SPEC_FILE = "highway_lc_tune.json"


def parse_grid(text: str) -> tuple[str, list]:
    """``"KEY=V1,V2,..."`` (values as YAML; ``env.KEY`` for env keys) as ``(KEY, [V1, V2, ...])``.

    :raises ValueError: without ``=`` or without values
    """
    key, sep, raw = text.partition("=")
    if not sep or not key.strip() or not raw.strip():
        raise ValueError(
            f"--grid {text!r} must look like KEY=V1,V2,... (e.g. learning_rate=1e-4,3e-4 or env.traffic_density=15,25)"
        )
    from highway_lc.experiments.training import parse_override

    values = []
    for item in raw.split(","):
        parsed = parse_override(f"{key.strip()}={item.strip()}")
        values.append(
            parsed["env"][key.strip()[4:]]
            if "env" in parsed and key.strip().startswith("env.")
            else parsed[key.strip()]
        )
    return key.strip(), values


def _override(key: str, value: Any) -> dict:
    """The training override of one grid value (JSON is YAML: :func:`parse_override` reads it back)."""
    from highway_lc.experiments.training import parse_override

    return parse_override(f"{key}={json.dumps(value)}")


def resolve_base(overrides: list[dict]):
    """The validated training configuration of ``overrides`` (defaults first)."""
    from highway_lc.experiments.training import TrainConfig, config_from_dict

    cfg = TrainConfig()
    for i, data in enumerate(overrides):
        cfg = config_from_dict(data, cfg, source=f"override {i}")
    return cfg


def check_grid(overrides: list[dict], seeds: list[int], grid: dict[str, list]) -> None:
    """Validate every trial's configuration before Ray starts (a bad key fails here, in one line)."""
    for values in itertools.product(seeds, *grid.values()):
        resolve_base(
            [*overrides, {"seed": values[0]}, *(_override(k, v) for k, v in zip(grid, values[1:], strict=True))]
        )


def run_trial(params: dict, overrides: list[dict], grid_keys: list[str]) -> None:
    """One Tune trial: a ``train`` run in ``<trial dir>/run`` (continued if it holds a checkpoint)."""
    from ray import tune

    from highway_lc.experiments.training import STATE_FILE, resolve_run_config, train

    out = Path(tune.get_context().get_trial_dir()) / "run"
    trial = [*overrides, {"seed": params["seed"]}, *(_override(k, params[k]) for k in grid_keys)]
    resume = (out / STATE_FILE).is_file()
    # Without a checkpoint, whatever a restarted trial left there is replaced (Tune reruns it from scratch).
    cfg, _ = resolve_run_config(out, resume, [] if resume else trial, overwrite=not resume)
    metrics = train(cfg, out, resume=resume, overwrite=not resume)
    final = metrics.get("final_evaluation") or {}
    tune.report(
        {
            **{key: float(final.get(key, math.nan)) for key in METRICS},
            "timesteps": metrics["timesteps"],
            "episodes": metrics["episodes"],
            "wall_time_s": metrics["wall_time_s"],
        }
    )


def tune_training(
    out_dir: str | Path,
    overrides: list[dict],
    seeds: list[int],
    grid: dict[str, list],
    cpus_per_trial: int = 1,
    resume: bool = False,
    address: str | None = None,
    max_concurrent: int = 0,
) -> dict:
    """Run (or resume) the experiment; write and return its summary.

    :param out_dir: the experiment directory (Tune's ``storage_path / name``)
    :param overrides: training config mappings applied to every trial (a config file, ``--set`` values)
    :param seeds: training seeds, one trial per seed and grid point
    :param grid: ``{key: values}`` of training config keys (``env.KEY`` for env keys)
    :param cpus_per_trial: CPUs Ray reserves per trial (its ``n_envs`` when the config leaves it unset)
    :param resume: restore the experiment in ``out_dir`` (Tune's restore); ``overrides``, ``seeds``,
        ``grid`` and ``cpus_per_trial`` are then the saved experiment's
    :param address: the Ray cluster (default: a new local Ray)
    :param max_concurrent: at most this many trials at once (0: as many as the CPUs allow)
    :raises ValueError: bad keys or values, nothing to resume, or an experiment already in ``out_dir``
    """
    from highway_lc.experiments.training import write_json_atomic
    from highway_lc.integrations.ray_executor import connect

    out = Path(out_dir).resolve()
    if resume:
        if not (out / SPEC_FILE).is_file():
            raise ValueError(f"nothing to resume: no tune experiment in {out}")
        spec = json.loads((out / SPEC_FILE).read_text())
        overrides, seeds, grid, cpus_per_trial = spec["overrides"], spec["seeds"], spec["grid"], spec["cpus_per_trial"]
    else:
        if (out / SPEC_FILE).exists():
            raise ValueError(f"{out} already holds a tune experiment; use --resume to continue it or another --out")
        if resolve_base(overrides).n_envs is None:
            overrides = [*overrides, {"n_envs": cpus_per_trial}]
        overrides = [*overrides, {"progress_bar": False}]  # trials share a terminal: Tune's reporter shows progress
        check_grid(overrides, seeds, grid)
        write_json_atomic(
            out / SPEC_FILE,
            {"overrides": overrides, "seeds": list(seeds), "grid": grid, "cpus_per_trial": cpus_per_trial},
        )
    from highway_lc.extras import require

    require("ray", "ray", "highway-lc tune")
    connect(address)
    from ray import tune

    trainable = tune.with_resources(
        tune.with_parameters(run_trial, overrides=overrides, grid_keys=list(grid)), {"cpu": cpus_per_trial}
    )
    if resume:
        if not tune.Tuner.can_restore(str(out)):
            raise ValueError(
                f"cannot resume {out}: Tune saved no experiment state there (interrupted before the first trial "
                "started?); remove it and start again"
            )
        tuner = tune.Tuner.restore(str(out), trainable, resume_errored=True)
    else:
        tuner = tune.Tuner(
            trainable,
            param_space={
                "seed": tune.grid_search(list(seeds)),
                **{key: tune.grid_search(values) for key, values in grid.items()},
            },
            tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent or None),
            run_config=tune.RunConfig(name=out.name, storage_path=str(out.parent)),
        )
    results = tuner.fit()
    summary = summarize_results(results, list(grid))
    write_summary(summary, out)
    return summary


def summarize_results(results, grid_keys: list[str]) -> dict:
    """Per-trial rows and their aggregate over seeds per grid point."""
    import numpy as np

    trials = []
    for result in results:
        metrics = result.metrics or {}
        trials.append(
            {
                "trial": Path(result.path).name,
                "seed": result.config["seed"],
                **{key: result.config[key] for key in grid_keys},
                **{key: metrics.get(key) for key in (*METRICS, "timesteps", "wall_time_s")},
                "error": None if result.error is None else str(result.error).splitlines()[0][:200],
                "run": str(Path(result.path) / "run"),
            }
        )
    trials.sort(key=lambda row: (tuple(json.dumps(row[k]) for k in grid_keys), row["seed"]))
    groups: dict[tuple, list[dict]] = {}
    for row in trials:
        groups.setdefault(tuple(json.dumps(row[k]) for k in grid_keys), []).append(row)
    aggregate = []
    for rows in groups.values():
        done = [r for r in rows if r["error"] is None and r["success_rate"] is not None]
        entry = {
            **{k: rows[0][k] for k in grid_keys},
            "seeds": [r["seed"] for r in done],
            "failed": len(rows) - len(done),
        }
        for key in METRICS:
            values = np.array([r[key] for r in done], dtype=float)
            entry[f"{key}_mean"] = float(values.mean()) if len(values) else None
            entry[f"{key}_std"] = float(values.std(ddof=1)) if len(values) > 1 else 0.0 if len(values) else None
        aggregate.append(entry)
    return {"grid_keys": grid_keys, "trials": trials, "aggregate": aggregate}


def _fmt(value: Any, pct: bool = False) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float):
        return f"{100 * value:.1f}" if pct else f"{value:.2f}"
    return str(value)


def summary_markdown(summary: dict) -> str:
    """The two tables: per trial, and per grid point over seeds (mean +- std)."""
    keys = summary["grid_keys"]
    lines = [
        "| trial | seed | "
        + "".join(f"{k} | " for k in keys)
        + "success (%) | collision (%) | average return | timesteps | wall time (s) | error |",
        "|---|---:|" + "---|" * len(keys) + "---:|---:|---:|---:|---:|---|",
    ]
    for r in summary["trials"]:
        lines.append(
            f"| {r['trial']} | {r['seed']} | "
            + "".join(f"{r[k]} | " for k in keys)
            + f"{_fmt(r['success_rate'], True)} | {_fmt(r['collision_rate'], True)} | {_fmt(r['average_return'])} | "
            + f"{_fmt(r['timesteps'])} | {_fmt(r['wall_time_s'])} | {r['error'] or ''} |"
        )
    lines += [
        "",
        "| "
        + "".join(f"{k} | " for k in keys)
        + "seeds | success (%) mean +- std | collision (%) mean +- std | average return mean +- std | failed |",
    ]
    lines.append("|" + "---|" * len(keys) + "---|---:|---:|---:|---:|")

    def pm(entry: dict, key: str, pct: bool) -> str:
        mean, std = entry[f"{key}_mean"], entry[f"{key}_std"]
        return "-" if mean is None else f"{_fmt(mean, pct)} +- {_fmt(std, pct)}"

    for e in summary["aggregate"]:
        lines.append(
            "| "
            + "".join(f"{e[k]} | " for k in keys)
            + f"{', '.join(map(str, e['seeds']))} | {pm(e, 'success_rate', True)} | "
            f"{pm(e, 'collision_rate', True)} | {pm(e, 'average_return', False)} | {e['failed']} |"
        )
    return "\n".join(lines)


def write_summary(summary: dict, out: Path) -> None:
    """``summary.md``, ``summary.csv`` (one row per trial) and ``summary.json`` in the experiment directory."""
    from highway_lc.experiments.training import write_json_atomic

    (out / "summary.md").write_text(summary_markdown(summary) + "\n")
    with open(out / "summary.csv", "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(summary["trials"][0]) if summary["trials"] else ["trial"])
        writer.writeheader()
        writer.writerows(summary["trials"])
    write_json_atomic(out / "summary.json", summary)

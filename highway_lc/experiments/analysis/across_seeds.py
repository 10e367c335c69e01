"""Results across training seeds (issue 17): final scores aggregated over runs with the interquartile mean
and stratified-bootstrap confidence intervals of ``rliable`` (Agarwal et al., NeurIPS 2021; the optional
``analysis`` extra), and learning curves (the paper's Figs. 5 and 6) as the mean and spread over runs,
read from the runs' ``metrics.json``.

One lucky seed is not a result: with 5 runs the IQM is the mean of the middle 3 (rliable trims 25% at
each end, ``int(0.25 * n)`` runs), robust to one outlier run, and its interval comes from resampling the
runs.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

#: Final scores read from each run's test evaluation (``evaluate --json``), as rliable's scores (higher
#: or lower is better, the table says which).
SCORES = {
    "success_rate": "success_rate",
    "collision_rate": "collision_rate",
    "average_return": "average_return",
    "average_return_to_change": "average_return_to_change",
}
#: Learning curves: (metrics.json history, row key, panel title). Fig. 5 from the per-update episode
#: means, Fig. 6 from the loss and the periodic evaluations.
CURVES = {
    "return": ("rollouts", "episode_return_mean", "cumulative total reward per episode"),
    "comfort": ("rollouts", "episode_comfort_mean", "cumulative comfort reward per episode"),
    "efficiency": ("rollouts", "episode_efficiency_mean", "cumulative efficiency reward per episode"),
    "safety": ("rollouts", "episode_safety_mean", "cumulative safety reward per episode"),
    "loss": ("rollouts", "loss", "total loss (SB3 train/loss)"),
    "success_rate": ("evaluations", "success_rate", "success rate (evaluation)"),
    "collision_rate": ("evaluations", "collision_rate", "collision rate (evaluation)"),
}
#: Points of the common timestep grid the curves are interpolated on.
GRID_POINTS = 50


def _rliable():
    from highway_lc.extras import require

    require("rliable", "analysis", "aggregating across seeds (rliable)")
    from rliable import library, metrics

    return library, metrics


def interquartile_mean(values) -> float:
    """rliable's IQM of one set of runs: the mean of the runs left after trimming 25% at each end."""
    _, metrics = _rliable()
    return float(metrics.aggregate_iqm(np.asarray(values, dtype=float).reshape(-1, 1)))


def aggregate_runs(scores: dict[str, list[float]], reps: int = 50_000, seed: int = 0) -> dict[str, dict]:
    """IQM, mean and 95% stratified-bootstrap intervals of each group's per-run scores (one task).

    :param scores: ``{group: [score of each run]}``
    :param reps: bootstrap resamples
    :param seed: numpy's global seed for rliable's bootstrap (it draws from ``np.random``), restored after
    :return: ``{group: {"runs", "values", "iqm", "iqm_ci95", "mean", "mean_ci95", "min", "max"}}``
    """
    library, metrics = _rliable()
    arrays = {}
    for group, given in scores.items():
        values = np.asarray(given, dtype=float)
        if values.ndim != 1 or len(values) == 0 or not np.isfinite(values).all():
            raise ValueError(f"group {group!r} needs one finite score per run, got {values.tolist()}")
        arrays[group] = values.reshape(-1, 1)  # rliable: (runs, tasks)

    def both(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    state = np.random.get_state()
    np.random.seed(seed)
    try:
        points, intervals = library.get_interval_estimates(arrays, both, reps=reps)
    finally:
        np.random.set_state(state)
    return {
        group: {
            "runs": len(values),
            "values": values.ravel().tolist(),
            "iqm": float(points[group][0]),
            "iqm_ci95": [float(intervals[group][0, 0]), float(intervals[group][1, 0])],
            "mean": float(points[group][1]),
            "mean_ci95": [float(intervals[group][0, 1]), float(intervals[group][1, 1])],
            "min": float(values.min()),
            "max": float(values.max()),
        }
        for group, values in arrays.items()
    }


def final_scores(evaluations: dict[str, list[dict]]) -> dict[str, dict[str, list[float]]]:
    """``{score: {group: [value per run]}}`` from each run's evaluation metrics (``evaluate --json``).

    A score some run lacks (``average_return_to_change`` of an old file) is left out.
    """
    out: dict[str, dict[str, list[float]]] = {}
    for score, key in SCORES.items():
        groups = {g: [m.get(key) for m in runs] for g, runs in evaluations.items()}
        if all(v is not None for values in groups.values() for v in values):
            out[score] = {g: [float(v) for v in values] for g, values in groups.items()}
    return out


def aggregate_final_scores(evaluations: dict[str, list[dict]], reps: int = 50_000, seed: int = 0) -> dict:
    """:func:`aggregate_runs` of every score of :func:`final_scores`: ``{score: {group: aggregate}}``."""
    return {score: aggregate_runs(groups, reps, seed) for score, groups in final_scores(evaluations).items()}


def aggregate_markdown(aggregates: dict, labels: dict[str, list[str]] | None = None) -> str:
    """The across-seeds table: one row per (score, group): IQM [95% CI], mean [95% CI], per-run values.

    :param labels: optional ``{group: [name of each run]}`` (e.g. its training seed) for the values column
    """
    lines = [
        "| score | group | runs | IQM [95% CI] | mean [95% CI] | min / max | per run |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for score, groups in aggregates.items():
        pct = score.endswith("_rate")

        def f(x: float, pct: bool = pct) -> str:
            return f"{100 * x:.1f}" if pct else f"{x:.2f}"

        for group, a in groups.items():
            names = (labels or {}).get(group) or [str(i) for i in range(a["runs"])]
            per_run = ", ".join(f"{n}: {f(v)}" for n, v in zip(names, a["values"], strict=True))
            lines.append(
                f"| {score}{' (%)' if pct else ''} | {group} | {a['runs']} | {f(a['iqm'])} [{f(a['iqm_ci95'][0])}, "
                f"{f(a['iqm_ci95'][1])}] "
                f"| {f(a['mean'])} [{f(a['mean_ci95'][0])}, {f(a['mean_ci95'][1])}] | {f(a['min'])} / {f(a['max'])} | "
                f"{per_run} |"
            )
    return "\n".join(lines)


# --------------------------------------------------------------------------------------- learning curves
def read_run_metrics(run_dir: str | Path) -> dict:
    """A run's ``metrics.json``.

    :raises ValueError: missing or not JSON (naming the file)
    """
    path = Path(run_dir) / "metrics.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"no metrics.json in {run_dir} (has the run finished or been interrupted once?)") from None
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"cannot read {path}: {error}") from None


def _series(metrics: dict, history: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    rows = [r for r in metrics.get(history, []) if r.get(key) is not None]
    return np.array([r["timesteps"] for r in rows], dtype=float), np.array([r[key] for r in rows], dtype=float)


def learning_curves(runs: dict[str, list[dict]], points: int = GRID_POINTS) -> dict:
    """Each group's curves on a common timestep grid: mean, standard deviation, min and max over its runs.

    Every run's series is linearly interpolated on the grid from 0 to the shortest run's last point of that
    series (no extrapolation: past a run's end there is no value to average).

    :param runs: ``{group: [metrics.json of each run]}``
    :param points: grid points
    :return: ``{group: {curve: {"timesteps", "mean", "std", "min", "max", "runs"}}}`` (lists), a curve
        left out when a run has no point of it
    """
    out: dict = {}
    for group, metrics_list in runs.items():
        curves = {}
        for name, (history, key, _) in CURVES.items():
            series = [_series(m, history, key) for m in metrics_list]
            if not series or any(len(x) == 0 for x, _ in series):
                continue
            start = max(x[0] for x, _ in series)
            end = min(x[-1] for x, _ in series)
            grid = np.linspace(start, end, points) if end > start else np.array([end])
            values = np.array([np.interp(grid, x, y) for x, y in series])
            curves[name] = {
                "timesteps": grid.tolist(),
                "mean": values.mean(axis=0).tolist(),
                "std": values.std(axis=0).tolist(),
                "min": values.min(axis=0).tolist(),
                "max": values.max(axis=0).tolist(),
                "runs": len(series),
            }
        out[group] = curves
    return out


def plot_curves(curves: dict, plot_dir: str | Path) -> list[Path]:
    """``rewards.png`` (Fig. 5: total, comfort, efficiency, safety) and ``training.png`` (Fig. 6: loss,
    success, collision rate): each group's mean over runs, shaded between the runs' min and max."""
    import matplotlib

    matplotlib.use("Agg")  # files only; never a display
    import matplotlib.pyplot as plt

    from highway_lc.experiments.training.plots import _save_figure_atomic

    plot_dir = Path(plot_dir)
    plot_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for file, names, shape in (
        ("rewards.png", ("return", "comfort", "efficiency", "safety"), (2, 2)),
        ("training.png", ("loss", "success_rate", "collision_rate"), (1, 3)),
    ):
        fig, axes = plt.subplots(*shape, figsize=(5 * shape[1], 3.5 * shape[0]))
        for ax, name in zip(np.ravel(axes), names, strict=True):
            for i, (group, group_curves) in enumerate(curves.items()):
                curve = group_curves.get(name)
                if curve is None:
                    continue
                color = f"C{i}"
                ax.plot(curve["timesteps"], curve["mean"], color=color, label=f"{group} (mean of {curve['runs']})")
                ax.fill_between(curve["timesteps"], curve["min"], curve["max"], color=color, alpha=0.2)
            ax.set_title(CURVES[name][2])
            ax.set_xlabel("timesteps")
            ax.grid(alpha=0.3)
            if name.endswith("_rate"):
                ax.set_ylim(-0.05, 1.05)
            if ax.lines:
                ax.legend(fontsize=8)
        fig.tight_layout()
        written.append(plot_dir / file)
        _save_figure_atomic(fig, written[-1])
    return written

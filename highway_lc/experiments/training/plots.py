"""The paper's Figs. 5 and 6 from a run's histories, written atomically."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from highway_lc.experiments.training.run_files import TrainingState, _write_atomic


def _smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average (the first points average what there is)."""
    if len(values) == 0 or window <= 1:
        return values
    cumsum = np.cumsum(np.insert(values, 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    return (cumsum[idx] - cumsum[lo]) / (idx - lo)


def plot_training(state: TrainingState, plot_dir: Path) -> list[Path]:
    """The paper's Fig. 5 (``rewards.png``) and Fig. 6 (``training.png``) from the training histories."""
    import matplotlib

    matplotlib.use("Agg")  # files only; never a display
    import matplotlib.pyplot as plt

    plot_dir.mkdir(parents=True, exist_ok=True)
    written = []
    episodes = state.episodes
    x = np.array([e["timesteps"] for e in episodes], dtype=float)
    window = max(1, len(episodes) // 50)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for ax, (key, title) in zip(
        axes.flat,
        [("return", "total"), ("comfort", "comfort"), ("efficiency", "efficiency"), ("safety", "safety")],
        strict=True,
    ):
        y = np.array([e[key] for e in episodes], dtype=float)
        if len(y):
            ax.plot(x, y, ".", ms=2, alpha=0.3, color="tab:blue")
            ax.plot(x, _smooth(y, window), color="tab:red", label=f"mean of {window} episodes")
            ax.legend(loc="lower right", fontsize=8)
        ax.set_title(f"cumulative {title} reward per episode")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("timesteps")
    fig.tight_layout()
    written.append(plot_dir / "rewards.png")
    _save_figure_atomic(fig, written[-1])

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    rx = [r["timesteps"] for r in state.rollouts if "loss" in r]
    axes[0].plot(rx, [r["loss"] for r in state.rollouts if "loss" in r], color="tab:blue")
    axes[0].set_title("total loss (SB3 train/loss)")
    ex = [e["timesteps"] for e in state.evaluations]
    axes[1].plot(ex, [e["success_rate"] for e in state.evaluations], "o-", color="tab:green")
    axes[1].set_title("success rate (evaluation)")
    axes[2].plot(ex, [e["collision_rate"] for e in state.evaluations], "o-", color="tab:red")
    axes[2].set_title("collision rate (evaluation)")
    for ax in axes:
        ax.set_xlabel("timesteps")
        ax.grid(alpha=0.3)
    for ax in axes[1:]:
        ax.set_ylim(-0.05, 1.05)
    fig.tight_layout()
    written.append(plot_dir / "training.png")
    _save_figure_atomic(fig, written[-1])
    return written


def _save_figure_atomic(fig, path: Path) -> None:
    """A PNG rendered in memory, then written atomically (a kill never leaves half an image)."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    _write_atomic(path, buffer.getvalue())

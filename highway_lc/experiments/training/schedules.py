"""Hyperparameter schedules of SB3's PPO (a function of SB3's ``progress_remaining``)."""

from __future__ import annotations

from typing import Callable


class LinearAnneal:
    """``initial`` at the start of training, 0 at its end, linear in the global progress.

    SB3 calls it with ``progress_remaining = 1 - num_timesteps / total_timesteps``, which continues across
    ``--resume`` (``learn(remaining, reset_num_timesteps=False)`` keeps the global counts).
    """

    def __init__(self, initial: float, final: float = 0.0):
        self.initial, self.final = float(initial), float(final)

    def __call__(self, progress_remaining: float) -> float:
        progress_remaining = min(max(progress_remaining, 0.0), 1.0)
        return self.final + (self.initial - self.final) * progress_remaining

    def __repr__(self) -> str:
        return f"LinearAnneal({self.initial}, {self.final})"


def _schedule(value: float, kind: str) -> float | Callable[[float], float]:
    return LinearAnneal(value) if kind == "linear" else float(value)

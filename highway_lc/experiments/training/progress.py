"""The progress bar of a training run (stderr): timesteps, steps/s and ETA, and how the finished episodes go.

SB3's own bar shows the steps only; this one adds the success rate, collision rate and mean return of
the last :data:`WINDOW` finished training episodes (behind the shield when training uses it), e.g.::

    train:  31%|███       | 163k/524k [01:02<02:18, 2.61kstep/s, last 100 episodes: success 0.41, collision 0.02, return 21.3]
"""  # noqa: E501 (a whole line of the bar)

from __future__ import annotations

import sys

import numpy as np

from highway_lc.experiments.training.run_files import TrainingState

#: Finished episodes the bar's success / collision / return are over.
WINDOW = 100


def episode_summary(episodes: list[dict], window: int = WINDOW) -> str:
    """``"last N episodes: success S, collision C, return R"`` of the last ``window`` episodes ("" for none)."""
    last = episodes[-window:]
    if not last:
        return ""
    success = np.mean([e["success"] for e in last])
    crashed = np.mean([e["crashed"] for e in last])
    returns = np.mean([e["return"] for e in last])
    return f"last {len(last)} episodes: success {success:.2f}, collision {crashed:.2f}, return {returns:.1f}"


def _progress_class():
    """The callback class (built lazily: importing SB3 pulls in torch)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class TrainingProgress(BaseCallback):
        """A tqdm bar over the run's timesteps, from the step it starts at (a resume) to ``total``.

        :param state: the run's state, whose ``episodes`` the training callback appends to
        :param total: the timesteps the run ends at
        """

        def __init__(self, state: TrainingState, total: int):
            super().__init__()
            self.state, self.total = state, total
            self.bar = None
            self._episodes = 0

        def _on_training_start(self) -> None:
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.total,
                initial=self.model.num_timesteps,
                desc="train",
                unit="step",
                unit_scale=True,
                dynamic_ncols=True,
                file=sys.stderr,
                smoothing=0.1,
            )
            self._episodes = len(self.state.episodes)

        def _on_step(self) -> bool:
            if self.bar is None:
                return True
            self.bar.update(self.num_timesteps - self.bar.n)
            if len(self.state.episodes) != self._episodes:
                self._episodes = len(self.state.episodes)
                self.bar.set_postfix_str(episode_summary(self.state.episodes), refresh=False)
            return True

        def _on_training_end(self) -> None:
            self.close()

        def close(self) -> None:
            """Close the bar (also after an interrupt, so the next line starts on its own line)."""
            if self.bar is not None:
                self.bar.close()
                self.bar = None

    return TrainingProgress

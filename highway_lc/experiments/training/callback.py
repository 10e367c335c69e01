"""The SB3 callback of a training run: episode and update histories, periodic evaluation, checkpoints,
and the rewind to the last complete update after an interrupt."""

from __future__ import annotations

import copy
import logging
import time
from pathlib import Path

import numpy as np

from highway_lc.envs.reward import REWARD_COMPONENTS  # summed per episode (Fig. 5)
from highway_lc.experiments.training.run_files import CHECKPOINT_DIR, TrainingState, save_model_atomic
from highway_lc.experiments.training.train_config import TrainConfig

logger = logging.getLogger(__name__)


# ---------------------------------------------------------------------------------------- evaluation
def evaluate(policy, cfg: TrainConfig) -> dict:
    """Periodic evaluation: :func:`highway_lc.experiments.evaluation.rollouts.evaluate_policy` on the fixed evaluation
    seeds.

    With the shield when training uses it (the paper's training curves are those of the shielded agent).
    The per-episode rows are left out (the training history keeps only the aggregates).
    """
    from highway_lc.experiments.evaluation.rollouts import evaluate_policy

    result = evaluate_policy(
        policy, cfg.env, cfg.eval_episodes, cfg.eval_seed, cfg.shield_argument, cfg.shield_penalty, backend=cfg.backend
    )
    result.pop("per_episode", None)
    return result


def _better(a: dict, b: dict | None) -> bool:
    """Evaluation ``a`` beats ``b``: higher success rate, then lower collision rate."""
    return b is None or (a["success_rate"], -a["collision_rate"]) > (b["success_rate"], -b["collision_rate"])


def _callback_class():
    """The callback class (built lazily: importing SB3 pulls in torch)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class TrainingCallback(BaseCallback):
        """Logs episodes and PPO updates, evaluates, checkpoints; all at rollout boundaries.

        :param cfg: the training configuration
        :param state: the training state, updated in place
        :param out_dir: the run's directory
        """

        def __init__(self, cfg: TrainConfig, state: TrainingState, out_dir: Path):
            super().__init__(verbose=cfg.verbose)
            self.cfg, self.state, self.out_dir = cfg, state, out_dir
            self._sums: np.ndarray | None = None  # per env: comfort, efficiency, safety, interventions
            self._segment_start = time.time()
            self._wall_base = state.wall_time
            last_eval = state.evaluations[-1]["timesteps"] if state.evaluations else None
            self._last_eval = last_eval
            self._last_checkpoint = state.num_timesteps
            self._episodes_at_rollout = len(state.episodes)
            self._snapshot: tuple | None = None  # the model at the last rollout boundary (see rewind_to_boundary)
            # perf_counter marks of the rollout in progress: collection start and end, and the time the
            # boundary's evaluation and checkpoint took (where the wall time goes: sim or learner).
            self._collect_start: float | None = None
            self._collect_end: float | None = None
            self._boundary_s = 0.0

        # --- helpers
        def wall_time(self) -> float:
            return self._wall_base + time.time() - self._segment_start

        def _record_update(self) -> None:
            """The PPO update that just ran (SB3 keeps its ``train/*`` values until the next dump)."""
            values = self.logger.name_to_value
            if "train/loss" not in values:
                return
            if self.state.rollouts and self.state.rollouts[-1]["timesteps"] == self.num_timesteps:
                return
            row = {"timesteps": int(self.num_timesteps), "wall_time": round(self.wall_time(), 2)}
            if self._collect_start is not None and self._collect_end is not None:
                row["collect_s"] = round(self._collect_end - self._collect_start, 4)
                row["update_s"] = round(time.perf_counter() - self._collect_end, 4)
                row["boundary_s"] = round(self._boundary_s, 4)
            for key, value in values.items():
                if key.startswith("train/"):
                    row[key[6:]] = float(value)
            new = self.state.episodes[self._episodes_at_rollout :]
            self._episodes_at_rollout = len(self.state.episodes)
            row["episodes"] = len(new)
            for name in ("return", *REWARD_COMPONENTS, "success", "crashed"):
                row[f"episode_{name}_mean"] = float(np.mean([e[name] for e in new])) if new else None
            self.state.rollouts.append(row)

        def evaluate_now(self) -> dict:
            result = evaluate(self.model, self.cfg)
            row = {"timesteps": int(self.num_timesteps), "wall_time": round(self.wall_time(), 2), **result}
            self.state.evaluations.append(row)
            self._last_eval = self.num_timesteps
            for key in ("success_rate", "collision_rate", "average_return"):
                self.logger.record(f"eval/{key}", result[key])
            if _better(row, self.state.best):
                self.state.best = row
                save_model_atomic(self.model, self.out_dir / "best_model.zip")
            # SB3's verbose setting also decides whether a user sees the evaluations (debug otherwise).
            level = logging.INFO if self.verbose else logging.DEBUG
            logger.log(
                level,
                f"[eval @ {self.num_timesteps}] success {result['success_rate']:.2f} collision "
                f"{result['collision_rate']:.2f}",
            )
            return row

        def checkpoint(self) -> None:
            """Model zip first, then the state pointing to it (atomic): a crash leaves a consistent pair."""
            name = f"{CHECKPOINT_DIR}/model_{int(self.num_timesteps):09d}.zip"
            save_model_atomic(self.model, self.out_dir / name)
            self.state.model = name
            self.state.num_timesteps = int(self.num_timesteps)
            self.state.wall_time = self.wall_time()
            self.state.config = self.cfg.to_dict()
            self.state.save(self.out_dir)
            self._last_checkpoint = self.num_timesteps

        def take_snapshot(self) -> None:
            """Remember the model at this rollout boundary: parameters, optimizer, step and update counts."""
            policy = self.model.policy
            self._snapshot = (
                int(self.model.num_timesteps),
                copy.deepcopy(policy.state_dict()),
                copy.deepcopy(policy.optimizer.state_dict()),
                self.model._n_updates,
            )

        def rewind_to_boundary(self) -> None:
            """After an interrupt: back to the last rollout boundary, dropping the unfinished rollout.

            Its samples were never trained on (or the update was cut short), so the checkpoint is the
            model as it was after the last complete update, at that step count: a resume then collects
            whole rollouts again and ends at ``total_timesteps``, and the interrupted rollout's episodes
            are neither in the history nor in a rollout row.
            """
            if self._snapshot is not None:
                steps, params, optimizer, n_updates = self._snapshot
                self.model.policy.load_state_dict(params)
                self.model.policy.optimizer.load_state_dict(optimizer)
                self.model.num_timesteps, self.model._n_updates = steps, n_updates
            self.num_timesteps = steps = int(self.model.num_timesteps)
            for name in ("episodes", "rollouts", "evaluations"):
                setattr(self.state, name, [row for row in getattr(self.state, name) if row["timesteps"] <= steps])

        # --- SB3 hooks
        def _on_training_start(self) -> None:
            self._sums = np.zeros((self.training_env.num_envs, len(REWARD_COMPONENTS) + 1))
            self.take_snapshot()
            if self.cfg.eval_freq and self.cfg.eval_at_start and not self.state.evaluations:
                self.evaluate_now()

        def _on_step(self) -> bool:
            infos, dones = self.locals["infos"], self.locals["dones"]
            for i, info in enumerate(infos):
                rewards = info.get("rewards", {})
                for j, name in enumerate(REWARD_COMPONENTS):
                    self._sums[i, j] += float(rewards.get(name, 0.0))
                self._sums[i, -1] += bool(info.get("shield", {}).get("intervened", False))
                if dones[i]:
                    episode = info.get("episode", {})
                    self.state.episodes.append(
                        {
                            "timesteps": int(self.num_timesteps),
                            "return": float(episode.get("r", np.nan)),
                            "length": int(episode.get("l", 0)),
                            **{name: round(float(self._sums[i, j]), 5) for j, name in enumerate(REWARD_COMPONENTS)},
                            "success": bool(info.get("is_success", False)),
                            "crashed": bool(info.get("crashed", False)),
                            "interventions": int(self._sums[i, -1]),
                        }
                    )
                    self._sums[i] = 0.0
            return True

        def _on_rollout_start(self) -> None:
            # Called after each PPO update (and before the first rollout): the boundary where nothing is pending.
            self._record_update()
            self.take_snapshot()
            start = time.perf_counter()
            self.boundary()
            self._collect_start = time.perf_counter()
            self._boundary_s = self._collect_start - start

        def _on_rollout_end(self) -> None:
            self._collect_end = time.perf_counter()

        def boundary(self) -> None:
            if self.num_timesteps == 0:
                return
            if self.cfg.eval_freq and (
                self._last_eval is None or self.num_timesteps - self._last_eval >= self.cfg.eval_freq
            ):
                self.evaluate_now()
            if self.cfg.checkpoint_freq and self.num_timesteps - self._last_checkpoint >= self.cfg.checkpoint_freq:
                self.checkpoint()

        def _on_training_end(self) -> None:
            self._record_update()

    return TrainingCallback

"""Safe PPO training (the paper's section V): SB3 PPO on the shielded scenario, with resumable runs.

One run lives in one output directory::

    out/
      config.yaml              the resolved training configuration
      checkpoint.json          the training state (steps, histories, best evaluation) -> latest checkpoint
      episodes.jsonl           one row per training episode, appended at each checkpoint (the state counts them)
      checkpoints/model_<steps>.zip, and model_<steps>.json (that checkpoint's state; the last 3 are kept)
      best_model.zip           best periodic evaluation (success rate, then lower collision rate)
      final_model.zip          the model at the end of training
      metrics.json             wall time, timesteps, final/best evaluation, per-rollout and evaluation history
      plots/rewards.png        the paper's Fig. 5: per-episode total/comfort/efficiency/safety reward vs timesteps
      plots/training.png       the paper's Fig. 6: total loss, success rate, collision rate vs timesteps
      tensorboard/             SB3's TensorBoard logs (when tensorboard is installed)

**Resuming** (``resume=True``) loads the latest checkpoint and continues: the step count, the learning-rate
schedule (a function of the *global* progress ``num_timesteps / total_timesteps``, as SB3 computes it
when ``learn(..., reset_num_timesteps=False)`` is given the remaining steps) and every history. The
checkpoint is written at rollout boundaries (after a PPO update), so nothing trained is lost; an
interrupt (Ctrl-C or SIGTERM) also writes one, of the model after the last complete update at that
update's step count: the unfinished rollout (or a half-done update) is dropped with its episodes, so a
resumed run ends at ``total_timesteps`` and counts every episode once. Every file is written atomically
(temporary file, fsync, rename); a damaged ``checkpoint.json`` or checkpoint zip is reported in one line
and the resume falls back to the newest intact checkpoint whose state copy is kept in ``checkpoints/``.

**Seeds**: training and periodic evaluation use the disjoint ranges of :mod:`highway_lc.experiments.seeds`.
"""

from __future__ import annotations

from highway_lc.experiments.training.callback import REWARD_COMPONENTS, evaluate
from highway_lc.experiments.training.loop import (
    TrainingInterrupted,
    make_vec_env,
    train,
    training_seed,
    write_outputs,
)
from highway_lc.experiments.training.plots import plot_training
from highway_lc.experiments.training.run_config import resolve_run_config
from highway_lc.experiments.training.run_files import (
    CHECKPOINT_DIR,
    EPISODES_FILE,
    RUN_OUTPUTS,
    STATE_COPIES_KEPT,
    STATE_FILE,
    TrainingState,
    check_run_outputs,
    checkpoint_exists,
    clear_run_outputs,
    existing_outputs,
    load_checkpoint,
    read_episode_log,
    save_model_atomic,
    write_json_atomic,
)
from highway_lc.experiments.training.schedules import LinearAnneal
from highway_lc.experiments.training.train_config import (
    EVAL_SEED,
    FINAL_EVAL_SEED,
    MAX_ROLLOUT_SAMPLES,
    RESUME_FIXED,
    SEED_STRIDE,
    SEGMENT_STRIDE,
    TrainConfig,
    TrainConfigError,
    config_from_dict,
    load_config_file,
    parse_override,
    validate_env_overrides,
    validate_train_config,
)

__all__ = [
    "CHECKPOINT_DIR",
    "EPISODES_FILE",
    "EVAL_SEED",
    "FINAL_EVAL_SEED",
    "LinearAnneal",
    "MAX_ROLLOUT_SAMPLES",
    "RESUME_FIXED",
    "REWARD_COMPONENTS",
    "RUN_OUTPUTS",
    "SEED_STRIDE",
    "SEGMENT_STRIDE",
    "STATE_COPIES_KEPT",
    "STATE_FILE",
    "TrainConfig",
    "TrainConfigError",
    "TrainingInterrupted",
    "TrainingState",
    "check_run_outputs",
    "checkpoint_exists",
    "clear_run_outputs",
    "config_from_dict",
    "evaluate",
    "existing_outputs",
    "load_checkpoint",
    "load_config_file",
    "make_vec_env",
    "parse_override",
    "plot_training",
    "read_episode_log",
    "resolve_run_config",
    "save_model_atomic",
    "train",
    "training_seed",
    "validate_env_overrides",
    "validate_train_config",
    "write_json_atomic",
    "write_outputs",
]

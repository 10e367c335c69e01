"""The training loop: envs and their seeds, PPO's arguments, :func:`train` with its interrupt handling, and
the metrics written at the end. A run's configuration (fresh or resumed) is :mod:`.run_config`'s."""

from __future__ import annotations

import io
import logging
import signal
import sys
import threading
from functools import partial
from pathlib import Path

import numpy as np
import yaml

from highway_lc import interrupts
from highway_lc.experiments.env_factory import make_env
from highway_lc.experiments.seeds import training_seed
from highway_lc.experiments.training.algorithms import ALGORITHMS, algorithm_class
from highway_lc.experiments.training.callback import REWARD_COMPONENTS, _callback_class
from highway_lc.experiments.training.plots import plot_training
from highway_lc.experiments.training.progress import _progress_class
from highway_lc.experiments.training.run_files import (
    INIT_MODEL_FILE,
    TrainingState,
    _remove_stale_temp_files,
    _write_atomic,
    clear_run_outputs,
    load_checkpoint,
    save_model_atomic,
    write_json_atomic,
)
from highway_lc.experiments.training.schedules import _schedule
from highway_lc.experiments.training.train_config import (
    FINAL_EVAL_SEED,
    SEGMENT_STRIDE,
    TrainConfig,
    TrainConfigError,
)

logger = logging.getLogger(__name__)


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during training (after the checkpoint is written).

    :param signum: the signal (``SIGINT`` for Ctrl-C)
    """

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


# ---------------------------------------------------------------------------------------------- envs
def make_vec_env(cfg: TrainConfig, segment: int = 0):
    """``n_envs`` training envs (SubprocVecEnv, or DummyVecEnv for one), seeded per :func:`training_seed`.

    SUMO envs always run in worker processes: libsumo runs one simulation per process, and the
    periodic evaluation opens its own in the learner's process. The batched backend's envs are one
    :class:`~highway_lc.backends.batched.sb3.BatchedSB3VecEnv` in this process, behind SB3's ``VecMonitor``.

    :raises TrainConfigError: the batched backend refuses a config key
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    n_envs = cfg.resolved_n_envs
    if cfg.backend == "batched":
        # One compiled batch in the learner's process (its envs spread over Numba's threads), not n_envs workers.
        from highway_lc.backends.batched.sb3 import BatchedSB3VecEnv

        try:
            batch = BatchedSB3VecEnv(
                n_envs,
                cfg.env,
                shield=cfg.shield_argument,
                shield_penalty=cfg.shield_penalty,
                levels=cfg.domain_randomization or None,
            )
        except ValueError as error:  # a key the kernels cannot honour
            raise TrainConfigError(f"--backend batched: {error}") from None
        batch.seed(training_seed(cfg.seed, segment))  # env i gets the seed + i, as SubprocVecEnv's worker i
        return VecMonitor(batch, info_keywords=("is_success", "crashed"))
    factory = partial(make_env, cfg.backend, cfg.env, cfg.shield_argument, cfg.shield_penalty, monitor=True)
    if n_envs == 1 and cfg.backend != "sumo":
        vec_env = DummyVecEnv([factory])
    else:
        vec_env = SubprocVecEnv([partial(_worker_env, factory)] * n_envs)
    vec_env.seed(training_seed(cfg.seed, segment))  # VecEnv.seed gives worker i the seed + i
    return vec_env


def _worker_env(factory):
    """``factory()`` in a SubprocVecEnv worker, which ignores Ctrl-C: it reaches the whole process group,
    and the learner handles it (checkpoint, then closing the workers) without a traceback from each worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return factory()


# ------------------------------------------------------------------------------------------ model
def _ppo_kwargs(cfg: TrainConfig, out_dir: Path) -> dict:
    """Hyperparameters given to PPO (fresh) or PPO.load (resume: they replace the stored ones)."""
    return {
        "n_steps": cfg.n_steps,
        "batch_size": cfg.batch_size,
        "n_epochs": cfg.n_epochs,
        "learning_rate": _schedule(cfg.learning_rate, cfg.lr_schedule),
        "clip_range": _schedule(cfg.clip_range, cfg.clip_range_schedule),
        "gamma": cfg.gamma,
        "gae_lambda": cfg.gae_lambda,
        "ent_coef": cfg.ent_coef,
        "vf_coef": cfg.vf_coef,
        "max_grad_norm": cfg.max_grad_norm,
        "normalize_advantage": cfg.normalize_advantage,
        "tensorboard_log": _tensorboard_dir(cfg, out_dir),
        "verbose": cfg.verbose,
    }


def _console_logger(verbose: int):
    """SB3's logger without files: left to itself, SB3 makes an empty ``SB3-<date>`` folder in the system's
    temporary directory for every run without TensorBoard, and leaves it there."""
    from stable_baselines3.common.logger import HumanOutputFormat, Logger

    return Logger(folder=None, output_formats=[HumanOutputFormat(sys.stdout)] if verbose else [])


def _tensorboard_dir(cfg: TrainConfig, out_dir: Path) -> str | None:
    if not cfg.tensorboard:
        return None
    from highway_lc.extras import require

    require("tensorboard", "tensorboard", "tensorboard: true (TensorBoard logs)")
    return str(out_dir / "tensorboard")


def _policy_kwargs(cfg: TrainConfig) -> dict:
    import torch

    return {
        "net_arch": dict(cfg.net_arch),
        "activation_fn": {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[cfg.activation],
    }


def load_init_parameters(model, path: str | Path) -> dict:
    """Start ``model`` from the policy and value networks of the saved model at ``path`` (``init_model``).

    Only the networks' weights are taken: the optimizer's moments and the schedules start afresh, as for
    any new run. PPO and MaskablePPO models share one network layout, so either can start the other.

    :param model: the freshly built PPO / MaskablePPO model of this run
    :param path: an SB3 model zip with the same observation and action spaces, ``net_arch`` and ``activation``;
        ``pretrained``: the shipped model (fine-tuning it, e.g. on another level)
    :return: ``{"path": ..., "sha256": ...}`` of the file, for the run's records
    :raises TrainConfigError: the file is missing, not an SB3 model, or its networks do not fit this run's
    """
    import hashlib

    from stable_baselines3.common.save_util import load_from_zip_file

    from highway_lc.policies.loading import model_file

    try:
        raw = model_file(path).read_bytes()
    except OSError as error:
        raise TrainConfigError(f"init_model {path}: {error.strerror or error}") from None
    try:
        data, params, _ = load_from_zip_file(io.BytesIO(raw), device="cpu")
    except Exception as error:  # a truncated zip, not a zip, a zip without SB3's entries
        raise TrainConfigError(f"init_model {path} is not a saved SB3 model: {type(error).__name__}: {error}") from None
    if not params or "policy" not in params:
        raise TrainConfigError(f"init_model {path} holds no policy parameters (not a saved SB3 model)")
    for space in ("observation_space", "action_space"):
        saved, ours = (data or {}).get(space), getattr(model, space)
        if saved is not None and saved != ours:
            raise TrainConfigError(f"init_model {path}: its {space} {saved} differs from this run's {ours}")
    try:
        model.policy.load_state_dict(params["policy"])
    except RuntimeError as error:  # missing / unexpected keys or other layer sizes
        first = str(error).strip().splitlines()
        raise TrainConfigError(
            f"init_model {path}: its networks do not fit this run's net_arch / activation "
            f"({first[1].strip() if len(first) > 1 else first[0]})"
        ) from None
    return {"path": str(path), "sha256": hashlib.sha256(raw).hexdigest()}  # of the bytes loaded, read once


# ------------------------------------------------------------------------------------------ train
def train(cfg: TrainConfig, out_dir: str | Path, resume: bool = False, overwrite: bool = False) -> dict:
    """Train (or continue training) Safe PPO; write checkpoints, models, metrics and plots into ``out_dir``.

    Progress messages are logged at INFO (``logging``; ``highway-lc train`` shows them on stderr).

    :param cfg: a validated configuration (:func:`resolve_run_config`)
    :param out_dir: the run's directory
    :param resume: continue from ``out_dir``'s latest intact checkpoint
    :param overwrite: first remove an earlier run's outputs from ``out_dir`` (a fresh run only)
    :return: the metrics written to ``metrics.json``
    :raises TrainingInterrupted: after writing a checkpoint, on Ctrl-C or SIGTERM
    :raises TrainConfigError: no intact checkpoint to resume from
    """
    import torch
    from stable_baselines3.common.utils import set_random_seed

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if overwrite and not resume:
        removed = clear_run_outputs(out)
        if removed:
            logger.info(f"--overwrite: removed the earlier run's {', '.join(removed)} from {out}")
    _remove_stale_temp_files(out)
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    if resume:
        state, _ = load_checkpoint(out)  # resolve_run_config already reported a fallback
        state.segment += 1
        state.finished = False
        if state.segment >= SEGMENT_STRIDE:
            raise TrainConfigError(f"a run can be resumed at most {SEGMENT_STRIDE - 1} times (its seeds would overlap)")
    else:
        state = TrainingState(config=cfg.to_dict())
    state.config = cfg.to_dict()
    set_random_seed(training_seed(cfg.seed, state.segment))
    vec_env = make_vec_env(cfg, state.segment)
    kwargs = _ppo_kwargs(cfg, out)
    try:
        algorithm = algorithm_class(cfg.algo, cfg.learner)
    except ValueError as error:
        _close(vec_env)
        raise TrainConfigError(str(error)) from None
    if resume and state.model:
        # From the bytes: SB3 given a path appends ".zip" when it cannot open it (model_x.zip.zip).
        try:
            model = algorithm.load(
                io.BytesIO((out / state.model).read_bytes()), env=vec_env, device=cfg.device, **kwargs
            )
        except Exception as error:  # a complete zip that is not an SB3 PPO model of this run
            _close(vec_env)
            raise TrainConfigError(
                f"cannot load the checkpoint {out / state.model}: {type(error).__name__}: {error}"
            ) from None
        logger.info(f"resuming {out} at {model.num_timesteps} timesteps (segment {state.segment})")
    else:
        model = algorithm("MlpPolicy", vec_env, policy_kwargs=_policy_kwargs(cfg), device=cfg.device, **kwargs)
        if cfg.init_model:
            try:
                source = load_init_parameters(model, cfg.init_model)
            except TrainConfigError:
                _close(vec_env)
                raise
            write_json_atomic(out / INIT_MODEL_FILE, source)
            logger.info(f"starting from the networks of {cfg.init_model} (sha256 {source['sha256'][:12]})")
    if kwargs["tensorboard_log"] is None:
        model.set_logger(_console_logger(cfg.verbose))
    # Only now: envs that cannot be built or an init_model that cannot be loaded leave no config.yaml behind
    # (a fresh run would refuse the directory it is in).
    _write_atomic(out / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False).encode())
    # Episodes finished after the checkpoint (before an interrupt that could not save) are dropped.
    state.episodes = [e for e in state.episodes if e["timesteps"] <= model.num_timesteps]
    state.rollouts = [r for r in state.rollouts if r["timesteps"] <= model.num_timesteps]
    state.evaluations = [r for r in state.evaluations if r["timesteps"] <= model.num_timesteps]
    callback = _callback_class()(cfg, state, out)
    progress = _progress_class()(state, cfg.final_timesteps) if cfg.progress_bar else None
    remaining = cfg.total_timesteps - model.num_timesteps
    try:
        with _sigterm_as_interrupt():
            if remaining > 0:
                model.learn(
                    total_timesteps=remaining,
                    callback=[callback, progress] if progress is not None else callback,
                    reset_num_timesteps=not resume,
                    tb_log_name=ALGORITHMS[cfg.algo][1],  # PPO_1, MaskablePPO_1 (CompiledPPO is PPO)
                )
            else:
                _attach(callback, model)
    except BaseException as interrupt:  # Ctrl-C, also as the error it surfaced as (numba compiling)
        signum = interrupts.interrupt_signal(interrupt)
        if signum is None:
            raise
        if progress is not None:
            progress.close()
        _attach(callback, model)
        callback.rewind_to_boundary()
        _close(vec_env)
        if not resume and model.num_timesteps == 0:
            # Nothing trained (e.g. stopped while the kernels compiled): leave no run behind, so that the
            # same command starts afresh instead of finding an earlier run's outputs in --out.
            clear_run_outputs(out)
            logger.info(f"interrupted before the first update: nothing to keep in {out}")
        else:
            callback.checkpoint()
            write_outputs(state, out, cfg, interrupted=True)
            logger.info(
                f"interrupted; checkpoint saved at the last complete update, {model.num_timesteps} timesteps "
                f"(the unfinished rollout is dropped); continue with --resume --out {out}"
            )
        if isinstance(interrupt, TrainingInterrupted):
            raise
        raise TrainingInterrupted(signum) from None
    # The curves end at the final model: evaluate it unless the last evaluation already did.
    if cfg.eval_freq and (not state.evaluations or state.evaluations[-1]["timesteps"] != model.num_timesteps):
        callback.evaluate_now()
    state.finished = True
    callback.checkpoint()
    save_model_atomic(model, out / "final_model.zip")
    if state.best is None:  # no evaluation at all: the final model is the best we know
        save_model_atomic(model, out / "best_model.zip")
    _close(vec_env)
    metrics = write_outputs(state, out, cfg)
    logger.info(f"trained {model.num_timesteps} timesteps in {state.wall_time:.0f} s; outputs in {out}")
    return metrics


class _sigterm_as_interrupt:
    """SIGTERM (a scheduler's or ``timeout``'s stop) raises :class:`TrainingInterrupted`, as Ctrl-C does.

    Only in the main thread (Python delivers signals there); the previous handler is restored on exit.
    """

    def __enter__(self) -> None:
        self._previous = None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._raise)

    @staticmethod
    def _raise(signum: int, frame) -> None:
        raise TrainingInterrupted(signum)

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)


def _attach(callback, model) -> None:
    """Make sure the callback knows the model and its step count (outside ``learn``, or interrupted early)."""
    if getattr(callback, "model", None) is None:
        callback.init_callback(model)
    if callback._sums is None:
        callback._sums = np.zeros((model.get_env().num_envs, len(REWARD_COMPONENTS) + 1))
    callback.num_timesteps = model.num_timesteps


def _close(vec_env) -> None:
    try:
        vec_env.close()
    except (EOFError, BrokenPipeError, ConnectionResetError):  # workers already gone (Ctrl-C reaches them too)
        pass


def _time_split(rollouts: list[dict]) -> dict:
    """Where the wall time of the PPO updates went, summed over the rollout rows that timed it (see the callback)."""
    timed = [r for r in rollouts if "collect_s" in r]
    return {
        "rollouts_timed": len(timed),
        **{key: round(sum(r[key] for r in timed), 2) for key in ("collect_s", "update_s", "boundary_s")},
    }


def _read_init_model(out_dir: Path) -> dict | None:
    """The path and digest of the model the run started from (:data:`INIT_MODEL_FILE`), if any."""
    import json

    path = out_dir / INIT_MODEL_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def write_outputs(state: TrainingState, out_dir: Path, cfg: TrainConfig, interrupted: bool = False) -> dict:
    """``metrics.json`` and the plots, from the training state."""
    final = state.evaluations[-1] if state.evaluations else None
    metrics = {
        "timesteps": state.num_timesteps,
        "total_timesteps": cfg.total_timesteps,
        "wall_time_s": round(state.wall_time, 2),
        "steps_per_second": round(state.num_timesteps / state.wall_time, 2) if state.wall_time > 0 else None,
        "segments": state.segment + 1,
        "finished": state.finished and not interrupted,
        "episodes": len(state.episodes),
        "n_envs": cfg.resolved_n_envs,
        "backend": cfg.backend,
        "time_split_s": _time_split(state.rollouts),
        "shield": cfg.shield,
        "shield_mode": cfg.shield_mode if cfg.shield else None,
        "final_evaluation": final,
        "best_evaluation": state.best,
        "seeds": {
            "training_first_reset": [training_seed(cfg.seed, s) for s in range(state.segment + 1)],
            "training_rule": "seed * 10000 + segment * 100 + worker, then the env's RNG stream",
            "evaluation": [cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes - 1],
            "reserved_final_evaluation_from": FINAL_EVAL_SEED,
        },
        "config": cfg.to_dict(),
        "init_model": _read_init_model(out_dir),
        "rollouts": state.rollouts,
        "evaluations": state.evaluations,
    }
    write_json_atomic(out_dir / "metrics.json", metrics)
    plot_training(state, out_dir / "plots")
    return metrics

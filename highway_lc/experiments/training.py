"""Safe PPO training (the paper's section V): SB3 PPO on the shielded scenario, with resumable runs.

One run lives in one output directory::

    out/
      config.yaml              the resolved training configuration
      checkpoint.json          the training state (steps, histories, best evaluation) -> latest checkpoint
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

**Seeds** (all env seeds are disjoint by construction):

- training: worker ``i`` of run seed ``s`` resets first with env seed ``s * 10_000 + segment * 100 + i``
  (``segment``: 0 for a fresh run, +1 per resume) and then follows its env's own RNG stream, as
  gymnasium does; hence ``s`` in [0, 999] and ``n_envs`` <= 100, and every training seed is < 10_000_000;
- periodic evaluation during training: episode ``k`` uses env seed ``eval_seed + k``, the same seeds at
  every evaluation, with ``eval_seed`` in [10_000_000, 20_000_000) (default 10_000_000);
- reserved for final evaluations (README numbers, ``highway-lc evaluate``): seeds >= 20_000_000
  (:data:`FINAL_EVAL_SEED`), never used by training or by periodic evaluation.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import importlib.util
import io
import json
import os
import shutil
import signal
import threading
import time
import warnings
import zipfile
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from highway_lc import config as env_schema
from highway_lc.envs.registration import BACKEND_IDS
from highway_lc.experiments.algorithms import ALGORITHMS, MASKING, algorithm_class

#: Training env seeds are below this; periodic evaluation seeds start here.
EVAL_SEED = 10_000_000
#: Seeds from here on are reserved for final evaluations (the README's numbers).
FINAL_EVAL_SEED = 20_000_000
#: Training seed layout: ``seed * SEED_STRIDE + segment * SEGMENT_STRIDE + worker``.
SEED_STRIDE, SEGMENT_STRIDE = 10_000, 100
#: Most samples of one rollout (n_steps * n_envs): its buffers are allocated up front (~0.2 KB a sample).
MAX_ROLLOUT_SAMPLES = 2**22
#: The reward components of ``info["rewards"]`` summed per episode (Fig. 5).
REWARD_COMPONENTS = ("comfort", "efficiency", "safety")

STATE_FILE = "checkpoint.json"
CHECKPOINT_DIR = "checkpoints"
#: Everything a run writes into its directory (``--overwrite`` removes these, and nothing else).
RUN_OUTPUTS = ("config.yaml", STATE_FILE, CHECKPOINT_DIR, "best_model.zip", "final_model.zip", "metrics.json", "plots", "tensorboard")
#: The state JSONs kept next to the newest checkpoint zips (the fallbacks of a damaged ``checkpoint.json``).
STATE_COPIES_KEPT = 3
PAPER_CONFIG = env_schema.CONFIGS_DIR / "ppo_paper.yaml"


class TrainConfigError(ValueError):
    """An invalid training configuration (unknown key or bad value); the message names the key."""


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during training (after the checkpoint is written).

    :param signum: the signal (``SIGINT`` for Ctrl-C)
    """

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


# ---------------------------------------------------------------------------------------------- config
@dataclass
class TrainConfig:
    """Every setting of a training run; defaults are the paper's (``configs/ppo_paper.yaml`` mirrors them).

    PPO hyperparameters follow Table I; the paper's names (``timesteps per actorbatch``, ``optim epochs``,
    ``clip parameter``) are those of OpenAI Baselines' ``pposgd_simple``, where each parallel actor
    collects ``timesteps_per_actorbatch`` steps per update: SB3's ``n_steps`` is that per-env horizon T,
    and one update uses ``n_steps * n_envs`` samples (the paper's N*T).
    """

    # --- run
    total_timesteps: int = 500_000
    n_envs: int | None = None  # None: os.cpu_count()
    seed: int = 0
    device: str = "cpu"
    torch_threads: int = 1  # the workers use the other cores; a 64x64 MLP does not need more
    backend: str = "highway-env"  # or "sumo" (the highway-lc[sumo] extra): where the training and evaluation episodes run
    algo: str = "ppo"  # or "maskable-ppo": the shield's masks remove catastrophic actions (highway_lc.experiments.algorithms)
    # --- policy (the paper does not give its network: Baselines' default MLP, 2 x 64 tanh, separate pi/vf)
    net_arch: dict = field(default_factory=lambda: {"pi": [64, 64], "vf": [64, 64]})
    activation: str = "tanh"
    # --- PPO (Table I)
    n_steps: int = 512
    batch_size: int = 64
    n_epochs: int = 10
    learning_rate: float = 1e-4
    lr_schedule: str = "linear"  # linear: annealed to 0 over total_timesteps; constant
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    clip_range_schedule: str = "constant"  # pposgd_simple also anneals it ("linear"); the paper states 0.2
    ent_coef: float = 0.0  # pposgd_simple's usual entcoeff
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    # --- safety shield (section IV-C)
    shield: bool = True
    shield_penalty: float = -1.0
    # --- periodic evaluation (Fig. 6 b, c)
    eval_freq: int = 20_000  # timesteps; evaluated at the first rollout boundary past each multiple
    eval_episodes: int = 10
    eval_seed: int = EVAL_SEED
    eval_at_start: bool = True
    # --- outputs
    checkpoint_freq: int = 20_000  # timesteps
    progress_bar: bool = True
    tensorboard: bool = True
    verbose: int = 0
    # --- env config overrides (validated by the env's schema, see highway_lc.config)
    env: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def resolved_n_envs(self) -> int:
        return self.n_envs if self.n_envs is not None else max(os.cpu_count() or 1, 1)


_FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}
#: Keys that may not change on ``--resume`` (they define the experiment, not how long or how often).
RESUME_FIXED = ("seed", "backend", "algo", "net_arch", "activation", "shield", "shield_penalty", "env", "eval_seed", "eval_episodes")


def _type_error(name: str, expected: str, value: Any) -> TrainConfigError:
    return TrainConfigError(f"training config key {name!r} must be {expected}, got {type(value).__name__} {value!r}")


def _check_int(name: str, value: Any, low: int | None = None, high: int | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise _type_error(name, "an integer", value)
    if (low is not None and value < low) or (high is not None and value > high):
        raise TrainConfigError(f"training config key {name!r} = {value!r} is out of range; allowed: [{low}, {high if high is not None else 'inf'}]")


def _check_float(name: str, value: Any, low: float | None = None, high: float | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) or value != value:
        raise _type_error(name, "a number", value)
    if not np.isfinite(value):
        raise TrainConfigError(f"training config key {name!r} = {value!r} is not a finite number")
    if (low is not None and value < low) or (high is not None and value > high):
        raise TrainConfigError(f"training config key {name!r} = {value!r} is out of range; allowed: [{low}, {high if high is not None else 'inf'}]")


def _check_choice(name: str, value: Any, choices: tuple) -> None:
    if value not in choices:
        raise TrainConfigError(f"training config key {name!r} = {value!r}; allowed: {', '.join(map(repr, choices))}")


def _check_bool(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise _type_error(name, "true or false", value)


def _check_net_arch(value: Any) -> dict:
    """Normalise ``net_arch``: a list of layer sizes (same for pi and vf) or ``{pi: [...], vf: [...]}``."""
    if isinstance(value, (list, tuple)):
        value = {"pi": list(value), "vf": list(value)}
    if not isinstance(value, dict) or set(value) != {"pi", "vf"}:
        raise TrainConfigError(f"training config key 'net_arch' must be a list of layer sizes or {{pi: [...], vf: [...]}}, got {value!r}")
    for part, layers in value.items():
        if not isinstance(layers, (list, tuple)) or not all(isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 4096 for n in layers):
            raise TrainConfigError(f"training config key 'net_arch.{part}' must be a list of layer sizes in [1, 4096], got {layers!r}")
    return {"pi": list(value["pi"]), "vf": list(value["vf"])}


def validate_env_overrides(env: Any, backend: str = "highway-env") -> dict:
    """Check ``env`` overrides against the scenario's schema (unknown key, bad value).

    :param env: the overrides
    :param backend: the backend whose env gets them (``sumo`` adds its own keys)
    :raises TrainConfigError: naming the key, prefixed ``env.``
    """
    if not isinstance(env, dict):
        raise TrainConfigError(f"training config key 'env' must be a mapping of env config keys, got {env!r}")
    extra_keys = {}
    if backend == "sumo":
        from highway_lc.backends.sumo.env import SUMO_KEYS as extra_keys  # the schema only: no SUMO import
    try:
        env_schema.validate_config({**env_schema.default_config(extra_keys), **env}, extra_keys)
    except ValueError as error:
        raise TrainConfigError(f"env: {error}") from None
    return env_schema.plain_config(env)


def validate_train_config(cfg: TrainConfig) -> TrainConfig:
    """Check every value (and normalise ``net_arch``); returns ``cfg``.

    :raises TrainConfigError: naming the first bad key
    """
    _check_int("total_timesteps", cfg.total_timesteps, 1, 10**10)
    if cfg.n_envs is not None:
        _check_int("n_envs", cfg.n_envs, 1, SEGMENT_STRIDE)
    _check_int("seed", cfg.seed, 0, EVAL_SEED // SEED_STRIDE - 1)
    _check_choice("device", cfg.device, ("cpu", "cuda", "auto"))
    _check_int("torch_threads", cfg.torch_threads, 0, 256)  # 0: leave torch's default
    _check_choice("backend", cfg.backend, tuple(BACKEND_IDS))
    _check_choice("algo", cfg.algo, tuple(ALGORITHMS))
    cfg.net_arch = _check_net_arch(cfg.net_arch)
    _check_choice("activation", cfg.activation, ("tanh", "relu"))
    _check_int("n_steps", cfg.n_steps, 2, MAX_ROLLOUT_SAMPLES)
    _check_int("batch_size", cfg.batch_size, 2, MAX_ROLLOUT_SAMPLES)
    _check_int("n_epochs", cfg.n_epochs, 1, 1000)
    _check_float("learning_rate", cfg.learning_rate, 0.0, 1.0)
    if cfg.learning_rate <= 0:
        raise TrainConfigError("training config key 'learning_rate' must be > 0")
    _check_choice("lr_schedule", cfg.lr_schedule, ("linear", "constant"))
    _check_float("gamma", cfg.gamma, 0.0, 1.0)
    _check_float("gae_lambda", cfg.gae_lambda, 0.0, 1.0)
    _check_float("clip_range", cfg.clip_range, 0.0, 10.0)
    _check_choice("clip_range_schedule", cfg.clip_range_schedule, ("linear", "constant"))
    _check_float("ent_coef", cfg.ent_coef, 0.0, 100.0)
    _check_float("vf_coef", cfg.vf_coef, 0.0, 100.0)
    _check_float("max_grad_norm", cfg.max_grad_norm, 0.0, 1e6)
    _check_bool("normalize_advantage", cfg.normalize_advantage)
    _check_bool("shield", cfg.shield)
    if cfg.algo in MASKING and not cfg.shield:
        raise TrainConfigError(f"training config key 'algo' = {cfg.algo!r} takes its action masks from the shield; it cannot run with shield: false")
    _check_float("shield_penalty", cfg.shield_penalty, -env_schema.MAX_WEIGHT, 0.0)
    _check_int("eval_freq", cfg.eval_freq, 0)  # 0: no periodic evaluation
    _check_int("eval_episodes", cfg.eval_episodes, 1, 100_000)
    _check_int("eval_seed", cfg.eval_seed, EVAL_SEED, FINAL_EVAL_SEED - 1)
    if cfg.eval_seed + cfg.eval_episodes > FINAL_EVAL_SEED:
        raise TrainConfigError(
            f"training config keys 'eval_seed' + 'eval_episodes' = {cfg.eval_seed + cfg.eval_episodes} must not reach "
            f"{FINAL_EVAL_SEED} (seeds from there on are reserved for final evaluations)"
        )
    _check_bool("eval_at_start", cfg.eval_at_start)
    _check_int("checkpoint_freq", cfg.checkpoint_freq, 0)  # 0: only at the end (and on interrupt)
    _check_bool("progress_bar", cfg.progress_bar)
    _check_bool("tensorboard", cfg.tensorboard)
    _check_int("verbose", cfg.verbose, 0, 2)
    cfg.env = validate_env_overrides(cfg.env, cfg.backend)
    n_envs = cfg.resolved_n_envs
    if n_envs > SEGMENT_STRIDE:
        raise TrainConfigError(f"n_envs = {n_envs} (os.cpu_count()) exceeds {SEGMENT_STRIDE}; set 'n_envs' explicitly")
    if cfg.n_steps * n_envs > MAX_ROLLOUT_SAMPLES:
        raise TrainConfigError(f"training config keys 'n_steps' * 'n_envs' = {cfg.n_steps * n_envs} samples per rollout exceed {MAX_ROLLOUT_SAMPLES} (its buffers would not fit in memory)")
    if cfg.n_steps * n_envs < cfg.batch_size:
        raise TrainConfigError(f"training config key 'batch_size' = {cfg.batch_size} exceeds a rollout of n_steps * n_envs = {cfg.n_steps * n_envs} samples")
    return cfg


def config_from_dict(data: dict, base: TrainConfig | None = None, source: str = "config") -> TrainConfig:
    """A validated :class:`TrainConfig`: ``base`` (default: the defaults) updated with ``data``.

    ``env`` overrides are merged key by key into the base's.

    :param data: a mapping of training config keys (e.g. a parsed YAML file)
    :param base: the configuration to update
    :param source: where ``data`` comes from, for error messages
    :raises TrainConfigError: naming an unknown key or a bad value
    """
    if not isinstance(data, dict):
        raise TrainConfigError(f"{source} must be a mapping of training config keys, got {type(data).__name__}")
    for name in data:
        if name not in _FIELDS:
            close = difflib.get_close_matches(str(name), list(_FIELDS), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise TrainConfigError(f"unknown training config key {name!r} in {source}{hint}")
    values = copy.deepcopy((base or TrainConfig()).to_dict())
    for name, value in data.items():
        if name == "env" and isinstance(value, dict) and isinstance(values["env"], dict):
            values["env"] = {**values["env"], **value}
        else:
            values[name] = copy.deepcopy(value)
    return validate_train_config(TrainConfig(**values))


def load_config_file(path: str | Path) -> dict:
    """The mapping of a training YAML file (not yet validated).

    :raises TrainConfigError: missing file, invalid YAML, not a mapping
    """
    try:
        return env_schema.read_yaml_mapping(path, what="training config")
    except ValueError as error:
        raise TrainConfigError(str(error)) from None


def parse_override(text: str) -> dict:
    """``"key=value"`` (``value`` parsed as YAML; ``env.key=value`` for an env override) as a mapping.

    :raises TrainConfigError: without ``=``
    """
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise TrainConfigError(f"override {text!r} must look like KEY=VALUE (e.g. n_steps=256 or env.traffic_density=10)")
    try:
        value = env_schema.load_yaml(raw)  # numbers as written: 3e-4 is a float
    except yaml.YAMLError:
        value = raw
    key = key.strip()
    if key.startswith("env."):
        return {"env": {key[4:]: value}}
    return {key: value}


# ----------------------------------------------------------------------------------------- schedules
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


# ---------------------------------------------------------------------------------------------- envs
def make_env(env_config: dict | None = None, shield: bool = True, shield_penalty: float = -1.0, monitor: bool = True, backend: str = "highway-env"):
    """The scenario as trained on: ``gym.make(BACKEND_IDS[backend], config=env_config)`` -> SafetyShield -> Monitor.

    :param env_config: env config overrides
    :param shield: wrap in :class:`highway_lc.SafetyShield`
    :param shield_penalty: R_p of the shield
    :param monitor: wrap in SB3's ``Monitor`` (episode return/length, ``is_success``, ``crashed``)
    :param backend: ``highway-env`` or ``sumo``
    """
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    import highway_lc  # noqa: F401  (registers the ids in worker processes)
    from highway_lc.policies.shield import SafetyShield

    env = gym.make(BACKEND_IDS[backend], config=dict(env_config or {}))
    if shield:
        env = SafetyShield(env, penalty=shield_penalty)
    if monitor:
        env = Monitor(env, info_keywords=("is_success", "crashed"))
    return env


def training_seed(seed: int, segment: int, worker: int = 0) -> int:
    """The env seed of the first reset of ``worker`` in run ``seed``, training segment ``segment``."""
    return seed * SEED_STRIDE + segment * SEGMENT_STRIDE + worker


def make_vec_env(cfg: TrainConfig, segment: int = 0):
    """``n_envs`` training envs (SubprocVecEnv, or DummyVecEnv for one), seeded per :func:`training_seed`.

    SUMO envs always run in worker processes: libsumo runs one simulation per process, and the
    periodic evaluation opens its own in the learner's process.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    n_envs = cfg.resolved_n_envs
    factory = partial(make_env, cfg.env, cfg.shield, cfg.shield_penalty, backend=cfg.backend)
    vec_env = DummyVecEnv([factory]) if n_envs == 1 and cfg.backend != "sumo" else SubprocVecEnv([factory] * n_envs)
    vec_env.seed(training_seed(cfg.seed, segment))  # VecEnv.seed gives worker i the seed + i
    return vec_env


# ---------------------------------------------------------------------------------------- evaluation
def evaluate(policy, cfg: TrainConfig) -> dict:
    """Periodic evaluation: :func:`highway_lc.experiments.evaluation.evaluate_policy` on the fixed evaluation seeds.

    With the shield when training uses it (the paper's training curves are those of the shielded agent).
    The per-episode rows are left out (the training history keeps only the aggregates).
    """
    from highway_lc.experiments.evaluation import evaluate_policy

    result = evaluate_policy(policy, cfg.env, cfg.eval_episodes, cfg.eval_seed, cfg.shield, cfg.shield_penalty, backend=cfg.backend)
    result.pop("per_episode", None)
    return result


def _better(a: dict, b: dict | None) -> bool:
    """Evaluation ``a`` beats ``b``: higher success rate, then lower collision rate."""
    return b is None or (a["success_rate"], -a["collision_rate"]) > (b["success_rate"], -b["collision_rate"])


# ------------------------------------------------------------------------------------------ files
def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` so that ``path`` holds either its old or its new content, never a partial one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as file:
        file.write(data)
        file.flush()
        os.fsync(file.fileno())
    os.replace(tmp, path)
    # The rename itself is durable only once the directory entry is on disk.
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)


def _remove_stale_temp_files(out_dir: Path) -> None:
    """Temporary files of :func:`_write_atomic` left by a killed run (never a finished output)."""
    for folder in (out_dir, out_dir / CHECKPOINT_DIR, out_dir / "plots"):
        for tmp in folder.glob(".*.tmp[0-9]*"):
            tmp.unlink(missing_ok=True)


def write_json_atomic(path: Path, data: Any) -> None:
    _write_atomic(path, (json.dumps(data, indent=1, default=_json_default) + "\n").encode())


def save_model_atomic(model, path: Path) -> None:
    """``model.save`` into memory, then an atomic write of the zip."""
    buffer = io.BytesIO()
    model.save(buffer)
    _write_atomic(path, buffer.getvalue())


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# ------------------------------------------------------------------------------------------ state
@dataclass
class TrainingState:
    """Everything a resumed run needs besides the model: counts and histories (``checkpoint.json``)."""

    config: dict
    num_timesteps: int = 0
    segment: int = 0
    wall_time: float = 0.0  # seconds of training, summed over segments
    model: str | None = None  # the latest checkpoint zip, relative to the out dir
    episodes: list = field(default_factory=list)  # one row per finished training episode
    rollouts: list = field(default_factory=list)  # one row per PPO update
    evaluations: list = field(default_factory=list)  # one row per periodic evaluation
    best: dict | None = None  # the best evaluation row
    finished: bool = False

    @classmethod
    def read(cls, path: Path, out_dir: Path) -> "TrainingState":
        """The state in ``path`` (``checkpoint.json`` or a copy in ``checkpoints/``), checked with its model zip.

        :param path: the state JSON
        :param out_dir: the run's directory (the model path in the state is relative to it)
        :raises TrainConfigError: one line naming the file and what is wrong with it
        """
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as error:
            raise TrainConfigError(f"cannot read {path}: {getattr(error, 'strerror', None) or error}") from None
        if not text.strip():
            raise TrainConfigError(f"{path} is empty")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise TrainConfigError(f"{path} is not valid JSON (truncated?): {error.msg} at line {error.lineno} column {error.colno}") from None
        if not isinstance(data, dict):
            raise TrainConfigError(f"{path} must hold a JSON object, got a JSON {type(data).__name__}")
        for name, (types, expected) in _STATE_SCHEMA.items():
            if name not in data:
                raise TrainConfigError(f"{path} is missing the key {name!r}")
            value = data[name]
            if not isinstance(value, types) or (isinstance(value, bool) and bool not in types) or (expected == "a count >= 0" and value < 0):
                raise TrainConfigError(f"{path}: key {name!r} must be {expected}, got {type(value).__name__} {value!r:.60}")
        for name in ("episodes", "rollouts", "evaluations"):
            if not all(isinstance(row, dict) and isinstance(row.get("timesteps"), int) for row in data[name]):
                raise TrainConfigError(f"{path}: key {name!r} must be a list of rows with integer 'timesteps'")
        try:
            config_from_dict(data["config"], source=f"{path} (key 'config')")
        except TrainConfigError as error:
            raise TrainConfigError(str(error)) from None
        model = out_dir / data["model"]
        if not model.is_file():
            raise TrainConfigError(f"{path}: its model {model} is missing")
        problem = _zip_problem(model)
        if problem:
            raise TrainConfigError(f"{path}: its model {model} is {problem}")
        return cls(**{k: data[k] for k in _STATE_SCHEMA})

    def save(self, out_dir: Path) -> None:
        """``checkpoint.json``, and its copy next to the model zip (the fallback if one gets damaged)."""
        data = dataclasses.asdict(self)
        copy_path = (out_dir / self.model).with_suffix(".json")
        write_json_atomic(copy_path, data)
        write_json_atomic(out_dir / STATE_FILE, data)
        for old in sorted((out_dir / CHECKPOINT_DIR).glob("model_*.json"))[:-STATE_COPIES_KEPT]:
            old.unlink(missing_ok=True)


#: The keys of ``checkpoint.json``: accepted types, and what the error says they must be.
_STATE_SCHEMA: dict[str, tuple[tuple, str]] = {
    "config": ((dict,), "a mapping of training config keys"),
    "num_timesteps": ((int,), "a count >= 0"),
    "segment": ((int,), "a count >= 0"),
    "wall_time": ((int, float), "a number of seconds"),
    "model": ((str,), "the path of a checkpoint zip"),
    "episodes": ((list,), "a list"),
    "rollouts": ((list,), "a list"),
    "evaluations": ((list,), "a list"),
    "best": ((dict, type(None)), "an evaluation row or null"),
    "finished": ((bool,), "true or false"),
}


def _zip_problem(path: Path) -> str | None:
    """What is wrong with a model zip (``None``: it is a complete zip archive)."""
    try:
        with zipfile.ZipFile(path) as archive:
            damaged = archive.testzip()  # reads every member and checks its CRC
    except (zipfile.BadZipFile, OSError, EOFError) as error:
        return f"not a complete zip archive (truncated?): {error}"
    return f"damaged (member {damaged!r} fails its CRC check)" if damaged else None


def checkpoint_exists(out_dir: str | Path) -> bool:
    """``out_dir`` holds a run to resume (``checkpoint.json`` or one of its copies)."""
    out = Path(out_dir)
    return (out / STATE_FILE).is_file() or any((out / CHECKPOINT_DIR).glob("model_*.json"))


def load_checkpoint(out_dir: str | Path) -> tuple[TrainingState, str | None]:
    """The run's latest intact checkpoint: ``checkpoint.json``, else the newest intact copy in ``checkpoints/``.

    :param out_dir: the run's directory
    :return: the state and, when it fell back to an earlier checkpoint, a one-line note saying why
    :raises TrainConfigError: no intact checkpoint (the message names the file and its problem)
    """
    out = Path(out_dir)
    try:
        return TrainingState.read(out / STATE_FILE, out), None
    except TrainConfigError as error:
        problem = error
    for candidate in sorted((out / CHECKPOINT_DIR).glob("model_*.json"), reverse=True):
        try:
            state = TrainingState.read(candidate, out)
        except TrainConfigError:
            continue
        return state, f"{problem}; falling back to the checkpoint {candidate} ({state.num_timesteps} timesteps)"
    raise problem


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
            if self.verbose:
                print(f"[eval @ {self.num_timesteps}] success {result['success_rate']:.2f} collision {result['collision_rate']:.2f}")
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
            self.boundary()

        def boundary(self) -> None:
            if self.num_timesteps == 0:
                return
            if self.cfg.eval_freq and (self._last_eval is None or self.num_timesteps - self._last_eval >= self.cfg.eval_freq):
                self.evaluate_now()
            if self.cfg.checkpoint_freq and self.num_timesteps - self._last_checkpoint >= self.cfg.checkpoint_freq:
                self.checkpoint()

        def _on_training_end(self) -> None:
            self._record_update()

    return TrainingCallback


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


def _tensorboard_dir(cfg: TrainConfig, out_dir: Path) -> str | None:
    if not cfg.tensorboard:
        return None
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        warnings.warn("tensorboard is not installed: no TensorBoard logs (pip install tensorboard)", stacklevel=2)
        return None
    return str(out_dir / "tensorboard")


def _policy_kwargs(cfg: TrainConfig) -> dict:
    import torch

    return {"net_arch": dict(cfg.net_arch), "activation_fn": {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[cfg.activation]}


# ------------------------------------------------------------------------------------------ train
def existing_outputs(out_dir: str | Path) -> list[str]:
    """The names of :data:`RUN_OUTPUTS` present in ``out_dir``."""
    out = Path(out_dir)
    return [name for name in RUN_OUTPUTS if (out / name).exists()]


def clear_run_outputs(out_dir: str | Path) -> list[str]:
    """Remove an earlier run's outputs (only :data:`RUN_OUTPUTS`; other files stay); returns their names."""
    out = Path(out_dir)
    removed = existing_outputs(out)
    for name in removed:
        path = out / name
        shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()
    return removed


def resolve_run_config(
    out_dir: str | Path, resume: bool, overrides: list[dict], overwrite: bool = False, on_message: Callable[[str], None] | None = None
) -> tuple[TrainConfig, list[str]]:
    """The configuration of a run: defaults (fresh) or the saved one (resume), updated by ``overrides``.

    :param out_dir: the run's directory
    :param resume: continue the run in ``out_dir``
    :param overrides: mappings applied in order (a config file, then command-line values)
    :param overwrite: a fresh run may replace the outputs of an earlier one in ``out_dir``
    :param on_message: where a note goes when the resume falls back to an earlier checkpoint
    :return: the configuration and the names of keys a resume changed
    :raises TrainConfigError: bad keys/values, no (intact) run to resume, a fixed key changed on resume,
        or a fresh run into a directory that holds a run's outputs (without ``overwrite``)
    """
    out = Path(out_dir)
    if resume:
        if overwrite:
            raise TrainConfigError("--overwrite starts a new run; it cannot be combined with --resume")
        if not checkpoint_exists(out):
            raise TrainConfigError(f"nothing to resume: no {STATE_FILE} in {out}")
        state, note = load_checkpoint(out)
        if note and on_message:
            on_message(note)
        saved = config_from_dict(state.config)
        cfg = saved
        for i, data in enumerate(overrides):
            cfg = config_from_dict(data, cfg, source=f"override {i}")
        changed = [k for k in _FIELDS if getattr(cfg, k) != getattr(saved, k)]
        fixed = [k for k in changed if k in RESUME_FIXED]
        if fixed:
            raise TrainConfigError(f"--resume cannot change {', '.join(fixed)} (saved run: {', '.join(f'{k}={getattr(saved, k)!r}' for k in fixed)})")
        return cfg, changed
    if not overwrite:
        if checkpoint_exists(out):
            raise TrainConfigError(f"{out} already holds a training run; use --resume to continue it, --overwrite to replace it, or another --out")
        found = existing_outputs(out)
        if found:
            raise TrainConfigError(
                f"{out} holds the outputs of an earlier run ({', '.join(found)}) but no {STATE_FILE} to resume; "
                "use --overwrite to replace them, or another --out"
            )
    cfg = TrainConfig()
    for i, data in enumerate(overrides):
        cfg = config_from_dict(data, cfg, source=f"override {i}")
    return validate_train_config(cfg), []


def train(cfg: TrainConfig, out_dir: str | Path, resume: bool = False, on_message: Callable[[str], None] = print, overwrite: bool = False) -> dict:
    """Train (or continue training) Safe PPO; write checkpoints, models, metrics and plots into ``out_dir``.

    :param cfg: a validated configuration (:func:`resolve_run_config`)
    :param out_dir: the run's directory
    :param resume: continue from ``out_dir``'s latest intact checkpoint
    :param on_message: where progress messages go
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
            on_message(f"--overwrite: removed the earlier run's {', '.join(removed)} from {out}")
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
    _write_atomic(out / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False).encode())

    set_random_seed(training_seed(cfg.seed, state.segment))
    vec_env = make_vec_env(cfg, state.segment)
    kwargs = _ppo_kwargs(cfg, out)
    try:
        algorithm = algorithm_class(cfg.algo)
    except ValueError as error:
        _close(vec_env)
        raise TrainConfigError(str(error)) from None
    if resume and state.model:
        # From the bytes: SB3 given a path appends ".zip" when it cannot open it (model_x.zip.zip).
        try:
            model = algorithm.load(io.BytesIO((out / state.model).read_bytes()), env=vec_env, device=cfg.device, **kwargs)
        except Exception as error:  # a complete zip that is not an SB3 model of this run's algorithm
            _close(vec_env)
            raise TrainConfigError(f"cannot load the checkpoint {out / state.model}: {type(error).__name__}: {error}") from None
        on_message(f"resuming {out} at {model.num_timesteps} timesteps (segment {state.segment})")
    else:
        model = algorithm("MlpPolicy", vec_env, policy_kwargs=_policy_kwargs(cfg), device=cfg.device, **kwargs)
    # Episodes finished after the checkpoint (before an interrupt that could not save) are dropped.
    state.episodes = [e for e in state.episodes if e["timesteps"] <= model.num_timesteps]
    state.rollouts = [r for r in state.rollouts if r["timesteps"] <= model.num_timesteps]
    state.evaluations = [r for r in state.evaluations if r["timesteps"] <= model.num_timesteps]
    callback = _callback_class()(cfg, state, out)
    remaining = cfg.total_timesteps - model.num_timesteps
    try:
        with _sigterm_as_interrupt():
            if remaining > 0:
                model.learn(
                    total_timesteps=remaining,
                    callback=callback,
                    reset_num_timesteps=not resume,
                    tb_log_name=algorithm.__name__,
                    progress_bar=cfg.progress_bar and _progress_bar_available(),
                )
            else:
                _attach(callback, model)
    except KeyboardInterrupt as interrupt:
        _attach(callback, model)
        callback.rewind_to_boundary()
        callback.checkpoint()
        write_outputs(state, out, cfg, interrupted=True)
        on_message(
            f"interrupted; checkpoint saved at the last complete update, {model.num_timesteps} timesteps "
            f"(the unfinished rollout is dropped); continue with --resume --out {out}"
        )
        _close(vec_env)
        if isinstance(interrupt, TrainingInterrupted):
            raise
        raise TrainingInterrupted(signal.SIGINT) from None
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
    on_message(f"trained {model.num_timesteps} timesteps in {state.wall_time:.0f} s; outputs in {out}")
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


def _progress_bar_available() -> bool:
    """SB3's progress bar needs tqdm and rich (dependencies of highway-lc): without them, train without it."""
    missing = [name for name in ("tqdm", "rich") if importlib.util.find_spec(name) is None]
    if missing:
        warnings.warn(f"no progress bar: {' and '.join(missing)} not installed (pip install {' '.join(missing)})", stacklevel=2)
    return not missing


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
        "shield": cfg.shield,
        "final_evaluation": final,
        "best_evaluation": state.best,
        "seeds": {
            "training_first_reset": [training_seed(cfg.seed, s) for s in range(state.segment + 1)],
            "training_rule": "seed * 10000 + segment * 100 + worker, then the env's RNG stream",
            "evaluation": [cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes - 1],
            "reserved_final_evaluation_from": FINAL_EVAL_SEED,
        },
        "config": cfg.to_dict(),
        "rollouts": state.rollouts,
        "evaluations": state.evaluations,
    }
    write_json_atomic(out_dir / "metrics.json", metrics)
    plot_training(state, out_dir / "plots")
    return metrics


# ------------------------------------------------------------------------------------------ plots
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
    for ax, (key, title) in zip(axes.flat, [("return", "total"), ("comfort", "comfort"), ("efficiency", "efficiency"), ("safety", "safety")]):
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

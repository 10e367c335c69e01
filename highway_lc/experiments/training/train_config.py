"""The training configuration: :class:`TrainConfig` (defaults: the paper's Table I), its checks, YAML files
and ``--set KEY=VALUE`` overrides; the seed ranges of training and evaluation."""

from __future__ import annotations

import copy
import dataclasses
import difflib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from highway_lc import config as env_schema
from highway_lc.envs.registration import BACKEND_IDS
from highway_lc.experiments.algorithms import ALGORITHMS, MASKING

#: Training env seeds are below this; periodic evaluation seeds start here.
EVAL_SEED = 10_000_000
#: Seeds from here on are reserved for final evaluations (the README's numbers).
FINAL_EVAL_SEED = 20_000_000
#: Training seed layout: ``seed * SEED_STRIDE + segment * SEGMENT_STRIDE + worker``.
SEED_STRIDE, SEGMENT_STRIDE = 10_000, 100
#: Most samples of one rollout (n_steps * n_envs): its buffers are allocated up front (~0.2 KB a sample).
MAX_ROLLOUT_SAMPLES = 2**22
PAPER_CONFIG = env_schema.CONFIGS_DIR / "ppo_paper.yaml"


class TrainConfigError(ValueError):
    """An invalid training configuration (unknown key or bad value); the message names the key."""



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

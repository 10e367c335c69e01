"""The training configuration: :class:`TrainConfig` (defaults: the paper's Table I), its checks, YAML files
and ``--set KEY=VALUE`` overrides; the seed ranges are in :mod:`highway_lc.experiments.seeds`."""

from __future__ import annotations

import copy
import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from highway_lc import config as env_schema
from highway_lc.envs.backend_config import validate_overrides
from highway_lc.envs.registration import BACKEND_IDS
from highway_lc.experiments.seeds import (  # noqa: F401  (re-exported: the seed layout is part of the training API)
    EVAL_SEED,
    FINAL_EVAL_SEED,
    MAX_RUN_SEEDS,
    SEED_STRIDE,
    SEGMENT_STRIDE,
)
from highway_lc.experiments.training.algorithms import ALGORITHMS, MASKING

#: Default ``n_envs`` of the batched backend: one batch in one process, its envs over Numba's threads.
BATCHED_N_ENVS = 64
#: Most samples of one rollout (n_steps * n_envs): its buffers are allocated up front (~0.2 KB a sample).
MAX_ROLLOUT_SAMPLES = 2**22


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
    n_envs: int | None = None  # None: os.cpu_count(); batched backend: BATCHED_N_ENVS
    seed: int = 0
    device: str = "cpu"
    torch_threads: int = 1  # the workers use the other cores; a 64x64 MLP does not need more
    # Where the episodes run: batched (compiled envs in one process, ~10x+ highway-env's steps/s), highway-env,
    # or sumo (the highway-lc[sumo] extra).
    backend: str = "batched"
    algo: str = "ppo"  # or "maskable-ppo": the shield's masks remove catastrophic actions (training.algorithms)
    # PPO's update: compiled (training.compiled_ppo: SB3's minibatch steps in one Numba call, the same parameters
    # to float32 rounding, the update ~6.8x faster: benchmarks/PROFILE.md sections 7, 8), or torch (SB3's own);
    # maskable-ppo always runs sb3-contrib's
    learner: str = "compiled"
    # --- policy (the paper does not give its network: Baselines' default MLP, 2 x 64 tanh, separate pi/vf)
    net_arch: dict = field(default_factory=lambda: {"pi": [64, 64], "vf": [64, 64]})
    activation: str = "tanh"
    # A saved model (.zip) whose policy and value networks start a fresh run (a curriculum: continue a model
    # under another shield penalty, algorithm or level); the optimizer and the schedules start afresh.
    init_model: str | None = None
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
    shield_mode: str = "model"  # SafetyShield's mode: model (the paper's) or worst-case (policies.worst_case)
    shield_penalty: float = -1.0
    # --- periodic evaluation (Fig. 6 b, c)
    eval_freq: int = 20_000  # timesteps; evaluated at the first rollout boundary past each multiple
    eval_episodes: int = 10
    eval_seed: int = EVAL_SEED
    eval_at_start: bool = True
    # --- outputs
    checkpoint_freq: int = 20_000  # timesteps
    progress_bar: bool = True
    tensorboard: bool = False  # SB3's TensorBoard logs: the highway-lc[tensorboard] extra
    verbose: int = 0
    # --- env config overrides (validated by the env's schema, see highway_lc.config)
    env: dict = field(default_factory=dict)
    # Domain randomisation (batched backend): stress overrides of ``env`` per training env, env i gets item
    # i % len (round-robin; ``{}``: the nominal level). The periodic evaluation stays on ``env``.
    domain_randomization: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def resolved_n_envs(self) -> int:
        """``n_envs``; None: one env process per core, or :data:`BATCHED_N_ENVS` envs of one batch on ``batched``."""
        if self.n_envs is not None:
            return self.n_envs
        return BATCHED_N_ENVS if self.backend == "batched" else max(os.cpu_count() or 1, 1)

    @property
    def shield_argument(self) -> bool | str:
        """The ``shield`` argument of the env factory and the evaluations: False, or the shield's mode."""
        return self.shield_mode if self.shield else False

    @property
    def final_timesteps(self) -> int:
        """Where the run ends: PPO collects whole rollouts of ``n_steps * n_envs`` samples, so
        ``total_timesteps`` rounded up to a multiple of one."""
        rollout = self.n_steps * self.resolved_n_envs
        return -(-self.total_timesteps // rollout) * rollout


_FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}
#: Keys that may not change on ``--resume`` (they define the experiment, not how long or how often).
RESUME_FIXED = (
    "seed",
    "backend",
    "algo",
    "net_arch",
    "activation",
    "init_model",
    "shield",
    "shield_mode",
    "shield_penalty",
    "env",
    "domain_randomization",
    "eval_seed",
    "eval_episodes",
)


_DEFAULTS = TrainConfig().to_dict()
#: (name, accepted types, bounds) of each training key; ``net_arch`` and ``env`` also have their own checks
#: (a layer list, the env's schema).
_TRAIN_RULES: list[tuple[str, type | tuple, dict[str, Any]]] = [
    ("total_timesteps", int, dict(low=1, high=10**10)),
    ("n_envs", int, dict(low=1, high=SEGMENT_STRIDE, nullable=True)),  # null: os.cpu_count()
    ("seed", int, dict(low=0, high=MAX_RUN_SEEDS - 1)),
    ("device", str, dict(choices=("cpu", "cuda", "auto"))),
    ("torch_threads", int, dict(low=0, high=256)),  # 0: leave torch's default
    ("backend", str, dict(choices=tuple(BACKEND_IDS))),
    ("algo", str, dict(choices=tuple(ALGORITHMS))),
    ("learner", str, dict(choices=("compiled", "torch"))),
    ("net_arch", (dict, list, tuple), {}),
    ("activation", str, dict(choices=("tanh", "relu"))),
    ("init_model", str, dict(nullable=True)),  # the file is checked when the run starts (see loop.py)
    ("n_steps", int, dict(low=2, high=MAX_ROLLOUT_SAMPLES)),
    ("batch_size", int, dict(low=2, high=MAX_ROLLOUT_SAMPLES)),
    ("n_epochs", int, dict(low=1, high=1000)),
    ("learning_rate", env_schema.Number, dict(low=0.0, high=1.0)),  # and > 0: see validate_train_config
    ("lr_schedule", str, dict(choices=("linear", "constant"))),
    ("gamma", env_schema.Number, dict(low=0.0, high=1.0)),
    ("gae_lambda", env_schema.Number, dict(low=0.0, high=1.0)),
    ("clip_range", env_schema.Number, dict(low=0.0, high=10.0)),
    ("clip_range_schedule", str, dict(choices=("linear", "constant"))),
    ("ent_coef", env_schema.Number, dict(low=0.0, high=100.0)),
    ("vf_coef", env_schema.Number, dict(low=0.0, high=100.0)),
    ("max_grad_norm", env_schema.Number, dict(low=0.0, high=1e6)),
    ("normalize_advantage", bool, {}),
    ("shield", bool, {}),
    ("shield_mode", str, dict(choices=("model", "worst-case"))),
    ("shield_penalty", env_schema.Number, dict(low=-env_schema.MAX_WEIGHT, high=0.0)),
    ("eval_freq", int, dict(low=0)),  # 0: no periodic evaluation
    ("eval_episodes", int, dict(low=1, high=100_000)),
    ("eval_seed", int, dict(low=EVAL_SEED, high=FINAL_EVAL_SEED - 1)),
    ("eval_at_start", bool, {}),
    ("checkpoint_freq", int, dict(low=0)),  # 0: only at the end (and on interrupt)
    ("progress_bar", bool, {}),
    ("tensorboard", bool, {}),
    ("verbose", int, dict(low=0, high=2)),
    ("env", dict, {}),
    ("domain_randomization", list, {}),
]
#: The schema of the training keys (the defaults are :class:`TrainConfig`'s), checked as the env's keys are.
TRAIN_KEYS: dict[str, env_schema.Key] = {
    name: env_schema.Key(_DEFAULTS[name], kind, **bounds) for name, kind, bounds in _TRAIN_RULES
}
assert set(TRAIN_KEYS) == set(_FIELDS), "every TrainConfig field has one schema row"


def _check_net_arch(value: Any) -> dict:
    """Normalise ``net_arch``: a list of layer sizes (same for pi and vf) or ``{pi: [...], vf: [...]}``."""
    if isinstance(value, (list, tuple)):
        value = {"pi": list(value), "vf": list(value)}
    if isinstance(value, dict):  # a typo (e.g. 'pj') named with a suggestion, not as a wrong shape
        try:
            env_schema.check_names(value, dict.fromkeys(("pi", "vf")), "training config 'net_arch'")
        except ValueError as error:
            raise TrainConfigError(str(error)) from None
    if not isinstance(value, dict) or set(value) != {"pi", "vf"}:
        raise TrainConfigError(
            f"training config key 'net_arch' must be a list of layer sizes or {{pi: [...], vf: [...]}}, got "
            f"{env_schema.short_text(repr(value), 80)}"
        )
    for part, layers in value.items():
        if not isinstance(layers, (list, tuple)) or not all(
            isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 4096 for n in layers
        ):
            raise TrainConfigError(
                f"training config key 'net_arch.{part}' must be a list of layer sizes in [1, 4096], got "
                f"{env_schema.short_text(repr(layers), 80)}"
            )
    return {"pi": list(value["pi"]), "vf": list(value["vf"])}


def validate_env_overrides(env: Any, backend: str = "highway-env") -> dict:
    """Check ``env`` overrides against the scenario's schema (unknown key, bad value).

    :param env: the overrides
    :param backend: the backend whose env gets them (``sumo`` adds its own keys)
    :raises TrainConfigError: naming the key, prefixed ``env.``
    """
    if not isinstance(env, dict):
        raise TrainConfigError(f"training config key 'env' must be a mapping of env config keys, got {env!r}")
    try:
        return validate_overrides(env, backend)
    except ValueError as error:
        raise TrainConfigError(f"env: {error}") from None


def _check_domain_randomization(cfg: TrainConfig) -> list:
    """``domain_randomization`` checked as the batch that gets it checks it (after ``env``).

    :raises TrainConfigError: not the batched backend, or a level the batch refuses (the message names the key)
    """
    levels = cfg.domain_randomization
    if not levels:
        return []
    if cfg.backend != "batched":
        raise TrainConfigError(
            "training config key 'domain_randomization' needs backend: batched (one batch holds envs at different "
            f"levels), got backend: {cfg.backend}"
        )
    from highway_lc.backends.batched.accepts import batched_config  # (the batched backend's Numba kernels)
    from highway_lc.backends.batched.drivers import level_configs

    try:
        for full in level_configs(batched_config(cfg.env), levels, len(levels)):
            batched_config(full)
    except ValueError as error:
        raise TrainConfigError(f"domain_randomization: {error}") from None
    return [{name: env_schema.plain_value(value) for name, value in level.items()} for level in levels]


def validate_train_config(cfg: TrainConfig) -> TrainConfig:
    """Check every value (and normalise ``net_arch``); returns ``cfg``.

    :raises TrainConfigError: naming the first bad key
    """
    values = {name: env_schema.plain_value(value) for name, value in cfg.to_dict().items()}
    if not isinstance(values["env"], dict):  # the message says what the mapping holds
        raise TrainConfigError(f"training config key 'env' must be a mapping of env config keys, got {values['env']!r}")
    try:
        env_schema.check_values(values, TRAIN_KEYS, what="training config")
    except ValueError as error:
        raise TrainConfigError(str(error)) from None
    for name in TRAIN_KEYS:
        if name not in ("net_arch", "env"):  # numpy scalars as Python numbers: the saved config.yaml stays plain
            setattr(cfg, name, values[name])
    cfg.net_arch = _check_net_arch(cfg.net_arch)
    if cfg.algo in MASKING and not cfg.shield:
        raise TrainConfigError(
            f"training config key 'algo' = {cfg.algo!r} takes its action masks from the shield; it cannot run with "
            "shield: false"
        )
    if cfg.init_model is not None and not cfg.init_model.strip():
        raise TrainConfigError("training config key 'init_model' must be the path of a saved model (.zip) or null")
    if cfg.learning_rate <= 0:
        raise TrainConfigError("training config key 'learning_rate' must be > 0")
    if cfg.eval_seed + cfg.eval_episodes > FINAL_EVAL_SEED:
        raise TrainConfigError(
            f"training config keys 'eval_seed' + 'eval_episodes' = {cfg.eval_seed + cfg.eval_episodes} must not reach "
            f"{FINAL_EVAL_SEED} (seeds from there on are reserved for final evaluations)"
        )
    cfg.env = validate_env_overrides(cfg.env, cfg.backend)
    cfg.domain_randomization = _check_domain_randomization(cfg)
    n_envs = cfg.resolved_n_envs
    if n_envs > SEGMENT_STRIDE:
        raise TrainConfigError(f"n_envs = {n_envs} (os.cpu_count()) exceeds {SEGMENT_STRIDE}; set 'n_envs' explicitly")
    if cfg.n_steps * n_envs > MAX_ROLLOUT_SAMPLES:
        raise TrainConfigError(
            f"training config keys 'n_steps' * 'n_envs' = {cfg.n_steps * n_envs} samples per rollout exceed "
            f"{MAX_ROLLOUT_SAMPLES} (its buffers would not fit in memory)"
        )
    if cfg.n_steps * n_envs < cfg.batch_size:
        raise TrainConfigError(
            f"training config key 'batch_size' = {cfg.batch_size} exceeds a rollout of n_steps * n_envs = "
            f"{cfg.n_steps * n_envs} samples"
        )
    return cfg


def config_from_dict(
    data: dict, base: TrainConfig | None = None, source: str = "config", validate: bool = True
) -> TrainConfig:
    """A validated :class:`TrainConfig`: ``base`` (default: the defaults) updated with ``data``.

    ``env`` overrides are merged key by key into the base's.

    :param data: a mapping of training config keys (e.g. a parsed YAML file)
    :param base: the configuration to update
    :param source: where ``data`` comes from, for error messages
    :param validate: check the values (False: only the key names, for a chain of overrides whose result
        is checked once: ``--set n_steps=8 --backend batched`` is valid with the batched backend's 64 envs)
    :raises TrainConfigError: naming an unknown key or a bad value
    """
    if not isinstance(data, dict):
        raise TrainConfigError(f"{source} must be a mapping of training config keys, got {type(data).__name__}")
    try:
        env_schema.check_names(data, TRAIN_KEYS, what="training config", source=source)
    except ValueError as error:
        raise TrainConfigError(str(error)) from None
    values = copy.deepcopy((base or TrainConfig()).to_dict())
    for name, value in data.items():
        if name == "env" and isinstance(value, dict) and isinstance(values["env"], dict):
            values["env"] = {**values["env"], **value}
        else:
            values[name] = copy.deepcopy(value)
    cfg = TrainConfig(**values)
    return validate_train_config(cfg) if validate else cfg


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
        raise TrainConfigError(
            f"override {text!r} must look like KEY=VALUE (e.g. n_steps=256 or env.traffic_density=10)"
        )
    try:
        value = env_schema.load_yaml(raw)  # numbers as written: 3e-4 is a float
    except yaml.YAMLError:
        value = raw
    key = key.strip()
    if key.startswith("env."):
        return {"env": {key[4:]: value}}
    return {key: value}

"""A run's configuration: the defaults (a fresh run) or the saved one (a resume), updated by the config file and
the command line, and checked against what the run directory already holds."""

from __future__ import annotations

import logging
from pathlib import Path

from highway_lc.experiments.training.run_files import STATE_FILE, checkpoint_exists, existing_outputs, load_checkpoint
from highway_lc.experiments.training.train_config import (
    _FIELDS,
    RESUME_FIXED,
    TrainConfig,
    TrainConfigError,
    config_from_dict,
    validate_train_config,
)

logger = logging.getLogger(__name__)


def resolve_run_config(
    out_dir: str | Path, resume: bool, overrides: list[dict], overwrite: bool = False
) -> tuple[TrainConfig, list[str]]:
    """:func:`_resolve_run_config`, saying so when the run would end past ``total_timesteps`` (a warning
    when by more than 10%: the default 500,000 ends at 524,288 on the batched backend's 64 x 512 rollouts)."""
    cfg, changed = _resolve_run_config(out_dir, resume, overrides, overwrite)
    if cfg.final_timesteps != cfg.total_timesteps:
        level = logging.WARNING if cfg.final_timesteps > 1.1 * cfg.total_timesteps else logging.INFO
        logger.log(
            level,
            f"total_timesteps {cfg.total_timesteps} is not a multiple of a rollout (n_steps * n_envs = "
            f"{cfg.n_steps} * {cfg.resolved_n_envs}): PPO collects whole rollouts, so the run ends at "
            f"{cfg.final_timesteps} timesteps",
        )
    return cfg, changed


def _resolve_run_config(
    out_dir: str | Path, resume: bool, overrides: list[dict], overwrite: bool = False
) -> tuple[TrainConfig, list[str]]:
    """The configuration of a run: defaults (fresh) or the saved one (resume), updated by ``overrides``.

    :param out_dir: the run's directory
    :param resume: continue the run in ``out_dir``
    :param overrides: mappings applied in order (a config file, then command-line values)
    :param overwrite: a fresh run may replace the outputs of an earlier one in ``out_dir``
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
        if note:
            logger.warning(note)
        saved = config_from_dict(state.config)
        cfg = saved
        for i, data in enumerate(overrides):
            cfg = config_from_dict(data, cfg, source=f"override {i}", validate=False)
        cfg = validate_train_config(cfg)  # the result, not each step (see config_from_dict)
        changed = [k for k in _FIELDS if getattr(cfg, k) != getattr(saved, k)]
        fixed = [k for k in changed if k in RESUME_FIXED]
        if fixed:
            raise TrainConfigError(
                f"--resume cannot change {', '.join(fixed)} (saved run: "
                f"{', '.join(f'{k}={getattr(saved, k)!r}' for k in fixed)})"
            )
        return cfg, changed
    if not overwrite:
        if checkpoint_exists(out):
            raise TrainConfigError(
                f"{out} already holds a training run; use --resume to continue it, --overwrite to replace it, or "
                "another --out"
            )
        found = existing_outputs(out)
        if found:
            raise TrainConfigError(
                f"{out} holds the outputs of an earlier run ({', '.join(found)}) but no {STATE_FILE} to resume; "
                "use --overwrite to replace them, or another --out"
            )
    cfg = TrainConfig()
    for i, data in enumerate(overrides):
        cfg = config_from_dict(data, cfg, source=f"override {i}", validate=False)
    return validate_train_config(cfg), []

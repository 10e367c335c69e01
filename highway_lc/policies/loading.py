"""Policies from their command-line names or model files: the rule-based baselines by name, Stable-Baselines3
(or sb3-contrib MaskablePPO) models from their zips, checked against this scenario's spaces, and the
shipped Safe PPO model. SB3 model files are pickles: loading one runs code from it, so load only files you trust.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

from highway_lc.envs.action import ACTIONS_COUNT
from highway_lc.envs.observation import OBSERVATION_SIZE
from highway_lc.policies.baselines import POLICIES, make_policy

#: The model shipped with the package (trained by ``highway-lc train``).
PRETRAINED_MODEL = Path(__file__).resolve().parent / "models" / "safe_ppo.zip"
#: The robust model shipped beside it (``configs/ppo_robust_shield.yaml``: that one trained on over traffic that
#: mixes in the stress ladders' middle levels).
ROBUST_MODEL = PRETRAINED_MODEL.with_name("safe_ppo_robust.zip")
#: The names the shipped models go by (:func:`model_file` gives each one's file).
SHIPPED_NAMES = ("pretrained", "pretrained-robust")


def model_file(spec: str | Path) -> Path:
    """The file of a model given by a shipped model's name (:data:`SHIPPED_NAMES`) or as a path."""
    name = str(spec)
    if name == "pretrained":
        return PRETRAINED_MODEL  # read at the call: tests put a stand-in here
    return ROBUST_MODEL if name == "pretrained-robust" else Path(spec)


class EvaluationError(ValueError):
    """A policy or model that cannot be evaluated (unknown name, missing or incompatible model file)."""


def _is_sb3_model(policy: Any) -> bool:
    return hasattr(policy, "policy") and hasattr(policy, "observation_space") and hasattr(policy, "action_space")


def check_model_spaces(model: Any, source: str = "model") -> None:
    """Check that a model was trained on this scenario's spaces: ``Box(21,)`` in, ``Discrete(6)`` out.

    :raises EvaluationError: naming the mismatch
    """
    obs_shape = getattr(model.observation_space, "shape", None)
    n_actions = getattr(model.action_space, "n", None)
    if obs_shape != (OBSERVATION_SIZE,):
        raise EvaluationError(
            f"{source} expects observations of shape {obs_shape}, this env gives ({OBSERVATION_SIZE},)"
        )
    if n_actions is None or int(n_actions) != ACTIONS_COUNT:
        raise EvaluationError(f"{source} has action space {model.action_space}, this env has Discrete({ACTIONS_COUNT})")


#: A saved model's training schedules, replaced on loading: acting never uses them, and unpickling them
#: would need their classes at the path they were saved from (the shipped model pickles the old
#: ``highway_lc.training.LinearAnneal``).
_TRAINING_SCHEDULES = {"learning_rate": 0.0, "lr_schedule": 0.0, "clip_range": 0.0}


def load_model(path: str | Path):
    """Load a Stable-Baselines3 PPO model (or sb3-contrib MaskablePPO) and check its spaces.

    Only load trusted files: SB3 model files contain pickles.

    :param path: a ``.zip`` saved by ``model.save``
    :raises EvaluationError: missing file, not an SB3 model, or incompatible spaces
    """
    file = Path(path)
    if not file.is_file():
        raise EvaluationError(f"model file not found: {path}")
    if not zipfile.is_zipfile(file):
        raise EvaluationError(f"{path} is not a Stable-Baselines3 model (not a zip file)")
    from stable_baselines3 import PPO

    errors = []
    loaders: list[Any] = [PPO]  # PPO and MaskablePPO: classes with .load (no common base for the type checker)
    try:
        from sb3_contrib import MaskablePPO

        loaders.append(MaskablePPO)
    except ImportError:  # sb3-contrib is optional: plain PPO models still load
        pass
    for loader in loaders:
        try:
            model = loader.load(file, device="cpu", custom_objects=_TRAINING_SCHEDULES)
            break
        except Exception as error:  # noqa: BLE001 - SB3 raises many kinds for a foreign zip
            errors.append(f"{loader.__name__}: {type(error).__name__}: {error}".splitlines()[0])
    else:
        raise EvaluationError(f"{path} is not a loadable Stable-Baselines3 PPO model ({'; '.join(errors)})")
    check_model_spaces(model, f"model {path}")
    return model


def resolve_policy(spec: str, threshold: float | None = None, env_config: dict | None = None):
    """A policy from its command-line name or a model path.

    :param spec: ``keep``, ``change``, ``gap``, ``ttc``, ``pretrained``, ``pretrained-robust`` or a path to an SB3
        ``.zip``
    :param threshold: threshold of ``gap`` [m] / ``ttc`` [s]
    :param env_config: config overrides of the evaluation env (rule-based agents de-normalise with it)
    :raises EvaluationError: unknown name, missing or incompatible model
    """
    if spec in POLICIES:
        try:
            return make_policy(spec, threshold, env_config)
        except ValueError as error:
            raise EvaluationError(str(error)) from None
    if spec in SHIPPED_NAMES:
        if not model_file(spec).is_file():
            raise EvaluationError(
                f"no {spec} model shipped: {model_file(spec)} does not exist (train one, or pass a PATH.zip)"
            )
        return load_model(model_file(spec))
    if spec.endswith(".zip") or Path(spec).exists():
        return load_model(spec)
    raise EvaluationError(
        f"unknown policy {spec!r}; choose one of {', '.join([*POLICIES, *SHIPPED_NAMES])} or a model PATH.zip"
    )


def policy_label(spec: str, threshold: float | None = None, shield: bool | str = False) -> str:
    """Display name of an evaluated policy, e.g. ``gap(15)+shield`` (``+shield(worst-case)`` in that mode)."""
    label = spec if threshold is None or spec not in ("gap", "ttc") else f"{spec}({threshold:g})"
    return label + ("+shield" if shield else "") + ("(worst-case)" if shield == "worst-case" else "")

"""The training algorithms ``highway-lc train --algo`` offers, and how a saved model is recognised.

- ``ppo``: Stable-Baselines3 PPO. Behind the shield (``shield: true``) a catastrophic action the policy
  samples is *replaced* by a safe one and penalised (R_p): the policy learns from the penalty.
- ``maskable-ppo``: sb3-contrib's ``MaskablePPO``. The shield's :meth:`SafetyShield.action_masks`
  *removes* the catastrophic actions before the policy samples (their probability is set to 0), so the
  shield never has to replace one and R_p is never paid; the policy gradient only sees safe actions.
  It needs the shield (the masks come from it).

At test (``highway-lc evaluate --policy MODEL.zip``) a MaskablePPO model runs behind the shield with its
masks (``--shield``: the executed action is always the policy's own, masked choice), or without the
shield unmasked (no ``--shield``: the raw policy, which may choose a catastrophic action).

Both algorithms take the same hyperparameters (Table I), so their runs differ only in this one choice.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # SB3 (and torch) are imported only when an algorithm is asked for
    from stable_baselines3.common.base_class import BaseAlgorithm

#: ``--algo`` name -> (module, class).
ALGORITHMS = {"ppo": ("stable_baselines3", "PPO"), "maskable-ppo": ("sb3_contrib", "MaskablePPO")}
#: The algorithms that take the shield's action masks.
MASKING = ("maskable-ppo",)


def algorithm_class(name: str, learner: str = "torch") -> type[BaseAlgorithm]:
    """The SB3 class of an ``--algo`` name.

    :param name: a key of :data:`ALGORITHMS`
    :param learner: ``compiled``: PPO with its update compiled (:class:`.compiled_ppo.CompiledPPO`); ``torch``: SB3's.
        (maskable-ppo has sb3-contrib's update either way.)
    :raises ValueError: unknown name, or its package is not installed (naming the extra)
    """
    import importlib

    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; allowed: {', '.join(map(repr, ALGORITHMS))}")
    if name == "ppo" and learner == "compiled":
        from highway_lc.experiments.training.compiled_ppo import CompiledPPO

        return CompiledPPO
    module, cls = ALGORITHMS[name]
    try:
        return getattr(importlib.import_module(module), cls)
    except ImportError:
        raise ValueError(
            f"algorithm {name!r} needs {module.replace('_', '-')}: pip install {module.replace('_', '-')}"
        ) from None

"""The one env factory: the scenario on a simulation backend, optionally behind the safety shield and
SB3's ``Monitor``. Training (also in ``SubprocVecEnv`` workers), evaluation (also in its worker
processes), rendering and the command line all build their envs here; importing this module registers
the ids (``highway_lc/__init__`` runs first), so a worker that unpickles a ``partial(make_env, ...)``
can ``gym.make`` them."""

from __future__ import annotations

import gymnasium as gym

from highway_lc.envs.registration import env_id_for


def shield_mode(shield: bool | str) -> str:
    """The :class:`~highway_lc.SafetyShield` mode of a ``shield`` argument (True: ``"model"``)."""
    return "model" if shield is True else str(shield)


def make_env(
    backend: str = "highway-env",
    config: dict | None = None,
    shield: bool | str = False,
    shield_penalty: float = -1.0,
    render_mode: str | None = None,
    monitor: bool = False,
) -> gym.Env:
    """``gym.make(env_id_for(backend), config=config)``, then the ego's stress wrappers (config keys
    ``ego_action_delay``, ``observation_noise``: :mod:`highway_lc.envs.wrappers`), then
    :class:`~highway_lc.SafetyShield`, then ``Monitor``.

    :param backend: ``highway-env``, ``sumo`` or ``batched`` (one env of the batch, as a ``gym.Env``)
    :param config: env config overrides (validated by the env: a bad key or value raises ``ValueError``)
    :param shield: wrap in :class:`highway_lc.SafetyShield` (batched: the batch's own shield): True or
        ``"model"`` for its model mode, ``"worst-case"`` for its worst-case mode
    :param shield_penalty: the shield's penalty R_p
    :param render_mode: gymnasium's render mode (``rgb_array`` for GIFs; the batched env does not render, see
        :mod:`highway_lc.experiments.rendering.gif`)
    :param monitor: wrap in SB3's ``Monitor`` (episode return and length, ``is_success``, ``crashed``)
    :raises ValueError: unknown backend or bad config; ``ImportError``: the SUMO extra is not installed
    """
    # The batched shield is part of the compiled batch (SafetyShield needs highway-env's road).
    batch_shield = {"shield": shield, "shield_penalty": shield_penalty} if backend == "batched" else {}
    env = gym.make(env_id_for(backend), config=dict(config or {}), render_mode=render_mode, **batch_shield)
    if batch_shield:  # the batch shields itself (``shield and not {}`` would turn "worst-case" into True)
        shield = False
    overrides = config or {}
    if overrides.get("ego_action_delay", 0):  # validated by the env (the batched one refuses it)
        from highway_lc.envs.wrappers import ActionDelay

        env = ActionDelay(env, overrides["ego_action_delay"])
    if overrides.get("observation_noise", 0.0):
        from highway_lc.envs.wrappers import ObservationNoise

        env = ObservationNoise(env, overrides["observation_noise"])
    if shield:
        from highway_lc.policies.shield import SafetyShield

        env = SafetyShield(env, penalty=shield_penalty, mode=shield_mode(shield))
    if monitor:
        from stable_baselines3.common.monitor import Monitor  # SB3 (and torch) only where asked for

        env = Monitor(env, info_keywords=("is_success", "crashed"))
    return env

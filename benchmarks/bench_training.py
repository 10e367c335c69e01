"""Where the time of ``highway-lc train --backend batched`` goes: rollout collection (the batch's simulation,
the policy's forward passes, SB3's buffer) against the PPO updates (the learner), wall-clock and CPU.

The paper's PPO settings (``configs/ppo_paper.yaml``; ``--set KEY=VALUE`` as ``train`` takes them), no
shield, ``BatchedSB3VecEnv`` behind SB3's ``VecMonitor`` exactly as training builds it. The first rollout
is a warm-up (Numba's compile and caches) and is not counted::

    python benchmarks/bench_training.py --rollouts 3 --set n_envs=64 --set torch_threads=1
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import highway_lc  # noqa: F401  (registers the envs)
from highway_lc.experiments.training.algorithms import algorithm_class
from highway_lc.experiments.training.loop import _policy_kwargs, _ppo_kwargs, make_vec_env
from highway_lc.experiments.training.train_config import (
    config_from_dict,
    load_config_file,
    parse_override,
    validate_train_config,
)


def measure(overrides: list[str], rollouts: int, episodes: bool = False) -> dict:
    """Time ``rollouts`` rollouts and updates after one warm-up; returns the totals and the rates.

    :param overrides: training config overrides, ``KEY=VALUE``
    :param rollouts: timed rollouts
    :param episodes: also return ``episodes``, a hash of every rollout's actions, rewards and episode starts
    """
    import hashlib

    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed

    from highway_lc.experiments.seeds import training_seed

    cfg = config_from_dict(load_config_file("configs/ppo_paper.yaml"))
    for text in ["backend=batched", "shield=false", "tensorboard=false", *overrides]:
        cfg = config_from_dict(parse_override(text), cfg, source=text, validate=False)
    cfg = validate_train_config(cfg)
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    set_random_seed(training_seed(cfg.seed, 0))  # as train seeds its first segment: the same run every time
    venv = make_vec_env(cfg)
    kwargs = _ppo_kwargs(cfg, Path("."))  # tensorboard=false: no logs written
    model = algorithm_class(cfg.algo, cfg.learner)(
        "MlpPolicy", venv, policy_kwargs=_policy_kwargs(cfg), device=cfg.device, **kwargs
    )

    class Nothing(BaseCallback):
        def _on_step(self) -> bool:
            return True

    callback = Nothing()
    model._setup_learn(cfg.n_steps * cfg.resolved_n_envs * (rollouts + 1), callback)
    callback.init_callback(model)
    totals = {"collect_s": 0.0, "collect_cpu_s": 0.0, "update_s": 0.0, "update_cpu_s": 0.0}
    digest = hashlib.sha256()
    for rollout in range(rollouts + 1):
        wall, cpu = time.perf_counter(), time.process_time()
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=cfg.n_steps)
        collected, collected_cpu = time.perf_counter(), time.process_time()
        buffer = model.rollout_buffer
        for array in (buffer.actions, buffer.rewards, buffer.episode_starts):
            digest.update(array.tobytes())
        model._update_current_progress_remaining(model.num_timesteps, model._total_timesteps)
        model.train()
        if rollout == 0:
            continue  # the warm-up
        totals["collect_s"] += collected - wall
        totals["collect_cpu_s"] += collected_cpu - cpu
        totals["update_s"] += time.perf_counter() - collected
        totals["update_cpu_s"] += time.process_time() - collected_cpu
    steps = rollouts * cfg.n_steps * cfg.resolved_n_envs
    venv.close()
    return {
        "settings": {k: getattr(cfg, k) for k in ("n_envs", "n_steps", "batch_size", "n_epochs", "torch_threads")},
        "n_envs": cfg.resolved_n_envs,
        "env_steps": steps,
        **{k: round(v, 4) for k, v in totals.items()},
        "steps_per_s": round(steps / (totals["collect_s"] + totals["update_s"]), 1),
        "collect_steps_per_s": round(steps / totals["collect_s"], 1),
        "update_steps_per_s": round(steps / totals["update_s"], 1),
        "steps_per_cpu_s": round(steps / (totals["collect_cpu_s"] + totals["update_cpu_s"]), 1),
        "load_average": os.getloadavg()[0],
        **({"episodes": digest.hexdigest()} if episodes else {}),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rollouts", type=int, default=2, help="timed rollouts after the warm-up (default 2)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="training config override")
    parser.add_argument("--json", help="also write the result to this file")
    args = parser.parse_args(argv)
    result = measure(args.set, args.rollouts)
    print(json.dumps(result, indent=1))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as file:
            json.dump(result, file, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

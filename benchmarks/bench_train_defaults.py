"""``highway-lc train`` as typed (its defaults: the batched backend, 64 envs, the shield, periodic
evaluation) against ``--backend highway-env``, in one run on one machine: timesteps/s and their ratio,
and whether the default run's output holds a warning.

Each run is the real command in a subprocess (only ``--timesteps`` and ``--backend`` given; a fresh
``--out``). A first default run compiles the batched kernels (or finds them cached) and is not counted.
Two rates per run: the training rate (timesteps / the time of the rollouts and PPO updates, from the
run's ``metrics.json``; periodic evaluation excluded) and the wall rate (timesteps / the command's wall time).
The JSON goes to ``results/bench/train_defaults.json``::

    python benchmarks/bench_train_defaults.py                 # 32,768 default steps, 2,048 highway-env steps
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HIGHWAY_LC = Path(sys.executable).parent / "highway-lc"


#: The warm-up run's settings: it only compiles (or loads) the kernels, so the smallest rollout and minibatch
#: (batch_size 8 <= n_steps 8 x any n_envs, quick mode's 2 included) and one evaluation episode.
WARM_UP = ["--set", "n_steps=8", "--set", "batch_size=8", "--set", "eval_episodes=1"]


def train(out: Path, timesteps: int, backend: list[str]) -> dict:
    """One ``highway-lc train`` run: its rates, stderr's warning lines and the wall time."""
    argv = [str(HIGHWAY_LC), "train", "--out", str(out), "--timesteps", str(timesteps), *backend]
    start = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        sys.exit(f"bench_train_defaults: {' '.join(argv[1:])} failed:\n{done.stderr}")
    metrics = json.loads((out / "metrics.json").read_text())
    split = metrics["time_split_s"]
    trained_s = split["collect_s"] + split["update_s"]
    lines = done.stderr.replace("\r", "\n").splitlines()
    return {
        "command": " ".join(["highway-lc", *argv[1:]]),
        "backend": metrics["backend"],
        "n_envs": metrics["n_envs"],
        "timesteps": metrics["timesteps"],
        "wall_s": round(wall, 2),
        "train_s": round(trained_s, 2),
        "steps_per_s_training": round(metrics["timesteps"] / trained_s, 1),
        "steps_per_s_wall": round(metrics["timesteps"] / wall, 1),
        "warning_lines": [line for line in lines if "warn" in line.lower()],
        "stderr_lines": len([line for line in lines if line.strip()]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=32_768, help="of the default run (default 32,768: 1 rollout)")
    parser.add_argument(
        "--highway-env-timesteps", type=int, default=2_048, help="of the highway-env run (default 2,048: 2 rollouts)"
    )
    parser.add_argument("--out", default="results/bench/train_defaults.json", help="the JSON (default %(default)s)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        # Compiles (or loads) the kernels of training (64 envs) and of its evaluations: not counted.
        warm = train(Path(work) / "warm", 512, WARM_UP)
        default = train(Path(work) / "default", args.timesteps, [])
        highway_env = train(Path(work) / "highway_env", args.highway_env_timesteps, ["--backend", "highway-env"])
    result = {
        "cpu_count": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "warm_up_wall_s": warm["wall_s"],
        "default": default,
        "highway_env": highway_env,
        "ratio_training": round(default["steps_per_s_training"] / highway_env["steps_per_s_training"], 1),
        "ratio_wall": round(default["steps_per_s_wall"] / highway_env["steps_per_s_wall"], 1),
        "default_log_has_warning": bool(default["warning_lines"]),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(
        f"default (batched, {default['n_envs']} envs): {default['steps_per_s_training']:,.0f} steps/s training, "
        f"{default['steps_per_s_wall']:,.0f} wall; highway-env ({highway_env['n_envs']} envs): "
        f"{highway_env['steps_per_s_training']:,.0f} / {highway_env['steps_per_s_wall']:,.0f}; "
        f"ratio {result['ratio_training']}x training, {result['ratio_wall']}x wall; "
        f"warnings in the default log: {len(default['warning_lines'])}; {args.out}"
    )


if __name__ == "__main__":
    main()

"""Training's compiled PPO update (``learner: compiled``), this source tree against another one, side by side.

For a change to the update (``experiments/training/compiled_update.py``) measured on a shared machine: each
repetition runs one update of ``CompiledPPO`` (the paper's settings: 10 epochs of 64-sample minibatches, two
MLPs of 2 x 64 tanh units) on the same rollout buffer of ``--n-envs`` x 512 random samples, once in a process
importing the baseline's ``highway_lc`` and once in one importing this tree's, in alternating order. Prints
the CPU seconds of each update and the median of the per-repetition ratios, and whether the two updates end
with the same parameters (to float32 rounding: a change of arithmetic order may move them by a few ulps)::

    git archive f4030dc highway_lc | tar -x -C /tmp/base          # the baseline's package, anywhere
    python benchmarks/ab_update.py --baseline /tmp/base --repeats 5

Both run one thread (``NUMBA_NUM_THREADS``, torch's threads), or with ``--threads 2`` two Numba threads (the update
runs its two nets on two threads): compare the wall seconds then, which the table shows beside the CPU seconds.
The first update of each process compiles or loads the kernel and is not timed.

``--portable`` (no ``--baseline``) instead runs this tree's update compiled for Numba's ``generic`` x86-64 CPU
(what a shipped portable kernel is: ``backends/batched/shipped.py``) against a compile for this host, each in a
kernel cache of its own that the first pair fills::

    python benchmarks/ab_update.py --portable --repeats 5
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from batched_runs import tree_child, write_json

from highway_lc.backends.batched.shipped import PORTABLE_CPU, SWITCH

#: A new process's run: an untimed then a timed update of a filled buffer; its CPU seconds and parameters.
CHILD = r"""
import json, sys, time
import numpy as np, torch
from stable_baselines3.common.logger import configure
import highway_lc
from highway_lc.backends.batched.sb3 import BatchedSB3VecEnv  # (the scenario's spaces; never stepped)
from highway_lc.experiments.training.compiled_ppo import CompiledPPO
torch.set_num_threads(1)

n_envs = int(sys.argv[1])
kwargs = dict(policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.Tanh})
model = CompiledPPO("MlpPolicy", BatchedSB3VecEnv(n_envs), n_steps=512, batch_size=64, n_epochs=10,
                    learning_rate=1e-4, seed=0, device="cpu", **kwargs)
model.set_logger(configure(None, [""]))

def fill():
    buffer, rng = model.rollout_buffer, np.random.default_rng(0)
    buffer.reset()
    buffer.observations[:] = rng.uniform(-1, 1, buffer.observations.shape)
    buffer.actions[:] = rng.integers(0, 6, buffer.actions.shape)
    buffer.log_probs[:] = np.log(1 / 6) + rng.normal(0, 0.2, buffer.log_probs.shape)
    buffer.values[:] = rng.standard_normal(buffer.values.shape)
    buffer.advantages[:] = rng.standard_normal(buffer.advantages.shape)
    buffer.returns[:] = rng.standard_normal(buffer.returns.shape)
    buffer.full = True
    np.random.seed(1)

fill()
model.train()  # compiles or loads the kernel
fill()
start, wall = time.process_time(), time.perf_counter()
model.train()
seconds, wall = time.process_time() - start, time.perf_counter() - wall
params = np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])
print(json.dumps({"cpu_s": seconds, "wall_s": wall, "params": params.tolist(), "package": highway_lc.__file__}))
"""


def run_once(tree: Path, n_envs: int, threads: int = 1, **extra: str) -> dict:
    """One child process importing ``tree``'s ``highway_lc``: its update's CPU and wall seconds and final
    parameters, on ``threads`` Numba threads (torch's: one); ``extra``: more of its environment."""
    return tree_child(tree, ["-c", CHILD, str(n_envs)], NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS="1", **extra)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", default=None, help="a directory holding the baseline's highway_lc package")
    parser.add_argument(
        "--portable", action="store_true", help="this tree compiled for the generic x86-64 CPU against this host"
    )
    parser.add_argument("--n-envs", type=int, default=64, help="envs of the rollout (512 steps each)")
    parser.add_argument("--repeats", type=int, default=5, help="pairs of runs")
    parser.add_argument("--threads", type=int, choices=(1, 2), default=1, help="Numba threads of both updates")
    parser.add_argument("--json", default=None, help="also write the runs' times to this JSON file")
    args = parser.parse_args(argv)
    if args.portable == bool(args.baseline):
        parser.error("give either --baseline or --portable")
    if args.baseline and not (Path(args.baseline) / "highway_lc" / "__init__.py").is_file():
        parser.error(f"--baseline {args.baseline} holds no highway_lc package")
    if args.repeats < 1 or args.n_envs < 1:
        parser.error("--repeats and --n-envs must be >= 1")
    tree = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory(prefix="ab-update-") as caches:  # (--portable's two kernel caches)
        if args.portable:  # (no shipped kernel installed into either: SWITCH off; each compiles once, then loads)
            generic = {"NUMBA_CACHE_DIR": f"{caches}/generic", SWITCH: "0", "NUMBA_CPU_NAME": PORTABLE_CPU}
            host = {"NUMBA_CACHE_DIR": f"{caches}/host", SWITCH: "0"}
            pair = [("portable", tree, generic), ("host compile", tree, host)]
        else:
            pair = [("baseline", Path(args.baseline), {}), ("this tree", tree, {})]
        runs: dict[str, list[dict]] = {name: [] for name, _, _ in pair}
        for r in range(args.repeats):
            for name, where, extra in pair if r % 2 == 0 else pair[::-1]:  # alternate who goes first
                runs[name].append(run_once(where, args.n_envs, args.threads, **extra))
    (first, base), (second, ours) = runs.items()
    ratios = [a["cpu_s"] / b["cpu_s"] for a, b in zip(base, ours, strict=True)]
    wall_ratios = [a["wall_s"] / b["wall_s"] for a, b in zip(base, ours, strict=True)]
    moved = max(abs(x) for x in ours[0]["params"])
    apart = max(abs(x - y) for x, y in zip(base[0]["params"], ours[0]["params"], strict=True))
    minibatches = 10 * -(-args.n_envs * 512 // 64)
    print(
        f"one update of {args.n_envs} x 512 samples ({minibatches} minibatches), {args.repeats} pairs, "
        f"{args.threads} thread{'s' if args.threads > 1 else ''}"
    )
    for name, rs in runs.items():
        cpu, wall = (statistics.median(run[k] for run in rs) for k in ("cpu_s", "wall_s"))
        per_minibatch = wall / minibatches * 1e3
        print(f"{name}: {cpu:.2f} CPU-s, {wall:.2f} s wall per update (medians), {per_minibatch:.3f} ms a minibatch")
    for what, rs in (("CPU", ratios), ("wall", wall_ratios)):
        print(
            f"speedup ({first} {what} / {second}'s, median of {len(rs)} pairs): {statistics.median(rs):.3f} "
            f"(range {min(rs):.3f}-{max(rs):.3f})"
        )
    print(f"parameters apart by at most {apart:.2e} (largest {moved:.2f})")
    result = {"args": vars(args), "ratios": ratios, "wall_ratios": wall_ratios}
    result.update({k: {name: [r[k] for r in rs] for name, rs in runs.items()} for k in ("cpu_s", "wall_s")})
    result["params_max_difference"] = apart
    return write_json(result, args.json)


if __name__ == "__main__":
    main()

"""Training's compiled update when the cores are oversubscribed: two updates at once on this machine, each on one
Numba thread or each on two (four threads on two cores), in alternating rounds.

The two-thread update waits for its partner once a minibatch; a wait that only spun could keep that partner off
the core for a scheduler slice. This prints each round's wall and CPU seconds of both updates, for the wait's
yield to be judged by (``backends/batched/atomics.py``); ``--tree`` runs another tree's package (e.g. one
whose wait only spun)::

    python benchmarks/update_contended.py --rounds 2 --json results/bench/update_contended.json
    git archive cfad843 highway_lc configs | tar -x -C /tmp/spin   # the wait that only spun
    python benchmarks/update_contended.py --tree /tmp/spin --json results/bench/update_contended_spin.json
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

from ab_update import CHILD
from batched_runs import last_json, of_tree, tree_env, write_json

TREE = Path(__file__).resolve().parents[1]


def two_at_once(tree: Path, threads: int, n_envs: int) -> list[dict]:
    """Two update processes of ``tree``'s package started together, each on ``threads`` Numba threads: their JSON
    lines."""
    env = tree_env(tree, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS="1")
    argv = [sys.executable, "-c", CHILD, str(n_envs)]
    procs = [subprocess.Popen(argv, env=env, cwd=tree, stdout=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [p.communicate()[0] for p in procs]
    if any(p.returncode for p in procs):
        sys.exit("update_contended: an update process failed")
    return [{k: v for k, v in of_tree(last_json(out), tree).items() if k != "params"} for out in outputs]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=2, help="rounds of (one thread each, two threads each)")
    parser.add_argument("--n-envs", type=int, default=64, help="envs of each update's rollout (512 steps each)")
    parser.add_argument("--tree", type=Path, default=TREE, help="a directory holding the highway_lc package to run")
    parser.add_argument("--json", default=None, help="also write the runs to this JSON file")
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.n_envs < 1:
        parser.error("--rounds and --n-envs must be >= 1")
    if not (args.tree / "highway_lc" / "__init__.py").is_file():
        parser.error(f"--tree {args.tree} holds no highway_lc package")
    runs: dict[str, list[dict]] = {"1 thread each": [], "2 threads each": []}
    for _ in range(args.rounds):
        for threads, name in ((1, "1 thread each"), (2, "2 threads each")):
            runs[name].extend(two_at_once(args.tree, threads, args.n_envs))
    print(
        f"two updates of {args.n_envs} x 512 samples at once, {os.cpu_count()} cores, {args.rounds} rounds, "
        f"package {args.tree}"
    )
    for name, rs in runs.items():
        walls = ", ".join(f"{r['wall_s']:.2f}" for r in rs)
        print(f"{name}: wall {walls} s (median {statistics.median(r['wall_s'] for r in rs):.2f}), "
              f"CPU median {statistics.median(r['cpu_s'] for r in rs):.2f} s")  # fmt: skip
    return write_json({"args": {**vars(args), "tree": str(args.tree)}, "runs": runs}, args.json)


if __name__ == "__main__":
    main()

"""The cold start of this source tree against another one, side by side: alternating processes, each with an
empty Numba cache (import, ``make_vec`` of ``--num-envs`` batched envs, ``reset``, one ``step``), compiling
(``HIGHWAY_LC_SHIPPED_KERNELS=0``: no shipped portable kernels installed).

For a change meant to shorten the first compile, on a shared machine: each repetition times one process
importing the baseline's ``highway_lc`` and one importing this tree's, in alternating order, so background load
falls on both alike. Prints each run's wall and CPU seconds, the median of the per-pair CPU ratios, and
whether both runs gave the same first observations::

    git archive main highway_lc | tar -x -C /tmp/base          # the baseline's package, anywhere
    python benchmarks/ab_cold_start.py --baseline /tmp/base --repeats 3
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The child: the cold start, then a digest of the observations of a second step (the same in both trees).
CHILD = (
    "import gymnasium as gym, numpy as np, highway_lc; "
    "env = gym.make_vec('highway_lc:exit-lane-change-batched-v0', num_envs={n}); env.reset(seed=0); "
    "env.step(np.zeros({n}, dtype=np.int64)); obs = env.step(np.zeros({n}, dtype=np.int64))[0]; "
    "print(highway_lc.__file__, float(np.abs(obs).sum()))"
)


def cold_run(tree: Path, num_envs: int) -> dict:
    """One cold start with ``tree``'s package first on the path: wall and CPU seconds, the package, a digest."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(tree), "HIGHWAY_LC_SHIPPED_KERNELS": "0"}
        before, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-c", CHILD.format(n=num_envs)],
            env=env,
            cwd=tree,  # ``-c`` puts the working directory first on the path: the tree's, not the caller's
            capture_output=True,
            text=True,
            check=True,
        )
        wall, after = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
    package, digest = done.stdout.split()[-2:]
    if not Path(package).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"ab_cold_start: the child imported {package}, not {tree}'s package")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "digest": digest}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="a directory holding the baseline's highway_lc")
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=3, help="pairs of runs")
    args = parser.parse_args(argv)
    if not (args.baseline / "highway_lc").is_dir():
        parser.error(f"--baseline {args.baseline} holds no highway_lc package")
    this = Path(__file__).resolve().parent.parent
    ratios, same = [], True
    for i in range(args.repeats):
        order = [("baseline", args.baseline), ("this tree", this)]
        runs = dict((name, cold_run(tree, args.num_envs)) for name, tree in (order if i % 2 == 0 else order[::-1]))
        ratios.append(runs["baseline"]["cpu_s"] / runs["this tree"]["cpu_s"])
        same &= runs["baseline"]["digest"] == runs["this tree"]["digest"]
        for name, run in runs.items():
            print(f"pair {i + 1} {name:9s}: {run['wall_s']:6.1f} s wall, {run['cpu_s']:6.1f} s CPU", flush=True)
    print(
        f"cold start, baseline CPU / this tree's (median of {len(ratios)} pairs): {statistics.median(ratios):.3f} "
        f"(range {min(ratios):.3f}-{max(ratios):.3f})"
    )
    print(f"first observations: {'identical in every pair' if same else 'DIFFERENT'}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())

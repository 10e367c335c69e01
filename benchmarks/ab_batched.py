"""The batched backend's step, this source tree against another one, side by side: alternating processes.

For a change to the kernels measured on a shared machine: each repetition runs the same workload
(``--num-envs`` envs at ``--density``, random actions from a fixed seed, no shield unless ``--shield``,
ended episodes reset untimed with the next seed) once in a process importing the baseline's ``highway_lc`` and once
in one importing this tree's, in alternating order, so background load falls on both alike. Prints
the CPU microseconds per decision of each, and the median of the per-repetition ratios; each process
also hashes its final state, and the run says whether both simulated the same thing::

    git archive main highway_lc | tar -x -C /tmp/base          # the baseline's package, anywhere
    NUMBA_NUM_THREADS=1 python benchmarks/ab_batched.py --baseline /tmp/base --repeats 5

``NUMBA_NUM_THREADS`` and ``--parallel`` pass to both (default: one thread, the serial kernel:
decisions per CPU-second single-threaded are what the 2-core throughput depends on).

``--portable`` instead compares this tree's shipped portable kernels (``highway-lc compile --portable``,
installed into an empty cache) with a host compile of the same sources (``HIGHWAY_LC_SHIPPED_KERNELS=0``, its
own cache; its first run compiles, untimed)::

    NUMBA_NUM_THREADS=1 python benchmarks/ab_batched.py --portable --repeats 5
"""

from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import tempfile
from pathlib import Path

import numpy as np
from batched_runs import (  # (the workload; imports highway_lc)
    json_child,
    new_batch,
    timed_decisions,
    tree_child,
    write_json,
)

import highway_lc
from highway_lc.backends.batched.shipped import SWITCH, shipped_set


def timed_run(density: float, num_envs: int, decisions: int, parallel: bool, shield: bool = False) -> dict:
    """The workload in this process, with whichever ``highway_lc`` it imports: wall and CPU seconds of the
    timed ``step`` calls, a hash of the final state (and of the shield's scores) and the package's path."""
    sim = new_batch(density, num_envs, parallel, shield=shield)
    sim.step(np.zeros(num_envs, dtype=np.int64))  # compile or load the cache (and start the threads)
    run = timed_decisions(sim, decisions)
    s = sim.state
    digest = hashlib.sha256()
    # The shield's executed actions and its scores of the final scenes (``shield_scores`` scores every action:
    # a step scores only what it needs to).
    shielded = [sim.last_actions, sim.shield_scores()] if shield else []
    for a in (s.x, s.y, s.heading, s.speed, s.lane, s.count, sim.obs, sim.rewards, *shielded):
        digest.update(np.ascontiguousarray(a).tobytes())
    return {"wall_s": run.wall_s, "cpu_s": run.cpu_s, "state": digest.hexdigest(), "package": highway_lc.__file__}


#: A new process's run: this file's ``timed_run`` with the ``highway_lc`` its ``PYTHONPATH`` gives.
CHILD = (
    "import json, sys; sys.path.insert(0, {here!r}); from ab_batched import timed_run; "
    "print(json.dumps(timed_run({density}, {num_envs}, {decisions}, {parallel}, {shield})))"
)


def child_code(*workload) -> str:
    """The ``python -c`` code of :func:`timed_run` of ``workload`` (its arguments) in a new process."""
    names = ("density", "num_envs", "decisions", "parallel", "shield")
    return CHILD.format(here=str(Path(__file__).resolve().parent), **dict(zip(names, workload, strict=True)))


def child_run(env: dict, cwd: Path, *workload) -> dict:
    """:func:`timed_run` of ``workload`` (its arguments) in a new process with the environment ``env``."""
    return json_child(["-c", child_code(*workload)], env, cwd)


def run_once(tree: Path, workload: tuple, **extra: str) -> dict:
    """One timed run of the workload (:func:`timed_run`'s arguments) in a new process importing ``tree``'s
    ``highway_lc`` (``extra``: more of its environment)."""
    return tree_child(tree, ["-c", child_code(*workload)], **extra)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", help="a directory holding the baseline's highway_lc package")
    parser.add_argument(
        "--portable", action="store_true", help="the shipped portable kernels against a host compile (no --baseline)"
    )
    parser.add_argument("--density", type=float, default=25.0)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--decisions", type=int, default=20, help="timed decisions per run")
    parser.add_argument("--repeats", type=int, default=5, help="pairs of runs")
    parser.add_argument("--parallel", action="store_true", help="the parallel kernel (envs over Numba's threads)")
    parser.add_argument("--shield", action="store_true", help="the batched shield on (its actions, scores hashed)")
    parser.add_argument("--json", default=None, help="also write the runs to this JSON file")
    args = parser.parse_args(argv)
    ours = Path(__file__).resolve().parents[1]
    if args.repeats < 1 or args.decisions < 1 or args.num_envs < 1:
        parser.error("--repeats, --decisions and --num-envs must be >= 1")
    if args.portable and (args.baseline or shipped_set() is None):
        parser.error("--portable takes no --baseline, and needs portable kernels: highway-lc compile --portable")
    if not args.portable and (not args.baseline or not (Path(args.baseline) / "highway_lc" / "__init__.py").is_file()):
        parser.error(f"--baseline {args.baseline} holds no highway_lc package")
    per = 1e6 / (args.decisions * args.num_envs)
    with tempfile.TemporaryDirectory(prefix="ab-portable-") as caches:  # (--portable's two kernel caches)
        if args.portable:
            host = {"NUMBA_CACHE_DIR": f"{caches}/host", SWITCH: "0"}
            pair = [("host compile", ours, host), ("portable", ours, {"NUMBA_CACHE_DIR": f"{caches}/portable"})]
        else:
            pair = [("baseline", Path(args.baseline), {}), ("this tree", ours, {})]
        runs: dict[str, list[dict]] = {name: [] for name, _, _ in pair}
        for r in range(args.repeats):
            for name, tree, extra in pair if r % 2 == 0 else pair[::-1]:  # alternate who goes first
                workload = (args.density, args.num_envs, args.decisions, args.parallel, args.shield)
                runs[name].append(run_once(tree, workload, **extra))
    (first, a), (second, b) = runs.items()
    ratios = [x["cpu_s"] / y["cpu_s"] for x, y in zip(a, b, strict=True)]
    same = len({run["state"] for rs in runs.values() for run in rs}) == 1
    print(
        f"density {args.density:g}, {args.num_envs} envs, {args.decisions} decisions x {args.repeats} pairs, "
        f"parallel={args.parallel}, shield={args.shield}, "
        f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'default')}"
    )
    print("| tree | CPU us / decision (median) | decisions / CPU-s | wall us / decision (median) |")
    print("|---|---:|---:|---:|")
    for name, rs in runs.items():
        cpu = statistics.median(run["cpu_s"] for run in rs) * per
        wall = statistics.median(run["wall_s"] for run in rs) * per
        print(f"| {name} | {cpu:.1f} | {1e6 / cpu:,.0f} | {wall:.1f} |")
    # (with --parallel the wall time is what threads save; the CPU time, what they cost)
    wall_ratios = [x["wall_s"] / y["wall_s"] for x, y in zip(a, b, strict=True)]
    for what, rs in (("CPU", ratios), ("wall", wall_ratios)):
        print(
            f"speedup ({first} {what} / {second}'s, median of {len(rs)} pairs): {statistics.median(rs):.3f} "
            f"(range {min(rs):.3f}-{max(rs):.3f})"
        )
    differ = f"DIFFERENT ({first} and {second} simulate differently)"
    print("final states: " + ("identical in every run" if same else differ))
    result = {"args": vars(args), "runs": runs, "ratios": ratios, "wall_ratios": wall_ratios, "same_state": same}
    return write_json(result, args.json)


if __name__ == "__main__":
    main()

"""The batched backend's speed figures of issue 33, side by side in one run.

Four measurements, each printed with its median over ``--repeats`` and the load average::

    python benchmarks/bench_speed.py                          # 256 envs, ~5 min idle (the cold start ~1 min)
    python benchmarks/bench_speed.py --repeats 3 --no-cold --train-timesteps 0   # the rates only
    python benchmarks/bench_speed.py --train-timesteps 32768 --json results/bench/speed.json

1. **Threads**: ``--num-envs`` envs (default 256) at ``--density``, random actions, the parallel
   batch with 1 and with 2 threads (``BatchSimulator(num_threads=...)``), in alternating order in
   this process, each repetition on a new batch reset with the same seeds (the workload of
   :mod:`batched_runs`). Wall decisions/s of each, their ratio per repetition (median), and the CPU
   seconds per decision of each: on a loaded machine the wall ratio says what the other processes
   left, ``cpu(1) / cpu(2)`` what the threads themselves cost (1.0: no overhead).
2. **Against the highway-env backend**: one env (FastRoad), random actions, ``--highway-steps``
   decisions from seed 0 (``bench_batched.measure_highway``), once per repetition between the
   batched runs; the ratio batched (2 threads) / highway-env per repetition.
3. **Cold start**: a new process with an empty kernel cache (``NUMBA_CACHE_DIR`` a new temporary
   folder): import, ``gym.make_vec`` of ``--num-envs`` batched envs, ``reset``, one ``step``; its wall
   and CPU seconds. Twice: as a user's first run, which installs the portable kernels the package ships
   (``highway-lc compile --portable``; skipped when it ships none for these sources), and compiling every
   kernel (``HIGHWAY_LC_SHIPPED_KERNELS=0``). ``--no-cold`` skips both.
4. **Training** (``--train-timesteps`` > 0): ``highway-lc train`` with its defaults for that many
   timesteps (``bench_train_defaults.train``): env steps/s of the rollouts and updates.

The JSON (``--json``) holds every repetition.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
from batched_runs import new_batch, timed_decisions, write_json  # the batched benchmarks' workload
from bench_batched import measure_highway  # the highway-env backend's timing loop
from bench_train_defaults import WARM_UP, train  # one `highway-lc train` run, its rates from metrics.json

from highway_lc.backends.batched.shipped import SWITCH, shipped_set

#: The cold start's child: seconds from before the import to after the first step.
COLD_START = (
    "import time; t = time.perf_counter(); import gymnasium as gym, numpy as np, highway_lc; "
    "env = gym.make_vec('highway_lc:exit-lane-change-batched-v0', num_envs={num_envs}); env.reset(seed=0); "
    "env.step(np.zeros({num_envs}, dtype=np.int64)); print(time.perf_counter() - t)"
)


def threads_run(density: float, num_envs: int, decisions: int, threads: int) -> dict:
    """Random-action decisions of a new parallel batch on ``threads`` threads: wall and CPU seconds."""
    run = timed_decisions(new_batch(density, num_envs, parallel=True, num_threads=threads), decisions)
    n = decisions * num_envs
    return {"decisions_per_s": n / run.wall_s, "cpu_us_per_decision": run.cpu_s / n * 1e6}


def cold_start(num_envs: int, shipped: bool) -> dict:
    """Wall and CPU seconds of import, ``make_vec``, ``reset`` and one ``step`` in a new process with an empty
    cache, which installs the shipped kernels (``shipped``) or compiles them all."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, SWITCH: "1" if shipped else "0"}
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-c", COLD_START.format(num_envs=num_envs)],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "to_first_step_s": float(done.stdout.split()[-1]), "cpu_s": cpu}


def median(values: list[float]) -> float:
    return float(statistics.median(values))


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--density", type=float, default=25.0, help="veh/km/lane (default: the config's 25)")
    parser.add_argument("--decisions", type=int, default=20, help="timed decisions per batched run")
    parser.add_argument("--highway-steps", type=int, default=20, help="timed decisions per highway-env run")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions of the rate measurements")
    parser.add_argument("--no-cold", action="store_true", help="skip the cold start (a fresh compile)")
    parser.add_argument("--train-timesteps", type=int, default=0, help="`highway-lc train` timesteps (0: skip)")
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    args = parser.parse_args(argv)
    if min(args.num_envs, args.decisions, args.highway_steps, args.repeats) < 1 or args.train_timesteps < 0:
        parser.error("--num-envs, --decisions, --highway-steps and --repeats must be >= 1, --train-timesteps >= 0")
    if numba.config.NUMBA_NUM_THREADS < 2:
        parser.error(f"needs 2 of Numba's threads, NUMBA_NUM_THREADS is {numba.config.NUMBA_NUM_THREADS}")
    threads_run(args.density, 1, 1, 2)  # compile (or load the cache) and start the threads before timing
    runs: dict[str, list[dict]] = {"1": [], "2": [], "highway-env": []}
    load = [os.getloadavg()[0]]
    for r in range(args.repeats):
        for n in (1, 2) if r % 2 == 0 else (2, 1):  # alternate who goes first
            runs[str(n)].append(threads_run(args.density, args.num_envs, args.decisions, n))
        highway = measure_highway(args.density, args.highway_steps, 1)
        runs["highway-env"].append({"decisions_per_s": highway.decisions_per_s})
        load.append(os.getloadavg()[0])
    one, two, hw = (runs[k] for k in ("1", "2", "highway-env"))
    result: dict = {
        "args": vars(args),
        "cpu_count": os.cpu_count(),
        "runs": runs,
        "decisions_per_s_1_thread": median([r["decisions_per_s"] for r in one]),
        "decisions_per_s_2_threads": median([r["decisions_per_s"] for r in two]),
        "decisions_per_s_highway_env": median([r["decisions_per_s"] for r in hw]),
        "ratio_2_over_1_threads": median(
            [b["decisions_per_s"] / a["decisions_per_s"] for a, b in zip(one, two, strict=True)]
        ),
        "cpu_ratio_1_over_2_threads": median(
            [a["cpu_us_per_decision"] / b["cpu_us_per_decision"] for a, b in zip(one, two, strict=True)]
        ),
        "ratio_batched_over_highway_env": median(
            [b["decisions_per_s"] / h["decisions_per_s"] for b, h in zip(two, hw, strict=True)]
        ),
    }
    print(
        f"{args.num_envs} envs, {args.density:g} veh/km/lane, random actions, {args.repeats} repetitions (medians); "
        f"load average {min(load):.1f}-{max(load):.1f} on {os.cpu_count()} cores"
    )
    print(
        f"batched, 1 thread: {result['decisions_per_s_1_thread']:,.0f} decisions/s "
        f"({median([r['cpu_us_per_decision'] for r in one]):.0f} CPU-us each); 2 threads: "
        f"{result['decisions_per_s_2_threads']:,.0f} ({median([r['cpu_us_per_decision'] for r in two]):.0f} CPU-us)"
    )
    print(
        f"2 threads / 1 thread: {result['ratio_2_over_1_threads']:.2f}x wall, CPU per decision 1 thread / 2 threads "
        f"{result['cpu_ratio_1_over_2_threads']:.2f} (1.0: the threads cost nothing extra)"
    )
    print(
        f"highway-env backend (1 env): {result['decisions_per_s_highway_env']:,.1f} decisions/s; "
        f"batched (2 threads) / highway-env: {result['ratio_batched_over_highway_env']:,.0f}x"
    )
    if not args.no_cold:
        kinds = {"cold_start_shipped": True, "cold_start": False} if shipped_set() else {"cold_start": False}
        for key, with_shipped in kinds.items():
            result[key] = c = cold_start(args.num_envs, with_shipped)
            print(
                f"cold start (empty kernel cache: import, make_vec({args.num_envs}), reset, one step), "
                f"{'the shipped kernels installed' if with_shipped else 'compiling every kernel'}: {c['wall_s']:.1f} s "
                f"wall, {c['cpu_s']:.1f} CPU-s; load average {os.getloadavg()[0]:.1f}"
            )
        if len(kinds) == 1:
            print("(no portable kernels of these sources are shipped: `highway-lc compile --portable` builds them)")
    if args.train_timesteps:
        with tempfile.TemporaryDirectory() as work:
            train(Path(work) / "warm", 512, WARM_UP)  # compiles: not counted
            result["train"] = train(Path(work) / "run", args.train_timesteps, [])
        t = result["train"]
        print(
            f"`highway-lc train` defaults ({t['n_envs']} envs, {t['timesteps']:,} timesteps): "
            f"{t['steps_per_s_training']:,.0f} env steps/s training, {t['steps_per_s_wall']:,.0f} wall"
        )
    result["load_average_end"] = os.getloadavg()[0]
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    print(json.dumps({k: v for k, v in result.items() if k.startswith(("ratio", "cpu_ratio"))}))
    return write_json(result, args.json)


if __name__ == "__main__":
    main()

"""Speed of the batched backend against the highway-env backend (FastRoad), side by side in one run.

Prints a Markdown table of decisions/s (policy steps, 5 simulation steps each) and simulation steps/s
per env, with random actions, at each traffic density, for the highway-env backend (one env) and the
batched backend with ``num_envs`` envs in one batch, without and with the safety shield (``SafetyShield``
on the highway-env backend, ``BatchSimulator(shield=True)`` batched: rows ``... + shield``); then the
first-call compile time (a fresh Numba cache, then the cache warm, each in a new process), the batch's
array memory and the process's peak memory::

    python benchmarks/bench_batched.py                    # a few minutes on 2 cores
    python benchmarks/bench_batched.py --densities 25 --num-envs 1 64 --steps 10 --json bench.json
    python benchmarks/bench_batched.py --densities 25 --num-envs 1 64 256 --shield on   # shielded rows only

Timing as ``bench_simulation``: only ``step`` calls are timed; an episode that ends is reset (untimed)
with the next seed. Both wall-clock and CPU time are given: on a shared machine the CPU time is the
one that says what the code costs.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from batched_runs import timed_decisions  # the batched benchmarks' workload
from bench_simulation import Totals, _run, markdown_table, report  # the FastRoad benchmark's timing loop and table

import highway_lc  # noqa: F401  (registers the envs)
from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.policies.shield import SafetyShield

#: ``--shield``: which variants to measure.
SHIELD_VARIANTS = {"off": (False,), "on": (True,), "both": (False, True)}


@dataclass
class Result:
    """One (backend, density, num_envs) measurement.

    :param backend: ``highway-env`` or ``batched``, ``+ shield`` when shielded
    :param density: traffic density [veh/km/lane]
    :param num_envs: envs stepped together
    :param vehicles: mean vehicles per env
    :param decisions_per_s: policy steps per second (all envs), wall clock
    :param decisions_per_cpu_s: policy steps per CPU second
    :param sim_per_s: simulation steps per second (all envs), wall clock
    :param reset_ms: wall-clock milliseconds per env reset (untimed in the rates)
    :param batch_mb: memory of the batch's arrays [MB] (batched only)
    """

    backend: str
    density: float
    num_envs: int
    vehicles: float
    decisions_per_s: float
    decisions_per_cpu_s: float
    sim_per_s: float
    reset_ms: float
    batch_mb: float = 0.0


def _label(backend: str, shield: bool) -> str:
    return f"{backend} + shield" if shield else backend


def measure_highway(density: float, steps: int, seeds: int, shield: bool = False) -> Result:
    """The highway-env backend (FastRoad), one env, as ``bench_simulation`` times it (behind
    ``SafetyShield`` if ``shield``)."""
    totals = Totals()
    cpu0 = time.process_time()

    def make(_fast: bool) -> gym.Env:
        env = gym.make("highway_lc:exit-lane-change-v0", config={"traffic_density": density})
        return SafetyShield(env) if shield else env

    for seed in range(seeds):
        totals.add(_run(make, True, seed, steps), steps)
    cpu = time.process_time() - cpu0  # includes the untimed resets: a lower bound of the CPU rate
    env = gym.make("highway_lc:exit-lane-change-v0", config={"traffic_density": density})
    t0 = time.perf_counter()
    for seed in range(seeds):
        env.reset(seed=seed)
    reset_ms = (time.perf_counter() - t0) / seeds * 1e3
    return Result(
        _label("highway-env", shield),
        density,
        1,
        totals.mean_vehicles,
        totals.policy_per_s,
        totals.policy_steps / cpu,
        totals.sim_per_s,
        reset_ms,
    )


def batch_bytes(sim: BatchSimulator) -> int:
    """Bytes of every array of the batch (state, scratch, results)."""
    arrays = [v for v in vars(sim.state).values() if isinstance(v, np.ndarray)] + list(sim.scratch)
    arrays += [sim.episode, sim.obs, sim.obs_si, sim.rewards, *sim.shield_buffers, sim.scores]
    return sum(a.nbytes for a in arrays)


def measure_batched(density: float, num_envs: int, steps: int, shield: bool = False) -> Result:
    """The batched backend: ``steps`` decisions of ``num_envs`` envs with random actions (shielded if ``shield``)."""
    sim = BatchSimulator(num_envs, {"traffic_density": density}, shield=shield)
    t0 = time.perf_counter()
    sim.reset_envs(range(num_envs), range(num_envs))  # (new_batch's reset, timed for the reset column)
    first_reset_s = time.perf_counter() - t0
    run = timed_decisions(sim, steps)
    decisions = steps * num_envs
    return Result(
        _label("batched", shield),
        density,
        num_envs,
        float(np.mean(run.vehicles)),
        decisions / run.wall_s,
        decisions / run.cpu_s,
        decisions * sim.frames / run.wall_s,
        (first_reset_s + run.reset_s) / (num_envs + run.resets) * 1e3,
        batch_bytes(sim) / 1e6,
    )


FIRST_CALL = (
    "import time; t = time.perf_counter(); import numpy as np; "
    "from highway_lc.backends.batched.batch import BatchSimulator; s = BatchSimulator(1); s.reset_envs([0], [0]); "
    "s.step(np.zeros(1, dtype=np.int64)); print(time.perf_counter() - t)"
)


def first_call_seconds() -> tuple[float, float]:
    """Seconds to the first decision in a new process: fresh Numba cache (compiling), then warm."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "HIGHWAY_LC_SHIPPED_KERNELS": "0"}  # a compile
        runs = [
            float(
                subprocess.run(
                    [sys.executable, "-c", FIRST_CALL], env=env, check=True, capture_output=True, text=True
                ).stdout.split()[-1]
            )
            for _ in range(2)
        ]
    return runs[0], runs[1]


def markdown(results: list[Result]) -> str:
    rows = [
        [
            r.backend,
            f"{r.density:g}",
            str(r.num_envs),
            f"{r.vehicles:.0f}",
            f"{r.decisions_per_s:,.0f}",
            f"{r.decisions_per_cpu_s:,.0f}",
            f"{r.sim_per_s:,.0f}",
            f"{r.reset_ms:.1f}",
            f"{r.batch_mb:.1f}" if r.backend.startswith("batched") else "-",
        ]
        for r in results
    ]
    return markdown_table(
        "backend | density (veh/km/lane) | envs | vehicles/env | decisions/s | decisions/CPU-s | sim steps/s | reset "
        "ms/env | batch MB",
        rows,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--densities", type=float, nargs="+", default=[10.0, 25.0, 35.0])
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 16, 64, 256])
    parser.add_argument("--steps", type=int, default=20, help="decisions per measurement")
    parser.add_argument("--seeds", type=int, default=3, help="episodes of the highway-env backend per density")
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    parser.add_argument(
        "--shield", choices=sorted(SHIELD_VARIANTS), default="both", help="random actions unshielded, shielded, or both"
    )
    args = parser.parse_args(argv)
    variants = SHIELD_VARIANTS[args.shield]
    for shield in variants:  # compile (or load the cache) before timing
        for parallel in sorted({n >= BatchSimulator.PARALLEL_FROM for n in args.num_envs}):
            warm = BatchSimulator(1, parallel=parallel, shield=shield)
            warm.reset_envs([0], [0])
            warm.step(np.zeros(1, dtype=np.int64))
    results = []
    for density in args.densities:
        for shield in variants:
            results.append(measure_highway(density, args.steps, args.seeds, shield))
            for num_envs in args.num_envs:
                results.append(measure_batched(density, num_envs, args.steps, shield))
    cold, warm = first_call_seconds()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    report(
        results,
        markdown,
        args.json,
        steps=args.steps,
        seeds=args.seeds,
        shield=args.shield,
        first_call_cold_s=cold,
        first_call_warm_s=warm,
        peak_rss_mb=peak_mb,
        load_average=os.getloadavg()[0],
    )
    print(
        f"\nfirst decision in a new process: {cold:.1f} s compiling (fresh cache), {warm:.1f} s with the cache warm; "
        f"peak memory of this process {peak_mb:.0f} MB; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )


if __name__ == "__main__":
    main()

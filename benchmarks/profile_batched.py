"""Where a batched decision's time goes: the CPU time of each phase of the simulation, the Python around
the compiled call, and the thread scaling.

Three measurements on the same workload (random actions, no shield, ended episodes reset untimed with
the next seed, as ``bench_batched`` does)::

    python benchmarks/profile_batched.py                         # 25 veh/km/lane, 256 envs, ~1 min
    python benchmarks/profile_batched.py --density 35 --num-envs 64 --decisions 40 --json profile.json
    NUMBA_NUM_THREADS=1 python benchmarks/profile_batched.py --no-threads   # the phases only

1. **Phases** (one thread): the decision run phase by phase over all envs
   (:mod:`highway_lc.backends.batched.phases`: the same operations per env as ``decide``, the same end
   state), each phase's CPU time per decision. Each phase is one compiled call per simulation step, so
   their sum includes ~11 calls' overhead per step that ``decide`` does not pay (listed as the
   difference ``phases - decide``).
2. **Around the kernel** (one thread): ``BatchSimulator.step``'s CPU time against that of the compiled
   ``decide`` call inside it: the rest is the step's Python (checks, allocations, copies).
3. **Threads**: ``BatchSimulator.step`` with the envs over Numba's threads, in a new process per
   ``NUMBA_NUM_THREADS`` (1, 2): wall and CPU time per decision.

CPU times (``time.process_time``) are the figures to compare on a shared machine: wall time then
depends on what else runs.
"""

from __future__ import annotations

import argparse
import os
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from ab_batched import child_run  # the A/B benchmark's timed run in a new process
from batched_runs import FIRST_RESET_SEED, new_batch, reset_ended, write_json

from highway_lc.backends.batched import phases, simulation
from highway_lc.backends.batched.batch import BatchSimulator


def phased_step(sim: BatchSimulator, actions: np.ndarray, seconds: np.ndarray | None = None) -> None:
    """One decision of every env of ``sim``, phase by phase (same end state as ``sim.step(actions)``),
    adding each phase's CPU seconds to ``seconds`` (``FRAME_PHASES`` then ``END_PHASES``) if given."""
    s = sim.state
    while int(s.count.max()) + 1 + sim.frames * len(sim.source_names) > s.capacity:  # as step
        sim._grow()
        s = sim.state
    sim.last_actions = np.asarray(actions, dtype=np.int64)
    active = np.ones(sim.num_envs, dtype=np.bool_)
    veh, ego = s.vehicles(), s.ego()
    frame_args = (sim.cfg, sim.road, sim.ids, veh, ego, s.traffic(), sim.rates, sim.rngs, s.drivers(), sim.driver_rngs)
    frame_args += (sim.scratch, sim.episode)
    frame_args += (sim.last_actions, active)
    end_args = (sim.cfg, sim.weights, sim.ids, veh, ego, sim.episode, sim.scales, sim.last_actions, active)
    end_args += (sim.obs_si, sim.obs, sim.rewards)
    clock = time.process_time
    for k in range(sim.frames):
        for p in range(len(phases.FRAME_PHASES)):
            t0 = clock()
            phases.frame_phase(p, *frame_args, k == 0)
            if seconds is not None:
                seconds[p] += clock() - t0
    for p in range(len(phases.END_PHASES)):
        t0 = clock()
        phases.end_phase(p, *end_args)
        if seconds is not None:
            seconds[len(phases.FRAME_PHASES) + p] += clock() - t0
    sim._stale |= active


@contextmanager
def timed_decide(totals: list[float]):
    """Within the block, ``BatchSimulator.step``'s compiled ``decide`` calls add their CPU time to ``totals[0]``."""
    original = simulation.decide

    def decide(*args):
        t0 = time.process_time()
        original(*args)
        totals[0] += time.process_time() - t0

    simulation.decide = decide
    try:
        yield
    finally:
        simulation.decide = original


def profile_phases(density: float, num_envs: int, decisions: int, seed: int = 0) -> dict:
    """CPU microseconds per decision (per env) of each phase, of ``decide`` and of ``step``, one thread.

    The phased batch and the stepped batch start from the same scenes and get the same actions, in
    alternation decision by decision (background load affects both alike).
    """
    names = phases.FRAME_PHASES + phases.END_PHASES
    seconds = np.zeros(len(names))
    phased, stepped = new_batch(density, num_envs, False), new_batch(density, num_envs, False)
    rng = np.random.default_rng(seed)
    decide_cpu, step_cpu, vehicles = [0.0], 0.0, []
    seeds = [FIRST_RESET_SEED, FIRST_RESET_SEED]
    for _ in range(decisions):
        actions = rng.integers(0, 6, num_envs)
        phased_step(phased, actions, seconds)
        with timed_decide(decide_cpu):
            t0 = time.process_time()
            stepped.step(actions)
            step_cpu += time.process_time() - t0
        vehicles.append(float(stepped.state.count.mean()))
        seeds = [reset_ended(phased, seeds[0]), reset_ended(stepped, seeds[1])]
    per = 1e6 / (decisions * num_envs)
    return {
        "phases_us": dict(zip(names, (seconds * per).tolist(), strict=True)),
        "phases_total_us": float(seconds.sum() * per),
        "decide_us": decide_cpu[0] * per,
        "step_us": step_cpu * per,
        "python_us": (step_cpu - decide_cpu[0]) * per,
        "vehicles": float(np.mean(vehicles)),
    }


def profile_threads(density: float, num_envs: int, decisions: int, threads=(1, 2)) -> dict:
    """Wall and CPU microseconds per decision of ``step`` over Numba's threads, one new process per thread count."""
    out = {}
    for n in threads:
        env = {**os.environ, "NUMBA_NUM_THREADS": str(n)}
        r = child_run(env, Path.cwd(), density, num_envs, decisions, True, False)
        per = 1e6 / (decisions * num_envs)
        out[str(n)] = {
            "wall_us": r["wall_s"] * per,
            "cpu_us": r["cpu_s"] * per,
            "decisions_per_s": 1e6 / (r["wall_s"] * per),
        }
    return out


def markdown(result: dict) -> str:
    """The profile as Markdown tables."""
    total = result["phases_total_us"]
    lines = [
        f"density {result['density']:g} veh/km/lane, {result['num_envs']} envs, {result['decisions']} decisions, "
        f"{result['vehicles']:.0f} vehicles/env; CPU us per decision (one env), one thread",
        "",
        "| phase | CPU us / decision | share |",
        "|---|---:|---:|",
    ]
    lines += [f"| {name} | {us:.1f} | {us / total:.0%} |" for name, us in result["phases_us"].items()]
    lines += [
        f"| **sum of the phases** | {total:.1f} | 100% |",
        f"| `decide` (one compiled call per decision) | {result['decide_us']:.1f} | |",
        f"| phases - decide (the phases' extra calls) | {total - result['decide_us']:.1f} | |",
        f"| `step` (decide + its Python) | {result['step_us']:.1f} | |",
        f"| Python around decide | {result['python_us']:.1f} | {result['python_us'] / result['step_us']:.0%} of step |",
        "",
        f"decisions per CPU-second, one thread: {1e6 / result['step_us']:,.0f} (`step`)",
    ]
    if result.get("threads"):
        lines += [
            "",
            "| NUMBA_NUM_THREADS | wall us / decision | CPU us / decision | decisions/s |",
            "|---|---:|---:|---:|",
        ]
        lines += [
            f"| {n} | {r['wall_us']:.1f} | {r['cpu_us']:.1f} | {r['decisions_per_s']:,.0f} |"
            for n, r in result["threads"].items()
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--density", type=float, default=25.0, help="veh/km/lane (default: the config's 25)")
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--decisions", type=int, default=20, help="decisions per measurement")
    parser.add_argument("--no-threads", action="store_true", help="skip the thread scaling (two more processes)")
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    args = parser.parse_args(argv)
    if args.num_envs < 1 or args.decisions < 1:
        parser.error("--num-envs and --decisions must be >= 1")
    warm = new_batch(args.density, 1, False)  # compile (or load the cache) before timing
    phased_step(warm, np.zeros(1, dtype=np.int64))
    warm.step(np.zeros(1, dtype=np.int64))
    result = {"density": args.density, "num_envs": args.num_envs, "decisions": args.decisions}
    result.update(profile_phases(args.density, args.num_envs, args.decisions))
    if not args.no_threads:
        result["threads"] = profile_threads(args.density, args.num_envs, args.decisions)
    result["load_average"] = os.getloadavg()[0]
    print(markdown(result))
    print(f"\nload average {result['load_average']:.1f} on {os.cpu_count()} cores")
    return write_json(result, args.json)


if __name__ == "__main__":
    main()

"""The batched benchmarks' shared workload: a batch reset with seeds 0..N-1, random actions from a fixed
seed, only the ``step`` calls timed, and every ended episode reset (untimed) with the next seed.

``bench_batched`` (throughput), ``ab_batched`` (this tree against another) and ``profile_batched``
(CPU per phase) all run it, so their figures are of the same workload. The A/B benchmarks (``ab_batched``,
``ab_training``, ``ab_update``) run their sides in new processes with :func:`tree_child`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from highway_lc.backends.batched.batch import BatchSimulator

#: The seed of the first episode reset after the initial ones (envs start with seeds 0..N-1).
FIRST_RESET_SEED = 10_000


def new_batch(
    density: float, num_envs: int, parallel: bool | None = None, shield: bool = False, num_threads: int | None = None
) -> BatchSimulator:
    """A batch at ``density`` veh/km/lane reset with seeds 0..num_envs-1.

    :param density: traffic density [veh/km/lane]
    :param num_envs: envs in the batch
    :param parallel: the parallel kernel (None: ``BatchSimulator``'s default for ``num_envs``)
    :param shield: the batched safety shield
    :param num_threads: threads of the parallel batch (None: all)
    """
    # (num_threads only when given: ab_batched runs this against trees from before the option)
    threads = {} if num_threads is None else {"num_threads": num_threads}
    sim = BatchSimulator(num_envs, {"traffic_density": density}, parallel=parallel, shield=shield, **threads)
    sim.reset_envs(range(num_envs), range(num_envs))
    return sim


def reset_ended(sim: BatchSimulator, next_seed: int) -> int:
    """Reset (with the next seeds) the envs whose episode ended; return the next unused seed."""
    done = np.flatnonzero(sim.terminated() | sim.truncated())
    if len(done):
        sim.reset_envs(done, range(next_seed, next_seed + len(done)))
    return next_seed + len(done)


@dataclass
class TimedRun:
    """What :func:`timed_decisions` measured.

    :param wall_s: wall-clock seconds of the ``step`` calls
    :param cpu_s: CPU seconds (``time.process_time``) of the ``step`` calls
    :param reset_s: wall-clock seconds of the resets of ended episodes (untimed in the rates)
    :param resets: episodes reset
    :param vehicles: mean vehicles per env after each decision
    """

    wall_s: float = 0.0
    cpu_s: float = 0.0
    reset_s: float = 0.0
    resets: int = 0
    vehicles: list[float] = field(default_factory=list)


def timed_decisions(sim: BatchSimulator, decisions: int, seed: int = 0) -> TimedRun:
    """``decisions`` decisions of every env of ``sim`` with random actions (drawn from ``seed``).

    :param sim: the batch (reset)
    :param decisions: decisions to time
    :param seed: the seed of the actions' generator
    :return: the times of the steps and of the resets
    """
    rng = np.random.default_rng(seed)
    run, next_seed = TimedRun(), FIRST_RESET_SEED
    for _ in range(decisions):
        actions = rng.integers(0, 6, sim.num_envs)
        w0, c0 = time.perf_counter(), time.process_time()
        sim.step(actions)
        run.wall_s += time.perf_counter() - w0
        run.cpu_s += time.process_time() - c0
        run.vehicles.append(float(sim.state.count.mean()))
        t0 = time.perf_counter()
        seed_after = reset_ended(sim, next_seed)
        if seed_after > next_seed:
            run.reset_s += time.perf_counter() - t0
            run.resets += seed_after - next_seed
        next_seed = seed_after
    return run


def json_child(argv: list[str], env: dict, cwd: Path) -> dict:
    """``python *argv`` in a new process: the JSON object the last line of its stdout holds (its stderr if it fails).

    :param argv: the interpreter's arguments (e.g. ``["-c", code]``)
    :param env: its environment
    :param cwd: its working directory
    """
    done = subprocess.run([sys.executable, *argv], env=env, cwd=cwd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"the child process failed:\n{done.stderr}")
    return last_json(done.stdout)


def last_json(stdout: str) -> dict:
    """The JSON object on the last line of a child's ``stdout`` (the lines before it may be anything it printed)."""
    return json.loads(stdout.strip().splitlines()[-1])


def tree_env(tree: Path, **extra: str) -> dict:
    """This process's environment with ``tree`` first on ``PYTHONPATH`` (a child then imports its ``highway_lc``).

    :param tree: a directory holding a ``highway_lc`` package
    :param extra: more of the environment
    """
    return {**os.environ, "PYTHONPATH": str(tree) + os.pathsep + os.environ.get("PYTHONPATH", ""), **extra}


def tree_child(tree: Path, argv: list[str], **extra: str) -> dict:
    """:func:`json_child` importing ``tree``'s ``highway_lc`` (first on ``PYTHONPATH``, and the working directory),
    whose JSON's ``package`` (the imported ``highway_lc.__file__``) must be that tree's.

    :param tree: a directory holding a ``highway_lc`` package
    :param argv: the interpreter's arguments
    :param extra: more of the child's environment
    """
    return of_tree(json_child(argv, tree_env(tree, **extra), tree), tree)


def of_tree(result: dict, tree: Path) -> dict:
    """``result``, a child's JSON, once its ``package`` (the ``highway_lc.__file__`` it imported) is ``tree``'s."""
    if not Path(result["package"]).resolve().is_relative_to(tree.resolve()):
        raise RuntimeError(f"the run for {tree} imported highway_lc from {result['package']}")
    return result


def write_json(result: dict, path: str | None) -> dict:
    """Write ``result`` to the JSON file ``path`` if one is given; return ``result`` (a ``main``'s value)."""
    if path:
        with open(path, "w") as f:
            json.dump(result, f, indent=2)
    return result

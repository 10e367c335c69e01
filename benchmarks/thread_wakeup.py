"""How long a thread of the batched backend's pool takes to start a job it is given after sleeping.

A step of a parallel batch hands one call to each pool thread (``backends/batched/threads.py``); between steps
the pool's threads sleep while the step's Python (the policy, SB3's buffer, the info dicts) runs. Each
repetition sleeps ``--gap-ms`` (that Python), submits a job that only reads the clock, and meanwhile keeps the
calling thread busy in a compiled loop without the GIL for ``--busy-us`` (as the calling thread runs its share
of the envs) or not at all (``--busy-us 0``: it waits for the job). The time from the submit to the job's start
is what a step loses of the second thread every time it wakes it::

    python benchmarks/thread_wakeup.py --repeats 300 --json results/bench/thread_wakeup.json
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from batched_runs import write_json
from numba import njit

from highway_lc.backends.batched.threads import pool


@njit(nogil=True)
def busy(iterations: float) -> float:
    """Work without the GIL: ``iterations`` sines of a running sum (:func:`calibrate` says how many a microsecond)."""
    x, k = 0.0, 0
    while k < iterations:
        x += np.sin(x + k)
        k += 1
    return x


def calibrate() -> float:
    """Iterations of :func:`busy` per microsecond on this machine."""
    busy(10.0)
    start = time.perf_counter()
    busy(200_000.0)
    return 200_000 / ((time.perf_counter() - start) * 1e6)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=300, help="jobs per setting")
    parser.add_argument("--gap-ms", type=float, default=2.0, help="sleep before each job (the step's Python)")
    parser.add_argument("--busy-us", type=float, nargs="+", default=[0.0, 400.0], help="the caller's work meanwhile")
    parser.add_argument("--json", default=None, help="also write the latencies to this JSON file")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.gap_ms < 0 or min(args.busy_us) < 0:
        parser.error("--repeats must be >= 1, --gap-ms and --busy-us >= 0")
    per_us, worker = calibrate(), pool(1)
    worker.submit(time.perf_counter).result()  # (the thread exists before the first timed job)
    result: dict = {"args": vars(args), "latency_us": {}}
    for busy_us in args.busy_us:
        latencies = []
        for _ in range(args.repeats):
            time.sleep(args.gap_ms / 1e3)
            submitted = time.perf_counter()
            job = worker.submit(time.perf_counter)
            busy(busy_us * per_us)
            latencies.append((job.result() - submitted) * 1e6)
        result["latency_us"][str(busy_us)] = latencies
        p10, p90 = np.percentile(latencies, [10, 90])
        print(
            f"caller busy {busy_us:g} us: the pool thread starts {statistics.median(latencies):.0f} us after the "
            f"submit (median of {args.repeats}; 10th-90th percentile {p10:.0f}-{p90:.0f} us)"
        )
    return write_json(result, args.json)


if __name__ == "__main__":
    main()

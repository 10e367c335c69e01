"""Where a cold start's time goes: each stage of the first ``make_vec``, ``reset`` and ``step`` in a new
process with an empty kernel cache, and the compile time Numba recorded for each compiled function.

Runs itself in a child process with ``NUMBA_CACHE_DIR`` a new temporary folder (nothing cached; the shipped
portable kernels not installed: ``HIGHWAY_LC_SHIPPED_KERNELS=0``), so every kernel compiles::

    python benchmarks/profile_compile.py                    # 256 envs, no shield (~40-60 s idle)
    python benchmarks/profile_compile.py --shield --json compile.json

Numba's per-function timers (``Dispatcher.get_metadata(sig)["timers"]``) are the seconds inside the
compiler lock (type inference, Numba's passes and LLVM) and inside LLVM alone; a kernel's time includes
that of the kernels it calls that compiled with it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from batched_runs import write_json


def child(num_envs: int, shield: bool) -> dict:
    """The stages of a cold start in this process, then every compiled function's timers."""
    stages: dict[str, float] = {}
    t = time.perf_counter()
    import gymnasium as gym
    import numpy as np

    import highway_lc  # noqa: F401

    stages["import"] = time.perf_counter() - t
    t = time.perf_counter()
    env = gym.make_vec("highway_lc:exit-lane-change-batched-v0", num_envs=num_envs, shield=shield)
    stages["make_vec"] = time.perf_counter() - t
    t = time.perf_counter()
    env.reset(seed=0)
    stages["reset"] = time.perf_counter() - t
    t = time.perf_counter()
    env.step(np.zeros(num_envs, dtype=np.int64))
    stages["first step"] = time.perf_counter() - t
    t = time.perf_counter()
    env.step(np.zeros(num_envs, dtype=np.int64))
    stages["second step"] = time.perf_counter() - t
    return {"stages_s": stages, "kernels": kernel_timers()}


def kernel_timers() -> list[dict]:
    """Compile seconds (compiler lock, LLVM) of every compiled function of the batched backend."""
    from numba.core.registry import CPUDispatcher

    import highway_lc.backends.batched as package

    rows = []
    for name, module in sorted(sys.modules.items()):
        if not name.startswith(package.__name__ + "."):
            continue
        for attr, value in vars(module).items():
            if not isinstance(value, CPUDispatcher) or value.py_func.__module__ != name:
                continue
            for sig in value.signatures:
                timers = value.get_metadata(sig).get("timers", {})
                rows.append(
                    {
                        "kernel": f"{name.rsplit('.', 1)[-1]}.{attr}",
                        "compile_s": timers.get("compiler_lock", 0.0),
                        "llvm_s": timers.get("llvm_lock", 0.0),
                    }
                )
    return sorted(rows, key=lambda r: -r["compile_s"])


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--shield", action="store_true")
    parser.add_argument("--json", default=None)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.num_envs, args.shield)))
        return {}
    with tempfile.TemporaryDirectory() as cache:
        argv = [sys.executable, __file__, "--child", "--num-envs", str(args.num_envs)] + ["--shield"] * args.shield
        t = time.perf_counter()
        done = subprocess.run(
            argv,
            env={**os.environ, "NUMBA_CACHE_DIR": cache, "HIGHWAY_LC_SHIPPED_KERNELS": "0"},
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t
    if done.returncode != 0:
        sys.exit(f"profile_compile: the child failed:\n{done.stderr}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    result.update(wall_s=wall, load_average=os.getloadavg()[0], num_envs=args.num_envs, shield=args.shield)
    print(f"cold start, {args.num_envs} envs, shield {args.shield}: {wall:.1f} s wall (the whole child process)")
    print("| stage | s |\n|---|---:|")
    print("\n".join(f"| {k} | {v:.1f} |" for k, v in result["stages_s"].items()))
    print("\n| compiled function | compile s | of it LLVM s |\n|---|---:|---:|")
    print("\n".join(f"| {r['kernel']} | {r['compile_s']:.1f} | {r['llvm_s']:.1f} |" for r in result["kernels"]))
    print(f"\nload average {result['load_average']:.1f} on {os.cpu_count()} cores")
    return write_json(result, args.json)


if __name__ == "__main__":
    main()

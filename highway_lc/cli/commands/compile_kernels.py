"""``highway-lc compile``: compile the batched backend's kernels into their cache ahead of the first run
(after an install or an upgrade), so no training or evaluation pays the compile."""

from __future__ import annotations

import argparse
import logging
import time

logger = logging.getLogger(__name__)

#: The kernel variants (``BatchSimulator``'s ``parallel`` and ``shield``), by name.
VARIANTS = {
    "serial-plain": (False, False),
    "parallel-plain": (True, False),
    "serial-shield": (False, True),
    "parallel-shield": (True, True),
}


def add_parser(sub) -> None:
    """The ``compile`` subcommand."""
    compile_ = sub.add_parser(
        "compile", help="compile the batched backend's kernels into their cache (once per install, ~1 min a variant)"
    )
    compile_.add_argument(
        "--variants",
        nargs="+",
        choices=tuple(VARIANTS),
        default=list(VARIANTS),
        help="kernel variants: serial (under 16 envs) or parallel, without or with the shield (default: all four)",
    )
    compile_.set_defaults(func=cmd_compile)


def cmd_compile(args: argparse.Namespace) -> int:
    """Compile (or find cached) each variant: a batch of it reset and stepped once; one line each."""
    import numpy as np

    from highway_lc.backends.batched import kernel_cache
    from highway_lc.backends.batched.batch import BatchSimulator

    for name in args.variants:
        parallel, shield = VARIANTS[name]
        cached = kernel_cache.is_warm(name)
        start = time.perf_counter()
        sim = BatchSimulator(2, parallel=parallel, shield=shield)
        sim.reset_envs([0, 1], [0, 1])
        sim.step(np.zeros(2, dtype=np.int64))
        seconds = time.perf_counter() - start
        logger.info(f"{name}: {'cached, loaded' if cached else 'compiled'} in {seconds:.1f} s")
    logger.info(f"kernels cached in {kernel_cache.cache_dir()}")
    return 0

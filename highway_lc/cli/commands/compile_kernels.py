"""``highway-lc compile``: compile the batched backend's kernels into their cache ahead of the first run (after an
install or an upgrade; an empty cache gets the shipped portable kernels instead), so no training or evaluation
pays the compile; ``--portable``: the batched variants for any x86-64 CPU into the package's ``kernels/`` folder
(:mod:`highway_lc.backends.batched.shipped`), which a wheel built from the tree ships and a first run in an empty
cache installs instead of compiling, and training's update (never shipped) for this host into the cache."""

from __future__ import annotations

import argparse
import logging
import os
import time

logger = logging.getLogger(__name__)

#: The kernel variants (``BatchSimulator``'s ``parallel`` and ``shield``), by name; ``ppo-update``: training's
#: compiled PPO update (``learner: compiled``).
VARIANTS = {
    "serial-plain": (False, False),
    "parallel-plain": (True, False),
    "serial-shield": (False, True),
    "parallel-shield": (True, True),
    "ppo-update": None,  # (compiled_update.VARIANT)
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
        help="kernel variants: serial (under 16 envs) or parallel, without or with the shield, and training's "
        "compiled PPO update (default: all five)",
    )
    compile_.add_argument(
        "--portable",
        action="store_true",
        help="compile the batched variants for any x86-64 CPU into the package's kernels/ folder (a wheel built from "
        "this tree ships it; a first run in an empty cache installs it), kept while the sources do not change; "
        "ppo-update, never shipped (it runs faster compiled for this CPU), into the kernel cache",
    )
    compile_.add_argument(
        "--prune",
        action="store_true",
        help="first remove the kernel cache folders of other versions, sources and install locations (each "
        "install keeps one; nothing removes the old ones otherwise)",
    )
    compile_.set_defaults(func=cmd_compile)


def cmd_compile(args: argparse.Namespace) -> int:
    """Compile (or find cached) each variant: a batch of it reset and stepped once; one line each."""
    from highway_lc.backends.batched import kernel_cache

    if args.prune:
        _prune()
    if args.portable:
        return _portable(args.variants)
    _compile(args.variants)
    logger.info(f"kernels cached in {kernel_cache.cache_dir()}")
    return 0


def _compile(variants: list[str]) -> None:
    """Compile (or load) each variant; one line each."""
    import numpy as np

    from highway_lc.backends.batched import kernel_cache, shipped
    from highway_lc.backends.batched.batch import BatchSimulator

    # (what the first batch would do: an empty cache gets the shipped set, which then loads variant by variant)
    if next((shipped.install(name) for name in variants if VARIANTS[name] is not None), False):
        logger.info(f"installed the package's portable kernels ({shipped.shipped_set()})")
    for name in variants:
        cached = kernel_cache.is_warm(name)
        start = time.perf_counter()
        if VARIANTS[name] is None:
            from highway_lc.experiments.training import compiled_update

            compiled_update.warm_up()
            kernel_cache.mark_warm(name)
        else:
            parallel, shield = VARIANTS[name]
            sim = BatchSimulator(2, parallel=parallel, shield=shield)
            sim.reset_envs([0, 1], [0, 1])
            sim.step(np.zeros(2, dtype=np.int64))
        seconds = time.perf_counter() - start
        logger.info(f"{name}: {'cached, loaded' if cached else 'compiled'} in {seconds:.1f} s")


def _prune() -> None:
    """Remove the other kernel cache folders (:func:`~highway_lc.backends.batched.kernel_cache.other_dirs`); one line
    each, and their total."""
    import shutil

    from highway_lc.backends.batched import kernel_cache

    total = 0
    for folder in kernel_cache.other_dirs():
        size = sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())
        try:
            shutil.rmtree(folder)
        except OSError as error:  # (another user's, or in use): said, and the others still go
            logger.info(f"could not remove {folder}: {error.strerror or error}")
            continue
        total += size
        logger.info(f"removed {folder} ({size / 2**20:.1f} MB)")
    logger.info(f"pruned {total / 2**20:.1f} MB of other kernel cache folders; kept {kernel_cache.cache_dir()}")


def _portable(variants: list[str]) -> int:
    """Build the shipped portable kernels of ``variants``, unless those of these sources are there; compile the
    host-only ones (``shipped.HOST_ONLY``) into the kernel cache."""
    from highway_lc.backends.batched import shipped

    host_only = [name for name in variants if name in shipped.HOST_ONLY]
    if portable := [name for name in variants if name not in shipped.HOST_ONLY]:
        _build_portable(portable)
    if host_only:
        _compile(host_only)  # (no shipped kernel installed: none of these is a batch's)
    return 0


def _build_portable(variants: list[str]) -> None:
    """The shipped set of ``variants`` (and of those it holds), unless one of these sources holds them all."""
    from highway_lc.backends.batched import shipped
    from highway_lc.errors import UserError

    folder = shipped.shipped_set(shipped.SHIPPED)
    have = shipped.shipped_variants(folder) if folder else []
    if set(variants) <= set(have):
        logger.info(f"portable kernels of these sources already in {folder}")
        return
    parent = shipped.SHIPPED.parent
    if not (parent.is_dir() and os.access(parent, os.W_OK)):
        raise UserError(f"cannot write the portable kernels into {parent}: not a writable folder")
    start = time.perf_counter()
    folder = shipped.build(sorted(set(variants) | set(have)), shipped.SHIPPED)
    logger.info(f"portable kernels compiled in {time.perf_counter() - start:.0f} s into {folder}")

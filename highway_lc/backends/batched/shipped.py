"""Portable kernels that ship with the package, so that a first run in an empty cache loads instead of compiling.

A cold compile of the batched kernels takes about two minutes a variant on 2 cores (benchmarks/PROFILE.md).
``highway-lc compile --portable`` (what ``scripts/setup.sh`` runs, before a wheel is built) compiles them once
for a CPU every x86-64 machine runs (Numba's ``NUMBA_CPU_NAME=generic``: no instruction set beyond the
x86-64 baseline) in a child process, and :func:`export` copies that cache into this package's ``kernels/``
folder, keyed by :func:`~.kernel_cache.source_key` (the sources and versions the kernels are compiled from).
The wheel ships that folder.

Numba files a cached kernel under the CPU it was compiled for, so it would never look up these generic ones
on its host. :func:`install` therefore copies them, the first time a batch is made in a kernel cache where no
variant compiled yet, into that cache under the host's CPU: code for the x86-64 baseline runs on any
x86-64 CPU, and the float operations are the same (Numba allows no fused multiply-add without
``fastmath``), so the episodes are those of a host compile. Nothing is installed when the key, Numba's
version, Python's or the platform differ, or when ``HIGHWAY_LC_SHIPPED_KERNELS=0``: the kernels then compile
as before.

Training's compiled PPO update is not shipped (:data:`HOST_ONLY`): its float32 loops vectorise for the host's
instruction set, and compiled for the baseline an update took 1.23x as long (``benchmarks/ab_update.py
--portable``, ``results/bench/ab_update_portable_vs_host.json``: the same parameters); it compiles on the host in
~10 s, at ``highway-lc compile`` or a first training's first update.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from highway_lc.backends.batched import kernel_cache
from highway_lc.outputs import write_atomic

#: The folder of the shipped kernels: ``<source key>/manifest.json`` and one folder per package directory.
SHIPPED = Path(__file__).with_name("kernels")
MANIFEST = "manifest.json"
#: What the kernels are compiled for (Numba's ``NUMBA_CPU_NAME``; its features are then none beyond the baseline).
PORTABLE_CPU = "generic"
#: Variants never shipped, compiled on the host: training's update (``experiments.training.compiled_update.VARIANT``).
HOST_ONLY = ("ppo-update",)
#: ``HIGHWAY_LC_SHIPPED_KERNELS=0`` turns :func:`install` off (a benchmark of the compile itself).
SWITCH = "HIGHWAY_LC_SHIPPED_KERNELS"
_tried: set[str] = set()  # cache folders install() looked at in this process


def _numba_subpath(directory: Path) -> str:
    """The folder Numba's cache gives the kernels of the sources in ``directory`` (it hashes the absolute path)."""
    from numba.core.caching import _CacheLocator

    return _CacheLocator.get_suitable_cache_subpath(str(directory / "any.py"))


def _source_dirs() -> dict[str, str]:
    """Numba's cache subfolder -> the package directory it holds kernels of (its parts joined by "-", e.g.
    ``backends-batched``)."""
    package = Path(__file__).resolve().parents[2]
    dirs = {path.parent for path in kernel_cache.compiled_sources()}
    return {_numba_subpath(d): "-".join(d.relative_to(package).parts) or "highway_lc" for d in dirs}


def _platform() -> dict[str, str]:
    """What a shipped set must match to be installed: Numba's and Python's versions, the target triple."""
    import llvmlite.binding as ll
    import numba

    return {"numba": numba.__version__, "python": sys.implementation.cache_tag, "triple": ll.get_process_triple()}


def export(cache: Path, out: Path, variants: list[str]) -> Path:
    """Copy a portable compile's cache folder (``cache``, one key's) into ``out/<key>``, with its manifest;
    the other keys' folders in ``out`` go (they are of other sources).

    :param cache: the kernel cache folder a ``PORTABLE_CPU`` compile of the current sources filled
    :param out: the shipped kernels' folder (:data:`SHIPPED`)
    :param variants: the variants that compiled (``highway-lc compile``'s names)
    :return: the folder written
    """
    if host_only := sorted(set(variants) & set(HOST_ONLY)):
        raise ValueError(f"{host_only} compile on the host, never shipped")
    key, dirs = kernel_cache.source_key(), _source_dirs()
    subs = sorted(p for p in cache.iterdir() if p.is_dir())
    unknown = [p.name for p in subs if p.name not in dirs]
    if unknown or not any(cache.glob("*/*.nbi")):
        problem = f"folders of no kernel source directory: {unknown}" if unknown else "no kernel"
        raise RuntimeError(f"{cache}: {problem}")
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=out))  # complete before it takes the key's name
    for sub in subs:
        (staging / dirs[sub.name]).mkdir()
        for f in sorted(sub.glob("*.nb[ic]")):
            shutil.copy2(f, staging / dirs[sub.name] / f.name)
    manifest = {"key": key, "cpu": PORTABLE_CPU, "variants": sorted(variants), **_platform()}
    (staging / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    for old in out.iterdir():
        if old.is_dir() and old != staging:
            shutil.rmtree(old)
    staging.rename(out / key)
    return out / key


def build(variants: list[str], out: Path = SHIPPED) -> Path:
    """Compile ``variants`` for :data:`PORTABLE_CPU` in a child process (an empty cache of its own) and
    :func:`export` them into ``out``.

    :param variants: ``highway-lc compile``'s variant names
    :param out: the shipped kernels' folder
    :return: the folder written
    """
    with tempfile.TemporaryDirectory(prefix="highway-lc-portable-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "NUMBA_CPU_NAME": PORTABLE_CPU, SWITCH: "0"}
        env.pop("NUMBA_CPU_FEATURES", None)  # (with the generic CPU Numba's default: none)
        argv = [sys.executable, "-m", "highway_lc.cli", "compile", "--variants", *variants]
        done = subprocess.run(argv, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"the portable compile failed:\n{done.stderr}")
        return export(kernel_cache.cache_dir(cache), out, variants)  # (the child's folder: this package's)


def shipped_set(shipped: Path = SHIPPED) -> Path | None:
    """The shipped folder of the current sources, or None (none, built for another Numba, Python or platform, or
    holding a :data:`HOST_ONLY` variant: a set of an older build, which ``highway-lc compile --portable`` rebuilds)."""
    folder = shipped / kernel_cache.source_key()
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    current = all(manifest.get(k) == v for k, v in _platform().items())
    return folder if current and not set(manifest.get("variants", ())) & set(HOST_ONLY) else None


def shipped_variants(folder: Path) -> list[str]:
    """The variants a shipped folder (:func:`shipped_set`'s) holds."""
    return json.loads((folder / MANIFEST).read_text())["variants"]


def _rekeyed_index(source: Path, host: tuple) -> bytes:
    """A shipped index file (Numba's ``.nbi``: its version, then the source's stamp and the entries) with each
    portable entry's CPU replaced by the host's (``host``: the codegen's ``magic_tuple()``)."""
    from numba.core.serialize import dumps

    with source.open("rb") as f:
        version = pickle.load(f)
        stamp, overloads = pickle.loads(f.read())
    rekeyed = {
        (sig, host, hashes): name
        for (sig, (triple, cpu, _), hashes), name in overloads.items()
        if triple == host[0] and cpu == PORTABLE_CPU
    }
    return pickle.dumps(version, protocol=-1) + dumps((stamp, rekeyed))


def install(variant: str, shipped: Path = SHIPPED) -> bool:
    """Install the shipped kernels into the kernel cache folder (:func:`~.kernel_cache.configured_dir`) if it
    holds no compiled variant yet (no ``warm-*`` marker but a :data:`HOST_ONLY` one's, whose kernels are in no
    shipped file) and ``variant`` is shipped (see the module docstring); looked at once a process.

    :param variant: the batch's kernel variant (e.g. ``parallel-shield``)
    :param shipped: the shipped kernels' folder
    :return: whether this call installed them
    """
    target = Path(kernel_cache.configured_dir())
    if os.environ.get(SWITCH) == "0" or str(target) in _tried or kernel_cache.is_warm(variant):
        return False
    _tried.add(str(target))
    folder = shipped_set(shipped)
    if folder is None or variant not in (variants := shipped_variants(folder)):
        return False
    from filelock import FileLock

    try:
        target.mkdir(parents=True, exist_ok=True)
        # Processes that start at once (test workers) wait here for the first one's install, then load it.
        with FileLock(target / ".install.lock"):
            if any(marker.name.removeprefix("warm-") not in HOST_ONLY for marker in target.glob("warm-*")):
                return False  # installed meanwhile, or a variant this host compiled itself: left as it is
            _copy(folder, target, variants)
    except (OSError, KeyError):  # a read-only cache, or a shipped folder of other sources: compile instead
        return False
    return True


def _copy(folder: Path, target: Path, variants: list[str]) -> None:
    """The shipped set ``folder`` into the cache folder ``target``, each index re-keyed to the host's CPU, then
    the warm markers of its ``variants``."""
    from numba.core.registry import cpu_target

    host = cpu_target.target_context.codegen().magic_tuple()
    dirs = {dotted: sub for sub, dotted in _source_dirs().items()}
    for source in sorted(p for p in folder.iterdir() if p.is_dir()):
        dest = target / dirs[source.name]
        dest.mkdir(exist_ok=True)
        for f in sorted(source.glob("*.nbc")) + sorted(source.glob("*.nbi")):  # an index after its data
            write_atomic(dest / f.name, _rekeyed_index(f, host) if f.suffix == ".nbi" else f.read_bytes())
    for name in variants:
        kernel_cache.mark_warm(name)

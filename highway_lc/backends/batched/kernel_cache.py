"""Where the batched backend's compiled kernels are cached, and the one line announcing a cold compile.

Numba caches each ``@njit(cache=True)`` kernel keyed by the content of *its own* file only: a kernel
that calls (inlines) a kernel of another file keeps its stale machine code when only that other file
changes, and the globals it reads (constants) are frozen into it. So the kernels are cached in a folder
keyed by highway-lc's version, highway-env's, and a hash of every source they are compiled from
(:func:`compiled_sources`: ``backends/batched/*.py`` and the package's modules those import, whose functions
the kernels compile and whose constants they freeze): an in-place upgrade or an edit compiles afresh, never
runs stale code.

The folder is ``$NUMBA_CACHE_DIR/highway-lc-<version>-<hash>-<place>`` when the user sets ``NUMBA_CACHE_DIR``,
else ``$XDG_CACHE_HOME/highway-lc/kernels/<version>-<hash>-<place>`` (``~/.cache`` without ``XDG_CACHE_HOME``),
``<place>`` a hash of where the package is installed (:func:`place_key`). Old folders are never used again:
``highway-lc compile --prune`` deletes them (:func:`other_dirs`). :func:`configure` must run before any kernel
module is imported (numba picks a kernel's cache folder when it is decorated): the package's
``__init__`` calls it.

The first decision of a batch with a cold cache compiles for 40-90 s: :func:`announce_cold_compile`
says so in one line (INFO on logger ``highway_lc``: ``highway-lc`` prints it on stderr), once a
process, until :func:`mark_warm` records that each variant (serial or parallel, with or without the
shield) compiled in this folder.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import time
from pathlib import Path

logger = logging.getLogger(__name__)

#: Seconds a cold compile took on the machine this estimate was measured on (2 shared cores), when
#: no earlier compile on this machine was timed.
DEFAULT_COMPILE_S = 60
#: What :func:`announce_cold_compile` names by default (every batch's variant shares its line and its timing).
BATCHED = "the batched kernels"
_TIMING_FILE = "last_compile_s"
#: variant -> (time.monotonic() at the announcement, -1 once timed; what it announced), in this process
_announced: dict[str, tuple[float, str]] = {}


#: ``from highway_lc.X import ...`` (its names, parenthesised over lines or not) / ``import highway_lc.X``.
_IMPORT = re.compile(
    r"^[ \t]*(?:from[ \t]+(highway_lc[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)|import[ \t]+(highway_lc[\w.]*))", re.M
)


#: The modules of ``backends/batched`` that find and fill the cache: no kernel is compiled from them (their edits
#: compile nothing afresh).
_CACHE_MACHINERY = ("kernel_cache.py", "shipped.py")


#: The one compiled module outside ``backends/batched``: PPO's compiled update (its kernels share this cache).
COMPILED_ELSEWHERE = ("experiments", "training", "compiled_update.py")


def _imports(path: Path, package: Path) -> set[Path]:
    """The files of the package's modules that the source at ``path`` imports."""
    files: set[Path] = set()
    for match in _IMPORT.finditer(path.read_text()):
        module = match.group(1) or match.group(3)
        names = [module] + [f"{module}.{n}" for n in re.findall(r"\w+", match.group(2) or "")]
        for name in names:  # ``from highway_lc.policies import worst_case`` names a module too
            base = package.joinpath(*name.split(".")[1:])
            files.update(p for p in (base.with_suffix(".py"), base / "__init__.py") if p.is_file())
    return files


def compiled_sources() -> list[Path]:
    """The sources the kernels are compiled from: ``backends/batched/*.py`` (but :data:`_CACHE_MACHINERY`), PPO's
    compiled update (:data:`COMPILED_ELSEWHERE`) and,
    transitively, the package's modules they import (the object model's functions they compile, the constants
    those freeze; a package's ``__init__`` is hashed but not followed: it imports everything). Read as text, so
    it runs before any kernel module is imported, in milliseconds (the package's import calls it)."""
    package, here = Path(__file__).resolve().parents[2], Path(__file__).resolve().parent
    machinery = {here / name for name in _CACHE_MACHINERY}
    pending = sorted(here.glob("*.py")) + [package.joinpath(*COMPILED_ELSEWHERE)]
    found: set[Path] = set()
    while pending:
        path = pending.pop()
        if path not in found and path not in machinery:
            found.add(path)
            if path.name != "__init__.py":
                pending.extend(_imports(path, package) - found)
    return sorted(found)


def source_key() -> str:
    """``<version>-<sha256 of highway-env's version and of the kernels' sources, 12 hex digits>``."""
    from importlib.metadata import PackageNotFoundError, version

    from highway_lc.version import __version__

    package = Path(__file__).resolve().parents[2]
    digest = hashlib.sha256()
    try:
        digest.update(version("highway-env").encode() + b"\0")  # its IDM's and MOBIL's constants are frozen in too
    except PackageNotFoundError:
        pass
    for path in compiled_sources():
        digest.update(str(path.relative_to(package)).encode() + b"\0" + path.read_bytes() + b"\0")
    return f"{__version__}-{digest.hexdigest()[:12]}"


def place_key(package: Path | None = None) -> str:
    """8 hex digits of the package's absolute path. Numba files each kernel under a hash of its source file's
    path, so two installs of the same sources (two venvs, two clones) share no kernel: in one folder, the second
    would find the first's ``warm-*`` markers, compile unannounced and install no shipped kernel.

    :param package: the ``highway_lc`` folder (default: this one)
    """
    package = package or Path(__file__).resolve().parents[2]
    return hashlib.sha256(os.fsencode(package)).hexdigest()[:8]


def cache_root(numba_cache_dir: str | None = None) -> tuple[Path, str]:
    """The folder holding the keyed cache folders, and the prefix of their names.

    :param numba_cache_dir: the ``NUMBA_CACHE_DIR`` to assume (default: the environment's)
    """
    user = numba_cache_dir or os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user).expanduser(), "highway-lc-"
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "highway-lc" / "kernels", ""


def cache_dir(numba_cache_dir: str | None = None) -> Path:
    """This package's kernel cache folder (see the module's docstring).

    :param numba_cache_dir: the ``NUMBA_CACHE_DIR`` to assume (default: the environment's; e.g. a child process's)
    """
    root, prefix = cache_root(numba_cache_dir)
    return root / f"{prefix}{source_key()}-{place_key()}"


def other_dirs() -> list[Path]:
    """The kernel cache folders beside :func:`cache_dir` (``highway-lc compile --prune`` removes them): of other
    versions, sources or install locations, never used by this install again (another install's folders among
    them are rebuilt by its next run: shipped kernels installed, or a compile)."""
    root, prefix = cache_root()
    if not root.is_dir():
        return []
    mine = cache_dir()
    return sorted(p for p in root.glob(f"{prefix}*") if p.is_dir() and p != mine and not p.is_symlink())


def configure() -> Path:
    """Point numba's cache at :func:`cache_dir` (before the kernel modules are imported)."""
    import numba

    folder = cache_dir()
    numba.config.CACHE_DIR = str(folder)
    return folder


def _marker(variant: str) -> Path:
    return Path(configured_dir()) / f"warm-{variant}"


def configured_dir() -> str:
    """The folder numba caches the kernels in: :func:`cache_dir` unless something pointed it elsewhere."""
    import numba

    return numba.config.CACHE_DIR or str(cache_dir())


def is_warm(variant: str) -> bool:
    """Whether the kernels of ``variant`` (e.g. ``parallel-shield``) compiled in this cache folder."""
    return _marker(variant).is_file()


def announce_cold_compile(variant: str, what: str = BATCHED, default_s: int = DEFAULT_COMPILE_S) -> None:
    """One line before the first decision of a ``variant`` whose kernels are not cached yet (one line a
    process for each ``what``: training's batch and its evaluations' compile one after the other).

    :param variant: the kernel variant (``highway-lc compile``'s name)
    :param what: what compiles, in the line (variants announced with another ``what`` have their own line and
        their own timing of the last compile, the next line's estimate)
    :param default_s: the estimate when no compile of ``what`` on this machine was timed
    """
    if variant in _announced or is_warm(variant):
        return
    said = any(announced == what for _, announced in _announced.values())
    _announced[variant] = (time.monotonic(), what)
    if said:
        return
    estimate = default_s
    try:
        estimate = max(int(float(_timing_file(what).read_text())), 1)
    except (OSError, ValueError):
        pass
    logger.info(f"compiling {what} once, ~{estimate} s; cached in {configured_dir()}")


def _timing_file(what: str) -> Path:
    """The file holding the seconds the last announced compile of ``what`` took (beside the cache folders)."""
    suffix = "" if what == BATCHED else "-" + re.sub(r"[^a-z0-9]+", "-", what.lower()).strip("-")
    return Path(configured_dir()).parent / (_TIMING_FILE + suffix)


def mark_warm(variant: str) -> None:
    """Record that ``variant`` compiled (after its first decision); time the compile that was announced."""
    try:
        _marker(variant).parent.mkdir(parents=True, exist_ok=True)
        _marker(variant).touch()
        start, what = _announced.get(variant, (-1.0, BATCHED))
        if start >= 0:  # (kept, timed: the process's one line stays said)
            _announced[variant] = (-1.0, what)
            _timing_file(what).write_text(f"{time.monotonic() - start:.0f}\n")
    except OSError:  # a read-only cache: numba then compiles in memory each run; the line repeats
        pass

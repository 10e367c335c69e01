"""The portable kernels a wheel ships (``highway-lc compile --portable``): a first run in an empty kernel cache
installs them and compiles nothing; a set of other sources, another Numba or a cache of the host's own
compiles is left alone."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import llvmlite.binding as ll
import numba
import pytest
from numba.core.serialize import dumps

from highway_lc.backends.batched import kernel_cache, shipped
from highway_lc.cli import main

# A child process: a serial batch in the empty cache it is given, 12 decisions; which kernels were loaded from
# the cache and which compiled (Numba's dispatcher statistics), and the observations' digest.
CHILD = r"""
import hashlib, json, sys
from pathlib import Path
import numpy as np
from numba.core.registry import CPUDispatcher
from highway_lc.backends.batched import shipped
from highway_lc.backends.batched.batch import BatchSimulator
installed = shipped.install("serial-plain", Path(sys.argv[1]))
sim = BatchSimulator(2, parallel=False)
sim.reset_envs([0, 1], [3, 4])
digest = hashlib.sha256()
rng = np.random.default_rng(0)
for _ in range(12):
    sim.step(rng.integers(0, 6, 2))
    digest.update(np.ascontiguousarray(sim.obs).tobytes())
hits = misses = 0
for name, module in list(sys.modules.items()):
    if name.startswith("highway_lc."):
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher) and value.signatures:
                hits += sum(value.stats.cache_hits.values())
                misses += sum(value.stats.cache_misses.values())
print(json.dumps({"installed": installed, "hits": hits, "misses": misses, "digest": digest.hexdigest()}))
"""


@pytest.fixture(scope="module")
def portable_set(tmp_path_factory) -> Path:
    """The shipped kernels' folder: the tree's (scripts/setup.sh builds it), else serial-plain built here (~2 min)."""
    folder = shipped.shipped_set()
    if folder is not None and "serial-plain" in json.loads((folder / shipped.MANIFEST).read_text())["variants"]:
        return shipped.SHIPPED
    out = tmp_path_factory.mktemp("shipped")
    shipped.build(["serial-plain"], out)
    return out


def run_child(cache: Path, portable: Path, package_parent: Path | None = None, **env: str) -> dict:
    """CHILD in the kernel cache root ``cache``, importing highway_lc from ``package_parent`` (default: this one)."""
    path = {"PYTHONPATH": os.pathsep.join([str(package_parent), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(
        [sys.executable, "-c", CHILD, str(portable)],
        env={**os.environ, "NUMBA_CACHE_DIR": str(cache), **(path if package_parent else {}), **env},
        cwd=package_parent,  # (python -c imports from its working directory first)
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert "compiling" not in done.stderr, done.stderr  # the cold-compile announcement
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_an_empty_cache_installs_the_shipped_kernels_and_compiles_nothing(portable_set, tmp_path):
    first = run_child(tmp_path / "cache", portable_set)
    assert first["installed"] and first["hits"] > 0 and first["misses"] == 0  # every kernel loaded, none compiled
    again = run_child(tmp_path / "cache", portable_set)  # the next process finds them installed
    assert not again["installed"] and again["misses"] == 0 and again["digest"] == first["digest"]
    manifest = json.loads((shipped.shipped_set(portable_set) / shipped.MANIFEST).read_text())
    warm = tmp_path / "cache" / f"highway-lc-{kernel_cache.source_key()}-{kernel_cache.place_key()}"
    assert sorted(p.name for p in warm.glob("warm-*")) == [f"warm-{v}" for v in manifest["variants"]]


def test_a_second_install_of_the_same_sources_installs_its_own_kernels(portable_set, tmp_path):
    # Numba files a kernel under its source's absolute path: a copy of the package elsewhere (another venv, another
    # clone) sharing the cache root must not take the first one's warm markers and compile unannounced.
    run_child(tmp_path / "cache", portable_set)
    shutil.copytree(Path(shipped.__file__).parents[2], tmp_path / "elsewhere" / "highway_lc",
                    ignore=shutil.ignore_patterns("kernels", "__pycache__"))  # fmt: skip
    second = run_child(tmp_path / "cache", portable_set, package_parent=tmp_path / "elsewhere")
    assert second["installed"] and second["hits"] > 0 and second["misses"] == 0
    assert len(list((tmp_path / "cache").glob(f"highway-lc-{kernel_cache.source_key()}-*"))) == 2


@pytest.mark.slow(reason="a host compile of the serial kernels, ~2 min")
def test_the_shipped_kernels_run_the_episodes_of_a_host_compile(portable_set, tmp_path):
    # A host compile (shipped kernels off, its own empty cache; ~2 min) and the portable kernels: the same steps.
    host = run_child(tmp_path / "host", portable_set, **{shipped.SWITCH: "0"})
    assert host["misses"] > 0  # it compiled
    assert run_child(tmp_path / "portable", portable_set)["digest"] == host["digest"]


def fake_set(root: Path, **manifest_changes) -> Path:
    """A shipped folder for the current sources holding one kernel's index (a portable and a host entry) and data."""
    folder = root / kernel_cache.source_key()
    (folder / "backends-batched").mkdir(parents=True)
    entries = {
        ("sig", (ll.get_process_triple(), shipped.PORTABLE_CPU, ""), ("h", "c")): "f-1.py311.1.nbc",
        ("sig", (ll.get_process_triple(), "znver9", "+avx"), ("h", "c")): "f-1.py311.2.nbc",
    }
    index = pickle.dumps(numba.__version__, protocol=-1) + dumps((b"stamp", entries))
    (folder / "backends-batched" / "f-1.py311.nbi").write_bytes(index)
    (folder / "backends-batched" / "f-1.py311.1.nbc").write_bytes(b"data")
    manifest = {"key": kernel_cache.source_key(), "cpu": "generic", "variants": ["serial-plain"], **shipped._platform()}
    (folder / shipped.MANIFEST).write_text(json.dumps({**manifest, **manifest_changes}))
    return root


@pytest.fixture
def cache(monkeypatch, tmp_path) -> Path:
    """numba pointed at an empty kernel cache folder; install() looks at it afresh."""
    folder = tmp_path / "cache" / "highway-lc-key"
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(folder))
    monkeypatch.setattr(shipped, "_tried", set())
    monkeypatch.delenv(shipped.SWITCH, raising=False)
    return folder


def test_install_rekeys_the_portable_entries_to_the_host(cache, tmp_path):
    assert shipped.install("serial-plain", fake_set(tmp_path / "shipped"))
    from numba.core.registry import cpu_target

    dest = cache / shipped._numba_subpath(Path(shipped.__file__).parent)
    with (dest / "f-1.py311.nbi").open("rb") as f:
        assert pickle.load(f) == numba.__version__
        stamp, overloads = pickle.loads(f.read())
    host = cpu_target.target_context.codegen().magic_tuple()
    assert stamp == b"stamp" and overloads == {("sig", host, ("h", "c")): "f-1.py311.1.nbc"}  # the host entry dropped
    assert (dest / "f-1.py311.1.nbc").read_bytes() == b"data" and kernel_cache.is_warm("serial-plain")


@pytest.mark.parametrize(
    "change", [{"numba": "0.1.0"}, {"python": "cpython-27"}, {"triple": "aarch64-unknown-linux-gnu"}, {"variants": []}]
)
def test_a_set_of_another_numba_python_platform_or_variant_is_not_installed(cache, tmp_path, change):
    assert not shipped.install("serial-plain", fake_set(tmp_path / "shipped", **change))
    assert not cache.exists()


def test_a_set_holding_the_host_only_update_is_an_old_build_never_installed(cache, tmp_path):
    # (the update runs 1.23x faster compiled for the host: results/bench/ab_update_portable_vs_host.json)
    from highway_lc.experiments.training import compiled_update

    assert shipped.HOST_ONLY == (compiled_update.VARIANT,)
    root = fake_set(tmp_path / "shipped", variants=["serial-plain", compiled_update.VARIANT])
    assert shipped.shipped_set(root) is None and not shipped.install("serial-plain", root)
    with pytest.raises(ValueError, match="ppo-update"):
        shipped.export(tmp_path, tmp_path / "kernels", ["serial-plain", compiled_update.VARIANT])


def test_an_update_the_host_compiled_does_not_keep_the_shipped_kernels_out(cache, tmp_path):
    cache.mkdir(parents=True)
    (cache / "warm-ppo-update").touch()  # a first training's update compiled here before any batch
    assert shipped.install("serial-plain", fake_set(tmp_path / "shipped"))
    assert kernel_cache.is_warm("serial-plain") and kernel_cache.is_warm("ppo-update")


def test_a_set_of_other_sources_is_not_installed(cache, tmp_path):
    root = fake_set(tmp_path / "shipped")
    (root / kernel_cache.source_key()).rename(root / "0.1.0-000000000000")
    assert shipped.shipped_set(root) is None and not shipped.install("serial-plain", root)


def test_a_cache_of_the_hosts_own_compiles_and_the_switch_are_respected(cache, tmp_path, monkeypatch):
    (cache / "batched_abc").mkdir(parents=True)
    (cache / "batched_abc" / "mine.nbi").write_bytes(b"the host's")
    (cache / "warm-parallel-shield").touch()  # a variant the host compiled
    assert not shipped.install("serial-plain", fake_set(tmp_path / "shipped"))
    assert [p.name for p in (cache / "batched_abc").iterdir()] == ["mine.nbi"]
    assert not kernel_cache.is_warm("serial-plain")
    (cache / "warm-parallel-shield").unlink()
    monkeypatch.setattr(shipped, "_tried", set())
    monkeypatch.setenv(shipped.SWITCH, "0")
    assert not shipped.install("serial-plain", tmp_path / "shipped")


def test_export_names_each_package_directory_and_keeps_one_set(tmp_path):
    compile_cache = tmp_path / "compiled"
    sub = compile_cache / shipped._numba_subpath(Path(shipped.__file__).parent)
    sub.mkdir(parents=True)
    (sub / "f-1.py311.nbi").write_bytes(b"index")
    out = tmp_path / "kernels"
    (out / "0.1.0-stale").mkdir(parents=True)
    folder = shipped.export(compile_cache, out, ["serial-plain"])
    assert sorted(p.name for p in out.iterdir()) == [kernel_cache.source_key()]
    assert (folder / "backends-batched" / "f-1.py311.nbi").read_bytes() == b"index"
    assert json.loads((folder / shipped.MANIFEST).read_text())["variants"] == ["serial-plain"]
    (compile_cache / "elsewhere_123").mkdir()
    with pytest.raises(RuntimeError, match="elsewhere_123"):
        shipped.export(compile_cache, out, ["serial-plain"])


def test_compile_portable_into_a_folder_it_cannot_write_is_one_line(monkeypatch, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setattr(shipped, "SHIPPED", blocker / "kernels")
    assert main(["compile", "--portable", "--variants", "serial-plain"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write the portable kernels" in err[0] and str(blocker) in err[0]

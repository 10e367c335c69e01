"""``highway-lc compile``: the batched kernels compiled (or found cached) ahead of the first run."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from highway_lc.backends.batched import kernel_cache
from highway_lc.cli import main


def test_compile_warms_the_named_variant_and_says_where(capsys):
    assert main(["compile", "--variants", "serial-plain"]) == 0
    err = capsys.readouterr().err
    assert "serial-plain: " in err and str(kernel_cache.cache_dir()) in err
    assert kernel_cache.is_warm("serial-plain")


def test_an_unknown_variant_is_refused_by_name(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["compile", "--variants", "gpu"])
    last = capsys.readouterr().err.strip().splitlines()[-1]  # argparse's usage, then its error line
    assert exit_.value.code == 2 and "invalid choice: 'gpu'" in last


def test_compile_as_typed_covers_every_variant(capsys):
    # (scripts/setup.sh's shipped kernels are installed in the cache: each variant loads, none compiles)
    assert main(["compile"]) == 0
    err = capsys.readouterr().err
    for name in ("serial-plain", "parallel-plain", "serial-shield", "parallel-shield", "ppo-update"):
        assert f"{name}: " in err and kernel_cache.is_warm(name)


def test_compile_portable_as_typed_keeps_the_set_of_these_sources(capsys):
    from highway_lc.backends.batched import shipped

    assert main(["compile", "--portable"]) == 0  # (built by scripts/setup.sh: found, not rebuilt)
    folder = shipped.shipped_set()
    assert folder is not None and str(folder) in capsys.readouterr().err
    assert [p.name for p in shipped.SHIPPED.iterdir() if p.is_dir()] == [folder.name]


def test_compile_portable_compiles_the_update_into_the_cache_not_the_shipped_set(capsys):
    from highway_lc.backends.batched import kernel_cache, shipped

    before = shipped.shipped_set()
    assert main(["compile", "--portable", "--variants", "ppo-update"]) == 0
    assert "ppo-update: " in capsys.readouterr().err and kernel_cache.is_warm("ppo-update")
    assert shipped.shipped_set() == before and (before is None or "ppo-update" not in shipped.shipped_variants(before))


def test_compile_in_an_empty_cache_says_it_installed_the_shipped_kernels(tmp_path):
    from highway_lc.backends.batched import shipped

    if shipped.shipped_set() is None:
        pytest.skip("no portable kernels of these sources (highway-lc compile --portable builds them)")
    argv = [sys.executable, "-m", "highway_lc.cli", "compile", "--variants", "serial-plain", "ppo-update"]
    done = subprocess.run(argv, env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "installed the package's portable kernels" in done.stderr and "compiling" not in done.stderr
    assert "serial-plain: cached, loaded" in done.stderr and "ppo-update: compiled in" in done.stderr  # (never shipped)


def test_compile_prune_removes_the_other_kernel_folders_only(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    mine = kernel_cache.cache_dir()
    old = [tmp_path / "highway-lc-0.0.9-000000000000-00000000", tmp_path / f"{mine.name[:-8]}ffffffff"]
    for folder in [mine, *old]:
        (folder / "batched_x").mkdir(parents=True)
        (folder / "batched_x" / "k.nbc").write_bytes(b"0" * 2048)
    (tmp_path / "someone-elses").mkdir()  # not a highway-lc folder: the user's NUMBA_CACHE_DIR is shared
    assert kernel_cache.other_dirs() == sorted(old)
    assert main(["compile", "--prune", "--variants", "serial-plain"]) == 0  # (compiles in the configured cache)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([mine.name, "someone-elses"])
    err = capsys.readouterr().err
    assert all(f"removed {folder}" in err for folder in old) and f"kept {mine}" in err


def test_compile_prune_says_which_folder_it_could_not_remove(monkeypatch, tmp_path, capsys):
    import shutil

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    stuck, gone = (tmp_path / f"highway-lc-0.0.{n}-000000000000-00000000" for n in (8, 9))
    for folder in (stuck, gone):
        folder.mkdir()
    real = shutil.rmtree

    def rmtree(path, *args, **kwargs):
        if path == stuck:
            raise PermissionError(13, "Permission denied", str(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(shutil, "rmtree", rmtree)
    assert main(["compile", "--prune", "--variants", "serial-plain"]) == 0
    err = capsys.readouterr().err
    assert f"could not remove {stuck}: Permission denied" in err and f"removed {gone}" in err
    assert f"removed {stuck}" not in err and stuck.is_dir() and not gone.exists()

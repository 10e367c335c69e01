"""The command's defaults and manners (issue 27): train's fast default backend and its progress line, the
defaults in every --help, Ctrl-C as one line and exit 130, a missing extra as one line and exit 2, the
kernel cache keyed by the sources, and nothing third-party on stdout."""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_training import TINY, write_config

from highway_lc import cli, extras, interrupts
from highway_lc.cli import DefaultsFormatter, build_parser, main
from highway_lc.cli.commands import run as run_command
from highway_lc.experiments.training import TrainConfig, resolve_run_config
from highway_lc.experiments.training.progress import episode_summary

HIGHWAY_LC = Path(sys.executable).parent / "highway-lc"


# ------------------------------------------------------------------------------------------ --help
def _options(parser: argparse.ArgumentParser, name: str = "highway-lc"):
    """(command, option, action) of every optional argument that takes a value, in every subcommand."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _options(sub, f"{name} {sub_name}")
        elif action.option_strings and action.nargs != 0 and not action.required:
            yield name, action.option_strings[-1], action


def test_every_option_of_every_command_states_its_default():
    options = list(_options(build_parser()))
    assert len(options) > 60  # every subcommand was walked (tune, paired, experiment included)
    missing = [
        f"{command} {option}"
        for command, option, action in options
        if "default" not in DefaultsFormatter("highway-lc")._get_help_string(action).lower()
    ]
    assert missing == []


def test_the_formatter_adds_a_default_the_text_does_not_state(capsys):
    parser = cli._Parser(prog="x")
    parser.add_argument("--speed", type=float, default=3.5, help="speed [m/s]")
    parser.add_argument("--said", type=int, default=2, help="said (default 2)")
    parser.print_help()
    out = " ".join(capsys.readouterr().out.split())
    assert "speed [m/s] (default: 3.5)" in out and "said (default 2)" in out and "(default: 2)" not in out


def test_train_help_names_both_backends_speeds(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "default batched" in out and cli.TRAIN_SPEEDS["highway-env"] in out and "os.cpu_count()" in out


# ------------------------------------------------------------------------------------------ train
def test_train_defaults_to_the_batched_backend_with_64_envs_and_no_warning(tmp_path, caplog):
    assert build_parser().parse_args(["train"]).backend is None  # the config decides (a resume keeps its own)
    cfg = TrainConfig()
    assert cfg.backend == "batched" and cfg.resolved_n_envs == 64 and cfg.tensorboard is False
    assert TrainConfig(backend="highway-env").resolved_n_envs == max(os.cpu_count() or 1, 1)
    with caplog.at_level(logging.INFO, logger="highway_lc"):
        cfg, _ = resolve_run_config(tmp_path / "run", False, [])
    assert cfg.final_timesteps == 524_288  # 16 whole rollouts of 64 x 512: said at INFO, not a warning
    assert [r for r in caplog.records if r.levelno >= logging.WARNING] == []
    assert "the run ends at 524288 timesteps" in caplog.text


def test_the_progress_line_summarises_the_last_100_episodes():
    assert episode_summary([]) == ""
    episodes = [{"success": i % 2 == 0, "crashed": i == 149, "return": float(i)} for i in range(150)]
    # the last 100: episodes 50..149, half successes, one collision, mean return 99.5
    assert episode_summary(episodes) == "last 100 episodes: success 0.50, collision 0.01, return 99.5"


def test_tensorboard_without_its_extra_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "tensorboard", None)  # an import of None raises ImportError
    config = write_config(tmp_path, {**TINY, "tensorboard": True})
    assert main(["train", "--config", str(config), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert (
        err == "highway-lc: error: tensorboard: true (TensorBoard logs) needs: pip install 'highway-lc[tensorboard]'\n"
    )


# ------------------------------------------------------------------------------------------ extras
def test_a_missing_extra_is_one_line_naming_it_and_exit_2(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "libsumo", None)
    assert main(["evaluate", "--policy", "keep", "--backend", "sumo", "--episodes", "1", "--no-progress"]) == 2
    assert capsys.readouterr().err == "highway-lc: error: --backend sumo needs: pip install 'highway-lc[sumo]'\n"
    with pytest.raises(extras.MissingExtra, match=r"^--executor ray needs: pip install 'highway-lc\[ray\]'$"):
        monkeypatch.setitem(sys.modules, "ray", None)
        from highway_lc.integrations.ray_executor import require_ray

        require_ray()
    with pytest.raises(ValueError, match="unknown extra"):
        extras.install_hint("x", "gpu")


def test_stdout_to_stderr_moves_python_and_c_writes(capfd):
    with extras.stdout_to_stderr():
        print("from python")
        os.write(1, b"from C\n")
    print("after")
    out, err = capfd.readouterr()
    assert out == "after\n" and err == "from python\nfrom C\n"


# ------------------------------------------------------------------------------------------ Ctrl-C
def _interrupted_as(error: type[BaseException]):
    """A command that gets Ctrl-C and lets it surface as ``error`` (numba compiling: ``RuntimeError``)."""

    def command(args) -> int:
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)  # the handler raises here (at once)
        except KeyboardInterrupt:
            raise error("no compiled object yet") from None
        raise AssertionError("SIGINT was not delivered")

    return command


@pytest.mark.parametrize("error", [KeyboardInterrupt, RuntimeError])
def test_ctrl_c_is_one_line_and_exit_130_whatever_it_surfaces_as(monkeypatch, capsys, error):
    monkeypatch.setattr(run_command, "cmd_run", _interrupted_as(error))
    before = signal.getsignal(signal.SIGINT)  # Python's default; SIG_IGN in a pytest-xdist worker
    assert main(["run"]) == 130
    assert capsys.readouterr().err == "highway-lc: interrupted\n"
    assert signal.getsignal(signal.SIGINT) is before  # restored


def test_a_real_error_is_not_taken_for_an_interrupt():
    with interrupts.recording():
        assert interrupts.interrupt_signal(RuntimeError("a bug")) is None
        assert interrupts.interrupt_signal(KeyboardInterrupt()) == signal.SIGINT


def test_train_interrupted_before_the_first_update_leaves_the_out_folder_reusable(tmp_path, monkeypatch, capsys):
    """Ctrl-C while the envs are first reset (where the batched kernels compile): no run is left behind,
    so the same command then starts afresh (it used to find config.yaml and refuse the folder)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    reset = DummyVecEnv.reset
    calls = []

    def interrupted_reset(self):
        calls.append(1)
        if len(calls) == 1:
            _interrupted_as(RuntimeError)(None)
        return reset(self)

    monkeypatch.setattr(DummyVecEnv, "reset", interrupted_reset)
    config = write_config(tmp_path, {**TINY, "total_timesteps": 64, "eval_freq": 0})
    argv = ["train", "--config", str(config), "--out", str(tmp_path / "run")]
    assert main(argv) == 130
    assert "nothing to keep" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == []
    assert main(argv) == 0
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["timesteps"] == 64


# ------------------------------------------------------------------------------------------ kernel cache
def test_the_kernel_cache_is_keyed_by_version_and_sources(monkeypatch, tmp_path):
    from highway_lc import __version__
    from highway_lc.backends.batched import kernel_cache, simulation

    key = kernel_cache.source_key()
    assert key.startswith(f"{__version__}-") and len(key.split("-")[-1]) == 12
    # numba caches the kernels in the keyed folder (set when the package was imported)
    assert Path(simulation.decide._cache._cache_path).is_relative_to(kernel_cache.cache_dir())
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    place = kernel_cache.place_key()  # this install's: another install of the same sources compiles its own
    assert kernel_cache.cache_dir() == tmp_path / "mine" / f"highway-lc-{key}-{place}"  # the user's folder, honoured
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert kernel_cache.cache_dir() == tmp_path / "xdg" / "highway-lc" / "kernels" / f"{key}-{place}"
    # another source of the backend: another key (an in-place upgrade never loads stale kernels)
    real = Path.read_bytes
    monkeypatch.setattr(
        Path, "read_bytes", lambda self: real(self) + (b"# edited" if self.name == "traffic.py" else b"")
    )
    assert kernel_cache.source_key() != key


def test_the_kernel_cache_key_covers_every_source_a_kernel_is_compiled_from(monkeypatch):
    """A kernel compiled from the object model (e.g. ``policies/worst_case.py``'s RSS distance, inlined into the
    batched shield) keeps its machine code when only that file changes: the key must hash that file too."""
    import importlib
    import pkgutil

    import numba.core.registry

    from highway_lc.backends import batched
    from highway_lc.backends.batched import kernel_cache

    sources = {str(p) for p in kernel_cache.compiled_sources()}
    origins = set()
    for module_info in pkgutil.iter_modules(batched.__path__):
        module = importlib.import_module(f"{batched.__name__}.{module_info.name}")
        for value in vars(module).values():
            if isinstance(value, numba.core.registry.CPUDispatcher):
                origins.add(str(Path(value.py_func.__code__.co_filename).resolve()))
    assert len(origins) > 5 and any(o.endswith("policies/worst_case.py") for o in origins)
    assert origins <= sources, f"kernels compiled from files the key does not hash: {origins - sources}"
    key = kernel_cache.source_key()
    real = Path.read_bytes
    monkeypatch.setattr(
        Path, "read_bytes", lambda self: real(self) + (b"# edited" if self.name == "worst_case.py" else b"")
    )
    assert kernel_cache.source_key() != key


def test_a_cold_compile_is_announced_once_until_warm(monkeypatch, tmp_path, caplog):
    import numba

    from highway_lc.backends.batched import kernel_cache

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "kernels" / "key"))
    monkeypatch.setattr(kernel_cache, "_announced", {})
    with caplog.at_level(logging.INFO, logger="highway_lc"):
        kernel_cache.announce_cold_compile("serial-plain")
        kernel_cache.announce_cold_compile("serial-plain")
    lines = [r.getMessage() for r in caplog.records]
    assert lines == [f"compiling the batched kernels once, ~60 s; cached in {tmp_path / 'kernels' / 'key'}"]
    kernel_cache.mark_warm("serial-plain")
    assert kernel_cache.is_warm("serial-plain") and not kernel_cache.is_warm("parallel-shield")
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="highway_lc"):
        kernel_cache.announce_cold_compile("serial-plain")
        kernel_cache.announce_cold_compile("parallel-shield")  # another variant's compile later: still one line
    assert caplog.records == []
    assert (tmp_path / "kernels" / "last_compile_s").read_text().strip().isdigit()  # the next estimate


def test_another_kind_of_compile_has_its_own_line_and_estimate(monkeypatch, tmp_path, caplog):
    import numba

    from highway_lc.backends.batched import kernel_cache

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "kernels" / "key"))
    monkeypatch.setattr(kernel_cache, "_announced", {})
    (tmp_path / "kernels").mkdir()
    (tmp_path / "kernels" / "last_compile_s").write_text("75\n")  # the batched kernels' last compile
    with caplog.at_level(logging.INFO, logger="highway_lc"):
        kernel_cache.announce_cold_compile("serial-plain")
        kernel_cache.announce_cold_compile("ppo-update", "training's PPO update", 15)  # (a line of its own)
    lines = [r.getMessage().split(";")[0] for r in caplog.records]
    assert lines == ["compiling the batched kernels once, ~75 s", "compiling training's PPO update once, ~15 s"]
    kernel_cache.mark_warm("ppo-update")
    assert (tmp_path / "kernels" / "last_compile_s").read_text() == "75\n"  # the batched estimate kept
    assert (tmp_path / "kernels" / "last_compile_s-training-s-ppo-update").read_text().strip().isdigit()


# ------------------------------------------------------------------------------------------ stdout
def test_evaluate_on_sumo_prints_pure_json_even_when_libsumo_warns(tmp_path):
    """libsumo prints a warning on stdout when pyarrow's version is not the one it was built against: a
    fake pyarrow 1.0 distribution first on the path makes it print, and stdout must still be the JSON."""
    if importlib.util.find_spec("libsumo") is None:  # (not imported here: it would print in this process)
        pytest.skip("the sumo extra is not installed")
    fake = tmp_path / "site"
    (fake / "pyarrow-1.0.0.dist-info").mkdir(parents=True)
    (fake / "pyarrow-1.0.0.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: pyarrow\nVersion: 1.0.0\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(fake), os.environ.get("PYTHONPATH", "")])}
    env.pop("LIBSUMO_AS_TRACI", None)
    argv = ["evaluate", "--policy", "keep", "--backend", "sumo", "--episodes", "1", "--no-progress", "--json", "-"]
    argv += ["--config", str(write_config(tmp_path, {"duration": 10.0}, "env.yaml"))]
    done = subprocess.run([str(HIGHWAY_LC), *argv], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "pyarrow is installed with version 1.0.0" in done.stderr  # the warning did trigger
    data = json.loads(done.stdout)  # nothing but the JSON
    assert data["episodes"] == 1 and data["policy"] == "keep"

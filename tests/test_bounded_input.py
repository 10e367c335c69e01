"""Bounded input and OS errors in one line (issue 28): a YAML alias bomb, deep nesting, a FIFO or a huge
file as ``--config``, unknown nested keys, ``--jobs`` past the cores, files of 0 episodes, and paths the OS
refuses (a 300-character name, a folder under a file, a read-only folder): each is one line and exit 2.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest
import yaml
from cli_process import one_error_line, run_cli  # the tests directory is on sys.path

from highway_lc import config as schema
from highway_lc.config.loading import MAX_DEPTH, MAX_MESSAGE, read_yaml_mapping

QUICK = {"traffic_density": 10.0, "onramp_flow": 200.0, "duration": 10.0}


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """A "billion laughs": each level's list holds ``width`` aliases of the level before."""
    lines = ["a0: &a0 [" + ", ".join(["lol"] * width) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


@pytest.fixture
def quick_config(tmp_path) -> str:
    path = tmp_path / "quick.yaml"
    path.write_text(yaml.safe_dump({"env": QUICK}))
    return str(path)


# --- bounded parsing
def test_the_alias_bomb_ends_at_once_in_a_short_line(tmp_path):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(alias_bomb())
    assert 300 < bomb.stat().st_size < 600  # the was 452 bytes (9^9 "lol"s expanded)
    start = time.monotonic()
    with pytest.raises(ValueError, match="expands to more than 100,000 nodes"):
        read_yaml_mapping(bomb)
    assert time.monotonic() - start < 1  # the parse itself: what hung for minutes
    start = time.monotonic()
    result = run_cli("evaluate", "--policy", "keep", "--episodes", "1", "--config", str(bomb), timeout=120)
    elapsed = time.monotonic() - start
    assert "expands to more than 100,000 nodes" in one_error_line(result)
    assert len(result.stdout) + len(result.stderr) <= 2000
    # The command's own start (imports) is most of it: ~12 s at a load of 13 on 2 cores. Past twice the
    # cores' load, the bound above on the parse is the one that tells.
    if os.getloadavg()[0] <= 2 * (os.cpu_count() or 1):
        assert elapsed <= 20


@pytest.mark.parametrize(("levels", "width"), [(4, 30), (6, 12)])
def test_smaller_bombs_are_refused_too(tmp_path, levels, width):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(alias_bomb(levels, width))  # fewer aliases than the bound, still past the expansion's
    with pytest.raises(ValueError, match="expands to more than") as error:
        read_yaml_mapping(bomb)
    assert len(str(error.value)) <= MAX_MESSAGE + 100  # the file name, and a cut message


def test_more_than_the_allowed_aliases_are_refused(tmp_path):
    path = tmp_path / "many.yaml"
    path.write_text("a: &x 1\nb: [" + ", ".join(["*x"] * 101) + "]\n")
    with pytest.raises(ValueError, match="more than 100 aliases"):
        read_yaml_mapping(path)


@pytest.mark.parametrize("text", ["a: " + "[" * 20 + "]" * 20 + "\n", "a: &x [1, *x]\n"], ids=["deep", "recursive"])
def test_nesting_is_bounded(tmp_path, text):
    path = tmp_path / "deep.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=f"nested deeper than {MAX_DEPTH} levels"):
        read_yaml_mapping(path)
    path.write_text("a: " + "[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1) + "\n")  # at the bound: read
    assert read_yaml_mapping(path)["a"] is not None


def test_a_fifo_as_config_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "config.yaml"
    os.mkfifo(fifo)
    result = run_cli("evaluate", "--policy", "keep", "--episodes", "1", "--config", str(fifo), timeout=60)
    assert f"config file {fifo} is not a regular file" in one_error_line(result)


def test_a_config_over_one_megabyte_is_refused_before_it_is_read(tmp_path):
    huge = tmp_path / "huge.yaml"
    with open(huge, "wb") as file:
        file.truncate(50 << 20)  # 50 MB, sparse: reading it whole would take the time the check saves
    start = time.monotonic()
    with pytest.raises(ValueError, match="is 52,428,800 bytes; at most 1,048,576 are read"):
        read_yaml_mapping(huge)
    assert time.monotonic() - start < 1


def test_an_error_about_a_huge_value_is_cut(tmp_path):
    config = {**schema.default_config(), "lanes_count": list(range(100_000))}
    with pytest.raises(ValueError) as error:
        schema.validate_config(config)
    assert "config key 'lanes_count' must be of type int" in str(error.value) and len(str(error.value)) <= MAX_MESSAGE


@pytest.mark.parametrize("name", ["observation", "action"])
def test_unknown_keys_inside_nested_config_dicts_are_refused(tmp_path, name):
    config = {**schema.default_config(), name: {**schema.ALL_KEYS[name].default, "tpye": "x"}}
    with pytest.raises(ValueError, match=f"unknown config '{name}' key 'tpye'; did you mean 'type'"):
        schema.validate_config(config)


def test_unknown_keys_of_the_training_net_arch_are_refused(tmp_path):
    from highway_lc.experiments.training import TrainConfigError, config_from_dict

    with pytest.raises(TrainConfigError, match="unknown training config 'net_arch' key 'pii'; did you mean 'pi'"):
        config_from_dict({"net_arch": {"pii": [64], "vf": [64]}})


# --- bounded resources
def test_jobs_above_the_cores_are_capped_with_a_notice(tmp_path, quick_config):
    out = tmp_path / "eval.json"
    result = run_cli(
        "evaluate", "--policy", "keep", "--episodes", "2", "--jobs", "64", "--config", quick_config, "--json", str(out)
    )
    assert result.returncode == 0, result.stderr
    cores = os.cpu_count()
    assert f"highway-lc: --jobs 64 is more than the {cores} cores here: running {cores} workers" in result.stderr
    assert json.loads(out.read_text())["episodes"] == 2


@pytest.fixture
def zero_episode_json(tmp_path, quick_config) -> Path:
    """A real ``evaluate --json``, emptied as one interrupted before its first episode is."""
    out = tmp_path / "keep.json"
    result = run_cli("evaluate", "--policy", "keep", "--episodes", "1", "--config", quick_config, "--json", str(out))
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    data.update(episodes=0, per_episode=[], interrupted=True)
    out.write_text(json.dumps(data))
    return out


def test_compare_refuses_a_file_of_zero_episodes(tmp_path, zero_episode_json):
    result = run_cli("compare", "--from-json", str(zero_episode_json), "--out", str(tmp_path / "table"))
    assert f"{zero_episode_json} holds 0 episodes: nothing to tabulate" in one_error_line(result)
    assert not (tmp_path / "table" / "table2.md").exists()


def test_sim_to_sim_refuses_a_file_of_zero_episodes(zero_episode_json):
    result = run_cli("sim-to-sim", "--first", str(zero_episode_json), "--second", str(zero_episode_json))
    assert "holds 0 episodes: nothing to tabulate" in one_error_line(result)


# --- OS errors in one line
def test_a_300_character_json_name_is_one_line(tmp_path):
    out = tmp_path / ("x" * 295 + ".json")
    result = run_cli("evaluate", "--policy", "keep", "--episodes", "1", "--json", str(out))
    assert one_error_line(result) == f"highway-lc: cannot write {out}: file name too long"
    assert list(tmp_path.iterdir()) == []


def test_an_out_under_a_file_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("keep me\n")
    result = run_cli("train", "--out", str(blocker / "run"), "--timesteps", "64")
    assert one_error_line(result) == f"highway-lc: cannot write {blocker / 'run'}: not a directory"
    assert blocker.read_text() == "keep me\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder: chmod cannot make one for it")
@pytest.mark.parametrize("command", ["train", "evaluate"])
def test_an_output_in_a_read_only_folder_is_one_line(tmp_path, command):
    folder = tmp_path / "read_only"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        if command == "train":
            result = run_cli("train", "--out", str(folder / "run"), "--timesteps", "64")
        else:
            result = run_cli("evaluate", "--policy", "keep", "--episodes", "1", "--json", str(folder / "x.json"))
        assert one_error_line(result).endswith(": permission denied")
        assert list(folder.iterdir()) == []
    finally:
        folder.chmod(0o700)


def test_an_out_under_proc_is_one_line():
    """A place even root cannot create a folder in."""
    result = run_cli("train", "--out", "/proc/highway-lc-run", "--timesteps", "64")
    line = one_error_line(result)
    assert line.startswith("highway-lc: cannot write /proc/highway-lc-run: ")
    assert not Path("/proc/highway-lc-run").exists()

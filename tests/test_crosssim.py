"""The cross-simulator comparison: paired outcomes, their interval and test, result files, the table."""

from __future__ import annotations

import doctest
import json
import math
import random

import pytest

from highway_lc.cli import main
from highway_lc.experiments.analysis.paired_outcomes import PairedOutcomes, pair_outcomes
from highway_lc.experiments.analysis.reports import read_results
from highway_lc.experiments.comparisons import crosssim
from highway_lc.experiments.comparisons.crosssim import check_same_scenario, merge_results, sim_to_sim_rows
from highway_lc.experiments.evaluation.statistics import wilson_interval


def test_module_docstring_example():
    assert doctest.testmod(crosssim).failed == 0


def test_mcnemar_exact_p_values():
    assert PairedOutcomes(50, 0, 6, 44).mcnemar_p == pytest.approx(2 / 64)  # 6 discordant seeds, all one way
    assert PairedOutcomes(50, 3, 3, 44).mcnemar_p == 1.0
    assert PairedOutcomes(100, 0, 0, 0).mcnemar_p == 1.0  # no discordant seed: no evidence of a difference
    assert PairedOutcomes(80, 1, 9, 10).mcnemar_p == pytest.approx(2 * (1 + 10) / 2**10)


def test_paired_interval_is_the_unpaired_one_without_correlation():
    """phi = 0 (here: a table whose cross product is within n / 2 of 0) gives Newcombe's independent-samples
    interval."""
    paired = PairedOutcomes(both=25, only_first=25, only_second=25, neither=25)
    p1, p2 = paired.rates
    (l1, u1), (l2, u2) = wilson_interval(50, 100), wilson_interval(50, 100)
    low, high = paired.difference_interval()
    assert low == pytest.approx(-math.hypot(p2 - l2, u1 - p1)) and high == pytest.approx(math.hypot(u2 - p2, p1 - l1))


def test_paired_interval_is_antisymmetric_and_narrowed_by_correlation():
    paired = PairedOutcomes(both=85, only_first=7, only_second=2, neither=6)
    swapped = PairedOutcomes(both=85, only_first=2, only_second=7, neither=6)
    low, high = paired.difference_interval()
    assert low < paired.difference < high
    assert swapped.difference_interval() == pytest.approx((-high, -low))
    independent = PairedOutcomes(both=25, only_first=25, only_second=25, neither=25)
    assert high - low < independent.difference_interval()[1] - independent.difference_interval()[0]


def test_paired_interval_covers_the_true_difference_95_percent_of_the_time():
    """Coverage on simulated paired episodes (correlated outcomes, as the same seed on two simulators)."""
    rng = random.Random(0)
    cells = {(True, True): 0.80, (True, False): 0.08, (False, True): 0.04, (False, False): 0.08}
    true_difference = (0.80 + 0.04) - (0.80 + 0.08)
    keys, weights = list(cells), list(cells.values())
    covered, trials = 0, 2000
    for _ in range(trials):
        draws = rng.choices(keys, weights, k=100)
        paired = PairedOutcomes(*(draws.count(k) for k in keys))
        low, high = paired.difference_interval()
        covered += low <= true_difference <= high
    assert 0.93 <= covered / trials <= 0.98


def test_pair_outcomes_matches_by_seed_and_ignores_unshared_seeds():
    first = [{"seed": s, "success": s % 2 == 0} for s in range(10)]
    second = [{"seed": s, "success": s < 4} for s in range(2, 8)]  # shares seeds 2..7
    paired = pair_outcomes(first, second, "success")
    # seed: first/second -> 2 T/T, 3 F/T, 4 T/F, 5 F/F, 6 T/F, 7 F/F
    assert (paired.both, paired.only_first, paired.only_second, paired.neither) == (1, 2, 1, 2)


def _episode(seed: int, success: bool, collision: bool = False, **extra) -> dict:
    record = {
        "seed": seed,
        "success": success,
        "collision": collision,
        "episode_return": -100.0 - seed % 7,
        "episode_time": 50.0,
        "decisions": 100,
        "interventions": 2,
        "aborts": 0,
    }
    return {**record, **extra}


def _metrics(episodes: list[dict], backend: str) -> dict:
    n = len(episodes)
    return {
        "seed": episodes[0]["seed"],
        "episodes": n,
        "backend": backend,
        "success_rate": sum(e["success"] for e in episodes) / n,
        "collision_rate": sum(e["collision"] for e in episodes) / n,
        "per_episode": episodes,
    }


def _write(path, data) -> str:
    path.write_text(json.dumps(data))
    return str(path)


def test_rows_use_the_common_seeds_only(tmp_path):
    """A 10-episode highway-env run against a 5-episode SUMO run: rates over the 5 shared seeds."""
    highway = {"gap(5)": _metrics([_episode(s, s != 3, collision=s == 3) for s in range(10)], "highway-env")}
    sumo = {
        "gap(5)": _metrics([_episode(s, s not in (1, 3), collision=s in (1, 3)) for s in range(5)], "sumo"),
        "other": {},
    }
    (row,) = sim_to_sim_rows(highway, sumo)
    assert row["episodes"] == 5
    assert row["success"]["highway-env"] == pytest.approx(0.8) and row["success"]["sumo"] == pytest.approx(0.6)
    assert row["success"]["gap"] == pytest.approx(-0.2)
    assert (row["success"]["only_highway_env"], row["success"]["only_sumo"]) == (1, 0)
    assert row["collision"]["sumo"] == pytest.approx(0.4)
    assert row["sumo"]["intervention_rate"] == pytest.approx(0.02)


def test_read_results_accepts_compare_and_evaluate_files_and_names_bad_ones(tmp_path):
    episodes = [_episode(s, True) for s in range(3)]
    compare = _write(
        tmp_path / "results.json", {"config": {}, "backend": "sumo", "results": {"ttc(2)": _metrics(episodes, "sumo")}}
    )
    evaluate = _write(tmp_path / "eval.json", {"policy": "keep", "config": {}, **_metrics(episodes, "highway-env")})
    assert read_results(compare)[0] == "sumo" and list(read_results(compare)[2]) == ["ttc(2)"]
    assert read_results(evaluate)[0] == "highway-env" and list(read_results(evaluate)[2]) == ["keep"]
    with pytest.raises(ValueError, match="not found"):
        read_results(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="neither"):
        read_results(_write(tmp_path / "list.json", [1, 2]))
    with pytest.raises(ValueError, match="no per-episode results"):
        read_results(_write(tmp_path / "old.json", {"policy": "keep", "success_rate": 1.0}))
    with pytest.raises(ValueError, match="expected highway-env"):
        merge_results([compare], "highway-env")
    with pytest.raises(ValueError, match="in two"):
        merge_results([compare, compare], "sumo")


def test_scenario_configs_must_agree_apart_from_sumo_keys():
    check_same_scenario(
        {"traffic_density": 25}, {"traffic_density": 25, "sumo_lateral_resolution": 0.5}, {"sumo_lateral_resolution"}
    )
    with pytest.raises(ValueError, match="traffic_density"):
        check_same_scenario({"traffic_density": 25}, {"traffic_density": 10}, {"sumo_lateral_resolution"})


def test_cli_writes_the_table(tmp_path, capsys):
    highway = [_episode(s, s % 10 != 0) for s in range(20)]
    sumo = [_episode(s, s % 5 != 0, collision=s % 5 == 0) for s in range(20)]
    files = {
        backend: _write(
            tmp_path / f"{backend}.json",
            {"config": {}, "backend": backend, "results": {"pretrained+shield": _metrics(episodes, backend)}},
        )
        for backend, episodes in (("highway-env", highway), ("sumo", sumo))
    }
    out = tmp_path / "table"
    assert main(["sim-to-sim", "--highway-env", files["highway-env"], "--sumo", files["sumo"], "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[2].startswith("| pretrained+shield | 20 | 90.0 | 80.0 | -10.0 [")
    assert (out / "sim_to_sim.md").read_text().splitlines()[2] == lines[2]
    assert json.loads((out / "sim_to_sim.json").read_text())["rows"][0]["collision"]["only_sumo"] == 4
    # the wrong way round: a clear error, exit code 2
    assert main(["sim-to-sim", "--highway-env", files["sumo"], "--sumo", files["highway-env"]]) == 2
    assert "is a sumo run, expected highway-env" in capsys.readouterr().err

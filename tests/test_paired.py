"""Paired comparisons on the same episodes (highway_lc.experiments.analysis.paired) and ``highway-lc paired``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from highway_lc.cli import main
from highway_lc.experiments.analysis.paired import (
    paired_markdown,
    paired_mean_difference,
    paired_row,
    read_paired_inputs,
)


def _episodes(outcomes: list[tuple[bool, bool, float]], first_seed: int = 100) -> list[dict]:
    return [
        {"seed": first_seed + i, "success": s, "collision": c, "episode_return": r, "return_to_change": r / 2}
        for i, (s, c, r) in enumerate(outcomes)
    ]


def _evaluation_file(path, label: str, episodes: list[dict], config: dict | None = None) -> str:
    n = len(episodes)
    data = {
        "policy": label,
        "config": config or {},
        "seed": episodes[0]["seed"],
        "episodes": n,
        "backend": "highway-env",
        "success_rate": sum(e["success"] for e in episodes) / n,
        "collision_rate": sum(e["collision"] for e in episodes) / n,
        "per_episode": episodes,
    }
    path.write_text(json.dumps(data))
    return str(path)


def test_constant_difference_has_a_zero_width_interval():
    result = paired_mean_difference(np.array([1.0, 2.0, 7.0]), np.array([0.0, 1.0, 6.0]))
    assert result["difference"] == 1.0
    assert result["std_error"] == 0.0
    assert result["difference_ci95"] == [1.0, 1.0]


def test_bootstrap_interval_matches_the_normal_one_on_many_pairs():
    rng = np.random.default_rng(3)
    a = rng.normal(0.0, 10.0, 2000)
    b = a - 1.5 + rng.normal(0.0, 2.0, 2000)  # paired: the shared scene's spread cancels in a - b
    result = paired_mean_difference(a, b, reps=4000, seed=1)
    diffs = a - b
    se = diffs.std(ddof=1) / math.sqrt(len(diffs))
    assert result["difference"] == pytest.approx(diffs.mean())
    assert result["std_error"] == pytest.approx(se)
    low, high = result["difference_ci95"]
    assert low == pytest.approx(diffs.mean() - 1.96 * se, abs=0.25 * se)
    assert high == pytest.approx(diffs.mean() + 1.96 * se, abs=0.25 * se)
    # Seeded: the same inputs give the same interval.
    assert paired_mean_difference(a, b, reps=4000, seed=1)["difference_ci95"] == [low, high]


def test_paired_mean_difference_refuses_unpaired_input():
    with pytest.raises(ValueError, match="equal, non-empty"):
        paired_mean_difference(np.zeros(3), np.zeros(4))


def test_paired_row_by_hand():
    # policy: 9 successes of 10; the rule: 7, with 2 collisions; the rule fails on seeds the policy passes.
    policy = _episodes([(True, False, -10.0)] * 9 + [(False, True, -110.0)])
    rule = _episodes([(True, False, -12.0)] * 7 + [(False, True, -12.0)] * 2 + [(False, True, -112.0)])
    row = paired_row("ppo", policy, "ttc", rule)
    assert row["episodes"] == 10
    assert row["success"]["policy"] == pytest.approx(0.9) and row["success"]["against"] == pytest.approx(0.7)
    assert row["success"]["difference"] == pytest.approx(0.2)
    assert (row["success"]["only_policy"], row["success"]["only_against"]) == (2, 0)
    assert row["success"]["mcnemar_p"] == pytest.approx(0.5)  # 2 discordant seeds, both one way: 2 * 1/4
    assert row["collision"]["difference"] == pytest.approx(-0.2)
    # Every per-seed return difference is +2: the mean is 2, the interval [2, 2].
    assert row["return"]["difference"] == pytest.approx(2.0)
    assert row["return"]["difference_ci95"] == pytest.approx([2.0, 2.0])
    assert row["return_to_change"]["difference"] == pytest.approx(1.0)
    low, high = row["success"]["difference_ci95"]
    assert low < 0.2 < high
    table = paired_markdown([row])
    assert "| ppo | ttc | 10 | +20.0 [" in table and "+2.00 [+2.00, +2.00]" in table


def test_paired_row_only_on_common_seeds_and_without_the_paper_return():
    policy = _episodes([(True, False, -10.0)] * 4)
    rule = _episodes([(True, False, -20.0)] * 4, first_seed=102)  # seeds 102..105: 2 in common
    for e in rule:
        e.pop("return_to_change")
    row = paired_row("a", policy, "b", rule)
    assert row["episodes"] == 2 and row["return_to_change"] is None
    assert "| - |" in paired_markdown([row])
    with pytest.raises(ValueError, match="no episode seed in common"):
        paired_row("a", policy, "b", _episodes([(True, False, 0.0)], first_seed=0))


def test_inputs_of_other_episodes_are_refused(tmp_path):
    a = _evaluation_file(tmp_path / "a.json", "ppo", _episodes([(True, False, -1.0)] * 3))
    b = _evaluation_file(tmp_path / "b.json", "ttc(2)", _episodes([(True, False, -1.0)] * 3), {"traffic_density": 35})
    with pytest.raises(ValueError, match="another config"):
        read_paired_inputs(a, [b])


def test_paired_command_default_path(tmp_path, capsys):
    a = _evaluation_file(tmp_path / "a.json", "ppo+shield", _episodes([(True, False, -10.0)] * 5))
    b = _evaluation_file(tmp_path / "b.json", "ttc(2)", _episodes([(True, False, -11.0)] * 4 + [(False, True, -111.0)]))
    assert main(["paired", "--policy", a, "--against", b, "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "| ppo+shield | ttc(2) | 5 | +20.0 [" in printed
    data = json.loads((tmp_path / "out" / "paired.json").read_text())
    assert data["rows"][0]["return"]["difference"] == pytest.approx(21.0)  # (1 * 4 + 101) / 5
    assert (tmp_path / "out" / "paired.md").read_text().startswith("| policy | against |")


def test_paired_command_bad_input(tmp_path, capsys):
    assert main(["paired", "--policy", str(tmp_path / "missing.json"), "--against", str(tmp_path / "x.json")]) == 2
    assert "evaluation file not found" in capsys.readouterr().err
    a = _evaluation_file(tmp_path / "a.json", "ppo", _episodes([(True, False, -1.0)]))
    assert main(["paired", "--policy", a, "--against", a, "--bootstrap-reps", "5"]) == 2
    assert "--bootstrap-reps must be in" in capsys.readouterr().err

"""Results across training seeds (highway_lc.experiments.analysis.across_seeds): rliable's IQM and intervals on
inputs whose answer is known by hand, and learning curves over runs."""

from __future__ import annotations

import json

import pytest

from highway_lc.experiments.analysis.across_seeds import (
    aggregate_final_scores,
    aggregate_markdown,
    aggregate_runs,
    interquartile_mean,
    learning_curves,
    plot_curves,
    read_run_metrics,
)

pytest.importorskip("rliable")


def test_iqm_trims_a_quarter_at_each_end():
    assert interquartile_mean([1.0, 2.0, 3.0, 4.0, 100.0]) == pytest.approx(3.0)  # mean of 2, 3, 4
    assert interquartile_mean([1.0, 2.0, 3.0, 4.0]) == pytest.approx(2.5)  # mean of 2, 3


def test_aggregate_of_equal_runs_has_a_point_interval_and_an_outlier_moves_the_mean_not_the_iqm():
    result = aggregate_runs({"same": [0.5] * 5, "outlier": [0.9, 0.9, 0.9, 0.9, 0.0]}, reps=2000)
    same = result["same"]
    assert same["iqm"] == same["mean"] == pytest.approx(0.5)
    assert same["iqm_ci95"] == pytest.approx([0.5, 0.5]) and same["mean_ci95"] == pytest.approx([0.5, 0.5])
    outlier = result["outlier"]
    assert outlier["iqm"] == pytest.approx(0.9) and outlier["mean"] == pytest.approx(0.72)
    assert outlier["mean_ci95"][0] < 0.72 < outlier["mean_ci95"][1] <= 0.9 + 1e-12
    assert (outlier["min"], outlier["max"], outlier["runs"]) == (0.0, 0.9, 5)
    # Seeded: the same intervals again, and numpy's global random state is left as it was.
    assert aggregate_runs({"outlier": [0.9, 0.9, 0.9, 0.9, 0.0]}, reps=2000)["outlier"] == outlier


def test_aggregate_refuses_a_missing_score():
    with pytest.raises(ValueError, match="one finite score per run"):
        aggregate_runs({"g": []})


def test_final_scores_table():
    runs = {
        "shield": [
            {"success_rate": 1.0, "collision_rate": 0.0, "average_return": -10.0, "average_return_to_change": -5.0},
            {"success_rate": 0.8, "collision_rate": 0.2, "average_return": -30.0, "average_return_to_change": -25.0},
        ],
        "no_shield": [{"success_rate": 0.5, "collision_rate": 0.5, "average_return": -60.0}],  # an old file
    }
    aggregates = aggregate_final_scores(runs, reps=500)
    assert set(aggregates) == {"success_rate", "collision_rate", "average_return"}  # to-change: not in every run
    assert aggregates["success_rate"]["shield"]["mean"] == pytest.approx(0.9)
    table = aggregate_markdown(aggregates, {"shield": ["seed 0", "seed 1"], "no_shield": ["seed 0"]})
    assert "| success_rate (%) | shield | 2 | 90.0 [" in table
    assert "seed 0: 100.0, seed 1: 80.0" in table
    assert "| average_return | no_shield | 1 | -60.00 [-60.00, -60.00]" in table


def _metrics(slope: float, end: int) -> dict:
    """A run's metrics.json histories: linear curves with ``slope`` per 1,000 timesteps."""
    steps = range(0, end + 1, 500)
    return {
        "rollouts": [
            {
                "timesteps": t,
                "loss": slope * t / 1000,
                **{f"episode_{k}_mean": slope * t / 1000 for k in ("return", "comfort", "efficiency", "safety")},
            }
            for t in steps
        ],
        "evaluations": [{"timesteps": t, "success_rate": t / end, "collision_rate": 1 - t / end} for t in steps],
    }


def test_learning_curves_mean_and_spread_on_the_common_range(tmp_path):
    curves = learning_curves({"g": [_metrics(1.0, 2000), _metrics(3.0, 3000)]}, points=5)
    loss = curves["g"]["loss"]
    assert loss["timesteps"] == [0.0, 500.0, 1000.0, 1500.0, 2000.0]  # the shorter run's end
    assert loss["mean"] == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0])  # (1 + 3) / 2 per 1,000 steps
    assert loss["min"] == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0])
    assert loss["max"] == pytest.approx([0.0, 1.5, 3.0, 4.5, 6.0])
    assert loss["std"][2] == pytest.approx(1.0) and loss["runs"] == 2
    assert curves["g"]["success_rate"]["mean"][-1] == pytest.approx((1.0 + 2000 / 3000) / 2)
    written = plot_curves(curves, tmp_path / "plots")
    assert [p.name for p in written] == ["rewards.png", "training.png"]
    assert all(p.read_bytes().startswith(b"\x89PNG") for p in written)


def test_learning_curves_leave_out_what_a_run_lacks():
    no_evaluations = {**_metrics(1.0, 1000), "evaluations": []}
    curves = learning_curves({"g": [_metrics(1.0, 1000), no_evaluations]})
    assert "loss" in curves["g"] and "success_rate" not in curves["g"]


def test_read_run_metrics_names_the_problem(tmp_path):
    with pytest.raises(ValueError, match="no metrics.json in"):
        read_run_metrics(tmp_path)
    (tmp_path / "metrics.json").write_text("{")
    with pytest.raises(ValueError, match="cannot read"):
        read_run_metrics(tmp_path)
    (tmp_path / "metrics.json").write_text(json.dumps({"rollouts": []}))
    assert read_run_metrics(tmp_path) == {"rollouts": []}

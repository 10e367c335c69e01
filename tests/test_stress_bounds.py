"""The worst-case shield's bounds as parameters of the batched shield, and the run that measures what each costs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from highway_lc.backends.batched import shield as batched_shield
from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.policies.prediction import TrajectoryPredictor
from highway_lc.policies.worst_case import WorstCasePredictor

CONFIG = {"duration": 10.0}


@pytest.mark.parametrize(
    ("shield", "predictor"),
    [(True, WorstCasePredictor()), ("worst-case", TrajectoryPredictor()), (False, TrajectoryPredictor())],
)
def test_a_predictor_that_does_not_fit_the_shield_mode_is_refused(shield, predictor) -> None:
    with pytest.raises(ValueError, match="does not fit shield mode|needs shield=True"):
        BatchSimulator(1, CONFIG, shield=shield, predictor=predictor)


@pytest.mark.parametrize(
    ("mode", "predictor"), [("model", WorstCasePredictor()), ("worst-case", TrajectoryPredictor())]
)
def test_the_object_shield_refuses_them_too(mode, predictor) -> None:
    import gymnasium as gym

    from highway_lc import SafetyShield

    with pytest.raises(ValueError, match="does not fit shield mode"):
        SafetyShield(gym.make("highway_lc:exit-lane-change-light-v0"), mode=mode, predictor=predictor)


def test_a_looser_bound_never_lowers_a_score_and_raises_some() -> None:
    """A follower that reacts at once needs less room than one with the 0.6 s delay: in the same scenes, every
    action's score is at least as high, and some are higher (the bound is used). The scenes stay the same while
    both shields execute the same actions (random ones, then each shield's replacement)."""
    n = 32
    strict = BatchSimulator(n, CONFIG, shield="worst-case")
    loose = BatchSimulator(n, CONFIG, shield="worst-case", predictor=WorstCasePredictor(reaction_delay=0.0))
    assert loose.predictor_params[batched_shield.P_REACTION] == 0.0
    assert strict.predictor_params[batched_shield.P_REACTION] == WorstCasePredictor().reaction_delay
    seeds = [int(s) for s in np.arange(n) + 7]
    strict.reset_envs(np.arange(n), seeds)
    loose.reset_envs(np.arange(n), seeds)
    rng = np.random.default_rng(0)
    same = np.ones(n, dtype=bool)  # envs whose scenes are still the same in both
    raised = compared = 0
    for _ in range(12):
        same &= ~(strict.terminated() | strict.truncated())
        a, b = strict.shield_scores()[same], loose.shield_scores()[same]
        assert np.all(b >= a - 1e-9), "a looser bound lowered a score"
        raised, compared = raised + int(np.sum(b > a + 1e-6)), compared + a.size
        actions = rng.integers(0, 6, size=n)
        strict.step(actions, same)
        loose.step(actions, same)
        same &= strict.last_actions == loose.last_actions
    assert compared > 500 and raised > 0, f"the reaction delay bound changed none of {compared} scores"


def test_a_predictor_is_refused_off_the_batched_backend() -> None:
    from highway_lc.experiments.evaluation.rollouts import evaluate_policy

    with pytest.raises(ValueError, match="batched backend only"):
        evaluate_policy("keep", CONFIG, episodes=1, shield="worst-case", predictor=WorstCasePredictor())


def test_the_bounds_run_writes_its_table_and_resumes(tmp_path, monkeypatch, capsys) -> None:
    from highway_lc.experiments.stress import bounds

    monkeypatch.setenv("HIGHWAY_LC_QUICK", "1")  # 2 episodes a cell, 20 s episodes
    settings = ["stated bounds", "reaction delay 0"]
    assert bounds.main(["--out", str(tmp_path), "--settings", *settings]) == 0
    table = capsys.readouterr().out
    assert "| stated bounds | " in table and "| reaction delay 0 | " in table and "of 2" in table
    results = json.loads((tmp_path / "results.json").read_text())
    assert set(results["cells"]) == set(settings)
    assert all(len(v) == len(bounds.LEVELS) for v in results["cells"].values())
    assert results["cells"]["reaction delay 0"]["nominal"]["bounds"] == {"reaction_delay": 0.0}
    cells = sorted((tmp_path / "cells").iterdir())
    assert len(cells) == len(settings) * len(bounds.LEVELS)
    stamps = [p.stat().st_mtime_ns for p in cells]

    def fail(*args, **kwargs):
        raise AssertionError("a finished cell ran again")

    monkeypatch.setattr(bounds, "run_cell", fail)
    assert bounds.main(["--out", str(tmp_path), "--settings", *settings]) == 0
    assert [p.stat().st_mtime_ns for p in cells] == stamps


def test_an_output_that_is_a_file_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    from highway_lc.experiments.stress import bounds

    (tmp_path / "taken").write_text("mine\n")
    assert bounds.main(["--out", str(tmp_path / "taken")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "taken" in err
    assert (tmp_path / "taken").read_text() == "mine\n"

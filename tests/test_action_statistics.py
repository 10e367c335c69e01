"""Per-episode action statistics (issue 17): the policy's actions, the shield's replacements, the lane changes
and aborts started and by whom, the first change; their summary, ``compare``'s action table, saved
evaluations of before, and ``render --find policy-abort``.
"""

from __future__ import annotations

import json
from itertools import pairwise
from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
import pytest
from test_cli import error_line  # (the tests directory is on sys.path)

from highway_lc.cli import main
from highway_lc.envs.action import ACTION_NAMES, CHANGE, describe_action, split_action
from highway_lc.experiments.analysis.reports import action_rows, format_summary
from highway_lc.experiments.evaluation.rollouts import evaluate_policy, run_episode
from highway_lc.experiments.evaluation.statistics import EpisodeResult, started_manoeuvre, summarize
from highway_lc.experiments.rendering.gif import FIND_EPISODES
from highway_lc.vehicle.ego import ABORT, ABORTING, CHANGING, IDLE

EVAL = Path(__file__).resolve().parent.parent / "results" / "eval"
#: Default density, 20 s episodes: the scripted policy changes, aborts and changes again in that time.
SHORT = {"duration": 20.0}
TEN_SECONDS = {"duration": 10.0}  # the short_config fixture's (conftest.py)
#: The per-episode fields of the action statistics.
FIELDS = (
    "actions",
    "shield_actions",
    "policy_changes",
    "shield_changes",
    "policy_aborts",
    "shield_aborts",
    "first_change_time",
    "first_change_distance",
)
LANE, LATERAL_SCALE = 3.75, 3.75 * 2  # the default lanes; observation 3 is the lateral position / (w (lanes - 1))


class ChangeThenAbort:
    """A scripted policy that aborts: keep for the first 1% of the road, then change; abort 1.2 m into the
    change and keep while returning; change again once back (obs 3 and 4: the ego's lateral position from the
    target lane's centre and its lateral speed, positive to the left). Batched observations give batched actions.
    """

    def predict(self, observation, deterministic=True, **kwargs):
        obs = np.asarray(observation, dtype=float)
        lateral, returning = obs[..., 3] * LATERAL_SCALE, obs[..., 4] > 1e-4
        action = np.where(obs[..., 0] > 0.99, 0, np.where(returning, 0, np.where(lateral < LANE - 1.2, 4, 2)))
        return (action if action.ndim else int(action)), None


class CommandLog(gym.Wrapper):
    """Counts what the ego's command logic starts (its mode before each executed command), independently of
    the statistics, which read the ``info`` before and after each decision."""

    def __init__(self, env):
        super().__init__(env)
        self.starts = {"change": 0, "abort": 0}

    def step(self, action):
        ego = self.env.unwrapped.vehicle
        lateral, _ = split_action(action)
        if lateral == CHANGE and ego.mode in (IDLE, ABORTING) and ego.target_lane != ego.origin_lane:
            self.starts["change"] += 1
        elif lateral == ABORT and ego.mode == CHANGING:
            self.starts["abort"] += 1
        return self.env.step(action)


def test_action_names_follow_the_encoding():
    assert len(ACTION_NAMES) == 6 and len(set(ACTION_NAMES)) == 6
    for action, name in enumerate(ACTION_NAMES):
        lateral, leader = name.split("_")
        assert describe_action(action).startswith(lateral) and f"{leader}-lane leader" in describe_action(action)


def _info(mode, changes=0, aborts=0, distance=500.0):
    return {
        "lane_change_mode": mode,
        "completed_changes": changes,
        "completed_aborts": aborts,
        "distance_to_exit": distance,
    }


@pytest.mark.parametrize(
    "before, after, started",
    [
        (_info(IDLE), _info(CHANGING), "change"),
        (_info(ABORTING), _info(CHANGING), "change"),  # a resumed change
        (_info(CHANGING), _info(ABORTING), "abort"),
        (_info(CHANGING), _info(IDLE, aborts=1), "abort"),  # a short abort that completes within the decision
        (_info(ABORTING), _info(IDLE, changes=1), "change"),  # a short resume that completes within it
        (_info(CHANGING), _info(CHANGING), None),
        (_info(CHANGING), _info(IDLE, changes=1), None),  # the change completed
        (_info(ABORTING), _info(IDLE, aborts=1), None),  # the abort completed
        (_info(IDLE), _info(IDLE), None),
    ],
)
def test_started_manoeuvre_reads_the_mode_and_the_counters(before, after, started):
    assert started_manoeuvre(before, after) == started


def test_the_statistics_count_what_the_ego_was_commanded_on_highway_env():
    env = CommandLog(gym.make("highway_lc:exit-lane-change-v0", config=SHORT))
    try:
        totals = {"change": 0, "abort": 0}
        for seed in range(20_000_000, 20_000_003):
            env.starts = {"change": 0, "abort": 0}
            result = run_episode(env, ChangeThenAbort(), seed)
            assert (result.policy_changes, result.policy_aborts) == (env.starts["change"], env.starts["abort"])
            assert result.shield_changes == result.shield_aborts == result.interventions == 0
            assert sum(result.actions.values()) == result.decisions and not any(result.shield_actions.values())
            for what in totals:
                totals[what] += env.starts[what]
            # It keeps for the first 1% of the road (8 m): the first change starts at a later decision.
            assert result.first_change_time > 0 and result.first_change_time % 0.5 == 0
            assert 780 < result.first_change_distance <= 792
        assert totals["change"] > 3 and totals["abort"] > 3  # the policy changed and aborted, several times
    finally:
        env.close()


def test_change_at_once_starts_one_change_at_the_first_decision():
    env = gym.make("highway_lc:exit-lane-change-light-v0", config={"duration": 10.0})
    try:
        from highway_lc.policies.baselines import ChangePolicy

        result = run_episode(env, ChangePolicy(), 0)
    finally:
        env.close()
    assert result.actions == {**dict.fromkeys(ACTION_NAMES, 0), "change_current": result.decisions}
    assert (result.policy_changes, result.policy_aborts, result.first_change_time) == (1, 0, 0.0)
    assert result.first_change_distance == 800.0  # the reset's distance to the exit


@pytest.mark.parametrize("policy, shield", [(ChangeThenAbort(), False), (ChangeThenAbort(), True), ("change", True)])
def test_highway_env_and_batched_report_the_same_statistics(policy, shield):
    """The same seeded episodes on both backends: the same counts, starts and first change (distances within
    the kernels' float tolerance); with the shield, its replacements and its aborts."""
    kwargs = {"episodes": 4, "seed": 20_000_000, "shield": shield}
    reference = evaluate_policy(policy, SHORT, **kwargs)
    batched = evaluate_policy(policy, SHORT, backend="batched", **kwargs)
    for h, b in zip(reference["per_episode"], batched["per_episode"], strict=True):
        assert (h["success"], h["collision"], h["decisions"]) == (b["success"], b["collision"], b["decisions"])
        for key in FIELDS:
            assert h[key] == pytest.approx(b[key], abs=1e-6), (key, h["seed"])
        assert sum(h["shield_actions"].values()) == h["interventions"]
    episodes = reference["per_episode"]
    if shield:
        assert sum(e["shield_aborts"] for e in episodes) > 0 and reference["shield_interventions"] > 0
    else:
        assert all(e["policy_aborts"] > 0 for e in episodes if e["decisions"] > 10)
    if policy == "change":
        assert sum(e["policy_aborts"] for e in episodes) == 0  # "change at once" never aborts by itself
    stats, again = reference["action_statistics"], batched["action_statistics"]
    assert stats.keys() == again.keys()
    assert stats["mean_aborts"] == pytest.approx(np.mean([e["policy_aborts"] + e["shield_aborts"] for e in episodes]))


def _episode(seed, actions, shield_actions=None, policy_aborts=0, shield_aborts=0, first=None, **kwargs):
    decisions = sum(actions.values())
    return EpisodeResult(
        seed=seed,
        episode_return=-1.0,
        success=True,
        collision=False,
        episode_time=decisions / 2,
        decisions=decisions,
        interventions=sum((shield_actions or {}).values()),
        rewards={"comfort": 0.0, "efficiency": -1.0, "safety": 0.0},
        actions={**dict.fromkeys(ACTION_NAMES, 0), **actions},
        shield_actions={**dict.fromkeys(ACTION_NAMES, 0), **(shield_actions or {})},
        policy_changes=1 + policy_aborts,
        shield_changes=0,
        policy_aborts=policy_aborts,
        shield_aborts=shield_aborts,
        first_change_time=None if first is None else first[0],
        first_change_distance=None if first is None else first[1],
    )


def test_summary_of_the_action_statistics():
    episodes = [
        _episode(0, {"keep_current": 6, "change_target": 2}, policy_aborts=2, first=(3.0, 700.0)),
        _episode(1, {"change_current": 8}, {"abort_current": 2}, shield_aborts=1, first=(0.0, 800.0)),
        _episode(2, {"keep_target": 4}),
    ]
    stats = summarize(episodes)["action_statistics"]
    assert stats["action_shares"] == pytest.approx(
        {
            **dict.fromkeys(ACTION_NAMES, 0.0),
            "keep_current": 0.3,
            "change_target": 0.1,
            "change_current": 0.4,
            "keep_target": 0.2,
        }
    )
    assert stats["shield_replacement_shares"]["abort_current"] == pytest.approx(0.1)  # 2 of 20 decisions
    assert stats["policy_abort_episode_rate"] == pytest.approx(1 / 3) == stats["shield_abort_episode_rate"]
    assert stats["policy_abort_episode_rate_ci95"][0] < 1 / 3 < stats["policy_abort_episode_rate_ci95"][1]
    assert (stats["mean_policy_aborts"], stats["mean_shield_aborts"], stats["mean_aborts"]) == pytest.approx(
        (2 / 3, 1 / 3, 1)
    )
    assert stats["episodes_with_change"] == 2
    assert (stats["mean_first_change_time"], stats["mean_first_change_distance"]) == (1.5, 750.0)
    text = format_summary("x", {"seed": 0, **summarize(episodes)})
    assert (
        "0.67 / 0.33 per episode; in 33.3% / 33.3% of episodes" in text and "aborts started (policy / shield)" in text
    )
    # An episode without the fields (an evaluation saved before them): no statistics, no summary rows.
    old = EpisodeResult(0, -1.0, True, False, 1.0, 2, 0, {"comfort": 0.0, "efficiency": -1.0, "safety": 0.0})
    assert summarize([*episodes, old])["action_statistics"] is None
    assert "aborts started" not in format_summary("x", {"seed": 0, **summarize([old])})
    assert action_rows({"old": summarize([old])})[0]["mean_policy_aborts"] is None


# ------------------------------------------------------------------------------------ the commands
def test_evaluate_json_keeps_the_per_episode_statistics(tmp_path, short_config, capsys):
    out = tmp_path / "ttc.json"
    argv = ["evaluate", "--policy", "ttc", "--config", short_config, "--episodes", "2", "--no-progress"]
    assert main([*argv, "--json", str(out)]) == 0
    assert "policy's actions" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert set(FIELDS) <= set(data["per_episode"][0])
    assert data["action_statistics"]["action_shares"].keys() == set(ACTION_NAMES)


def test_compare_writes_the_action_table(tmp_path, short_config, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "--policies", "ttc", "change+shield", "--config", short_config, "--episodes", "3"]
    assert main([*argv, "--no-progress", "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())["results"]
    rows = (out / "actions.csv").read_text().splitlines()
    assert rows[0].split(",")[:3] == ["policy", "episodes", "keep_current_pct"] and len(rows) == 3
    markdown = (out / "actions.md").read_text()
    assert "| ttc(3) | 3 |" in markdown and "| change+shield | 3 |" in markdown and "| - |" not in markdown
    by_label = {row["policy"]: row for row in action_rows(results)}
    shielded = results["change+shield"]
    assert by_label["change+shield"]["change_current_pct"] == 100.0  # it always proposes "change"
    assert by_label["change+shield"]["shield_replaced_pct"] == pytest.approx(
        100 * shielded["shield_intervention_rate"], abs=0.01
    )
    assert by_label["ttc(3)"]["shield_replaced_pct"] == 0.0


def test_saved_evaluations_of_before_still_load_in_compare_and_paired(tmp_path, capsys):
    """Committed evaluations without the action fields: ``compare --from-json`` builds its tables (the action
    table with empty cells) and ``paired`` is unaffected."""
    files = [str(EVAL / f"{name}_300.json") for name in ("keep", "change", "change_shield")]
    assert "policy_aborts" not in json.loads(Path(files[0]).read_text())["per_episode"][0]
    out = tmp_path / "cmp"
    assert main(["compare", "--from-json", *files, "--out", str(out)]) == 0
    assert "| keep | 300 | - |" in (out / "actions.md").read_text()
    assert (out / "actions.csv").read_text().splitlines()[1].startswith("keep,300,,")
    capsys.readouterr()
    argv = ["paired", "--policy", files[2], "--against", *files[:2], "--bootstrap-reps", "200"]
    assert main([*argv, "--out", str(tmp_path / "paired")]) == 0
    rows = json.loads((tmp_path / "paired" / "paired.json").read_text())["rows"]
    assert [row["against"] for row in rows] == ["keep", "change"] and all(row["episodes"] == 300 for row in rows)


def test_render_find_policy_abort_default_path(tmp_path, short_config, capsys):
    """``render --find policy-abort`` as a user types it (the default backend: highway-env; the search on the
    batched backend): the first seed whose episode has an abort of the policy's own, rendered."""
    gif = tmp_path / "abort.gif"
    argv = ["render", "--policy", "ttc", "--find", "policy-abort", "--config", short_config, "--out", str(gif)]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["policy_aborts"] > 0 and summary["seed"] >= 20_000_000
    # The rendered episode is that seed's on highway-env, and it has the policy's abort.
    again = evaluate_policy("ttc", TEN_SECONDS, episodes=1, seed=summary["seed"])["per_episode"][0]
    assert again["policy_aborts"] == summary["policy_aborts"] and again["decisions"] == summary["steps"]
    # The first such seed: none of the earlier ones has one (on highway-env either).
    if summary["seed"] > 20_000_000:
        earlier = evaluate_policy("ttc", TEN_SECONDS, episodes=summary["seed"] - 20_000_000, seed=20_000_000)
        assert not any(e["policy_aborts"] for e in earlier["per_episode"])
    frames = [np.asarray(f)[..., :3].astype(int) for f in imageio.mimread(gif, memtest=False)]
    assert len(frames) >= 5 * summary["steps"] and all(f.std() > 10 for f in frames)  # 10 Hz (identical frames merge)
    assert any(np.any(a != b) for a, b in pairwise(frames))


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--find-limit", "5"], "--find-limit needs --find KIND"),
        (["--find", "policy-abort", "--find-limit", "0"], "--find-limit must be in [1, 1,000,000], got 0"),
        (["--find", "policy-abort", "--find-limit", "2"], "no episode with policy-abort in seeds 20000000..20000001"),
    ],
)
def test_render_find_bad_input_is_one_line(extra, message, tmp_path, short_config, capsys):
    argv = ["render", "--policy", "keep", "--config", short_config, "--out", str(tmp_path / "x.gif"), *extra]
    assert main(argv) == 2
    assert message in error_line(capsys)
    assert not (tmp_path / "x.gif").exists()


def test_find_kinds_are_the_commands_choices():
    from highway_lc.cli import build_parser

    render = build_parser()._subparsers._group_actions[0].choices["render"]
    find = next(a for a in render._actions if a.dest == "find")
    assert tuple(find.choices) == tuple(FIND_EPISODES)

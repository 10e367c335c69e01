"""The experiment runner (highway_lc.experiments.campaigns, ``highway-lc experiment``): its spec checks,
the skip / resume / overwrite logic of every step, and a whole run with a fake ``highway-lc`` that writes
what each command would (the real commands are tested by their own tests; a real tiny run is slow)."""

from __future__ import annotations

import json
import threading
import zlib
from pathlib import Path

import pytest

from highway_lc.cli import load_env_config, main
from highway_lc.config import resolve_config_path
from highway_lc.envs.backend_config import validate_overrides
from highway_lc.experiments.campaigns import runner, steps
from highway_lc.experiments.campaigns.runner import Experiment
from highway_lc.experiments.campaigns.spec import _KEYS, ExperimentError, load_spec
from highway_lc.experiments.campaigns.steps import train_action
from highway_lc.experiments.evaluation.statistics import EpisodeResult, summarize
from highway_lc.outputs import file_sha256
from highway_lc.policies.loading import policy_label

LEVELS = ("default", "harder", "two_changes_short")  # paper.yaml's levels


def _option(argv: list[str], name: str, default=None):
    return argv[argv.index(name) + 1] if name in argv else default


class FakeHighwayLc:
    """Stands in for ``python -m highway_lc.cli``: writes each command's outputs, records the commands."""

    def __init__(self, fail_on: str | None = None):
        self.calls: list[list[str]] = []
        self.envs: list[dict] = []
        self.fail_on = fail_on

    def __call__(self, argv: list[str], cwd: Path, log: Path, env: dict | None = None) -> int:
        self.calls.append(argv)
        self.envs.append(env or {})
        if self.fail_on and self.fail_on in " ".join(argv):
            return 1
        command = argv[0]
        if command == "sweep-baseline":
            thresholds = [float(t) for t in argv[argv.index("--thresholds") + 1 : argv.index("--config")]]
            results = {t: self._metrics(f"{argv[1]}{t}", 30000000, 4) for t in thresholds}
            data = {
                "policy": argv[1],
                "config": validate_overrides(load_env_config(_option(argv, "--config")), _option(argv, "--backend")),
                "episodes": int(_option(argv, "--episodes")),
                "seed": int(_option(argv, "--seed")),
                "backend": _option(argv, "--backend"),
            }
            data.update(thresholds=results, best_threshold=thresholds[-1])
            self._write(cwd / _option(argv, "--json"), data)
        elif command == "train":
            out = cwd / _option(argv, "--out")
            out.mkdir(parents=True, exist_ok=True)
            seed, steps = int(_option(argv, "--seed")), int(_option(argv, "--timesteps"))
            (out / "final_model.zip").write_bytes(f"model of seed {seed} {argv.count('--resume')}".encode())
            (out / "checkpoint.json").write_text("{}")
            rollouts = [
                {"timesteps": t, "loss": 1.0 / (t + 1) + seed, "episode_return_mean": -t / 100}
                for t in (0, steps // 2, steps)
            ]
            evaluations = [{"timesteps": t, "success_rate": 0.5 + seed / 10, "collision_rate": 0.1} for t in (0, steps)]
            self._write(
                out / "metrics.json",
                {"finished": True, "timesteps": steps, "rollouts": rollouts, "evaluations": evaluations},
            )
        elif command == "evaluate":
            policy, shield = _option(argv, "--policy"), "--shield" in argv
            threshold = _option(argv, "--threshold")
            threshold = float(threshold) if threshold is not None else None
            config = validate_overrides(load_env_config(_option(argv, "--config")))
            episodes, seed = int(_option(argv, "--episodes")), int(_option(argv, "--seed"))
            tag = (cwd / policy).read_bytes().decode() if (cwd / policy).is_file() else policy
            metrics = self._metrics(f"{tag}{threshold}{shield}", seed, episodes)
            label = policy_label(policy, threshold, shield)
            data = {"policy": label, "config": config, "seed": seed, "backend": _option(argv, "--backend"), **metrics}
            if (cwd / policy).is_file():  # as the real command: the model's digest
                data["policy_sha256"] = file_sha256(cwd / policy)
            self._write(cwd / _option(argv, "--json"), data)
        else:
            raise AssertionError(f"unexpected command {argv}")
        return 0

    @staticmethod
    def _metrics(tag: str, seed: int, episodes: int) -> dict:
        results = []
        for s in range(seed, seed + episodes):
            h = zlib.crc32(f"{tag} {s}".encode())
            success = h % 5 != 0
            results.append(
                EpisodeResult(
                    seed=s,
                    episode_return=-float(h % 97),
                    success=success,
                    collision=not success,
                    episode_time=30.0,
                    decisions=60,
                    interventions=h % 3,
                    rewards={"comfort": -1.0, "efficiency": -float(h % 97) + 2.0, "safety": -1.0},
                    return_to_change=-float(h % 50),
                )
            )
        return summarize(results)

    @staticmethod
    def _write(path: Path, data: dict) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(data))

    def commands(self, name: str) -> list[list[str]]:
        return [c for c in self.calls if c[0] == name]


SPEC = """
levels: {hard: configs/levels/hard.yaml}
groups:
  shield: {shield: true, seeds: [0, 1]}
  no_shield: {shield: false, seeds: [0]}
timesteps: 256
n_envs: 2
shield_penalty: -2.5
train_set: [env.terminate_on_success=true]
tuning: {episodes: 4, seed: 30000000, ttc: [2, 3], gap: [5]}
validation: {backend: highway-env, episodes: 3, seed: 15000000}
test: {backend: highway-env, episodes: 6, seed: 20000000}
reference: [{backend: highway-env, episodes: 8, seed: 20000000}]
bootstrap_reps: 200
"""


@pytest.fixture
def spec_file(tmp_path) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(SPEC)
    return path


def test_levels_resolve_from_any_directory_and_are_valid_configs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for level in LEVELS:
        path = resolve_config_path(f"configs/levels/{level}.yaml")
        assert path.is_file(), level
        validate_overrides(load_env_config(str(path)))
    hard = load_env_config("configs/levels/hard.yaml")
    assert (hard["distance_to_exit"], hard["traffic_density"], hard["onramp_position"]) == (300.0, 35.0, 100.0)
    assert load_env_config("configs/levels/two_changes.yaml") == load_env_config("configs/two_lane_changes.yaml")
    assert not resolve_config_path("configs/../configs/levels/hard.yaml").is_file()  # no escape from the folder


def test_shipped_specs_load(monkeypatch):
    small = load_spec("configs/experiments/small.yaml")
    assert small.train_backend == "highway-env" and set(small.levels) == {"default", "hard"}
    # The paper spec trains on the batched backend; until `--backend batched` exists it is refused clearly.
    from highway_lc.envs import registration

    if "batched" not in registration.BACKEND_IDS:
        with pytest.raises(ExperimentError, match="train_backend 'batched' is not a backend of this version"):
            load_spec("configs/experiments/paper.yaml")
        monkeypatch.setitem(registration.BACKEND_IDS, "batched", "highway_lc:exit-lane-change-batched-v0")
    paper = load_spec("configs/experiments/paper.yaml")
    assert set(paper.levels) == set(LEVELS)
    assert [len(g["seeds"]) for g in paper.groups.values()] == [5, 3]
    assert paper.timesteps >= 2_000_000 and paper.test.episodes >= 1000
    assert {r.backend: r.episodes for r in paper.reference} == {"batched": 1000, "highway-env": 1000, "sumo": 300}
    assert paper.shield_penalty == -10.0  # R_p is a parameter of the spec (issue 17's sweep chose -10)
    # The sweep's PPO settings are the spec's --set items, so every run of the experiment trains with them.
    assert {"n_steps=64", "batch_size=256", "learning_rate=4e-4"} <= set(paper.train_set)
    # paper_batched.yaml: the same training on the default level, every evaluation on the batched backend.
    batched = load_spec("configs/experiments/paper_batched.yaml")
    assert set(batched.levels) == {"default"} and [r.backend for r in batched.reference] == ["batched"]
    same = sorted(_KEYS - {"levels", "reference", "jobs"})  # every other key of the spec
    assert all(getattr(batched, key) == getattr(paper, key) for key in same)
    # harder_maskable.yaml: paper_batched.yaml's training on level harder with MaskablePPO, shielded runs only.
    masked = load_spec("configs/experiments/harder_maskable.yaml")
    assert set(masked.levels) == {"harder"} and list(masked.groups) == ["shield"]
    assert masked.groups["shield"]["shield"] and len(masked.groups["shield"]["seeds"]) == 5
    assert masked.train_set == ["algo=maskable-ppo", *batched.train_set]
    same = sorted(_KEYS - {"levels", "groups", "train_set"})
    assert all(getattr(masked, key) == getattr(batched, key) for key in same)
    # The curricula: paper_batched.yaml's training, then each shielded seed continued at R_p = -30.
    for name, level in (("harder_curriculum", "harder"), ("default_curriculum", "default")):
        curriculum = load_spec(f"configs/experiments/{name}.yaml")
        assert set(curriculum.levels) == {level} and curriculum.shipped_group == "curriculum"
        assert curriculum.groups["shield"] == batched.groups["shield"]
        stage = curriculum.groups["curriculum"]
        assert stage["init_from"] == "shield" and stage["shield_penalty"] == -30.0
        assert stage["seeds"] == batched.groups["shield"]["seeds"]
        same = sorted(_KEYS - {"levels", "groups", "shipped_group"})
        assert all(getattr(curriculum, key) == getattr(batched, key) for key in same), name
    # two_changes_short_transfer.yaml: the same training on level two_changes_short, every seed from the shipped model.
    transfer = load_spec("configs/experiments/two_changes_short_transfer.yaml")
    assert set(transfer.levels) == {"two_changes_short"} and transfer.shipped_group == "transfer"
    assert transfer.groups == {
        "transfer": {**batched.groups["shield"], "init_from": "pretrained"},
        "no_shield": {**batched.groups["no_shield"], "init_from": "pretrained"},
    }
    same = sorted(_KEYS - {"levels", "groups", "shipped_group", "train_jobs"})  # train_jobs: 2 (two side by side)
    assert all(getattr(transfer, key) == getattr(batched, key) for key in same)


@pytest.mark.parametrize(
    "change, message",
    [
        ("colour: red", "unknown key 'colour'"),
        ("levels: {hard: configs/levels/nope.yaml}", "config file not found: configs/levels/nope.yaml"),
        ("groups: {shield: {shield: true, seeds: []}}", "seeds must be a non-empty list"),
        ("groups: {shield: {shield: true, seeds: [1000]}}", "seed must be an integer in [0, 999]"),
        ("shield_penalty: 3", "shield_penalty (R_p) must be a number in [-1e6, 0]"),
        ("shipped_group: best", "shipped_group 'best' is not one of the groups"),
        ("test: {backend: carla, episodes: 5, seed: 0}", "test.backend 'carla' is not a backend"),
        ("validation: {backend: highway-env, episodes: 10, seed: 19999995}", "validation seeds reach"),
        ("tuning: {episodes: 4, seed: 0, ttc: [], gap: [5]}", "tuning.ttc must be a non-empty list"),
        (
            "tuning: {backend: carla, episodes: 4, seed: 0, ttc: [2], gap: [5]}",
            "tuning.backend 'carla' is not a backend",
        ),
        ("tuning: {episodes: 4, seed: 0, ttc: [2], gap: [5], jobs: 2}", "tuning must have exactly episodes, seed"),
        ("groups: {shield: {shield: true, seeds: [0], lr: 1}}", "optionally init_from, shield_penalty and train_set"),
        (
            "groups: {stage: {shield: true, seeds: [0], init_from: shield}, shield: {shield: true, seeds: [0]}}",
            "init_from 'shield' must name a group listed before it (none)",
        ),
        (
            "groups: {shield: {shield: true, seeds: [0]}, stage: {shield: true, seeds: [0, 1], init_from: shield}}",
            "group stage: init_from shield has no run of seed 1",
        ),
        (
            "groups: {shield: {shield: true, seeds: [0]}, stage: {shield: true, seeds: [0], shield_penalty: 1}}",
            "group stage: shield_penalty (R_p) must be a number",
        ),
        ("groups: {shield: {shield: true, seeds: [0], train_set: [n_steps]}}", "train_set must be a list of KEY=VALUE"),
        ("groups: {pretrained: {shield: true, seeds: [0]}}", "other than 'pretrained'"),
        (
            "groups: {shield: {shield: true, seeds: [0]}, stage: {shield: true, seeds: [0], init_from: scratch}}",
            "init_from 'scratch' must name a group listed before it (shield) or be 'pretrained'",
        ),
        ("train_jobs: 0", "train_jobs must be an integer in [1, 64]"),
    ],
)
def test_bad_specs_are_named(tmp_path, change, message):
    path = tmp_path / "spec.yaml"
    path.write_text(SPEC + change + "\n")
    with pytest.raises(ExperimentError) as error:
        load_spec(path)
    assert message in str(error.value)


def test_train_action(tmp_path):
    run = tmp_path / "run"
    assert train_action(run, 100) == "fresh"
    run.mkdir()
    (run / "config.yaml").write_text("seed: 0\n")  # killed before its first checkpoint
    assert train_action(run, 100) == "overwrite"
    (run / "checkpoint.json").write_text("{}")
    assert train_action(run, 100) == "resume"  # interrupted
    (run / "metrics.json").write_text(json.dumps({"finished": True, "timesteps": 100}))
    (run / "final_model.zip").write_bytes(b"zip")
    assert train_action(run, 100) == "skip"
    assert train_action(run, 200) == "resume"  # finished, but the spec now asks for more timesteps
    (run / "metrics.json").write_text(json.dumps({"finished": False, "timesteps": 50}))
    assert train_action(run, 100) == "resume"
    # A curriculum stage: started from the bytes its source has now, or else started again from them.
    source = tmp_path / "stage1.zip"
    source.write_bytes(b"stage 1 model")
    (run / "metrics.json").write_text(json.dumps({"finished": True, "timesteps": 100}))
    (run / "init_model.json").write_text(json.dumps({"path": str(source), "sha256": file_sha256(source)}))
    assert train_action(run, 100, source) == "skip"
    source.write_bytes(b"stage 1 model, retrained")
    assert train_action(run, 100, source) == "overwrite"
    assert train_action(run, 100, tmp_path / "not_yet_trained.zip") == "skip"


def test_whole_run_then_every_step_is_skipped_and_an_interrupted_run_resumes(tmp_path, spec_file):
    spec, out = load_spec(spec_file), tmp_path / "out"
    fake = FakeHighwayLc()
    summary = Experiment(spec, out, fake).run()
    # tuning 2, training 3, validation 3, test 3 (+ 2 shielded models without the shield at test), reference 4
    assert [c[0] for c in fake.calls].count("sweep-baseline") == 2 and len(fake.commands("train")) == 3
    assert len(fake.commands("evaluate")) == 3 + 3 + 2 + 4
    unshielded = [
        c for c in fake.commands("evaluate") if _option(c, "--json") == "test/shield_seed1_noshield_at_test.json"
    ]
    assert len(unshielded) == 1 and "--shield" not in unshielded[0]
    assert "shield_no_shield_at_test" in json.loads((out / "hard" / "across_seeds.json").read_text())["success_rate"]
    train = fake.commands("train")[0]
    assert (
        "--set" in train
        and "shield_penalty=-2.5" in train
        and 'env={"distance_to_exit": 300.0, "traffic_density": 35.0, "onramp_position": 100.0}' in train
    )
    assert "env.terminate_on_success=true" in train and "--no-shield" in fake.commands("train")[2]
    # The tuned rules (the fake's best: the last threshold) and the chosen model reach the reference runs.
    reference = [c for c in fake.commands("evaluate") if "reference/highway-env/ttc.json" in c]
    assert _option(reference[0], "--threshold") == "3"
    chosen = json.loads((out / "hard" / "chosen.json").read_text())
    assert chosen["group"] == "shield" and chosen["seed"] in (0, 1) and set(chosen["validation"]) == {"0", "1"}
    best = max(
        chosen["validation"].values(), key=lambda v: (v["success_rate"] - v["collision_rate"], v["average_return"])
    )
    assert chosen["validation"][str(chosen["seed"])] == best
    assert (out / "hard" / "safe_ppo.zip").read_bytes() == (out / "hard" / chosen["model"]).read_bytes()
    text = summary.read_text()
    for piece in (
        "Table II on highway-env",
        "safe_ppo.zip+shield",
        "ttc(3)",
        "gap(5)",
        "Paired by seed",
        "IQM",
        "Actions and aborts",
    ):
        assert piece in text, piece
    for name in ("table2_highway-env.md", "table2_highway-env.csv", "actions_highway-env.md", "actions_highway-env.csv",
                 "paired_highway-env.json", "across_seeds.json",
                 "curves/rewards.png", "curves/training.png", "curves/curves.json"):  # fmt: skip
        assert (out / "hard" / name).is_file(), name
    paired = json.loads((out / "hard" / "paired_highway-env.json").read_text())["rows"]
    assert [(r["policy"], r["against"]) for r in paired] == [
        ("safe_ppo.zip+shield", "ttc(3)"), ("safe_ppo.zip+shield", "gap(5)"),
        ("safe_ppo.zip", "ttc(3)"), ("safe_ppo.zip", "gap(5)"),
    ]  # fmt: skip
    assert (out / "commands.sh").read_text().count("highway-lc ") == len(fake.calls)

    # Rerun: everything is complete, nothing runs.
    again = FakeHighwayLc()
    Experiment(spec, out, again).run()
    assert again.calls == []

    # An interrupted run (checkpoint, no finished metrics) resumes; the evaluations of its model rerun.
    run = out / "hard" / "runs" / "shield_seed1"
    (run / "metrics.json").write_text(json.dumps({"finished": False, "timesteps": 128}))
    third = FakeHighwayLc()
    Experiment(spec, out, third).run()
    assert len(third.commands("train")) == 1 and "--resume" in third.commands("train")[0]
    evaluated = {_option(c, "--json") for c in third.commands("evaluate")}
    assert {
        "validation/shield_seed1.json",
        "test/shield_seed1.json",
        "test/shield_seed1_noshield_at_test.json",
    } <= evaluated
    assert "test/shield_seed0.json" not in evaluated


def test_a_curriculum_group_starts_each_seed_from_the_earlier_groups_model(tmp_path, spec_file):
    spec_file.write_text(
        SPEC.replace(
            "  no_shield: {shield: false, seeds: [0]}",
            "  stage: {shield: true, seeds: [1], init_from: shield, shield_penalty: -30, train_set: [algo=ppo]}",
        )
    )
    spec, fake = load_spec(spec_file), FakeHighwayLc()
    summary = Experiment(spec, tmp_path / "out", fake).run()
    trains = fake.commands("train")
    assert [_option(c, "--out") for c in trains] == ["runs/shield_seed0", "runs/shield_seed1", "runs/stage_seed1"]
    stage = trains[2]
    assert _option(stage, "--init-model") == "runs/shield_seed1/final_model.zip" and _option(stage, "--seed") == "1"
    sets = [stage[i + 1] for i, a in enumerate(stage) if a == "--set"]
    assert sets[:3] == ["shield_penalty=-30.0", "env.terminate_on_success=true", "algo=ppo"]  # the group's items last
    assert all("--init-model" not in c and "shield_penalty=-2.5" in c for c in trains[:2])
    assert "stage (shield on, seeds [1], each seed started from group shield's model of that seed, R_p = -30" in (
        summary.read_text()
    )


def test_a_group_can_start_every_seed_from_the_shipped_model(tmp_path, spec_file):
    spec_file.write_text(
        SPEC.replace(
            "  no_shield: {shield: false, seeds: [0]}",
            "  fine_tuned: {shield: true, seeds: [0, 1], init_from: pretrained, shield_penalty: -10}",
        )
    )
    spec, fake = load_spec(spec_file), FakeHighwayLc()
    summary = Experiment(spec, tmp_path / "out", fake).run()
    tuned = [c for c in fake.commands("train") if "fine_tuned" in _option(c, "--out")]
    assert [_option(c, "--init-model") for c in tuned] == ["pretrained", "pretrained"]
    assert "fine_tuned (shield on, seeds [0, 1], each seed started from the shipped model (pretrained), R_p = -10" in (
        summary.read_text()
    )


class SideBySideFake(FakeHighwayLc):
    """Trainings that must run two at a time (a barrier of 2) and a log of when each starts and ends."""

    def __init__(self, fail_on: str | None = None):
        super().__init__(fail_on)
        self.barrier, self.events, self.lock = threading.Barrier(2, timeout=20), [], threading.Lock()

    def __call__(self, argv, cwd, log, env=None):
        if argv[0] != "train":
            return super().__call__(argv, cwd, log, env)
        run = _option(argv, "--out")
        with self.lock:
            self.events.append(("start", run))
        if run in ("runs/shield_seed0", "runs/shield_seed1"):
            self.barrier.wait()  # both first runs are running at once, or this times out
        code = super().__call__(argv, cwd, log, env)
        with self.lock:
            self.events.append(("end", run))
        return code


def test_trainings_run_side_by_side_and_a_stage_waits_for_its_source(tmp_path, spec_file):
    spec_file.write_text(
        SPEC.replace(
            "  no_shield: {shield: false, seeds: [0]}",
            "  stage: {shield: true, seeds: [0, 1], init_from: shield}\n  no_shield: {shield: false, seeds: [0]}",
        )
        + "train_jobs: 2\n"
    )
    fake = SideBySideFake()
    Experiment(load_spec(spec_file), tmp_path / "out", fake).run()
    events = fake.events
    assert len(events) == 10 and events[:2] == [("start", "runs/shield_seed0"), ("start", "runs/shield_seed1")]
    for seed in (0, 1):  # each stage run starts after its own source run ended
        assert events.index(("end", f"runs/shield_seed{seed}")) < events.index(("start", f"runs/stage_seed{seed}"))
    trains = [env for call, env in zip(fake.calls, fake.envs, strict=True) if call[0] == "train"]
    assert trains and all(env == steps.train_job_threads(2) for env in trains)
    evaluations = [env for call, env in zip(fake.calls, fake.envs, strict=True) if call[0] == "evaluate"]
    assert all(env == {} for env in evaluations)  # the evaluations run one at a time, with every thread


def test_a_failed_training_stops_new_ones_and_is_raised(tmp_path, spec_file):
    spec_file.write_text(
        SPEC.replace(
            "  no_shield: {shield: false, seeds: [0]}", "  stage: {shield: true, seeds: [0], init_from: shield}"
        )
        + "train_jobs: 2\n"
    )
    fake = SideBySideFake(fail_on="runs/shield_seed0")
    fake.barrier = threading.Barrier(1)  # the failing run does not wait for the other
    with pytest.raises(ExperimentError, match=r"\[hard\] train shield seed 0 failed \(exit code 1\)"):
        Experiment(load_spec(spec_file), tmp_path / "out", fake).run()
    started = [run for kind, run in fake.events if kind == "start"]
    assert "runs/stage_seed0" not in started and fake.commands("evaluate") == []


def test_train_job_threads_share_the_cores(monkeypatch):
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    assert steps.train_job_threads(1, cores=8) == {}
    assert steps.train_job_threads(2, cores=8) == {"NUMBA_NUM_THREADS": "4"}
    assert steps.train_job_threads(3, cores=2) == {"NUMBA_NUM_THREADS": "1"}
    monkeypatch.setenv("NUMBA_NUM_THREADS", "3")
    assert steps.train_job_threads(2, cores=8) == {}  # the user's setting is inherited as it is


def test_a_copied_experiment_is_complete_and_a_changed_model_or_config_reruns(tmp_path, spec_file):
    """Freshness by content: a copy with new file times (a fresh clone, ``cp``) skips everything; a model with
    other bytes reruns its evaluations even when they are newer; a level config with another value reruns
    the tuning and every evaluation."""
    import shutil

    level = tmp_path / "level.yaml"
    level.write_text("distance_to_exit: 300.0\ntraffic_density: 35.0\nonramp_position: 100.0\n")
    spec_file.write_text(SPEC.replace("configs/levels/hard.yaml", str(level)))
    out = tmp_path / "out"
    Experiment(load_spec(spec_file), out, FakeHighwayLc()).run()
    copy = tmp_path / "copy"
    shutil.copytree(out, copy, copy_function=shutil.copy)  # every file gets a new time, in any order
    level.touch()
    again = FakeHighwayLc()
    Experiment(load_spec(spec_file), copy, again).run()
    assert again.calls == []

    model = copy / "hard" / "runs" / "shield_seed1" / "final_model.zip"
    model.write_bytes(b"another model")  # e.g. retrained elsewhere and copied in
    for path in (copy / "hard" / "validation").iterdir():
        path.touch()  # newer than the model: the digest decides
    third = FakeHighwayLc()
    Experiment(load_spec(spec_file), copy, third).run()
    assert {_option(c, "--json") for c in third.commands("evaluate")} >= {
        "validation/shield_seed1.json", "test/shield_seed1.json", "test/shield_seed1_noshield_at_test.json",
    }  # fmt: skip
    assert "validation/shield_seed0.json" not in {_option(c, "--json") for c in third.commands("evaluate")}

    level.write_text("distance_to_exit: 300.0\ntraffic_density: 30.0\nonramp_position: 100.0\n")
    fourth = FakeHighwayLc()
    Experiment(load_spec(spec_file), copy, fourth).run()
    assert len(fourth.commands("sweep-baseline")) == 2 and len(fourth.commands("evaluate")) == 3 + 3 + 2 + 4


def test_a_changed_spec_reruns_what_it_changes(tmp_path, spec_file):
    out = tmp_path / "out"
    Experiment(load_spec(spec_file), out, FakeHighwayLc()).run()
    spec_file.write_text(
        SPEC.replace("test: {backend: highway-env, episodes: 6", "test: {backend: highway-env, episodes: 7")
    )
    fake = FakeHighwayLc()
    Experiment(load_spec(spec_file), out, fake).run()
    assert {_option(c, "--json").split("/")[0] for c in fake.commands("evaluate")} == {"test"}
    assert fake.commands("train") == [] and fake.commands("sweep-baseline") == []


def test_a_run_trained_with_other_settings_is_refused_not_reused(tmp_path, spec_file):
    """A finished run whose config.yaml has another level setting (the level file changed since) is an error,
    not silently reused by the tables; with the step's settings it is skipped."""
    import yaml

    out, fake = tmp_path / "out", FakeHighwayLc()
    Experiment(load_spec(spec_file), out, fake).run()  # the fake writes no config.yaml: nothing to compare
    run = out / "hard" / _option(fake.commands("train")[0], "--out")
    level = load_env_config("configs/levels/hard.yaml")
    trained = {"shield": True, "shield_penalty": -2.5, "env": {"terminate_on_success": True, **level}}
    (run / "config.yaml").write_text(yaml.safe_dump(trained))
    again = FakeHighwayLc()
    Experiment(load_spec(spec_file), out, again).run()
    assert again.commands("train") == []  # the same settings: skipped
    trained["env"]["traffic_density"] = 20.0  # trained on an earlier version of the level
    (run / "config.yaml").write_text(yaml.safe_dump(trained))
    with pytest.raises(
        ExperimentError,
        match=r"train shield seed 0: .* was trained with env.traffic_density = 20.0, the spec now gives 35.0",
    ):
        Experiment(load_spec(spec_file), out, FakeHighwayLc()).run()
    trained["env"]["traffic_density"], trained["shield_penalty"] = 35.0, -10.0
    (run / "config.yaml").write_text(yaml.safe_dump(trained))
    with pytest.raises(ExperimentError, match=r"shield_penalty = -10.0, the spec now gives -2.5"):
        Experiment(load_spec(spec_file), out, FakeHighwayLc()).run()


def test_tuning_on_the_batched_backend_and_a_changed_tuning_backend_reruns_it(tmp_path, spec_file):
    out = tmp_path / "out"
    Experiment(load_spec(spec_file), out, FakeHighwayLc()).run()  # tuned on highway-env (the default)
    spec_file.write_text(SPEC.replace("tuning: {episodes: 4", "tuning: {backend: batched, episodes: 4"))
    fake = FakeHighwayLc()
    Experiment(load_spec(spec_file), out, fake).run()
    sweeps = fake.commands("sweep-baseline")
    assert len(sweeps) == 2 and all(_option(c, "--backend") == "batched" and "--jobs" not in c for c in sweeps)
    assert json.loads((out / "hard" / "tuning" / "ttc.json").read_text())["backend"] == "batched"
    assert fake.commands("train") == []  # the tuned thresholds feed the reference runs, not the training
    assert "4 batched episodes" in (out / "summary.md").read_text()


def test_a_failed_step_names_its_log(tmp_path, spec_file):
    with pytest.raises(ExperimentError, match=r"\[hard\] train no_shield seed 0 failed \(exit code 1\): see .*logs"):
        Experiment(load_spec(spec_file), tmp_path / "out", FakeHighwayLc(fail_on="--no-shield")).run()


def test_a_missing_simulator_is_named_before_anything_runs(tmp_path, spec_file, monkeypatch):
    from highway_lc.envs.registration import env_class_for

    def missing():
        raise ImportError('the SUMO backend needs SUMO: pip install "highway-lc[sumo]"')

    monkeypatch.setattr(env_class_for("sumo"), "check_simulator", staticmethod(missing))
    spec_file.write_text(SPEC + "reference: [{backend: sumo, episodes: 3, seed: 20000000}]\n")
    fake = FakeHighwayLc()
    with pytest.raises(ExperimentError, match="uses the sumo backend, which cannot run here: the SUMO backend needs"):
        Experiment(load_spec(spec_file), tmp_path / "out", fake).run()
    assert fake.calls == []


def test_experiment_command_default_path(tmp_path, spec_file, monkeypatch, capsys):
    fake = FakeHighwayLc()
    monkeypatch.setattr(runner, "subprocess_executor", fake)
    monkeypatch.chdir(tmp_path)
    assert main(["experiment", "--spec", str(spec_file)]) == 0  # default --out: results/experiment_SPECNAME
    assert (tmp_path / "results" / "experiment_spec" / "summary.md").is_file()
    assert "# Experiment summary" in capsys.readouterr().out
    assert main(["experiment", "--spec", str(spec_file), "--levels", "easy"]) == 2
    assert "unknown level 'easy'" in capsys.readouterr().err
    assert main(["experiment", "--spec", str(tmp_path / "none.yaml")]) == 2
    assert "experiment spec file not found" in capsys.readouterr().err
    assert main(["experiment", "--spec", str(spec_file), "--train-jobs", "0"]) == 2
    assert "--train-jobs must be an integer in [1, 64], got 0" in capsys.readouterr().err


@pytest.mark.slow(reason="the real commands of a campaign end to end, twice (minutes)")
def test_a_real_tiny_experiment_runs_and_resumes(tmp_path):
    """The real commands end to end (minutes): 128 timesteps per run, 2 episodes per evaluation."""
    spec_file = tmp_path / "tiny.yaml"
    spec_file.write_text(
        """
levels: {hard: configs/levels/hard.yaml}
groups:
  shield: {shield: true, seeds: [0]}
  no_shield: {shield: false, seeds: [0]}
timesteps: 128
n_envs: 1
train_set: [n_steps=64, eval_freq=0, checkpoint_freq=64, tensorboard=false, env.terminate_on_success=true]
tuning: {episodes: 2, seed: 30000000, ttc: [2], gap: [5]}
validation: {backend: highway-env, episodes: 2, seed: 15000000}
test: {backend: highway-env, episodes: 2, seed: 20000000}
reference: [{backend: highway-env, episodes: 2, seed: 20000000}]
bootstrap_reps: 200
"""
    )
    out = tmp_path / "out"
    summary = Experiment(load_spec(spec_file), out).run()
    assert "Table II on highway-env" in summary.read_text()
    test = json.loads((out / "hard" / "test" / "shield_seed0.json").read_text())
    assert test["episodes"] == 2 and test["average_return_to_change"] is not None
    again = Experiment(load_spec(spec_file), out)
    again.run()
    assert {row["action"] for row in again.log} == {"skip"}

"""Write the documentation's result tables from the tracked result files (no number is typed by hand).

    python scripts/make_tables.py            # docs/_generated/*.md, and the README's table between its markers
    python scripts/make_tables.py --check    # exit 1 if the README's table differs from the tracked files'

Each table is rendered by the same function that the command producing its files uses (``highway-lc compare``,
``sim-to-sim``, ``paired``, ``experiment``), from the JSON files that command wrote, and is printed beside
that command. The Sphinx build (docs/conf.py) runs :func:`write_tables` first.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "_generated"
README = ROOT / "README.md"
SHIPPED = "results/issue17/default_curriculum"
#: Readable names of the policies for the tables (the files name them by their model file).
LABELS = {
    "safe_ppo.zip+shield": "Safe PPO (shipped) + shield",
    "safe_ppo.zip": "Safe PPO (shipped), no shield",
    "pretrained+shield": "Safe PPO (shipped) + shield",  # the same model, evaluated by name (issue 29's rerun)
    "pretrained": "Safe PPO (shipped), no shield",
    "masked-change+shield": "masked-change + shield",
    "pretrained+shield(worst-case)": "Safe PPO (shipped) + worst-case shield",
    # The stress suite labels a model by its path (issue 32's trained models):
    "results/stress/robust/safe_ppo_robust.zip": "Robust PPO (pretrained-robust), no shield",
    **{
        f"results/stress/worst_case_trained/safe_ppo_worst_case{suffix}.zip+shield(worst-case)": (
            f"PPO trained behind worst-case (R_p {penalty}) + worst-case shield"
        )
        for suffix, penalty in (("", "-30"), ("_rp0", "0"))
    },
}


@dataclass(frozen=True)
class Table:
    """One generated table: its inputs, how to render them, and the command that reproduces them."""

    name: str
    title: str
    inputs: tuple[str, ...]
    render: Callable[[list[Path]], str]
    command: str
    note: str = ""


def _relabel(results: dict) -> dict:
    return {LABELS.get(k, k): v for k, v in results.items()}


def _table_two(paths: list[Path]) -> str:
    from highway_lc.experiments.analysis.reports import table_markdown
    from highway_lc.experiments.comparisons.comparison import saved_evaluations

    results, _, episodes, seed, backend = saved_evaluations([str(p) for p in paths])
    head = (
        f"{episodes:,} episodes, test seeds {seed:,}..{seed + episodes - 1:,}, {backend} backend; 95% Wilson intervals."
    )
    return head + "\n\n" + table_markdown(_relabel(results))


def _compare_results(paths: list[Path]) -> str:
    from highway_lc.experiments.analysis.reports import table_markdown

    data = json.loads(paths[0].read_text())
    results = data["results"]
    first = next(iter(results.values()))
    episodes, seed = first["episodes"], first["seed"]
    backend = data.get("backend", "highway-env")
    head = (
        f"{episodes:,} episodes, test seeds {seed:,}..{seed + episodes - 1:,}, {backend} backend; 95% Wilson intervals."
    )
    return head + "\n\n" + table_markdown(_relabel(results))


def _sim_to_sim(paths: list[Path]) -> str:
    from highway_lc.experiments.comparisons.crosssim import sim_to_sim_markdown

    rows = json.loads(paths[0].read_text())["rows"]
    for row in rows:
        row["policy"] = LABELS.get(row["policy"], row["policy"])
    return sim_to_sim_markdown(rows)


def _paired(paths: list[Path]) -> str:
    from highway_lc.experiments.analysis.paired import paired_markdown

    rows = [row for path in paths for row in json.loads(path.read_text())["rows"]]
    for row in rows:
        row["policy"], row["against"] = LABELS.get(row["policy"], row["policy"]), row["against"]
    return paired_markdown(rows)


def _across_seeds(paths: list[Path]) -> str:
    from highway_lc.experiments.analysis.across_seeds import aggregate_markdown

    return aggregate_markdown(json.loads(paths[0].read_text()))


def _bench_batched(paths: list[Path]) -> str:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_batched import Result, markdown

    data = json.loads(paths[0].read_text())
    head = (
        f"{data['steps']} decisions x {data['seeds']} seeds per row, random actions; load average "
        f"{data['load_average']:.1f} (idle); first call {data['first_call_cold_s']:.0f} s with a fresh Numba cache, "
        f"{data['first_call_warm_s']:.1f} s warm; peak memory {data['peak_rss_mb']:.0f} MB."
    )
    return head + "\n\n" + markdown([Result(**row) for row in data["results"]])


def _tracked_markdown(paths: list[Path]) -> str:
    """A table as its command wrote it (a tracked ``.md``), unchanged."""
    return "\n\n".join(path.read_text().strip() for path in paths)


def _stress(paths: list[Path]) -> str:
    """The stress suite's tables (``stress.md`` without its title), rendered from its ``results.json``."""
    from highway_lc.experiments.stress.report import stress_markdown

    data = json.loads(paths[0].read_text())
    results = {
        axis: [{**row, "policies": _relabel(row["policies"])} for row in rows] for axis, rows in data["results"].items()
    }
    text = stress_markdown(results, data["episodes"], data["seed"], data["backend"], data["interrupted"])
    return text.split("\n", 2)[2].strip().replace("\n## ", "\n### ")  # a section of the docs page


def _speed(paths: list[Path]) -> str:
    """``benchmarks/bench_speed.py``'s figures (its ``--json``) against issue 33's bars."""
    d = json.loads(paths[0].read_text())
    args, cold, train = d["args"], d.get("cold_start"), d.get("train")
    rows = [
        ("batched, 1 thread", f"{d['decisions_per_s_1_thread']:,.0f} decisions/s", ""),
        ("batched, 2 threads", f"{d['decisions_per_s_2_threads']:,.0f} decisions/s", ""),
        ("2 threads / 1 thread (wall)", f"{d['ratio_2_over_1_threads']:.2f}x", ">= 1.7x"),
        ("CPU per decision, 1 thread / 2 threads", f"{d['cpu_ratio_1_over_2_threads']:.2f}", "1.0: no overhead"),
        ("highway-env backend, 1 env", f"{d['decisions_per_s_highway_env']:,.1f} decisions/s", ""),
        ("batched (2 threads) / highway-env", f"{d['ratio_batched_over_highway_env']:,.0f}x", ">= 450x"),
    ]
    shipped = d.get("cold_start_shipped")
    if shipped:
        rows.append(
            (
                "cold start, a user's first run (empty kernel cache, the shipped kernels installed)",
                f"{shipped['wall_s']:.1f} s",
                "<= 20 s",
            )
        )
    if cold:
        what = "compiling every kernel" if shipped else "empty kernel cache"
        rows.append((f"cold start ({what}: import, make_vec, reset, one step)", f"{cold['wall_s']:.1f} s", ""))
    if train:
        rows.append(
            (
                f"`highway-lc train` defaults ({train['n_envs']} envs)",
                f"{train['steps_per_s_training']:,.0f} env steps/s",
                ">= 6,000",
            )
        )
    head = (
        f"{args['num_envs']} envs, {args['density']:g} veh/km/lane, random actions, medians of {args['repeats']} "
        f"repetitions on {d['cpu_count']} cores; load average {d['load_average_end']:.1f} at the end."
    )
    lines = ["| figure | measured | bar |", "|---|---:|---|", *(f"| {a} | {b} | {c} |" for a, b, c in rows)]
    return head + "\n\n" + "\n".join(lines)


def _training_run(paths: list[Path]) -> str:
    """A training run's course from its ``metrics.json``: per 100k timesteps, its training episodes' success and
    collision rates (behind its shield), and its periodic evaluations (success, interventions, changes proposed)."""
    d = json.loads(paths[0].read_text())
    buckets: dict[int, list[float]] = {}
    for r in d["rollouts"]:
        b = buckets.setdefault(int(r["timesteps"] - 1) // 100_000, [0.0, 0.0, 0.0])
        b[0] += r["episodes"]
        b[1] += r["episodes"] * r["episode_success_mean"]
        b[2] += r["episodes"] * r["episode_crashed_mean"]
    lines = ["| timesteps | training episodes | success | collisions |", "|---|---:|---:|---:|"]
    for k, (n, success, crashed) in sorted(buckets.items()):
        lines.append(
            f"| {k * 100:,}k-{(k + 1) * 100:,}k | {n:,.0f} | {100 * success / n:.1f} % | {100 * crashed / n:.2f} % |"
        )
    evals = ["| timesteps | evaluation success | shield interventions per decision | decisions proposing a change |"]
    evals.append("|---:|---:|---:|---:|")
    for e in d["evaluations"]:
        shares = e["action_statistics"]["action_shares"]
        change = shares["change_current"] + shares["change_target"]
        evals.append(
            f"| {e['timesteps']:,} | {100 * e['success_rate']:.0f} % ({e['episodes']} seeds) | "
            f"{e['shield_intervention_rate']:.3f} | {100 * change:.1f} % |"
        )
    head = (
        f"{d['timesteps']:,} of {d['total_timesteps']:,} timesteps ({'finished' if d['finished'] else 'interrupted'}), "
        f"{d['n_envs']} envs, {d['backend']} backend, shield {d.get('shield_mode') or 'off'}, "
        f"R_p {d['config']['shield_penalty']:g}."
    )
    return head + "\n\n" + "\n".join(lines) + "\n\n" + "\n".join(evals)


def _tracked_output(paths: list[Path]) -> str:
    """A command's tracked printed output (its tables), without the lines that name the files it wrote."""
    return "\n\n".join(
        "\n".join(line for line in path.read_text().strip().splitlines() if not line.startswith("wrote "))
        for path in paths
    )


def _bench_training(paths: list[Path]) -> str:
    """``benchmarks/bench_training.py`` runs: one rollout + update each, its wall and CPU time split."""
    lines = [
        "| file | settings | env steps | wall s | env steps/s | CPU s | env steps/CPU-s "
        "| collection / updates (CPU s) | load average |",
        "|---|---|---:|---:|---:|---:|---:|---|---:|",
    ]
    for path in paths:
        d = json.loads(path.read_text())
        settings = ", ".join(f"{k} {v}" for k, v in d["settings"].items())
        lines.append(
            f"| `{path.name}` | {settings} | {d['env_steps']:,} | {d['collect_s'] + d['update_s']:.1f} "
            f"| {d['steps_per_s']:,.0f} | {d['collect_cpu_s'] + d['update_cpu_s']:.1f} | {d['steps_per_cpu_s']:,.0f} "
            f"| {d['collect_cpu_s']:.1f} / {d['update_cpu_s']:.1f} | {d['load_average']:.1f} |"
        )
    return "\n".join(lines)


def _bench_history(paths: list[Path]) -> str:
    """The idle ``bench_batched.py`` runs side by side: decisions/s at 25 veh/km/lane, compile times, load."""
    lines = [
        "| file | load average | decisions/s, 1 / 64 / 256 envs | + shield, 1 / 64 / 256 envs "
        "| highway-env (+ shield) | first call cold / warm (s) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for path in paths:
        d = json.loads(path.read_text())
        rate = {(r["backend"], r["num_envs"]): r["decisions_per_s"] for r in d["results"] if r["density"] == 25}

        def row(backend: str, rate: dict = rate) -> str:
            return " / ".join(f"{rate[(backend, n)]:,.0f}" if (backend, n) in rate else "-" for n in (1, 64, 256))

        reference = f"{rate[('highway-env', 1)]:.0f} ({rate.get(('highway-env + shield', 1), float('nan')):.0f})"
        lines.append(
            f"| `{path.name}` | {d['load_average']:.1f} | {row('batched')} | {row('batched + shield')} | {reference} "
            f"| {d['first_call_cold_s']:.1f} / {d['first_call_warm_s']:.1f} |"
        )
    return "\n".join(lines)


def _ab(paths: list[Path]) -> str:
    """``benchmarks/ab_batched.py`` runs: CPU time of the baseline over this tree's, per pair of processes."""
    import statistics

    lines = [
        "| file | envs | decisions | pairs | CPU ratio, median [range] | CPU-µs per decision, baseline -> tree "
        "| final states identical |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for path in paths:
        d = json.loads(path.read_text())
        a, ratios = d["args"], d["ratios"]
        per = 1e6 / (a["decisions"] * a["num_envs"])
        cpu = {name: statistics.median(r["cpu_s"] for r in runs) * per for name, runs in d["runs"].items()}
        lines.append(
            f"| `{path.name}` | {a['num_envs']} | {a['decisions']} | {len(ratios)} | {statistics.median(ratios):.3f} "
            f"[{min(ratios):.3f}, {max(ratios):.3f}] | {cpu['baseline']:.1f} -> {cpu['this tree']:.1f} "
            f"| {'yes' if d['same_state'] else 'no'} |"
        )
    return "\n".join(lines)


REF = f"{SHIPPED}/reference"
TABLES: tuple[Table, ...] = (
    Table(
        "headline",
        "The shipped policy against the tuned rules (Table II of the paper, on highway-env)",
        tuple(f"{REF}/highway-env/{n}.json" for n in ("safe_ppo_shield", "safe_ppo", "ttc", "gap")),
        _table_two,
        "highway-lc evaluate --policy pretrained --shield --episodes 1000 --seed 20000000 --json safe_ppo_shield.json\n"
        "highway-lc evaluate --policy pretrained --episodes 1000 --seed 20000000 --json safe_ppo.json\n"
        "highway-lc evaluate --policy ttc --threshold 3 --episodes 1000 --seed 20000000 --json ttc.json\n"
        "highway-lc evaluate --policy gap --threshold 10 --episodes 1000 --seed 20000000 --json gap.json\n"
        "highway-lc compare --from-json safe_ppo_shield.json safe_ppo.json ttc.json gap.json --out table2",
        "The rules' thresholds were tuned on 300 other seeds (`highway-lc sweep-baseline`).",
    ),
    Table(
        "paired",
        "The shipped policy minus each tuned rule, paired by seed (highway-env)",
        (f"{REF}/highway-env/paired/paired.json", f"{REF}/highway-env/paired_noshield/paired.json"),
        _paired,
        "highway-lc paired --policy safe_ppo_shield.json --against ttc.json gap.json --out paired\n"
        "highway-lc paired --policy safe_ppo.json --against ttc.json gap.json --out paired_noshield",
        "Return differences: mean of the per-seed differences with a paired bootstrap interval; rates: "
        "Newcombe's interval and the exact McNemar test.",
    ),
    Table(
        "crossbackend",
        "The same 1,000 episodes on the highway-env and the batched backends",
        (f"{REF}/sim_to_sim/sim_to_sim.json",),
        _sim_to_sim,
        "highway-lc sim-to-sim --highway-env highway-env/*.json --batched batched/*.json --out sim_to_sim",
        "The batched backend runs the same episodes as highway-env: every gap is zero.",
    ),
    Table(
        "crosssim",
        "Cross-simulator: SUMO's traffic against the batched backend (300 episodes)",
        (f"{REF}/sim_to_sim_sumo/sim_to_sim.json",),
        _sim_to_sim,
        "highway-lc evaluate --policy pretrained --shield --backend sumo --episodes 300 --seed 20000000 "
        "--json sumo/safe_ppo_shield.json\n"
        "highway-lc sim-to-sim --sumo sumo/*.json --batched batched/*.json --out sim_to_sim_sumo",
        "The policy was trained on the batched backend only; SUMO's traffic is another simulator.",
    ),
    Table(
        "across_seeds",
        "Every training seed's final model on 1,000 test episodes (batched)",
        (f"{SHIPPED}/across_seeds.json",),
        _across_seeds,
        "highway-lc experiment --spec configs/experiments/default_curriculum.yaml --out results/default_curriculum "
        "--train-jobs 2",
        "IQM: interquartile mean over the runs; intervals: rliable's stratified bootstrap.",
    ),
    Table(
        "bench_batched",
        "Simulation speed: the batched backend against highway-env (2 cores, idle)",
        ("results/bench/batched_idle_session8.json",),
        _bench_batched,
        "python benchmarks/bench_batched.py --densities 25 --num-envs 1 64 256 --steps 20 --seeds 3 --shield both "
        "--json bench.json",
        "Machine: the project's 2-core machine without a GPU, every other job stopped; Numba's threads over both "
        "cores (workqueue layer), one torch thread.",
    ),
    Table(
        "batched_cli",
        "The command line on both backends: 20 whole episodes of the default scenario",
        ("results/batched_cli/sim_to_sim.md",),
        _tracked_markdown,
        "highway-lc compare --policies ttc:2 gap:5 change+shield --episodes 20 --seed 20000000 "
        "--out results/batched_cli/highway_env\n"
        "highway-lc compare --policies ttc:2 gap:5 change+shield --episodes 20 --seed 20000000 "
        "--out results/batched_cli/batched --backend batched\n"
        "highway-lc sim-to-sim --highway-env results/batched_cli/highway_env/results.json "
        "--batched results/batched_cli/batched/results.json --out results/batched_cli",
    ),
    Table(
        "crossbackend_300",
        "The first shipped model (30k steps) and the references on both backends, 300 test seeds",
        ("results/crossbackend/sim_to_sim.md",),
        _tracked_markdown,
        'the commands above the table (docs/envs_batched.md, "Cross-backend table")',
    ),
    Table(
        "bench_batched_all",
        "Simulation speed at three densities (2 cores, idle)",
        ("results/bench/batched_idle_all.json",),
        _bench_batched,
        "python benchmarks/bench_batched.py --densities 10 25 35 --num-envs 1 16 64 256 --shield both "
        "--json results/bench/batched_idle_all.json",
    ),
    Table(
        "bench_history",
        "The idle benchmark runs, oldest first (25 veh/km/lane)",
        tuple(
            f"results/bench/{name}.json"
            for name in ("batched_idle_speed", "batched_idle_session7", "batched_idle_session8")
        )
        + ("results/bench/batched_idle_session8_256_rerun.json",),
        _bench_history,
        "python benchmarks/bench_batched.py --densities 25 --num-envs 1 64 256 --shield both --json FILE "
        "(the rerun: --num-envs 256)",
        "Each run measured the code of its time; the spread between two runs of the same code is part of the table.",
    ),
    Table(
        "ab_main",
        "The third speed follow-up against main, side by side (serial kernel, 25 veh/km/lane)",
        ("results/bench/ab_session8_main_64.json", "results/bench/ab_session8_main_256.json"),
        _ab,
        "git archive main highway_lc | tar -x -C /tmp/base\n"
        "NUMBA_NUM_THREADS=1 python benchmarks/ab_batched.py --baseline /tmp/base --repeats 5 --num-envs 64 "
        "--json ab_64.json   # and --num-envs 256",
    ),
    Table(
        "bench_training_loaded",
        "One rollout + PPO update on the batched backend, paper settings, under load",
        tuple(f"results/bench/training_paper_64{s}.json" for s in ("", "_b256", "_shield")),
        _bench_training,
        "nice -n 10 python benchmarks/bench_training.py --rollouts 1 --set n_envs=64 "
        "[--set batch_size=256 | --set shield=true]",
        "Under load, wall-clock rates are lower bounds; the CPU seconds say what the code costs.",
    ),
    Table(
        "bench_training_idle",
        "Two rollouts + PPO updates on the batched backend, paper settings, idle",
        tuple(f"results/bench/training_idle_n_envs_64{s}.json" for s in ("", "_shield_true", "_batch_size_256")),
        _bench_training,
        "python benchmarks/bench_training.py --rollouts 2 --set n_envs=64 [--set shield=true | --set batch_size=256]",
    ),
    Table(
        "maskable",
        "PPO (the shield replaces) and MaskablePPO (the shield masks), 4,096 steps each, with and without the "
        "shield at test",
        tuple(
            f"results/maskable/{name}.json"
            for name in ("ppo_4k_shield", "maskable_ppo_4k_shield", "ppo_4k_noshield", "maskable_ppo_4k_noshield")
        ),
        _table_two,
        "the commands above (docs/training.md, MaskablePPO); without the shield at test: the same evaluate "
        "commands without --shield, --json results/maskable/ppo_4k_noshield.json and maskable_ppo_4k_noshield.json",
    ),
    Table(
        "experiment_small",
        "The small experiment, Table II and the paired table per level (highway-env, 10 test episodes)",
        tuple(
            f"results/experiment_small/{level}/{name}.md"
            for level in ("default", "hard")
            for name in ("table2_highway-env", "paired_highway-env")
        ),
        _tracked_markdown,
        "highway-lc experiment --spec configs/experiments/small.yaml --out results/experiment_small",
        "In order: default level's Table II and paired table, then the hard level's.",
    ),
    Table(
        "first_sweeps",
        "The rules tuned for the first shipped model (50 episodes, seeds 30,000,000..049)",
        ("results/sweeps/gap.txt", "results/sweeps/ttc.txt"),
        _tracked_output,
        "highway-lc sweep-baseline gap --thresholds 5 10 15 20 30 --episodes 50 --seed 30000000 "
        "--json results/sweeps/gap.json\n"
        "highway-lc sweep-baseline ttc --thresholds 2 3 4 --episodes 50 --seed 30000000 --json results/sweeps/ttc.json",
    ),
    Table(
        "first_model_before_fixes",
        "The first shipped model's Table II before the low-speed and traffic fixes",
        ("results/history_before_issue18/table2/table2.md",),
        _tracked_markdown,
        "superseded code: git show 111699e:results/history_before_issue18/table2/table2.md",
    ),
    Table(
        "first_model_shield_ablation",
        "The first shipped model and the ablation trained without the shield, 100 episodes",
        tuple(
            f"results/eval/{name}.json"
            for name in (
                "safe_ppo_noshield_at_test_100",
                "ppo_trained_noshield_100",
                "ppo_trained_noshield_shield_at_test_100",
            )
        ),
        _table_two,
        "highway-lc evaluate --policy results/history_30k/safe_ppo_30k.zip --episodes 100 --seed 20000000 "
        "--json results/eval/safe_ppo_noshield_at_test_100.json\n"
        "highway-lc evaluate --policy results/ablation/ppo_noshield.zip --episodes 100 --seed 20000000 "
        "--json results/eval/ppo_trained_noshield_100.json\n"
        "highway-lc evaluate --policy results/ablation/ppo_noshield.zip --shield --episodes 100 --seed 20000000 "
        "--json results/eval/ppo_trained_noshield_shield_at_test_100.json",
    ),
    Table(
        "references_300",
        "Reference policies on the 300 test seeds 20,000,000..299 (highway-env)",
        tuple(f"results/eval/{name}_300.json" for name in ("keep", "change", "change_shield")),
        _table_two,
        "highway-lc evaluate --policy keep --episodes 300 --seed 20000000 --json results/eval/keep_300.json\n"
        "highway-lc evaluate --policy change --episodes 300 --seed 20000000 --json results/eval/change_300.json\n"
        "highway-lc evaluate --policy change --shield --episodes 300 --seed 20000000 "
        "--json results/eval/change_shield_300.json",
    ),
    Table(
        "issue17_sweep",
        "The training-settings sweep (training seed 0, 2 M steps; 200 validation seeds, batched)",
        ("results/issue17/sweep/sweep.md",),
        _tracked_markdown,
        "bash scripts/issue17_sweep.sh",
    ),
    Table(
        "issue17_default_stage1",
        "Stage 1 of the default level: the chosen model (training seed 4) and the tuned rules, 1,000 test seeds",
        ("results/issue17/default/table2_batched.md",),
        _tracked_markdown,
        "highway-lc experiment --spec configs/experiments/paper_batched.yaml --out results/issue17",
    ),
    Table(
        "bench_speed",
        "The batched backend's speed figures side by side (benchmarks/bench_speed.py, idle machine)",
        ("results/bench/speed_idle_session16.json",),
        _speed,
        "python benchmarks/bench_speed.py --repeats 3 --train-timesteps 131072 "
        "--json results/bench/speed_idle_session16.json",
    ),
    Table(
        "stress_batched",
        "The stress suite on the batched backend: the shipped policy with and without the shield, and the tuned rules",
        ("results/stress/batched/results.json",),
        _stress,
        "highway-lc stress --backend batched --episodes 100 --out results/stress/batched",
    ),
    Table(
        "stress_worst_case",
        "The shipped policy behind the model and the worst-case shield (highway-env backend)",
        ("results/stress/worst_case/results.json",),
        _stress,
        "highway-lc stress --policies pretrained+shield pretrained+worst-case --axes reaction_latency brake_checks "
        "--levels 0 2 --episodes 68 --out results/stress/worst_case",
    ),
    Table(
        "stress_robust",
        "The robust model (domain-randomised training) and the shipped one, both without a shield (batched)",
        ("results/stress/robust/results.json",),
        _stress,
        "highway-lc stress --backend batched --policies results/stress/robust/safe_ppo_robust.zip pretrained "
        "--axes reaction_latency brake_checks idm_spread --levels 0 1 2 --episodes 300 --out results/stress/robust",
    ),
    Table(
        "stress_worst_case_batched",
        "The shipped policy behind the model and the worst-case shield, 300 seeds a cell (batched backend)",
        ("results/stress/worst_case_batched/results.json",),
        _stress,
        "highway-lc stress --backend batched --policies pretrained+shield pretrained+worst-case --axes "
        "reaction_latency brake_checks --levels 0 2 --episodes 300 --out results/stress/worst_case_batched",
    ),
    Table(
        "stress_worst_case_trained",
        "The policy trained behind the worst-case shield, behind it (batched backend)",
        ("results/stress/worst_case_trained/results.json",),
        _stress,
        "highway-lc stress --backend batched --policies results/stress/worst_case_trained/safe_ppo_worst_case.zip"
        "+worst-case results/stress/worst_case_trained/safe_ppo_worst_case_rp0.zip+worst-case --axes reaction_latency "
        "brake_checks --levels 0 2 --episodes 100 --out results/stress/worst_case_trained",
    ),
    Table(
        "stress_worst_case_rules",
        "The rules behind the worst-case shield, 300 seeds a cell (batched backend)",
        ("results/stress/worst_case_rules/results.json",),
        _stress,
        "highway-lc stress --backend batched --policies change+worst-case gap:5+worst-case ttc:2+worst-case --axes "
        "reaction_latency brake_checks --levels 0 2 --episodes 300 --out results/stress/worst_case_rules",
    ),
    Table(
        "stress_worst_case_bounds",
        "The shipped policy behind the worst-case shield with its bounds loosened, 300 seeds a cell (batched backend)",
        ("results/stress/worst_case_bounds/bounds.md",),
        _tracked_markdown,
        "python -m highway_lc.experiments.stress.bounds --episodes 300 --out results/stress/worst_case_bounds",
    ),
    Table(
        "worst_case_training",
        "The shipped networks trained on behind the worst-case shield (configs/ppo_worst_case_shield.yaml)",
        ("results/stress/worst_case_trained/training_metrics.json",),
        _training_run,
        "highway-lc train --config configs/ppo_worst_case_shield.yaml --out runs/worst_case_shield  "
        "# interrupted at 487,424 timesteps; its metrics.json",
    ),
    Table(
        "worst_case_training_rp0",
        "The same behind the worst-case shield with R_p = 0, 500k timesteps",
        ("results/stress/worst_case_trained/training_metrics_rp0.json",),
        _training_run,
        "highway-lc train --config configs/ppo_worst_case_shield.yaml --set shield_penalty=0 --timesteps 500000 "
        "--out runs/worst_case_rp0  # its metrics.json",
    ),
    Table(
        "worst_case_refusals",
        "Which worst-case check refuses the shipped policy's changes (nominal traffic, highway-env)",
        ("results/stress/worst_case/refusals.md",),
        _tracked_markdown,
        "python -m highway_lc.experiments.stress.refusals --episodes 10 > results/stress/worst_case/refusals.md",
    ),
    Table(
        "ladder",
        "The difficulty ladder (300 tuning seeds per level, batched)",
        ("results/levels/ladder.md",),
        _tracked_markdown,
        "bash scripts/levels.sh 300",
    ),
    Table(
        "first_model",
        "The first shipped model (30k steps), 500 episodes",
        ("results/table2/results.json",),
        _compare_results,
        "highway-lc compare --policies results/history_30k/safe_ppo_30k.zip+shield ttc:2 gap:5 --episodes 500 --seed "
        "20000000 --out table2",
    ),
)


def render(table: Table) -> str:
    """The Markdown of ``table``: a short heading line, the table, the command that reproduces it."""
    paths = [ROOT / p for p in table.inputs]
    body = table.render(paths)
    sources = ", ".join(f"`{p}`" for p in table.inputs)
    note = f"{table.note} " if table.note else ""
    return f"{body}\n\n{note}From {sources}. Reproduce:\n\n```text\n{table.command}\n```\n"


def readme_block(text: str) -> tuple[int, int]:
    """Start and end offsets of the headline table between the README's markers."""
    start, end = "<!-- table:headline -->\n", "<!-- /table:headline -->"
    i, j = text.find(start), text.find(end)
    if i < 0 or j < i:
        raise SystemExit(f"{README} has no {start.strip()} ... {end} markers")
    return i + len(start), j


def headline_for_readme() -> str:
    """The README's headline: Table II alone (its command is in the docs' results page)."""
    table = TABLES[0]
    return table.render([ROOT / p for p in table.inputs]) + "\n"


def _cell(value: object) -> str:
    return json.dumps(value).replace("|", "\\|")  # the YAML/JSON spelling: null, true, [0.3, 0.5]


def config_table(keys: dict) -> str:
    """The config table of a schema (:class:`highway_lc.config.Key` rows): key, default, unit, range, meaning."""
    lines = ["| key | default | unit | range | meaning |", "|---|---|---|---|---|"]
    for name, key in keys.items():
        meaning = key.doc.replace("|", "\\|")
        lines.append(f"| `{name}` | `{_cell(key.default)}` | {key.unit} | {key.range_text()} | {meaning} |")
    return "\n".join(lines) + "\n"


def config_tables() -> dict[str, str]:
    """``{file name: Markdown}`` of the code's own data: the env's schema (scenario keys, highway-env's keys,
    each backend's own) and the stress suite's axes and levels (its ladders)."""
    from highway_lc import config
    from highway_lc.envs.backend_config import backend_keys
    from highway_lc.experiments.stress.ladders import ladder_table_markdown

    tables = {
        "config_scenario": config.SCENARIO_KEYS,
        "config_stress": config.STRESS_KEYS,
        "config_highway_env": config.HIGHWAY_ENV_KEYS,
    }
    for backend in ("sumo", "batched"):
        tables[f"config_{backend}"] = backend_keys(backend)
    generated = {
        name: config_table(keys) if keys else "This backend adds no key of its own.\n" for name, keys in tables.items()
    }
    return {**generated, "stress_ladders": ladder_table_markdown() + "\n"}


def write_tables(out: Path = OUT) -> list[Path]:
    """Write every table (results and config schema) to ``out/NAME.md``; return the files."""
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, text in config_tables().items():
        path = out / f"{name}.md"
        path.write_text(text)
        files.append(path)
    for table in TABLES:
        path = out / f"{table.name}.md"
        path.write_text(render(table))
        files.append(path)
    return files


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check the README's table; exit 1 if it differs")
    args = parser.parse_args(argv)
    text = README.read_text()
    i, j = readme_block(text)
    wanted = headline_for_readme()
    if args.check:
        if text[i:j] != wanted:
            print(
                "README.md's headline table differs from the tracked results: run scripts/make_tables.py",
                file=sys.stderr,
            )
            return 1
        return 0
    for path in write_tables():
        print(f"wrote {path.relative_to(ROOT)}")
    if text[i:j] != wanted:
        README.write_text(text[:i] + wanted + text[j:])
        print("updated README.md's headline table")
    return 0


if __name__ == "__main__":
    sys.exit(main())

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
    "masked-change+shield": "masked-change + shield",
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
    head = f"{episodes:,} episodes, test seeds {seed:,}..{seed + episodes - 1:,}, {data.get('backend', 'highway-env')} backend; 95% Wilson intervals."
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
        "highway-lc evaluate --policy pretrained --shield --backend sumo --episodes 300 --seed 20000000 --json sumo/safe_ppo_shield.json\n"
        "highway-lc sim-to-sim --sumo sumo/*.json --batched batched/*.json --out sim_to_sim_sumo",
        "The policy was trained on the batched backend only; SUMO's traffic is another simulator.",
    ),
    Table(
        "across_seeds",
        "Every training seed's final model on 1,000 test episodes (batched)",
        (f"{SHIPPED}/across_seeds.json",),
        _across_seeds,
        "highway-lc experiment --spec configs/experiments/default_curriculum.yaml --out results/default_curriculum --train-jobs 2",
        "IQM: interquartile mean over the runs; intervals: rliable's stratified bootstrap.",
    ),
    Table(
        "bench_batched",
        "Simulation speed: the batched backend against highway-env (2 cores, idle)",
        ("results/bench/batched_idle_session8.json",),
        _bench_batched,
        "python benchmarks/bench_batched.py --densities 25 --num-envs 1 64 256 --steps 20 --seeds 3 --shield both --json bench.json",
        "Machine: the project's 2-core machine without a GPU, every other job stopped; Numba's threads over both "
        "cores (workqueue layer), one torch thread.",
    ),
    Table(
        "first_model",
        "The first shipped model (30k steps), 500 episodes",
        ("results/table2/results.json",),
        _compare_results,
        "highway-lc compare --policies results/history_30k/safe_ppo_30k.zip+shield ttc:2 gap:5 --episodes 500 --seed 20000000 --out table2",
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
    """``{file name: Markdown}`` of the env's schema: scenario keys, highway-env's keys, each backend's own."""
    from highway_lc import config
    from highway_lc.envs.backend_config import backend_keys

    tables = {
        "config_scenario": config.SCENARIO_KEYS,
        "config_stress": config.STRESS_KEYS,
        "config_highway_env": config.HIGHWAY_ENV_KEYS,
    }
    for backend in ("sumo", "batched"):
        tables[f"config_{backend}"] = backend_keys(backend)
    return {
        name: config_table(keys) if keys else "This backend adds no key of its own.\n" for name, keys in tables.items()
    }


def write_tables(out: Path = OUT) -> list[Path]:
    """Write every table (results and config schema) to ``out/NAME.md``; return the files."""
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, text in config_tables().items():
        path = out / f"{name}.md"
        path.write_text(text)
        files.append(path)
    from highway_lc.experiments.stress.ladders import ladder_table_markdown

    path = out / "stress_ladders.md"  # the stress suite's axes and levels, from the ladders' data
    path.write_text(ladder_table_markdown() + "\n")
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

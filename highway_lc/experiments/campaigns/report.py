"""An experiment's reports: each level's Table II, paired differences, actions, across-seeds table and
learning curves, and the head of the summary."""

from __future__ import annotations

from pathlib import Path

from highway_lc.experiments.campaigns.spec import PRETRAINED, RULES, Spec


def level_report(
    spec: Spec,
    level: str,
    directory: Path,
    run_dirs: dict[str, dict[int, Path]],
    runs: dict,
    chosen: dict,
    thresholds: dict,
    files: dict,
) -> str:
    """A level's tables and curves, written into ``directory`` (``OUT/LEVEL``); returns its Markdown section.

    :param spec: the experiment
    :param level: the level's name
    :param directory: the level's output directory
    :param run_dirs: ``{group: {seed: run directory}}`` of the level
    :param runs: the validation and test metrics (``Experiment.evaluate_runs``)
    :param chosen: the shipped model's choice (``Experiment.choose``)
    :param thresholds: the tuned rules' thresholds
    :param files: ``{backend: {stem: evaluation JSON}}`` of the reference evaluations
    """
    from highway_lc.experiments.analysis import across_seeds, paired
    from highway_lc.experiments.analysis.reports import action_markdown
    from highway_lc.experiments.comparisons import comparison
    from highway_lc.outputs import json_text, write_outputs

    section = [f"## Level {level} (`{spec.levels[level]}`)", ""]
    section += [
        f"Tuned rules (sweep on {spec.tuning['episodes']} {spec.tuning['backend']} episodes, "
        f"seeds {spec.tuning['seed']}+): "
        + ", ".join(f"{rule} {t:g}" for rule, t in thresholds.items())
        + f". Shipped model: group {chosen['group']}, training seed {chosen['seed']} (best validation score of "
        + ", ".join(
            f"seed {s}: {100 * v['success_rate']:.1f}% / {100 * v['collision_rate']:.1f}% / {v['average_return']:.2f}"
            for s, v in chosen["validation"].items()
        )
        + "; success / collisions / return).",
        "",
    ]
    outputs: dict[Path, str] = {}
    summary: dict = {"thresholds": thresholds, "chosen": chosen, "table2": {}, "paired": {}}
    for backend, stems in files.items():
        results, _, episodes, seed, _ = comparison.saved_evaluations([str(p) for p in stems.values()])
        markdown, table_files = comparison.table_two(results, directory, episodes, seed, backend)
        for path, text in table_files.items():
            outputs[path.with_name(f"{path.stem}_{backend}{path.suffix}")] = text
        rows = []
        for stem in ("safe_ppo_shield", "safe_ppo"):
            policy, others = paired.read_paired_inputs(stems[stem], [stems[rule] for rule in RULES])
            rows += paired.paired_rows(policy, others, spec.bootstrap_reps)
        paired_md = paired.paired_markdown(rows)
        outputs[directory / f"paired_{backend}.md"] = paired_md + "\n"
        outputs[directory / f"paired_{backend}.json"] = json_text({"rows": rows})
        summary["table2"][backend], summary["paired"][backend] = results, rows
        section += [
            f"### Table II on {backend} ({episodes} episodes, seeds {seed}..{seed + episodes - 1})",
            "",
            markdown,
            "",
            "Paired by seed (policy minus the tuned rule):",
            "",
            paired_md,
            "",
            f"Actions and aborts (`actions_{backend}.md`: {comparison.ACTIONS_NOTE})",
            "",
            action_markdown(results),
            "",
        ]
    tests = {group: [runs["test"][group][s] for s in sorted(runs["test"][group])] for group in runs["test"]}
    names = {group: [f"seed {s}" for s in sorted(runs["test"][group])] for group in runs["test"]}
    aggregates = across_seeds.aggregate_final_scores(tests, spec.bootstrap_reps)
    seeds_md = across_seeds.aggregate_markdown(aggregates, names)
    outputs[directory / "across_seeds.md"] = seeds_md + "\n"
    outputs[directory / "across_seeds.json"] = json_text(aggregates)
    summary["across_seeds"] = aggregates
    metrics = {
        group: [across_seeds.read_run_metrics(d) for _, d in sorted(dirs.items())] for group, dirs in run_dirs.items()
    }
    curves = across_seeds.learning_curves(metrics)
    outputs[directory / "curves" / "curves.json"] = json_text(curves)
    (directory / "curves").mkdir(exist_ok=True)
    write_outputs(outputs, summary)
    across_seeds.plot_curves(curves, directory / "curves")
    test = spec.test
    section += [
        (
            f"### Across training seeds: every final model on {test.episodes} test episodes ({test.backend}, seeds "
            f"{test.seed}+)"
        ),
        "",
        seeds_md,
        "",
        (
            f"Learning curves (mean, shaded min..max over the runs): `{level}/curves/rewards.png`, "
            f"`{level}/curves/training.png`."
        ),
        "",
    ]
    (directory / "summary.json").write_text(json_text(summary))
    return "\n".join(section)


def summary_head(spec: Spec) -> list[str]:
    """The head of ``OUT/summary.md``: the training budget, the groups and the validation, in words."""
    return [
        "# Experiment summary",
        "",
        f"Training: {spec.timesteps:,} timesteps per run on {spec.train_backend} (`{spec.train_config}`, "
        f"shield penalty R_p = {spec.shield_penalty:g}"
        + (f", {' '.join(spec.train_set)}" if spec.train_set else "")
        + "); groups "
        + ", ".join(f"{g} ({_group_text(v)})" for g, v in spec.groups.items())
        + f". Validation: {spec.validation.episodes} episodes on {spec.validation.backend} (seeds "
        + f"{spec.validation.seed}+).",
        "",
    ]


def _group_text(group: dict) -> str:
    """A group in words, for the summary: shield, seeds and what makes it a curriculum stage."""
    parts = [f"shield {'on' if group['shield'] else 'off'}", f"seeds {group['seeds']}"]
    if group.get("init_from") == PRETRAINED:
        parts.append("each seed started from the shipped model (pretrained)")
    elif "init_from" in group:
        parts.append(f"each seed started from group {group['init_from']}'s model of that seed")
    if "shield_penalty" in group:
        parts.append(f"R_p = {group['shield_penalty']:g}")
    if group.get("train_set"):
        parts.append(" ".join(group["train_set"]))
    return ", ".join(parts)

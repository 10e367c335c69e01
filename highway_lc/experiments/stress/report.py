"""The stress suite's report: ``results.json``, ``stress.md`` (a table per axis: level x policy, success and
ego-at-fault collision rates with 95% Wilson intervals) and ``stress.png`` (a panel per axis: both rates
against severity, a line per policy, the intervals as bands)."""

from __future__ import annotations

import io
from pathlib import Path

from highway_lc.experiments.stress.ladders import AXES

#: The files ``stress`` writes in its output folder (the cells' files are under ``cells/``).
STRESS_FILES = ("results.json", "stress.md", "stress.png")


def _percent(rate: dict) -> str:
    low, high = rate["ci95"]
    return f"{100 * rate['rate']:.1f} [{100 * low:.1f}, {100 * high:.1f}]"


def _value(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def stress_markdown(results: dict, episodes: int, seed: int, backend: str, interrupted: bool = False) -> str:
    """The tables of ``stress.md``.

    :param results: :meth:`~highway_lc.experiments.stress.runner.StressRun.run`'s results
    """
    lines = [
        "# Stress suite",
        "",
        f"{episodes} episodes per cell, seeds {seed:,} to {seed + episodes - 1:,} (the same at every level and for "
        f"every policy), backend {backend}. Success and ego-at-fault collision rates in %, with 95% Wilson "
        "intervals. At fault: by the collision responsibility rule (docs: shield); an episode recorded without "
        "its verdict counts a collision as the ego's."
        + (
            " The batched backend has no responsibility rule: every collision counts (an upper bound)."
            if backend == "batched"
            else ""
        ),
    ]
    if interrupted:
        lines += ["", "**Interrupted**: the cells below finished; the same command runs the others."]
    for name, rows in results.items():
        axis = AXES[name]
        labels = list(dict.fromkeys(label for row in rows for label in row["policies"]))
        unit = f" [{axis.unit}]" if axis.unit != "-" else ""
        lines += ["", f"## {name}", "", f"{axis.description} (`{axis.parameter}`).", ""]
        header = [f"level: {axis.parameter}{unit}"] + [f"{label} success" for label in labels]
        header += [f"{label} at fault" for label in labels]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for row in rows:
            cells = [f"{row['level']}: {_value(row['value'])}"]
            for key in ("success", "ego_at_fault"):
                cells += [
                    _percent(row["policies"][label][key]) if label in row["policies"] else "-" for label in labels
                ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def stress_plot(results: dict) -> bytes:
    """``stress.png``: a panel per axis, success (solid) and ego-at-fault rate (dashed) against severity."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    columns = min(len(names), 3) or 1
    rows_count = (len(names) + columns - 1) // columns or 1
    figure, panels = plt.subplots(rows_count, columns, figsize=(4.2 * columns, 3.2 * rows_count), squeeze=False)
    for panel in panels.flat[len(names) :]:
        panel.set_visible(False)
    for panel, name in zip(panels.flat[: len(names)], names, strict=True):
        axis, rows = AXES[name], results[name]
        numeric = all(isinstance(v, (int, float)) for v in axis.values)
        labels = list(dict.fromkeys(label for row in rows for label in row["policies"]))
        for k, label in enumerate(labels):
            color = f"C{k}"
            done = [row for row in rows if label in row["policies"]]
            xs = [row["value"] if numeric else row["level"] for row in done]
            for key, style, what in (("success", "-", "success"), ("ego_at_fault", "--", "at fault")):
                rates = [row["policies"][label][key] for row in done]
                panel.plot(xs, [r["rate"] for r in rates], style, marker="o", color=color, label=f"{label} {what}")
                panel.fill_between(
                    xs, [r["ci95"][0] for r in rates], [r["ci95"][1] for r in rates], color=color, alpha=0.15
                )
        if not numeric:
            panel.set_xticks(range(len(axis.values)), [str(v) for v in axis.values])
        unit = f" [{axis.unit}]" if axis.unit != "-" else ""
        panel.set(title=name, xlabel=f"{axis.parameter}{unit}", ylabel="rate", ylim=(-0.02, 1.02))
        panel.grid(alpha=0.3)
    handles, legend_labels = panels.flat[0].get_legend_handles_labels()
    if handles:
        # Two columns: a policy's success and at-fault entries side by side (long labels overflow four).
        figure.legend(handles, legend_labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=2, fontsize="small")
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100, bbox_inches="tight")  # "tight": the image holds the legend too
    plt.close(figure)
    return buffer.getvalue()


def report_files(out: Path, data: dict, interrupted: bool = False) -> dict[Path, str | bytes]:
    """The report's files: results.json's text, stress.md's, stress.png's bytes.

    :param data: ``{"config", "backend", "seed", "episodes", "results"}``
    """
    from highway_lc.outputs import json_text

    markdown = stress_markdown(data["results"], data["episodes"], data["seed"], data["backend"], interrupted)
    return {
        out / "results.json": json_text({**data, "interrupted": interrupted}),
        out / "stress.md": markdown,
        out / "stress.png": stress_plot(data["results"]),
    }

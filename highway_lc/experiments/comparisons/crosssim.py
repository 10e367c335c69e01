"""Cross-simulator comparison: the same policies on the same seeds, on two backends (highway-env, SUMO, batched).

Every backend starts episode ``seed`` from the same scene (:mod:`highway_lc.backends.sumo.env`,
:mod:`highway_lc.backends.batched.batch`), so two evaluations are *paired* by seed: the sim-to-sim gap of a
rate is estimated on the seeds both runs share, with Newcombe's interval for a difference of paired
proportions and the exact McNemar test on the seeds whose outcome differs between the backends.

>>> from highway_lc.experiments.analysis.paired_outcomes import PairedOutcomes
>>> paired = PairedOutcomes(both=90, only_first=4, only_second=1, neither=5)
>>> round(paired.difference, 2), round(paired.mcnemar_p, 3)
(-0.03, 0.375)
"""

from __future__ import annotations

from pathlib import Path

from highway_lc.experiments.analysis.paired_outcomes import pair_outcomes
from highway_lc.experiments.analysis.reports import read_results

#: Backends of a cross-simulator comparison, in table order (the gap is the later one minus the earlier one).
BACKENDS = ("highway-env", "sumo", "batched")
#: How the tables name them.
BACKEND_NAMES = {"highway-env": "highway-env", "sumo": "SUMO", "batched": "batched"}


def backend_key(backend: str) -> str:
    """The backend as part of a JSON key: ``only_highway_env``, ``only_sumo``, ``only_batched``."""
    return backend.replace("-", "_")


def merge_results(paths: list[str | Path], backend: str | None = None) -> tuple[dict, dict[str, dict]]:
    """Read result files of one backend and merge their policies.

    :param paths: ``compare`` / ``evaluate --json`` files
    :param backend: the backend they must all be from (None: the first file's; :func:`results_backend` says which)
    :raises ValueError: a file from another backend, scenario configs that differ, a policy in two files
    """
    config, merged = None, {}
    for path in paths:
        file_backend, file_config, results = read_results(path)
        backend = backend or file_backend
        if file_backend != backend:
            raise ValueError(f"{path} is a {file_backend} run, expected {backend}")
        if config is not None and file_config != config:
            raise ValueError(f"{path} was run with another scenario config than {paths[0]}")
        config = file_config
        for label, metrics in results.items():
            if label in merged:
                raise ValueError(f"policy {label} is in two {backend} files")
            merged[label] = metrics
    return config or {}, merged


def results_backend(paths: list[str | Path]) -> str:
    """The backend of the first result file (:func:`merge_results` checks that the others agree)."""
    return read_results(paths[0])[0]


def check_same_scenario(first_config: dict, second_config: dict, backend_only_keys) -> None:
    """Both runs must simulate the same scenario: equal configs apart from one backend's own keys (SUMO's).

    :raises ValueError: naming the keys that differ
    """
    keys = (set(first_config) | set(second_config)) - set(backend_only_keys)
    differ = sorted(k for k in keys if first_config.get(k) != second_config.get(k))
    if differ:
        raise ValueError(f"the two backends ran different scenarios: config keys {', '.join(differ)} differ")


def _matched(first: list[dict], second: list[dict]) -> tuple[list[dict], list[dict]]:
    seeds = {e["seed"] for e in first} & {e["seed"] for e in second}
    return [e for e in first if e["seed"] in seeds], [e for e in second if e["seed"] in seeds]


def _mean(values) -> float:
    values = list(values)
    return sum(values) / len(values) if values else float("nan")


def sim_to_sim_rows(
    first_runs: dict[str, dict], second_runs: dict[str, dict], backends: tuple[str, str] = ("highway-env", "sumo")
) -> list[dict]:
    """One row per policy in both runs, on the seeds both evaluated (the second backend minus the first for gaps).

    :param first_runs: ``{label: metrics}`` of the first backend's run(s)
    :param second_runs: ``{label: metrics}`` of the second backend's run(s)
    :param backends: the two backends (keys of the rows, e.g. ``row["success"]["sumo"]``, ``"only_sumo"``)
    """
    rows = []
    for label in first_runs:
        if label not in second_runs:
            continue
        first, second = _matched(first_runs[label]["per_episode"], second_runs[label]["per_episode"])
        if not first:
            continue
        row: dict = {"policy": label, "episodes": len(first), "backends": list(backends)}
        for key in ("success", "collision"):
            paired = pair_outcomes(first, second, key)
            low, high = paired.difference_interval()
            row[key] = {
                backends[0]: paired.rates[0],
                backends[1]: paired.rates[1],
                "gap": paired.difference,
                "gap_ci95": (low, high),
                f"only_{backend_key(backends[0])}": paired.only_first,
                f"only_{backend_key(backends[1])}": paired.only_second,
                "mcnemar_p": paired.mcnemar_p,
            }
        for backend, episodes in zip(backends, (first, second), strict=True):
            decisions = sum(e["decisions"] for e in episodes)
            row[backend] = {
                "average_return": _mean(e["episode_return"] for e in episodes),
                "mean_episode_time": _mean(e["episode_time"] for e in episodes),
                "intervention_rate": sum(e["interventions"] for e in episodes) / decisions if decisions else 0.0,
                "episodes_with_abort": sum(e.get("aborts", 0) > 0 for e in episodes),
            }
        rows.append(row)
    return rows


def _pp(x: float) -> str:
    return f"{100 * x:+.1f}"


def sim_to_sim_markdown(rows: list[dict]) -> str:
    """Two Markdown tables of :func:`sim_to_sim_rows`: the rates with their gaps, then the behaviour."""
    first, second = rows[0]["backends"] if rows else ("highway-env", "sumo")
    a, b = BACKEND_NAMES.get(first, first), BACKEND_NAMES.get(second, second)
    rates = [
        (
            f"| policy | episodes | success % {a} | success % {b} | success gap (pp) [95% CI] | collision % {a} | "
            f"collision % {b} | collision gap (pp) [95% CI] |"
        ),
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    behaviour = [
        (
            f"| policy | seeds: success only on {a} / only on {b} (McNemar p) "
            f"| seeds: collision only on {a} / only on {b} (McNemar p) "
            f"| mean episode time (s) {a} / {b} | average return {a} / {b} "
            f"| shield interventions (% of decisions) {a} / {b} | episodes with an abort {a} / {b} |"
        ),
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    only_first, only_second = f"only_{backend_key(first)}", f"only_{backend_key(second)}"
    for row in rows:
        s, c = row["success"], row["collision"]
        rates.append(
            f"| {row['policy']} | {row['episodes']} | {100 * s[first]:.1f} | {100 * s[second]:.1f} "
            f"| {_pp(s['gap'])} [{_pp(s['gap_ci95'][0])}, {_pp(s['gap_ci95'][1])}] "
            f"| {100 * c[first]:.1f} | {100 * c[second]:.1f} | {_pp(c['gap'])} [{_pp(c['gap_ci95'][0])}, "
            f"{_pp(c['gap_ci95'][1])}] |"
        )
        h, m = row[first], row[second]
        behaviour.append(
            f"| {row['policy']} | {s[only_first]} / {s[only_second]} ({s['mcnemar_p']:.2g}) "
            f"| {c[only_first]} / {c[only_second]} ({c['mcnemar_p']:.2g}) "
            f"| {h['mean_episode_time']:.1f} / {m['mean_episode_time']:.1f} | {h['average_return']:.2f} / "
            f"{m['average_return']:.2f} "
            f"| {100 * h['intervention_rate']:.2f} / {100 * m['intervention_rate']:.2f} | {h['episodes_with_abort']} "
            f"/ {m['episodes_with_abort']} |"
        )
    return "\n".join(rates) + "\n\n" + "\n".join(behaviour)

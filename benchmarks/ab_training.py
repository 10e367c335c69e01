"""Training's collection and update, this source tree against another one, side by side: alternating processes.

For a change that training's speed should show (the simulation, the shield, the learner) on a shared machine:
each repetition runs :func:`bench_training.measure` (the paper's PPO, one warm-up rollout, then ``--rollouts``
timed rollouts and updates) once in a process importing the baseline's ``highway_lc`` and once in one importing
this tree's, in alternating order, so background load falls on both alike. Prints the medians of each and the
median of the per-repetition ratios of env steps/s::

    git archive main highway_lc configs | tar -x -C /tmp/base  # the baseline's package (its configs link)
    python benchmarks/ab_training.py --baseline /tmp/base --repeats 3 --set n_envs=64 --set shield=true

Both runs start from the same seed and settings; ``same_rollouts`` says whether the two trees' timed rollouts
collected the same episodes (a change that should not change what is simulated).
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from batched_runs import tree_child, write_json

#: A new process's run: ``bench_training.measure`` with the ``highway_lc`` its ``PYTHONPATH`` gives.
CHILD = (
    "import json, sys; sys.path.insert(0, {here!r}); import highway_lc; from bench_training import measure; "
    "r = measure({overrides!r}, {rollouts}, episodes=True); r['package'] = highway_lc.__file__; print(json.dumps(r))"
)
#: The figures the table shows, medians over the repetitions.
FIGURES = ("steps_per_s", "collect_s", "update_s", "collect_steps_per_s")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", required=True, help="a directory holding the baseline's highway_lc package")
    parser.add_argument("--rollouts", type=int, default=2, help="timed rollouts per run after the warm-up")
    parser.add_argument("--repeats", type=int, default=3, help="pairs of runs")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="training config override")
    parser.add_argument("--json", default=None, help="also write the runs to this JSON file")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.rollouts < 1:
        parser.error("--repeats and --rollouts must be >= 1")
    if not (Path(args.baseline) / "highway_lc" / "__init__.py").is_file():
        parser.error(f"--baseline {args.baseline} holds no highway_lc package")
    here = Path(__file__).resolve().parent
    code = CHILD.format(here=str(here), overrides=args.set, rollouts=args.rollouts)
    pair = [("baseline", Path(args.baseline)), ("this tree", here.parent)]
    runs: dict[str, list[dict]] = {name: [] for name, _ in pair}
    for r in range(args.repeats):
        for name, tree in pair if r % 2 == 0 else pair[::-1]:  # alternate who goes first
            runs[name].append(tree_child(tree, ["-c", code]))
    (first, a), (second, b) = runs.items()
    ratios = [y["steps_per_s"] / x["steps_per_s"] for x, y in zip(a, b, strict=True)]
    same = len({json.dumps(run.pop("episodes")) for rs in runs.values() for run in rs}) == 1
    print(f"{args.rollouts} rollouts x {args.repeats} pairs, overrides {' '.join(args.set) or 'none'}")
    print("| tree | env steps/s | collect s | update s | collect steps/s |")
    print("|---|---:|---:|---:|---:|")
    for name, rs in runs.items():
        medians = [statistics.median(run[k] for run in rs) for k in FIGURES]
        print(f"| {name} | {medians[0]:,.0f} | {medians[1]:.2f} | {medians[2]:.2f} | {medians[3]:,.0f} |")
    print(
        f"speedup ({second}'s env steps/s / {first}'s, median of {len(ratios)} pairs): {statistics.median(ratios):.3f} "
        f"(range {min(ratios):.3f}-{max(ratios):.3f})"
    )
    print("timed rollouts: " + ("the same episodes in every run" if same else "DIFFERENT episodes"))
    return write_json({"args": vars(args), "runs": runs, "ratios": ratios, "same_rollouts": same}, args.json)


if __name__ == "__main__":
    main()

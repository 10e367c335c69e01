"""Why the worst-case shield refuses lane changes: over episodes of a policy behind it, at every decision the
policy proposes to start a change and the shield refuses it, which check of
:data:`~highway_lc.policies.worst_case.CHECKS` is the binding (smallest, negative) one.

``python -m highway_lc.experiments.stress.refusals --episodes 5`` prints the counts as a Markdown table
(``results/stress/worst_case/refusals.md`` is its output for the shipped policy).
"""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Sequence
from typing import Any

from highway_lc.envs.action import split_action
from highway_lc.vehicle.ego import CHANGE, IDLE


def refusals(policy, config: dict, seeds: Sequence[int]) -> tuple[Counter, int, int]:
    """The binding check of every change the policy proposes and the worst-case shield refuses.

    :param policy: an SB3 model or rule with ``predict`` (see :func:`~highway_lc.policies.loading.resolve_policy`)
    :param config: the env's config overrides
    :param seeds: episode seeds (one episode each)
    :return: the refusals by binding check, the changes proposed (from lane keeping), the successes
    """
    from highway_lc.experiments.env_factory import make_env
    from highway_lc.experiments.evaluation.rollouts import act

    counts: Counter = Counter()
    proposed = successes = 0
    env = make_env("highway-env", config, shield="worst-case")
    predictor = env.get_wrapper_attr("predictor")
    try:
        for seed in seeds:
            obs, info = env.reset(seed=int(seed))
            done = False
            while not done:
                base: Any = env.unwrapped  # the scenario (its ``vehicle``, road and config)
                action = act(policy, obs, env)
                if base.vehicle.mode == IDLE and split_action(action)[0] == CHANGE:
                    proposed += 1
                    checks = predictor.check_scores(base)
                    binding = min(checks, key=lambda name: checks[name][action])
                    if checks[binding][action] < 0:
                        counts[binding] += 1
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            successes += bool(info["is_success"])
    finally:
        env.close()
    return counts, proposed, successes


def refusals_markdown(counts: Counter, proposed: int, successes: int, seeds: Sequence[int]) -> str:
    """The counts as a Markdown table, with the episodes' size and outcome."""
    total = sum(counts.values())
    lines = [
        f"{len(seeds)} episodes (seeds {seeds[0]}..{seeds[-1]}), {successes} successes; the policy proposed "
        f"{proposed} changes from lane keeping, the worst-case shield refused {total}, by their binding check:",
        "",
        "| check | refused changes | share |",
        "|---|---:|---:|",
    ]
    for name, count in counts.most_common():
        lines.append(f"| {name} | {count} | {100 * count / max(total, 1):.1f} % |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Print the refusals of a policy behind the worst-case shield (``--policy``, ``--episodes``, ``--seed``)."""
    from highway_lc.policies.loading import resolve_policy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="pretrained", help="as evaluate's --policy (default: the shipped one)")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=25_000_000, help="first seed (default: the stress suite's)")
    args = parser.parse_args(argv)
    seeds = list(range(args.seed, args.seed + args.episodes))
    print(refusals_markdown(*refusals(resolve_policy(args.policy), {}, seeds), seeds), end="")


if __name__ == "__main__":
    main()

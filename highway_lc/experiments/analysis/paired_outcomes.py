"""Paired proportions: a binary outcome (success, or collision) of two runs on the same seeds as a 2 x 2
table, with Newcombe's interval for the difference of the rates and the exact McNemar test on the seeds
whose outcome differs. Two policies on one backend (:mod:`~highway_lc.experiments.analysis.paired`) and one
policy on two backends (:mod:`~highway_lc.experiments.comparisons.crosssim`) are compared with it.

>>> paired = PairedOutcomes(both=90, only_first=4, only_second=1, neither=5)
>>> round(paired.difference, 2), round(paired.mcnemar_p, 3)
(-0.03, 0.375)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from highway_lc.experiments.evaluation.statistics import wilson_interval


@dataclass(frozen=True)
class PairedOutcomes:
    """A binary outcome (success, or collision) on the seeds of two runs: the 2 x 2 table.

    :param both: seeds where it happened in both runs
    :param only_first: seeds where it happened in the first run only
    :param only_second: seeds where it happened in the second run only
    :param neither: seeds where it happened in neither
    """

    both: int
    only_first: int
    only_second: int
    neither: int

    @property
    def n(self) -> int:
        """Matched seeds."""
        return self.both + self.only_first + self.only_second + self.neither

    @property
    def rates(self) -> tuple[float, float]:
        """The outcome's rate in the first and in the second run."""
        return (self.both + self.only_first) / self.n, (self.both + self.only_second) / self.n

    @property
    def difference(self) -> float:
        """Second rate minus first rate."""
        first, second = self.rates
        return second - first

    def difference_interval(self) -> tuple[float, float]:
        """95% interval of :attr:`difference`: Newcombe (1998, paired method 10), from the two Wilson intervals
        and the (continuity-corrected) phi correlation of the outcomes across seeds."""
        a, b, c, d = self.both, self.only_first, self.only_second, self.neither
        p1, p2 = self.rates
        l1, u1 = wilson_interval(a + b, self.n)
        l2, u2 = wilson_interval(a + c, self.n)
        margins = (a + b) * (c + d) * (a + c) * (b + d)
        # Newcombe's continuity-corrected phi: a positive correlation counts only beyond n / 2.
        cross = a * d - b * c
        corrected = cross - self.n / 2 if cross > self.n / 2 else min(cross, 0)
        phi = corrected / math.sqrt(margins) if margins > 0 else 0.0
        diff = p2 - p1
        low = diff - math.sqrt(max((p2 - l2) ** 2 - 2 * phi * (p2 - l2) * (u1 - p1) + (u1 - p1) ** 2, 0.0))
        high = diff + math.sqrt(max((u2 - p2) ** 2 - 2 * phi * (u2 - p2) * (p1 - l1) + (p1 - l1) ** 2, 0.0))
        return max(low, -1.0), min(high, 1.0)

    @property
    def mcnemar_p(self) -> float:
        """Two-sided exact McNemar p-value: are the discordant seeds split evenly between the runs?"""
        discordant = self.only_first + self.only_second
        if discordant == 0:
            return 1.0
        k = min(self.only_first, self.only_second)
        tail = sum(math.comb(discordant, i) for i in range(k + 1)) / 2**discordant
        return min(1.0, 2 * tail)


def pair_outcomes(first: list[dict], second: list[dict], key: str) -> PairedOutcomes:
    """The 2 x 2 table of ``key`` (``"success"`` or ``"collision"``) over the seeds both runs have.

    :param first: per-episode records (``seed`` and ``key``) of the first run
    :param second: those of the second run
    :param key: the outcome
    """
    by_seed = {episode["seed"]: bool(episode[key]) for episode in second}
    counts = {(True, True): 0, (True, False): 0, (False, True): 0, (False, False): 0}
    for episode in first:
        if episode["seed"] in by_seed:
            counts[bool(episode[key]), by_seed[episode["seed"]]] += 1
    return PairedOutcomes(counts[True, True], counts[True, False], counts[False, True], counts[False, False])

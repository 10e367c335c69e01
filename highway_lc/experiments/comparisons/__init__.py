"""Comparisons that run or read evaluations side by side: policies on the same episodes (the paper's Table
II, :mod:`~highway_lc.experiments.comparisons.comparison`), one policy on two simulators
(:mod:`~highway_lc.experiments.comparisons.crosssim`), the difficulty ladder's table
(:mod:`~highway_lc.experiments.comparisons.levels`) and the backends' lateral-motion bound
(:mod:`~highway_lc.experiments.comparisons.lateral_bound`).

The package imports none of its modules.
"""

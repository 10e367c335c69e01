"""Statistics and reports over finished evaluations and training runs: the one-evaluation summary and the
paper's Table II (:mod:`~highway_lc.experiments.analysis.reports`), paired comparisons of two policies on the
same seeds (:mod:`~highway_lc.experiments.analysis.paired_outcomes`: the 2 x 2 tables, Newcombe and McNemar;
:mod:`~highway_lc.experiments.analysis.paired`: returns and the table) and results across training seeds
(:mod:`~highway_lc.experiments.analysis.across_seeds`).

The package imports none of its modules.
"""

"""The stress suite (``highway-lc stress``): policies on severity ladders of perturbations of the traffic and
of the ego (:mod:`~highway_lc.experiments.stress.ladders`), run cell by cell with a resumable episode log each
(:mod:`~highway_lc.experiments.stress.runner`), reported as JSON, Markdown tables and a plot
(:mod:`~highway_lc.experiments.stress.report`).

The package imports none of its modules.
"""

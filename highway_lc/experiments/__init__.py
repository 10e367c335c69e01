"""Experiments on the scenario, a package per job:

- :mod:`~highway_lc.experiments.evaluation`: seeded rollouts of a policy, their episode results and
  statistics, the resumable episode log, threshold sweeps;
- :mod:`~highway_lc.experiments.training`: Safe PPO training (and the algorithms it offers);
- :mod:`~highway_lc.experiments.analysis`: reports of evaluations (Table II), paired comparisons, results
  across training seeds;
- :mod:`~highway_lc.experiments.comparisons`: policies side by side (Table II), simulators side by side,
  the difficulty ladder, the lateral-motion bound of the backends;
- :mod:`~highway_lc.experiments.campaigns`: campaigns of runs across seeds and levels;
- :mod:`~highway_lc.experiments.rendering`: GIFs of episodes.

Two modules serve every job: :mod:`~highway_lc.experiments.env_factory` (the one env factory) and
:mod:`~highway_lc.experiments.seeds` (the disjoint env seed ranges).

The packages import in one direction: evaluation <- training <- analysis <- comparisons, rendering <- campaigns.
This package, and each of its packages, imports none of its modules (import each from where it is defined):
an ``__init__`` that re-exports its children is imported by every one of them, which made import cycles.
"""

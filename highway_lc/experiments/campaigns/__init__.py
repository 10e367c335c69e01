"""The whole multi-seed experiment of issue 17 as one resumable command, ``highway-lc experiment``.

Modules: :mod:`.spec` (the YAML spec, checked), :mod:`.steps` (running one ``highway-lc`` command and
whether its outputs are complete), :mod:`.runner` (:class:`~.runner.Experiment`: the stages of a level),
:mod:`.report` (the tables, curves and summary) and :mod:`.command` (the ``experiment`` subcommand).
The package imports none of them.

A YAML spec (``highway_lc/configs/experiments/``: ``paper.yaml`` for the paper-scale run, ``small.yaml``
for tiny budgets) names the levels (scenario configs), the training groups (with / without the shield, their
seeds), the budget and the evaluations. For each level, in ``OUT/LEVEL/``:

1. ``tuning/``: ``sweep-baseline ttc`` and ``gap`` on the tuning seeds; the best thresholds are the tuned rules;
2. ``runs/GROUP_seedS/``: ``highway-lc train`` per group and seed (skipped when finished, ``--resume``
   when interrupted, ``--overwrite`` when killed before its first checkpoint);
3. ``validation/`` and ``test/``: ``evaluate`` of every final model on the validation seeds and the test seeds
   (a shielded group's models on the test seeds also without the shield at test);
4. ``chosen.json`` and ``safe_ppo.zip``: the shipped group's run with the best validation score
   (success minus collision rate, then return), not the best test score;
5. ``reference/BACKEND/``: the chosen model with and without the shield at test and the tuned rules, on
   the same test seeds of each reference backend;
6. the reports: ``table2_BACKEND.md`` (Table II), ``actions_BACKEND.md`` (the actions taken and the aborts
   started by the policy and by the shield), ``paired_BACKEND.md`` (Safe PPO minus each tuned rule, paired by seed),
   ``across_seeds.md`` (IQM over the runs' test scores) and ``curves/`` (Figs. 5, 6 over seeds);

and ``OUT/summary.md`` with every level's tables. Every step is a ``highway-lc`` command run in a
subprocess, in ``OUT/LEVEL`` (so labels are short relative paths), logged to ``OUT/LEVEL/logs/`` and
appended to ``OUT/commands.sh``; a step whose outputs are complete (the same episodes, env config and, by its
recorded SHA-256, model) is skipped, so
rerunning the command after an interruption continues where it stopped.
"""

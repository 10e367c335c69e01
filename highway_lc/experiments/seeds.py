"""The env seed ranges: every seed has one use, and the ranges are disjoint by construction.

- training, ``[0, EVAL_SEED)``: worker ``i`` of run seed ``s`` resets first with env seed
  ``s * SEED_STRIDE + segment * SEGMENT_STRIDE + i`` (:func:`training_seed`; ``segment``: 0 for a fresh
  run, +1 per resume) and then follows its env's own RNG stream, as gymnasium does; hence ``s`` in
  [0, 999] and ``n_envs`` <= 100;
- periodic evaluation during training, ``[EVAL_SEED, FINAL_EVAL_SEED)``: episode ``k`` uses env seed
  ``eval_seed + k``, the same seeds at every evaluation (default ``eval_seed``: :data:`EVAL_SEED`);
  from :data:`VALIDATION_SEED` on, the validation episodes that choose a model among training runs
  (``highway-lc experiment``), never the final evaluations' seeds;
- final evaluations (the README's Table II, ``highway-lc evaluate``'s default), ``[FINAL_EVAL_SEED, TUNING_SEED)``:
  never used by training, periodic evaluation or tuning;
- tuning (baseline threshold sweeps, the reference points, statistical tests), ``TUNING_SEED`` and up.
"""

from __future__ import annotations

#: Training env seeds are below this; periodic evaluation seeds start here.
EVAL_SEED = 10_000_000
#: Validation (choosing the shipped model among training runs) from here, within the periodic-evaluation range.
VALIDATION_SEED = 15_000_000
#: Seeds from here on are reserved for final evaluations (the README's numbers).
FINAL_EVAL_SEED = 20_000_000
#: Seeds from here on are for tuning (threshold sweeps, reference points): never the final evaluations' seeds.
TUNING_SEED = 30_000_000
#: Training seed layout: ``seed * SEED_STRIDE + segment * SEGMENT_STRIDE + worker``.
SEED_STRIDE, SEGMENT_STRIDE = 10_000, 100
#: Run seeds are below this, so that every training seed is below :data:`EVAL_SEED`.
MAX_RUN_SEEDS = EVAL_SEED // SEED_STRIDE


def training_seed(seed: int, segment: int, worker: int = 0) -> int:
    """The env seed of the first reset of ``worker`` in run ``seed``, training segment ``segment``.

    :param seed: the run seed, in [0, MAX_RUN_SEEDS)
    :param segment: 0 for a fresh run, +1 per resume
    :param worker: the worker's index, in [0, SEGMENT_STRIDE)
    """
    return seed * SEED_STRIDE + segment * SEGMENT_STRIDE + worker

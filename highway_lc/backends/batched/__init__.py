"""The batched backend: every env of a process in one struct-of-arrays state, stepped by compiled kernels.

Modules by concept: :mod:`.geometry` (the road network as arrays, lane formulas), :mod:`.state` (the
arrays and parameters), :mod:`.neighbours` (neighbour queries), :mod:`.traffic` (IDM / MOBIL traffic,
controllers, kinematics), :mod:`.collisions`, :mod:`.inflows` (removal and inflow), :mod:`.ego` (the
lane-changing ego), :mod:`.simulation` (one decision: steps, observation, reward), :mod:`.batch` (the
Python driver) and :mod:`.status` (what it reports per env).
"""

import os

import numba

# Numba's default OpenMP threading layer keeps its worker threads spinning against the OpenMP runtime
# torch bundles: in one process with a parallel kernel, each PPO update took about 25x the CPU time
# (15.5 CPU-s instead of 0.6 for 320 minibatches, measured). No kernel here is a prange any more (the
# envs and the shield run on .threads' pool); should anything start Numba's threads (a user's parallel
# kernel, numba.get_num_threads), the workqueue layer, which does not spin, is the default. A user's
# NUMBA_THREADING_LAYER still decides.
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

from highway_lc.backends.batched import kernel_cache  # noqa: E402  (numba's config first)

# Before any kernel module is imported: numba picks a kernel's cache folder when it is decorated.
kernel_cache.configure()

"""The envs of a batch over a pool of threads: chunks of envs, each stepped by the serial compiled kernel
with the GIL released, taken by the threads as they come free.

Numba's ``prange`` on its ``workqueue`` layer splits the envs statically, one block per thread: on a
machine shared with other processes the step then waits for whichever thread the OS gave less CPU. Here
the envs are cut into several chunks per thread and a thread that finishes early takes the next chunk,
so the step ends when the work does. Every env is stepped by one thread with its own generator, and
nothing is summed across envs: the results are the same bits for any number of threads.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

#: Chunks per thread: enough for the free thread to take over a busy one's share, few enough that the
#: kernel calls' dispatch (under the GIL, ~50 us each with the state's tuples) stays a few % of a step.
CHUNKS_PER_THREAD = 8
#: Envs a chunk has at least (but one chunk a thread): smaller chunks' dispatch outweighs the balance they buy
#: (training's 64 envs on 2 threads: 16 chunks of 4 took ~1.1x the CPU of 4 chunks of 16, measured).
MIN_CHUNK_ENVS = 16

_pools: dict[tuple[int, str], ThreadPoolExecutor] = {}
_pools_lock = threading.Lock()


def pool(threads: int, purpose: str = "envs") -> ThreadPoolExecutor:
    """The process's pool of ``threads`` threads for ``purpose`` (one per count and purpose: every batch shares
    the ``envs`` pools; training's compiled update has its own, ``update``, so it never waits behind a batch).

    :param threads: its threads
    :param purpose: what it runs (its threads' names: ``highway-lc-<purpose>``)
    """
    with _pools_lock:
        if (threads, purpose) not in _pools:
            _pools[threads, purpose] = ThreadPoolExecutor(threads, thread_name_prefix=f"highway-lc-{purpose}")
        return _pools[threads, purpose]


class EnvChunks:
    """The envs ``0..num_envs-1`` cut into chunks for ``threads`` threads.

    :param num_envs: envs of the batch
    :param threads: threads to run the chunks on (1: one call on the calling thread)
    """

    def __init__(self, num_envs: int, threads: int) -> None:
        self.threads = threads
        most = min(num_envs, threads * CHUNKS_PER_THREAD, max(threads, num_envs // MIN_CHUNK_ENVS))
        count = 1 if threads == 1 else most
        size = math.ceil(num_envs / count)
        self.bounds = [(lo, min(lo + size, num_envs)) for lo in range(0, num_envs, size)]
        self._masks = [np.zeros(num_envs, dtype=np.bool_) for _ in self.bounds]

    def run(self, kernel: Callable, args: tuple, active_at: int) -> None:
        """``kernel(*args)`` once per chunk, with ``args[active_at]`` (the active envs' mask) restricted to it.

        :param kernel: a compiled kernel that steps the envs its mask selects, ``nogil``
        :param args: its arguments
        :param active_at: the position of the mask in ``args``
        """
        active = args[active_at]
        if len(self.bounds) == 1:
            kernel(*args)
            return
        calls = []
        for (lo, hi), mask in zip(self.bounds, self._masks, strict=True):
            mask[lo:hi] = active[lo:hi]
            if mask[lo:hi].any():
                calls.append((*args[:active_at], mask, *args[active_at + 1 :]))
        for future in [pool(self.threads).submit(kernel, *call) for call in calls]:
            future.result()  # re-raises a kernel's error

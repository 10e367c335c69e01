"""The envs of a batch over several threads: each thread runs the same compiled call (the GIL released), and the
call takes the envs one at a time from a counter they share, so every thread works until no env is left.

Numba's ``prange`` on its ``workqueue`` layer splits the envs statically, one block per thread: on a machine
shared with other processes the step then waits for whichever thread the OS gave less CPU. Chunks of envs
taken by a pool's threads as they came free (this module before) still left the step waiting for the last
chunk (training's 64 envs were four chunks of 16 on two threads), and each chunk was a call to dispatch under
the GIL. Here the calling thread and ``threads - 1`` pool threads each make one call, and each call takes the
next env with an atomic addition (:func:`.atomics.take`): a thread that comes free takes over env by env.
Every env is stepped by one thread with its own generator, and nothing is summed across envs: the results are
the same bits for any number of threads.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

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


class EnvQueue:
    """The envs of a batch, taken one at a time by ``threads`` threads.

    :param threads: threads that run a kernel at once (1: one call on the calling thread)
    """

    def __init__(self, threads: int) -> None:
        self.threads = threads
        #: The next env to take: a kernel claims it with ``atomics.take(queue)`` and stops past its last env.
        self.queue = np.zeros(1, dtype=np.int64)

    def run(self, kernel: Callable, args: tuple) -> None:
        """``kernel(*args, queue)`` on each of the threads at once (on the calling thread among them), the queue
        emptied afresh; returns once every call has.

        :param kernel: a compiled ``nogil`` kernel that steps the envs it takes from its last argument
        :param args: its other arguments
        """
        self.queue[0] = 0
        if self.threads == 1:
            kernel(*args, self.queue)
            return
        others = [pool(self.threads - 1).submit(kernel, *args, self.queue) for _ in range(self.threads - 1)]
        try:
            kernel(*args, self.queue)
        finally:  # (every call done before the state is read, or an error raised)
            for future in others:
                future.result()  # re-raises a kernel's error

"""Ctrl-C (SIGINT) as one line and exit code 130, whatever it interrupts.

Python raises ``KeyboardInterrupt`` where the main thread is when Ctrl-C arrives; inside a C library's
callback the exception can surface as another one (numba compiling a kernel: LLVM's callback swallows
it and numba then raises ``RuntimeError: no compiled object yet``). :func:`recording` notes every
SIGINT it delivers, so :func:`interrupt_signal` can tell such an error from a real one.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_received: list[int] = []  # the signals delivered while recording (this process)


def _handler(signum: int, frame) -> None:
    _received.append(signum)
    raise KeyboardInterrupt


@contextmanager
def recording() -> Iterator[None]:
    """SIGINT raises ``KeyboardInterrupt`` as Python's default handler does, and is remembered.

    Only in the main thread (where Python runs signal handlers); the previous handler is restored on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, _handler)
    _received.clear()
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def interrupt_signal(error: BaseException) -> int | None:
    """The signal number ``error`` stands for: a ``KeyboardInterrupt`` (its ``signum``, else SIGINT), or any
    exception raised after a recorded SIGINT (what the interrupt surfaced as); ``None``: a real error."""
    if isinstance(error, KeyboardInterrupt):
        return int(getattr(error, "signum", signal.SIGINT))
    if isinstance(error, Exception) and _received:
        return _received[-1]
    return None

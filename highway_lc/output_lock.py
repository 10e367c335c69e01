"""One writer per output: a lock on every folder and file a command writes.

Two commands writing one ``--out`` (or one ``--json``) at once interleave their files, so the second is
refused. The lock is ``filelock``'s (``flock`` on Unix): the kernel releases it when its process ends,
however it ends (Ctrl-C, a crash, ``kill -9``), so the next run in the same place is never blocked. The
lock file records the holder's PID and host while it is held, for the message that refuses a second
writer; a record left by a process that died (its PID no longer runs on this host) is taken over with a
one-line notice.

Where the lock lives: ``D/.highway-lc.lock`` for a folder ``D``; ``.NAME.lock`` next to a file ``NAME``.
A clean exit removes it; one left by a killed process records that process, and is taken over.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import logging
import os
import socket
from collections.abc import Iterator
from pathlib import Path

from filelock import FileLock, Timeout

from highway_lc.outputs import OutputError

logger = logging.getLogger(__name__)

#: The lock file inside an output folder.
DIR_LOCK = ".highway-lc.lock"


def lock_path(output: Path, is_dir: bool) -> Path:
    """The lock file of ``output`` (a folder, or a file).

    :param output: the output path
    :param is_dir: whether it is a folder
    """
    if is_dir:
        return output / DIR_LOCK
    name = f".{output.name}.lock"
    if len(os.fsencode(name)) > 255:  # a long file name: its lock's name must fit too (the write reports the name)
        name = f".highway-lc-{hashlib.sha256(os.fsencode(output.name)).hexdigest()[:16]}.lock"
    return output.parent / name


def _holder(path: Path) -> tuple[int, str] | None:
    """The ``(pid, host)`` a lock file records (``None``: none, or unreadable)."""
    try:
        pid, _, host = path.read_text().strip().partition(" ")
        return int(pid), host
    except (OSError, ValueError, UnicodeDecodeError):
        return None


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


class OutputLock:
    """The lock of one output; :meth:`acquire` refuses when another process holds it.

    :param output: the folder or file written
    :param what: how messages name it (e.g. ``--out``)
    :param is_dir: whether ``output`` is a folder (created if missing)
    """

    def __init__(self, output: str | Path, what: str, is_dir: bool):
        self.output = Path(output)
        self.what = what
        self.path = lock_path(self.output, is_dir)
        self.is_dir = is_dir
        self._lock = FileLock(self.path, timeout=0)

    def acquire(self) -> None:
        """Take the lock, or raise.

        :raises OutputError: another process holds it (naming its PID and host)
        :raises OSError: the lock file cannot be created (e.g. a read-only folder)
        """
        try:
            (self.output if self.is_dir else self.output.parent).mkdir(parents=True, exist_ok=True)
            self._lock.acquire()
        except Timeout:
            holder = _holder(self.path)
            by = f"PID {holder[0]} on {holder[1]}" if holder else "another process"
            raise OutputError(
                f"{self.what} {self.output} is in use by {by} (lock {self.path}): wait for it to finish, or choose "
                "another output"
            ) from None
        except OSError as error:  # named by the output the user gave, not by its lock file
            if isinstance(error, FileExistsError):  # mkdir under a file
                error = NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR))
            raise OSError(error.errno, error.strerror, str(self.output)) from None
        previous = _holder(self.path)
        if previous is not None and previous[0] != os.getpid():
            # Held by nobody now: its writer died (kill -9, a crash) before clearing the record.
            pid, host = previous
            state = "no longer running" if host != socket.gethostname() or not _running(pid) else "not holding it"
            logger.warning(f"{self.what} {self.output}: taking over the stale lock of PID {pid} on {host} ({state})")
        self._record(f"{os.getpid()} {socket.gethostname()}\n")

    def release(self) -> None:
        """Remove the lock file, then release: a clean exit leaves nothing behind (a process that opened the
        removed file meanwhile sees it unlinked once it gets the lock, and does not count it as held)."""
        if self._lock.is_locked:
            with contextlib.suppress(OSError):
                self.path.unlink()
            self._lock.release(force=True)

    def _record(self, text: str) -> None:
        # O_NOFOLLOW: a symlink planted at the lock's path is not written through.
        fd = os.open(self.path, os.O_WRONLY | getattr(os, "O_NOFOLLOW", 0))
        try:
            os.ftruncate(fd, 0)
            os.write(fd, text.encode())
        finally:
            os.close(fd)


@contextlib.contextmanager
def hold_outputs(outputs: dict[str, tuple[str | Path, bool]]) -> Iterator[None]:
    """Hold the lock of every output while the block runs (released on any exit, Ctrl-C included).

    :param outputs: ``{description: (path, is_dir)}``; an existing path that is neither a folder nor a
        regular file (``/dev/stdout``) is not locked
    :raises OutputError: one of them is in use
    """
    with contextlib.ExitStack() as stack:
        for what, (path, is_dir) in outputs.items():
            output = Path(path)
            if output.exists() and not (output.is_dir() if is_dir else output.is_file()):
                continue  # a device or a FIFO (e.g. --json /dev/stdout): nothing on disk to guard
            lock = OutputLock(output, what, is_dir)
            lock.acquire()
            stack.callback(lock.release)
        yield

"""Run ``highway-lc ARGS`` with one fault injected, for tests/test_training_faults.py.

``python tests/fault_driver.py FAULT K ARGS...`` where FAULT is

- ``kill-write``: SIGKILL at the K-th fsync of a file, after cutting the file to half its size
  (a kill in the middle of writing a checkpoint, a model, metrics or a plot; for a file written in
  place, the episode log, to half of what was added since its last fsync); ``kill-write=NAME``:
  the K-th fsync of a file whose name contains NAME. Says which file on stderr first;
- ``kill-step``: SIGKILL at the K-th step of the training envs (a kill in the middle of a rollout);
- ``sigterm-step``: SIGTERM to itself at the K-th step of the training envs (what ``timeout`` sends);
- ``none``: no fault.

The faults are patched in from outside: the package has no test hooks.
"""

from __future__ import annotations

import os
import signal
import stat
import sys


def main(fault: str, k: int, argv: list[str]) -> int:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from highway_lc.cli import main as cli_main

    count = [0]

    if fault.startswith("kill-write"):
        real_fsync = os.fsync
        name = fault.partition("=")[2]

        synced: dict[str, int] = {}  # the size of each file written in place at its last fsync

        def fsync(fd: int) -> None:
            path = os.readlink(f"/proc/self/fd/{fd}")
            if stat.S_ISREG(os.fstat(fd).st_mode) and name in os.path.basename(path):
                count[0] += 1
                if count[0] == k:
                    size = os.fstat(fd).st_size
                    kept = synced.get(path, 0)  # a kill cannot undo what an earlier fsync made durable
                    os.ftruncate(fd, kept + (size - kept) // 2)
                    print(f"fault: SIGKILL while writing {path}", file=sys.stderr, flush=True)
                    os.kill(os.getpid(), signal.SIGKILL)
            real_fsync(fd)
            if stat.S_ISREG(os.fstat(fd).st_mode) and not os.path.basename(path).startswith("."):
                synced[path] = os.fstat(fd).st_size  # not the temporary files of atomic writes (renamed away)

        os.fsync = fsync
    elif fault in ("kill-step", "sigterm-step"):
        real_step_wait = DummyVecEnv.step_wait
        sig = signal.SIGKILL if fault == "kill-step" else signal.SIGTERM

        def step_wait(self):
            count[0] += 1
            if count[0] == k:
                os.kill(os.getpid(), sig)
            return real_step_wait(self)

        DummyVecEnv.step_wait = step_wait
    elif fault != "none":
        raise SystemExit(f"unknown fault {fault!r}")
    return cli_main(argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], int(sys.argv[2]), sys.argv[3:]))

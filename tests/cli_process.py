"""The ``highway-lc`` command as a real process, for the tests that check what a user sees (imported by the tests
as a plain module: the tests directory is on sys.path)."""

from __future__ import annotations

import subprocess
import sys

CLI = [sys.executable, "-m", "highway_lc.cli"]


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``highway-lc ARGS`` in a new process, its output captured as text."""
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


def one_error_line(result: subprocess.CompletedProcess) -> str:
    """The one line of a refused command (exit 2, no traceback)."""
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    return lines[0]

"""The finished episodes of a running evaluation, one JSON line each, so that an interrupted evaluation resumes.

``highway-lc evaluate --json F`` keeps ``F.partial.jsonl`` while it runs. Its first line names the
evaluation (the policy and its model file's digest, the env config, R_p, the backend, highway-lc's
version); every other line is one finished episode. Killed (or interrupted, or crashed), the same command
runs only the seeds the log does not have: every episode is reset with its own seed, so the resumed
evaluation has exactly the episodes of an uninterrupted one. The log goes once ``F`` is written.

>>> import tempfile
>>> from pathlib import Path
>>> from highway_lc.experiments.evaluation.statistics import EpisodeResult
>>> path = Path(tempfile.mkdtemp()) / "ttc.json.partial.jsonl"
>>> log = EpisodeLog(path, {"policy": "ttc:3"})
>>> log.open()  # nothing finished yet
{}
>>> log.append(EpisodeResult(7, -140.0, True, False, 30.0, 60, 0))
>>> log.close()
>>> sorted(EpisodeLog(path, {"policy": "ttc:3"}).open())  # the same evaluation, run again: seed 7 is done
[7]
>>> EpisodeLog(path, {"policy": "gap:10"}).open()  # another evaluation's log is replaced
{}
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import IO, Any

from highway_lc.experiments.evaluation.statistics import EpisodeResult
from highway_lc.outputs import write_atomic

#: What the log of ``evaluate --json F`` is called: F's name with this suffix.
SUFFIX = ".partial.jsonl"


class EpisodeLog:
    """Append-only log of one evaluation's finished episodes.

    :param path: the log file
    :param identity: what makes two runs the same evaluation (JSON-serialisable); a log whose first line
        names another is replaced by :meth:`open`
    """

    def __init__(self, path: str | Path, identity: dict[str, Any]):
        self.path = Path(path)
        # Compared in its JSON form, so that a tuple and a list (or 3 and 3.0 written as 3.0) agree.
        self.identity = json.loads(json.dumps({"evaluation": identity}, sort_keys=True))
        self.replaced = False  # set by open(): the file held another evaluation's episodes
        self._file: IO[str] | None = None

    @classmethod
    def next_to(cls, json_file: str | Path, identity: dict[str, Any]) -> EpisodeLog:
        """The log of the evaluation that writes ``json_file``."""
        json_file = Path(json_file)
        return cls(json_file.with_name(json_file.name + SUFFIX), identity)

    def open(self) -> dict[int, EpisodeResult]:
        """The episodes this evaluation already finished, by seed; the log is then open for :meth:`append`.

        A log of another evaluation is replaced (``replaced`` is set); a last line cut short by a kill is
        dropped (its episode runs again).
        """
        finished: dict[int, EpisodeResult] = {}
        lines = self._read_lines()
        if lines and self._parse(lines[0]) == self.identity:
            for line in lines[1:]:
                row = self._parse(line)
                try:
                    result = EpisodeResult(**row)
                except TypeError:  # not a row of this version's EpisodeResult: the rest is not trusted
                    break
                finished[result.seed] = result
        else:
            self.replaced = bool(lines)
        # Rewritten with what was kept, so that a cut line is not followed by new ones; as a new file
        # renamed into place, so that a symlink there is replaced, never written through.
        kept = [json.dumps(self.identity, sort_keys=True)] + [json.dumps(asdict(r)) for r in finished.values()]
        write_atomic(self.path, "".join(line + "\n" for line in kept).encode())
        # O_NOFOLLOW: a symlink put there since is refused (ELOOP), not appended through.
        self._file = os.fdopen(os.open(self.path, os.O_WRONLY | os.O_APPEND | getattr(os, "O_NOFOLLOW", 0)), "a")
        return finished

    def append(self, result: EpisodeResult) -> None:
        """Add one finished episode (written through at once: a kill loses at most the running episodes).

        :raises RuntimeError: the log is not open
        """
        if self._file is None:
            raise RuntimeError("EpisodeLog.append() needs open() first")
        self._file.write(json.dumps(asdict(result)) + "\n")  # one whole line a write: a kill never splits one
        self._file.flush()

    def close(self) -> None:
        """Close the file, keeping it (the evaluation did not finish)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def remove(self) -> None:
        """Close and delete the log (the evaluation's results are written)."""
        self.close()
        self.path.unlink(missing_ok=True)

    def _read_lines(self) -> list[str]:
        try:
            return self.path.read_text().splitlines()
        except FileNotFoundError:
            return []
        except (OSError, UnicodeDecodeError):  # unreadable: replaced like another evaluation's log
            return ["?"]

    @staticmethod
    def _parse(line: str) -> Any:
        try:
            return json.loads(line)
        except json.JSONDecodeError:
            return None

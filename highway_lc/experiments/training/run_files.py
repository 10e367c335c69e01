"""A run's files: atomic writes, the resumable training state (``checkpoint.json`` and its copies) with
its checks, the append-only episode log (``episodes.jsonl``), and the outputs an earlier run left in a
directory."""

from __future__ import annotations

import dataclasses
import io
import json
import os
import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from highway_lc.experiments.training.train_config import TrainConfigError, config_from_dict
from highway_lc.outputs import OutputError, check_not_symlink
from highway_lc.outputs import write_atomic as _write_atomic

STATE_FILE = "checkpoint.json"
#: One JSON line per finished training episode, appended at each checkpoint; ``checkpoint.json`` keeps only
#: their count (the file's first ``count`` lines belong to it: later ones, of a killed run, are cut on resume).
EPISODES_FILE = "episodes.jsonl"
CHECKPOINT_DIR = "checkpoints"
#: Where a run started from ``init_model`` records that model's path and digest (written once, at the start).
INIT_MODEL_FILE = "init_model.json"
#: Everything a run writes into its directory (``--overwrite`` removes these, and nothing else).
RUN_OUTPUTS = (
    "config.yaml",
    INIT_MODEL_FILE,
    STATE_FILE,
    EPISODES_FILE,
    CHECKPOINT_DIR,
    "best_model.zip",
    "final_model.zip",
    "metrics.json",
    "plots",
    "tensorboard",
)
#: The state JSONs kept next to the newest checkpoint zips (the fallbacks of a damaged ``checkpoint.json``).
STATE_COPIES_KEPT = 3


# ------------------------------------------------------------------------------------------ files
def _fsync_directory(path: Path) -> None:
    directory = os.open(path, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)


def _remove_stale_temp_files(out_dir: Path) -> None:
    """Temporary files of :func:`_write_atomic` left by a killed run (never a finished output)."""
    for folder in (out_dir, out_dir / CHECKPOINT_DIR, out_dir / "plots"):
        for tmp in folder.glob(".*.tmp[0-9]*"):
            tmp.unlink(missing_ok=True)


def write_json_atomic(path: Path, data: Any) -> None:
    _write_atomic(path, (json.dumps(data, indent=1, default=_json_default) + "\n").encode())


def save_model_atomic(model, path: Path) -> None:
    """``model.save`` into memory, then an atomic write of the zip."""
    buffer = io.BytesIO()
    model.save(buffer)
    _write_atomic(path, buffer.getvalue())


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# ------------------------------------------------------------------------------------------ state
@dataclass
class TrainingState:
    """Everything a resumed run needs besides the model: counts and histories (``checkpoint.json``)."""

    config: dict
    num_timesteps: int = 0
    segment: int = 0
    wall_time: float = 0.0  # seconds of training, summed over segments
    model: str | None = None  # the latest checkpoint zip, relative to the out dir
    # One row per finished training episode; saved to EPISODES_FILE (checkpoint.json holds their count).
    episodes: list = field(default_factory=list)
    rollouts: list = field(default_factory=list)  # one row per PPO update
    evaluations: list = field(default_factory=list)  # one row per periodic evaluation
    best: dict | None = None  # the best evaluation row
    finished: bool = False
    # How many rows of ``episodes`` are in the episode log, and their bytes there (not saved in the JSON).
    episodes_logged: int = field(default=0, repr=False, compare=False)
    episodes_log_bytes: int = field(default=0, repr=False, compare=False)

    @classmethod
    def read(cls, path: Path, out_dir: Path) -> TrainingState:
        """The state in ``path`` (``checkpoint.json`` or a copy in ``checkpoints/``), checked with its model zip.

        :param path: the state JSON
        :param out_dir: the run's directory (the model path in the state is relative to it)
        :raises TrainConfigError: one line naming the file and what is wrong with it
        """
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as error:
            raise TrainConfigError(f"cannot read {path}: {getattr(error, 'strerror', None) or error}") from None
        if not text.strip():
            raise TrainConfigError(f"{path} is empty")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise TrainConfigError(
                f"{path} is not valid JSON (truncated?): {error.msg} at line {error.lineno} column {error.colno}"
            ) from None
        if not isinstance(data, dict):
            raise TrainConfigError(f"{path} must hold a JSON object, got a JSON {type(data).__name__}")
        for name, (types, expected) in _STATE_SCHEMA.items():
            if name not in data:
                raise TrainConfigError(f"{path} is missing the key {name!r}")
            value = data[name]
            if (
                not isinstance(value, types)
                or (isinstance(value, bool) and bool not in types)
                or (expected == "a count >= 0" and value < 0)
            ):
                raise TrainConfigError(
                    f"{path}: key {name!r} must be {expected}, got {type(value).__name__} {value!r:.60}"
                )
        logged, log_bytes = 0, 0
        if not isinstance(data["episodes"], list):  # a count of logged rows; a list: a run saved before the log
            logged = data["episodes"]
            if logged < 0:
                raise TrainConfigError(f"{path}: key 'episodes' must be a count >= 0, got {logged}")
            data["episodes"], log_bytes = read_episode_log(out_dir / EPISODES_FILE, logged, path)
        for name in ("episodes", "rollouts", "evaluations"):
            if not all(isinstance(row, dict) and isinstance(row.get("timesteps"), int) for row in data[name]):
                raise TrainConfigError(f"{path}: key {name!r} must be a list of rows with integer 'timesteps'")
        try:
            config_from_dict(data["config"], source=f"{path} (key 'config')")
        except TrainConfigError as error:
            raise TrainConfigError(str(error)) from None
        model = out_dir / data["model"]
        if not model.is_file():
            raise TrainConfigError(f"{path}: its model {model} is missing")
        problem = _zip_problem(model)
        if problem:
            raise TrainConfigError(f"{path}: its model {model} is {problem}")
        return cls(**{k: data[k] for k in _STATE_SCHEMA}, episodes_logged=logged, episodes_log_bytes=log_bytes)

    def save(self, out_dir: Path) -> None:
        """The new episodes into the episode log, then ``checkpoint.json`` and its copy next to the model zip
        (the fallback if one gets damaged), which count them."""
        self._log_episodes(out_dir / EPISODES_FILE)
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name in _STATE_SCHEMA}
        data["episodes"] = len(self.episodes)
        copy_path = (out_dir / self.model).with_suffix(".json")
        write_json_atomic(copy_path, data)
        write_json_atomic(out_dir / STATE_FILE, data)
        for old in sorted((out_dir / CHECKPOINT_DIR).glob("model_*.json"))[:-STATE_COPIES_KEPT]:
            old.unlink(missing_ok=True)

    def _log_episodes(self, path: Path) -> None:
        """Append the episodes not yet in the log, durably, before any state counts them.

        Written in place: rows past the logged ones (of a run killed after appending, before its state
        was saved, or resumed from an earlier checkpoint) are cut first, and a kill mid-append leaves only
        rows that no state counts. A history rewound past logged rows (never at a rollout boundary) or a
        log shorter than its logged rows is rewritten whole.
        """
        created = not path.exists()
        with open(path, "ab" if created else "r+b") as file:
            if self.episodes_logged > len(self.episodes) or file.seek(0, os.SEEK_END) < self.episodes_log_bytes:
                self.episodes_logged = self.episodes_log_bytes = 0
            data = b"".join(_episode_line(row) for row in self.episodes[self.episodes_logged :])
            file.truncate(self.episodes_log_bytes)
            file.seek(self.episodes_log_bytes)
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        if created:
            _fsync_directory(path.parent)
        self.episodes_logged = len(self.episodes)
        self.episodes_log_bytes += len(data)


#: The keys of ``checkpoint.json``: accepted types, and what the error says they must be.
_STATE_SCHEMA: dict[str, tuple[tuple, str]] = {
    "config": ((dict,), "a mapping of training config keys"),
    "num_timesteps": ((int,), "a count >= 0"),
    "segment": ((int,), "a count >= 0"),
    "wall_time": ((int, float), "a number of seconds"),
    "model": ((str,), "the path of a checkpoint zip"),
    "episodes": ((int, list), f"the count of rows in {EPISODES_FILE}"),
    "rollouts": ((list,), "a list"),
    "evaluations": ((list,), "a list"),
    "best": ((dict, type(None)), "an evaluation row or null"),
    "finished": ((bool,), "true or false"),
}


def _episode_line(row: dict) -> bytes:
    return (json.dumps(row, default=_json_default, separators=(",", ":")) + "\n").encode()


def read_episode_log(path: Path, count: int, state_path: Path | None = None) -> tuple[list[dict], int]:
    """The first ``count`` rows of an episode log, and their size in bytes (later rows are ignored).

    :param path: the run's ``episodes.jsonl``
    :param count: the rows the checkpoint counts
    :param state_path: the state file that counts them (named in the error)
    :raises TrainConfigError: the log is missing, or holds fewer than ``count`` complete rows
    """
    counted = f" ({state_path} counts {count})" if state_path else ""
    rows: list[dict] = []
    size = 0
    try:
        with open(path, "rb") as file:
            for line in file:
                if len(rows) == count:
                    break
                if not line.endswith(b"\n"):
                    break  # the half-written last row of a killed append
                try:
                    row = json.loads(line)
                except (json.JSONDecodeError, UnicodeDecodeError):
                    raise TrainConfigError(f"{path}: row {len(rows) + 1} is not valid JSON{counted}") from None
                rows.append(row)
                size += len(line)
    except OSError as error:
        if count == 0:
            return [], 0
        raise TrainConfigError(f"cannot read {path}: {error.strerror or error}{counted}") from None
    if len(rows) < count:
        raise TrainConfigError(f"{path} holds {len(rows)} complete episode rows, fewer than counted{counted}")
    return rows, size


def _zip_problem(path: Path) -> str | None:
    """What is wrong with a model zip (``None``: it is a complete zip archive)."""
    try:
        with zipfile.ZipFile(path) as archive:
            damaged = archive.testzip()  # reads every member and checks its CRC
    except (zipfile.BadZipFile, OSError, EOFError) as error:
        return f"not a complete zip archive (truncated?): {error}"
    return f"damaged (member {damaged!r} fails its CRC check)" if damaged else None


def checkpoint_exists(out_dir: str | Path) -> bool:
    """``out_dir`` holds a run to resume (``checkpoint.json`` or one of its copies)."""
    out = Path(out_dir)
    return (out / STATE_FILE).is_file() or any((out / CHECKPOINT_DIR).glob("model_*.json"))


def load_checkpoint(out_dir: str | Path) -> tuple[TrainingState, str | None]:
    """The run's latest intact checkpoint: ``checkpoint.json``, else the newest intact copy in ``checkpoints/``.

    :param out_dir: the run's directory
    :return: the state and, when it fell back to an earlier checkpoint, a one-line note saying why
    :raises TrainConfigError: no intact checkpoint (the message names the file and its problem)
    """
    out = Path(out_dir)
    try:
        return TrainingState.read(out / STATE_FILE, out), None
    except TrainConfigError as error:
        problem = error
    for candidate in sorted((out / CHECKPOINT_DIR).glob("model_*.json"), reverse=True):
        try:
            state = TrainingState.read(candidate, out)
        except TrainConfigError:
            continue
        return state, f"{problem}; falling back to the checkpoint {candidate} ({state.num_timesteps} timesteps)"
    raise problem


def check_run_outputs(out_dir: str | Path, inputs: dict[str, str | None]) -> None:
    """Refuse a run directory where training would overwrite one of its inputs or write through a symlink
    (e.g. an ``episodes.jsonl`` linked to another run's log).

    :param out_dir: the run's directory
    :param inputs: ``{option: path}`` of the files the run reads (``None``: not given; ``pretrained``: the
        shipped model, never in a run directory)
    :raises OutputError: naming the path
    """
    out = Path(out_dir)
    for name in RUN_OUTPUTS:
        check_not_symlink(out / name, "run output")
        for option, value in inputs.items():
            if value and value != "pretrained" and Path(value).resolve().is_relative_to((out / name).resolve()):
                raise OutputError(
                    f"{option} {value} is an output of the run in {out_dir} (training would overwrite it); copy it "
                    "elsewhere"
                )


def existing_outputs(out_dir: str | Path) -> list[str]:
    """The names of :data:`RUN_OUTPUTS` present in ``out_dir``."""
    out = Path(out_dir)
    return [name for name in RUN_OUTPUTS if (out / name).exists()]


def clear_run_outputs(out_dir: str | Path) -> list[str]:
    """Remove an earlier run's outputs (only :data:`RUN_OUTPUTS`; other files stay); returns their names."""
    out = Path(out_dir)
    removed = existing_outputs(out)
    for name in removed:
        path = out / name
        shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()
    return removed

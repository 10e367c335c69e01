"""The commands' output files: checked before a long run (writable, not one of the command's inputs),
written as strict JSON, and saved to a fallback file when a write fails, so that results are never
lost silently. Errors are :class:`OutputError` (one line; the command line exits with code 2)."""

from __future__ import annotations

import errno
import json
import logging
import math
import os
from pathlib import Path

logger = logging.getLogger(__name__)


class OutputError(Exception):
    """An output file that cannot be written, or would overwrite an input; the message names it."""


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, in hex: what identifies a model in the records that name it."""
    import hashlib

    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def os_error_line(error: OSError, outputs: list[Path] = ()) -> str:
    """One line for an OS error on a user-given path: ``cannot write PATH: permission denied``.

    :param outputs: the command's outputs: a path at or under one is being written, any other read
    """
    if error.filename is None:
        return _reason(error)
    path = Path(os.fsdecode(error.filename))
    written = any(path == out or out in path.parents for out in outputs)
    return f"cannot {'write' if written else 'read'} {path}: {_reason(error)}"


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and a.samefile(b))
    except OSError:
        return False


def check_not_input(file: Path, inputs: dict[str, str | None], what: str = "output file") -> None:
    """Refuse to write ``file`` over one of the command's inputs (a model, a config, a saved evaluation).

    :param inputs: ``{description: path}`` of the inputs (``None``: not given)
    :raises OutputError: naming the output and the input
    """
    for description, path in inputs.items():
        if path is not None and _same_file(file, Path(path)):
            raise OutputError(f"{what} {file} is the {description}: it would be overwritten; choose another file")


def check_output_file(path: str, what: str = "output file", inputs: dict[str, str] | None = None) -> Path:
    """Make sure ``path`` can be written, before any long run: creates missing parent directories.

    :param inputs: the command's input files, which it must not overwrite (see :func:`command_inputs`)
    :raises OutputError: when it cannot be written, is a symlink (never followed), or is an input
    """
    file = Path(path)
    check_not_input(file, inputs or {}, what)
    check_not_symlink(file, what)
    if file.is_dir():
        raise OutputError(f"{what} {path} is a directory")
    ancestor = file.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"cannot write {what} {path}: {ancestor} is not a directory")
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        if not is_stream(file):
            _probe(file.parent)  # the file is written as a new one renamed into place: its folder must take it
        if len(os.fsencode(file.name)) > 255:
            raise OSError(errno.ENAMETOOLONG, os.strerror(errno.ENAMETOOLONG))
    except OSError as error:
        raise OutputError(f"cannot write {what} {path}: {_reason(error)}") from None
    return file


def check_not_symlink(file: Path, what: str = "output file") -> None:
    """Refuse an output path that is a symlink: writing through it would change the file it points to.

    :raises OutputError: naming the path and its target
    """
    if file.is_symlink() and not is_stream(file):  # /dev/stdout is a symlink to the command's own stdout
        raise OutputError(
            f"{what} {file} is a symlink (to {os.readlink(file)}): outputs are never written through one; give a real "
            "path"
        )


def is_stream(file: Path) -> bool:
    """Whether ``file`` is an existing output that is not a file on disk (a terminal, a pipe: ``/dev/stdout``)."""
    return file.exists() and not file.is_file() and not file.is_dir()


def _reason(error: OSError) -> str:
    """An OS error's reason as a message ends with it: ``permission denied``."""
    reason = error.strerror or str(error)
    return reason[:1].lower() + reason[1:]


def _probe(directory: Path) -> None:
    """Create and remove a file in ``directory`` (``OSError``: it takes none)."""
    import tempfile

    handle, probe = tempfile.mkstemp(prefix=".highway-lc-write-test", dir=directory)
    os.close(handle)
    os.unlink(probe)


def check_output_dir(path: str, files: tuple[str, ...] = (), inputs: dict[str, str] | None = None) -> Path:
    """Create ``path`` if needed and make sure files can be written in it.

    :param files: the names the command writes in it, which must not be among its ``inputs`` nor symlinks
    """
    directory = Path(path)
    for name in files:
        check_not_input(directory / name, inputs or {}, "output file")
        check_not_symlink(directory / name)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        _probe(directory)
    except OSError as error:
        raise OutputError(f"cannot write to output directory {path}: {_reason(error)}") from None
    return directory


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` so that ``path`` holds either its old or its new content, never a partial one: a
    temporary file in the same folder, renamed into place (a symlink at ``path`` is replaced, not followed)."""
    if is_stream(path):  # nothing to rename over: written as it goes
        with open(path, "wb") as stream:
            stream.write(data)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name[:200]}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as file:
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)  # the rename itself is durable only once the directory entry is on disk
    finally:
        os.close(directory)


def _finite(value):
    """``value`` with non-finite floats as ``None``: JSON has no NaN or Infinity."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def json_text(data: dict) -> str:
    """Strict JSON (no NaN/Infinity: they become null) of ``data``, numpy numbers included."""

    def plain(value):
        return value.item() if hasattr(value, "item") else float(value)

    return json.dumps(_finite(json.loads(json.dumps(data, default=plain))), indent=2, allow_nan=False) + "\n"


def write_outputs(files: dict[Path, str], results: dict) -> None:
    """Write each file's text; if one cannot be written, save ``results`` as JSON in a fallback file and say where.

    :raises OutputError: naming the file that failed and the fallback (the work is never lost silently)
    """
    import tempfile

    for file, text in files.items():
        try:
            check_not_symlink(file)
            write_atomic(file, text.encode())
        except (OSError, OutputError) as error:  # OutputError: a symlink put there while the command ran
            reason = _reason(error) if isinstance(error, OSError) else str(error)
            try:
                handle, fallback = tempfile.mkstemp(prefix="highway-lc-results-", suffix=".json")
                with open(handle, "w") as out:
                    out.write(json_text(results))
            except OSError as second:
                raise OutputError(
                    f"cannot write {file} ({reason}), nor a fallback file ({second.strerror or second}): the results "
                    "are lost"
                ) from None
            raise OutputError(f"cannot write {file} ({reason}); the results are saved in {fallback}") from None
        logger.info(f"wrote {file}")

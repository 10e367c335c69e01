"""The commands' output files: checked before a long run (writable, not one of the command's inputs),
written as strict JSON, and saved to a fallback file when a write fails, so that results are never
lost silently. Errors are :class:`OutputError` (one line; the command line exits with code 2)."""

from __future__ import annotations

import json
import logging
import math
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
    :raises OutputError: when it cannot be written, or is an input
    """
    file = Path(path)
    check_not_input(file, inputs or {}, what)
    if file.is_dir():
        raise OutputError(f"{what} {path} is a directory")
    existed = file.exists()
    ancestor = file.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"cannot write {what} {path}: {ancestor} is not a directory")
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        with open(file, "a"):
            pass
    except OSError as error:
        raise OutputError(f"cannot write {what} {path}: {error.strerror or error}") from None
    if not existed:
        file.unlink()  # only a probe: the real content is written at the end
    return file


def check_output_dir(path: str, files: tuple[str, ...] = (), inputs: dict[str, str] | None = None) -> Path:
    """Create ``path`` if needed and make sure files can be written in it.

    :param files: the names the command writes in it, which must not be among its ``inputs``
    """
    directory = Path(path)
    for name in files:
        check_not_input(directory / name, inputs or {}, "output file")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / ".highway-lc-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise OutputError(f"cannot write to output directory {path}: {error.strerror or error}") from None
    return directory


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
            file.write_text(text)
        except OSError as error:
            reason = error.strerror or str(error)
            try:
                handle, fallback = tempfile.mkstemp(prefix="highway-lc-results-", suffix=".json")
                with open(handle, "w") as out:
                    out.write(json_text(results))
            except OSError as second:
                raise OutputError(
                    f"cannot write {file} ({reason}), nor a fallback file ({second.strerror or second}): the results are lost"
                ) from None
            raise OutputError(f"cannot write {file} ({reason}); the results are saved in {fallback}") from None
        logger.info(f"wrote {file}")

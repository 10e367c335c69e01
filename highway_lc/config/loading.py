"""Reading the YAML files a user gives (env configs, training configs, experiment specs), with bounds.

A config is a small file: anything else is refused in one line before it can hang or exhaust the
command. The file must be a regular file of at most :data:`MAX_CONFIG_BYTES` (checked on the open
descriptor, which a FIFO yields without waiting for a writer); its YAML may use at most
:data:`MAX_ALIASES` aliases, expand to at most :data:`MAX_NODES` nodes and nest at most :data:`MAX_DEPTH`
levels (a "billion laughs" of nested aliases is a few hundred bytes that expand to 10^9 nodes).
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml

from highway_lc.errors import UserError

#: The YAML configs shipped inside the package (the docs' ``configs/NAME.yaml``).
CONFIGS_DIR = Path(__file__).resolve().parents[1] / "configs"
#: Largest config file read (the shipped ones are a few kB).
MAX_CONFIG_BYTES = 1 << 20
#: Aliases (``*name``) one document may use.
MAX_ALIASES = 100
#: Nodes of a document with every alias expanded (what a consumer walking it would visit).
MAX_NODES = 100_000
#: Nesting levels of a document (with aliases expanded).
MAX_DEPTH = 16
#: Longest message about a file's content (a value in it can be huge).
MAX_MESSAGE = 300


def short_text(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` on one line, cut to ``limit`` characters (with ``...``)."""
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def resolve_config_path(path) -> Path:
    """``path``, or the shipped ``CONFIGS_DIR / NAME.yaml`` when ``path`` is ``configs/NAME.yaml`` and
    no such file exists: the docs' ``--config configs/ppo_paper.yaml`` works from any directory, also
    from an installed wheel (a local file of that name still takes precedence).

    :param path: a config file path as the user gave it
    """
    file = Path(path)
    # Also one folder down (configs/levels/NAME.yaml, configs/experiments/NAME.yaml).
    parts = file.parts
    if not file.is_file() and parts[:1] == ("configs",) and len(parts) in (2, 3) and ".." not in parts:
        shipped = CONFIGS_DIR.joinpath(*parts[1:])
        if shipped.is_file():
            return shipped
    return file


class _YamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader, reading numbers as YAML 1.2 (and a user) writes them, with bounded aliases
    and nesting.

    YAML 1.1's float pattern needs a dot, so PyYAML reads ``3e-4`` and ``1e5`` as strings.
    """

    def __init__(self, stream) -> None:
        super().__init__(stream)
        self._aliases = 0
        self._depth = 0

    def _refuse(self, problem: str) -> None:
        raise yaml.composer.ComposerError(None, None, problem, self.peek_event().start_mark)

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                self._refuse(f"more than {MAX_ALIASES} aliases")
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                self._refuse(f"nested deeper than {MAX_DEPTH} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def compose_document(self):
        node = super().compose_document()
        _check_expansion(node, 1, {})
        return node


def _check_expansion(node: yaml.Node, level: int, seen: dict[int, tuple[int, int]]) -> tuple[int, int]:
    """``(nodes, height)`` of ``node`` with aliases expanded, memoised by node (an alias is the same
    node object); raises once either passes its bound, so the walk stays <= MAX_DEPTH calls deep.

    :param level: the nesting level of ``node``
    :param seen: the memo, by ``id(node)``
    """
    if id(node) in seen:
        size, height = seen[id(node)]
    else:
        if level > MAX_DEPTH:  # also what ends a recursive alias (a node inside itself)
            raise yaml.composer.ComposerError(
                None, None, f"nested deeper than {MAX_DEPTH} levels (aliases expanded)", node.start_mark
            )
        children: list = []
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [item for pair in node.value for item in pair]
        size, height = 1, 1
        for child in children:
            child_size, child_height = _check_expansion(child, level + 1, seen)
            size, height = size + child_size, max(height, child_height + 1)
            if size > MAX_NODES:
                break
        seen[id(node)] = (size, height)
    if size > MAX_NODES:
        raise yaml.composer.ComposerError(
            None, None, f"expands to more than {MAX_NODES:,} nodes (aliases expanded)", node.start_mark
        )
    if level + height - 1 > MAX_DEPTH:
        raise yaml.composer.ComposerError(
            None, None, f"nested deeper than {MAX_DEPTH} levels (aliases expanded)", node.start_mark
        )
    return size, height


_FLOAT_TAG = "tag:yaml.org,2002:float"
_YamlLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != _FLOAT_TAG]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_YamlLoader.add_implicit_resolver(
    _FLOAT_TAG,
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
        |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def load_yaml(text: str) -> Any:
    """Parse YAML text safely, with numbers as written (``3e-4`` is a float) and bounded aliases and nesting.

    :raises yaml.YAMLError: invalid YAML, or past a bound
    """
    return yaml.load(text, Loader=_YamlLoader)  # noqa: S506 - a SafeLoader subclass


def yaml_error_line(error: yaml.YAMLError) -> str:
    """One line for a YAML error: where (line, column) and what, at most :data:`MAX_MESSAGE` characters."""
    mark = getattr(error, "problem_mark", None) or getattr(error, "context_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return short_text(where + str(getattr(error, "problem", None) or error))


def read_text_bounded(path, what: str = "config", limit: int = MAX_CONFIG_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes, checked before it is read.

    :param path: the file
    :param what: what the file holds, for the messages
    :raises ValueError: missing, not a regular file (a FIFO, a device, a directory), too large, unreadable
        or not UTF-8 (one line, naming the file)
    """
    try:
        # O_NONBLOCK: a FIFO opens at once (without a writer it would block here), and is refused below.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise ValueError(f"{what} file not found: {path}") from None
    except OSError as error:
        raise ValueError(f"cannot read {what} file {path}: {(error.strerror or str(error)).lower()}") from None
    with os.fdopen(fd, "rb") as file:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = "a directory" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise ValueError(f"{what} file {path} is {kind}")
        if info.st_size > limit:
            raise ValueError(f"{what} file {path} is {info.st_size:,} bytes; at most {limit:,} are read")
        try:
            data = file.read(limit + 1)  # a file growing while read is cut at the bound too
        except OSError as error:
            raise ValueError(f"cannot read {what} file {path}: {(error.strerror or str(error)).lower()}") from None
    if len(data) > limit:
        raise ValueError(f"{what} file {path} is over {limit:,} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{what} file {path} is not UTF-8 text (byte {error.start}: {error.reason})") from None


def read_yaml_mapping(path, what: str = "config") -> dict:
    """The mapping held by a YAML file (an empty file is an empty mapping).

    :param path: the file (``configs/NAME.yaml``: see :func:`resolve_config_path`)
    :param what: what the file holds, for the messages (e.g. ``"training config"``)
    :raises ValueError: see :func:`read_text_bounded`; invalid YAML, past a bound of :func:`load_yaml`,
        not a mapping (one line, naming the file)
    """
    text = read_text_bounded(resolve_config_path(path), what)
    try:
        data = load_yaml(text)
    except yaml.YAMLError as error:
        raise ValueError(f"{what} file {path} is not valid YAML ({yaml_error_line(error)})") from None
    except RecursionError:  # a structure PyYAML's own recursion cannot build (our bounds come first)
        raise ValueError(f"{what} file {path} is nested too deeply") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"{what} file {path} must hold a mapping of {what} keys")
    return data


def load_env_config(path: str | None) -> dict:
    """Env config overrides from a YAML file (``None``: defaults), not yet validated.

    The file is either a flat mapping of env keys or has them under ``env:`` (a training config such as a
    run's ``config.yaml``).

    :param path: the file (``configs/NAME.yaml``: see :func:`resolve_config_path`)
    :raises UserError: see :func:`read_yaml_mapping`, or ``env`` is not a mapping (one line, naming the file)
    """
    if path is None:
        return {}
    try:
        data = read_yaml_mapping(path)
    except ValueError as error:
        raise UserError(str(error)) from None
    data = data.get("env", data)
    if not isinstance(data, dict):
        raise UserError(f"config file {path}: 'env' must be a mapping of config keys")
    return data

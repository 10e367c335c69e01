"""Every ``python`` and ``bash`` code block of the README and of the docs runs, as printed, in quick mode.

Python blocks run in a subprocess, bash blocks with ``bash -e``, each in its own empty directory (with the
repository's ``examples/`` and ``benchmarks/`` linked in, as a reader in the repository root has them) and the
interpreter's environment first on ``PATH``; a block that names ``results/`` gets a copy of the repository's
``results/`` (it reads the tracked files and writes beside them, as in the repository root). ``HIGHWAY_LC_QUICK=1``
caps their timesteps and episodes (:mod:`highway_lc.quick`). Fenced blocks may be indented (in a list item).

The blocks not run: the set-up ones listed in :data:`SETUP_BLOCKS`, and those whose source carries the marker
line :data:`NOT_RUN_MARK` right above the fence, with its reason; :data:`NOT_RUN` lists them and a test checks
the two agree. Any other block that holds a command must be a ``bash`` / ``python`` block (a ``text`` block
with a command fails a test). The README's blocks are in the default suite; the docs' (more of them, some
training: minutes) are slow tests, which ``.ci/run`` runs.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FENCE = re.compile(r"^([ \t]*)```(python|bash|console|sh)[ \t]*\n(.*?)^\1```[ \t]*$", re.S | re.M)
#: Any fenced block of a page (the language may be empty or ``text``).
ANY_FENCE = re.compile(r"^([ \t]*)```([\w{}-]*)[^\n]*\n(.*?)^\1```[ \t]*$", re.S | re.M)
#: A line of a block that a reader would run.
COMMAND = re.compile(r"^(\$ )?(highway-lc|python|bash|pip|nice|NUMBA_\w+=\S+ python) ", re.M)
#: The marker, on the line right above a fence (a MyST comment: in the source, not in the site), of a block
#: the suite does not run; the reason follows it.
NOT_RUN_MARK = "% not run by the docs test:"
#: The marked blocks, (page, start of the block's first line) -> why not. Keep it short: every other block runs.
NOT_RUN = {
    ("docs/baselines.md", "highway-lc evaluate --policy {keep,"): "a synopsis: placeholders, [optional] parts",
    ("docs/training.md", "highway-lc experiment --spec configs/experiments/paper.yaml"):
        "five multi-seed experiments, each many trainings even in quick mode (model_card.md runs the small one)",
    ("docs/experiment_log.md", "highway-lc experiment --spec configs/experiments/two_changes_short_transfer.yaml"):
        "a multi-seed experiment, as above",
    ("docs/experiment_log.md", "bash scripts/levels.sh 300"):
        "the script cds to the repository and writes into its results/levels/ (tens of batched runs)",
    ("docs/training.md", "python -m rl_zoo3.train --algo ppo"):
        "rl-zoo3's own command line, which quick mode cannot shrink: tests/test_zoo.py runs it with small budgets",
    ("docs/training.md", "highway-lc tune --config configs/ppo_paper.yaml"):
        "a Ray cluster (--address): tests/test_ray.py runs tune and the ray executor on a local Ray",
    ("docs/stress.md", "highway-lc stress --out results/stress --jobs 0"):
        "the whole suite: over 200 episodes even in quick mode (the page's next block runs a part of it)",
}  # fmt: skip
#: The install commands (they change the environment the suite runs in): listed, never run.
SETUP = "pip install torch==2.13.0\npip install -e .\n"
SETUP_BLOCKS = {("README.md", SETUP), ("docs/getting_started.md", SETUP)}
LINKED = ("examples", "benchmarks")


def doc_files() -> list[Path]:
    skip = ("_build", "_generated", "_autosummary")
    docs = [p for p in sorted((ROOT / "docs").rglob("*.md")) if not any(s in p.parts for s in skip)]
    return [ROOT / "README.md", *docs]


def _marked(text: str, start: int) -> bool:
    """Whether the line right above offset ``start`` (a fence) is the :data:`NOT_RUN_MARK` marker."""
    above = text[:start].rstrip("\n").rpartition("\n")[2]
    return above.strip().startswith(NOT_RUN_MARK)


def _code(match: re.Match) -> str:
    """A fenced block's code without the fence's indentation."""
    return textwrap.dedent(match.group(3)) if match.group(1) else match.group(3)


def blocks(path: Path) -> list[tuple[str, str]]:
    """``(language, code)`` of every runnable fenced block of ``path`` (not those marked not run)."""
    text = path.read_text()
    return [(m.group(2), _code(m)) for m in FENCE.finditer(text) if not _marked(text, m.start())]


def not_run_blocks(path: Path) -> dict[str, str]:
    """``{first line: reason}`` of the blocks of ``path`` marked not run."""
    text = path.read_text()
    found = {}
    for m in ANY_FENCE.finditer(text):
        if _marked(text, m.start()):
            reason = text[: m.start()].rstrip("\n").rpartition("\n")[2].strip()[len(NOT_RUN_MARK) :].strip()
            found[_code(m).splitlines()[0]] = reason
    return found


def unrun_commands(path: Path) -> list[str]:
    """The first command line of every block of ``path`` that holds a command but is neither run nor marked."""
    text = path.read_text()
    found = []
    for m in ANY_FENCE.finditer(text):
        if m.group(2) in ("python", "bash", "console", "sh") or _marked(text, m.start()):
            continue
        command = COMMAND.search(_code(m))
        if command:
            found.append(_code(m)[command.start() :].splitlines()[0])
    return found


def cases(readme: bool) -> list:
    params = []
    for path in doc_files():
        name = str(path.relative_to(ROOT))
        if (name == "README.md") != readme:
            continue
        for i, (language, code) in enumerate(blocks(path)):
            if (name, code) in SETUP_BLOCKS:
                continue
            params.append(pytest.param(language, code, id=f"{name}:{i}"))
    return params


def run_block(language: str, code: str, cwd: Path) -> subprocess.CompletedProcess:
    for name in LINKED:
        (cwd / name).symlink_to(ROOT / name)
    if "results/" in code:  # a copy: the block writes there too
        shutil.copytree(ROOT / "results", cwd / "results", symlinks=True)
    env = dict(os.environ, HIGHWAY_LC_QUICK="1", MPLBACKEND="Agg")
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    if language == "python":
        argv = [sys.executable, "-c", code]
    else:  # console blocks: the commands without their prompts
        lines = code.splitlines()
        if language == "console":
            lines = [line[2:] for line in lines if line.startswith("$ ")]
        argv = ["bash", "-e", "-c", "\n".join(lines)]
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=1500)


def check(language: str, code: str, tmp_path: Path) -> None:
    result = run_block(language, code, tmp_path)
    assert result.returncode == 0, f"{language} block failed:\n{code}\n--- stderr:\n{result.stderr[-4000:]}"


@pytest.mark.parametrize(("language", "code"), cases(readme=True))
def test_readme_block_runs(language: str, code: str, tmp_path: Path) -> None:
    check(language, code, tmp_path)


@pytest.mark.slow(
    reason="every docs page's code blocks, some of them trainings in quick mode (minutes); CI runs them (.ci/run)"
)
@pytest.mark.parametrize(("language", "code"), cases(readme=False))
def test_docs_block_runs(language: str, code: str, tmp_path: Path) -> None:
    check(language, code, tmp_path)


def test_setup_blocks_are_the_listed_ones() -> None:
    """The exempt blocks exist exactly as listed, and no other block installs anything."""
    found = {(str(p.relative_to(ROOT)), code) for p in doc_files() for _, code in blocks(p)}
    assert SETUP_BLOCKS <= found, f"a listed set-up block changed or is gone: {SETUP_BLOCKS - found}"
    installs = {item for item in found if "pip install" in item[1]}
    assert installs == SETUP_BLOCKS, f"blocks that install but are not listed: {installs - SETUP_BLOCKS}"


def test_not_run_blocks_are_the_listed_ones() -> None:
    """The marked blocks are exactly :data:`NOT_RUN`, each with a reason in the page."""
    found = {(str(p.relative_to(ROOT)), first): why for p in doc_files() for first, why in not_run_blocks(p).items()}

    def listed(page: str, first: str) -> list[tuple[str, str]]:
        return [key for key in NOT_RUN if key[0] == page and first.startswith(key[1])]

    unlisted = [key for key in found if len(listed(*key)) != 1]
    assert not unlisted, f"blocks marked in the pages, not listed (once) in NOT_RUN: {unlisted}"
    unmarked = set(NOT_RUN) - {key for found_key in found for key in listed(*found_key)}
    assert not unmarked, f"NOT_RUN lists blocks that no page marks: {unmarked}"
    assert all(found.values()), f"a marker without its reason: {[k for k, v in found.items() if not v]}"


def test_every_command_block_is_run_or_marked() -> None:
    # A command in a ``text`` block would be exempt without saying so: it must be bash (run) or marked.
    found = {str(p.relative_to(ROOT)): unrun_commands(p) for p in doc_files()}
    found = {page: commands for page, commands in found.items() if commands}
    assert not found, f"command blocks neither run nor marked ({NOT_RUN_MARK} ...): {found}"


def test_the_markers_are_found(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text(
        f"{NOT_RUN_MARK} a cluster\n```bash\nhighway-lc tune --address A\n```\n\n"
        "- item\n\n  ```bash\n  highway-lc evaluate --policy keep\n  ```\n\n```text\nhighway-lc compare\n```\n"
    )
    assert not_run_blocks(page) == {"highway-lc tune --address A": "a cluster"}
    assert blocks(page) == [("bash", "highway-lc evaluate --policy keep\n")]
    assert unrun_commands(page) == ["highway-lc compare"]


def test_there_are_blocks_to_run() -> None:
    assert len(cases(readme=True)) >= 4 and len(cases(readme=False)) >= 8


def test_fence_parser_finds_a_block(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("text\n\n```bash\necho hi\n```\n\n```text\nnot run\n```\n\n```python\nprint(1)\n```\n")
    assert blocks(page) == [("bash", "echo hi\n"), ("python", "print(1)\n")]


def test_a_failing_block_fails(tmp_path: Path) -> None:
    assert run_block("bash", "false\necho never\n", tmp_path).returncode != 0

"""Every ``python`` and ``bash`` code block of the README and of the docs runs, as printed, in quick mode.

Python blocks run in a subprocess, bash blocks with ``bash -e``, each in its own empty directory (with the
repository's ``examples/`` and ``benchmarks/`` linked in, as a reader in the repository root has them) and the
interpreter's environment first on ``PATH``. ``HIGHWAY_LC_QUICK=1`` caps their timesteps and episodes
(:mod:`highway_lc.quick`). The only blocks not run are the set-up ones listed in :data:`SETUP_BLOCKS`, and a
test checks that each still exists exactly as listed. The README's blocks are in the default suite; the docs'
(more of them, some training) are slow tests.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FENCE = re.compile(r"^```(python|bash|console|sh)[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)
#: The install commands (they change the environment the suite runs in): listed, never run.
SETUP = "pip install torch==2.13.0\npip install -e .\n"
SETUP_BLOCKS = {("README.md", SETUP), ("docs/getting_started.md", SETUP)}
LINKED = ("examples", "benchmarks")


def doc_files() -> list[Path]:
    skip = ("_build", "_generated", "_autosummary")
    docs = [p for p in sorted((ROOT / "docs").rglob("*.md")) if not any(s in p.parts for s in skip)]
    return [ROOT / "README.md", *docs]


def blocks(path: Path) -> list[tuple[str, str]]:
    """``(language, code)`` of every runnable fenced block of ``path``."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(path.read_text())]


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


def test_there_are_blocks_to_run() -> None:
    assert len(cases(readme=True)) >= 4 and len(cases(readme=False)) >= 8


def test_fence_parser_finds_a_block(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("text\n\n```bash\necho hi\n```\n\n```text\nnot run\n```\n\n```python\nprint(1)\n```\n")
    assert blocks(page) == [("bash", "echo hi\n"), ("python", "print(1)\n")]


def test_a_failing_block_fails(tmp_path: Path) -> None:
    assert run_block("bash", "false\necho never\n", tmp_path).returncode != 0

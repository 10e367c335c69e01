"""The README and the documentation: short README, generated tables in sync, the Sphinx site builds with -W."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

from highway_lc.config import default_config

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"


def make_tables():
    spec = importlib.util.spec_from_file_location("make_tables", ROOT / "scripts" / "make_tables.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules["make_tables"] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_readme_is_short_and_has_no_issue_numbers() -> None:
    text = README.read_text()
    assert len(text.splitlines()) <= 200
    assert not re.search(r"issue \d+|#\d+", text, re.I), re.search(r"issue \d+|#\d+", text, re.I)


def test_readme_names_every_example() -> None:
    text = README.read_text()
    scripts = sorted((ROOT / "examples").glob("*.py"))
    assert scripts
    missing = [p.name for p in scripts if f"examples/{p.name}" not in text]
    assert not missing, f"examples not named in the README: {missing}"


def test_readme_headline_table_is_generated_from_the_tracked_results() -> None:
    tables = make_tables()
    text = README.read_text()
    start, end = tables.readme_block(text)
    assert text[start:end] == tables.headline_for_readme()
    assert tables.main(["--check"]) == 0


def test_check_fails_on_an_edited_table(tmp_path: Path, monkeypatch) -> None:
    tables = make_tables()
    edited = tmp_path / "README.md"
    edited.write_text(README.read_text().replace("| 1000 |", "| 999 |", 1))
    monkeypatch.setattr(tables, "README", edited)
    assert tables.main(["--check"]) == 1


def test_config_tables_hold_every_key_with_unit_and_range(tmp_path: Path) -> None:
    tables = make_tables()
    text = "".join(path.read_text() for path in tables.write_tables(tmp_path))
    for key in default_config():
        assert f"| `{key}` |" in text, key
    assert "| `traffic_density` | `25.0` | veh/km/lane | [1, 80] |" in text


@pytest.mark.slow(reason="the Sphinx build of the whole site (a few minutes); CI runs it (.ci/run)")
def test_sphinx_site_builds_without_warnings(tmp_path: Path) -> None:
    out = tmp_path / "html"
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(ROOT / "docs"), str(out)],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert result.returncode == 0, result.stderr[-5000:]
    html = "".join(p.read_text() for p in out.rglob("*.html"))
    missing = [key for key in default_config() if key not in html]
    assert not missing, f"config keys absent from the built site: {missing}"
    for page in ("getting_started", "envs_highway_env", "model_card", "cli", "api", "results"):
        assert (out / f"{page}.html").is_file(), page
    assert "--timesteps" in (out / "cli.html").read_text()  # sphinx-argparse rendered the parser


def test_every_generated_include_is_written_and_reads_tracked_files() -> None:
    tables = make_tables()
    written = {table.name for table in tables.TABLES} | set(tables.config_tables())
    pages = sorted((ROOT / "docs").glob("*.md"))
    included = {m.group(1) for p in pages for m in re.finditer(r"\{include\} _generated/(\w+)\.md", p.read_text())}
    assert included and included <= written, f"pages include tables make_tables.py does not write: {included - written}"
    tracked = set(subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split())
    untracked = [p for table in tables.TABLES for p in table.inputs if p not in tracked]
    assert not untracked, f"tables generated from files git does not track: {untracked}"

"""Sphinx configuration: MyST Markdown pages, the furo theme, autodoc/autosummary and sphinx-argparse.

Builds offline (no intersphinx, no remote images): ``python -m sphinx -W --keep-going -b html docs docs/_build/html``.
The result and config tables are generated from the tracked result files and the config schema first
(``scripts/make_tables.py``), into ``docs/_generated/`` (not tracked).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import make_tables  # noqa: E402

import highway_lc  # noqa: E402

make_tables.write_tables()
# autosummary writes a stub per module into _autosummary/ (not tracked) and never deletes one: the stub of a module
# that moved would fail the next build (-W) in that checkout. The folder is generated whole each build: start afresh.
shutil.rmtree(Path(__file__).parent / "_autosummary", ignore_errors=True)

project = "highway-lc"
author = "highway-lc contributors"
copyright = "highway-lc contributors, MIT License"
release = version = getattr(highway_lc, "__version__", "0.1.0")

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.viewcode",
    "sphinxarg.ext",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "_generated", "Thumbs.db", ".DS_Store"]
templates_path = ["_templates"]
myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3

autosummary_generate = True
autosummary_imported_members = False
# Each name documented once, where it is defined: the packages' __all__ re-export their modules' names.
autodoc_default_options = {"members": True, "ignore-module-all": True}
# Methods without a docstring of their own (gymnasium's step, reset, ...) show none rather than the parent's.
autodoc_inherit_docstrings = False
autodoc_typehints = "description"
autodoc_member_order = "bysource"
# The shipped modules import heavy optional dependencies lazily; these are the ones imported at module level.
autodoc_mock_imports = ["libsumo", "sumolib", "ray", "rl_zoo3"]

html_theme = "furo"
html_title = "highway-lc"
html_static_path: list[str] = []

# The docstrings are written to read as plain text too: a ``|x|`` there is an absolute value, not an RST
# substitution. Re-exports (``highway_lc.SafetyShield`` is ``highway_lc.policies.shield.SafetyShield``)
# make short cross-references ambiguous; either name is right.
suppress_warnings = ["ref.python"]


def _escape_bars(app, what, name, obj, options, lines: list[str]) -> None:
    for i, line in enumerate(lines):
        if "|" in line and not line.lstrip().startswith(("+", "|")):  # grid tables keep theirs
            lines[i] = line.replace("|", r"\|")


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _escape_bars)

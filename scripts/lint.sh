#!/usr/bin/env bash
# Lint, format check and type check (what .ci/run and the pre-commit hooks run), in the set-up .venv.
set -euo pipefail
cd "$(dirname "$0")/.."
. .venv/bin/activate
ruff check .
ruff format --check .
mypy

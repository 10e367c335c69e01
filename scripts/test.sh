#!/usr/bin/env bash
# Set up (if needed, with every extra: setup.sh --test) and run the fast test suite; extra arguments go to pytest (e.g. -m slow).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --test
. .venv/bin/activate
python -m pytest -q "$@"

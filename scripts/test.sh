#!/usr/bin/env bash
# Set up (if needed, with every extra: setup.sh --test) and run the fast test suite; extra arguments go to pytest (e.g. -m slow).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --test
. .venv/bin/activate
# One pytest worker per core (pytest-xdist): the suite is CPU-bound, and its tests are independent (each uses its
# own tmp_path and seeds). PYTEST_WORKERS=1 runs it in one process.
python -m pytest -q -n "${PYTEST_WORKERS:-auto}" "$@"

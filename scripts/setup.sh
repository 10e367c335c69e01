#!/usr/bin/env bash
# Create .venv and install highway-lc with its test, sumo, zoo (rl-zoo3), ray and docs extras. Safe to rerun.
# torch's CPU wheel is installed first (pinned 2.13.0, which this kind of machine serves locally), so the
# package's open `torch>=2.1` range is already met and pip never pulls a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
. .venv/bin/activate
python -m pip install --quiet --upgrade pip 2>/dev/null || true
if ! python -c "import torch" 2>/dev/null; then
  python -m pip install --quiet "torch==2.13.0" \
    || echo "setup: torch==2.13.0 is not available here; pip will pick a torch build for the package" >&2
fi
python -m pip install --quiet -e ".[test,sumo,zoo,ray,docs]"

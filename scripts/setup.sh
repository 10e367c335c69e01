#!/usr/bin/env bash
# Create .venv and install highway-lc. Safe to rerun.
#   bash scripts/setup.sh          the core install: what scripts/main.sh needs (train, evaluate, compare,
#                                  render on the highway-env and batched backends; <= 1.5 GB with CPU torch)
#   bash scripts/setup.sh --test   also every extra the tests exercise (test, sumo, zoo, ray, analysis,
#                                  tensorboard, docs; ~3.2 GB): what scripts/test.sh and .ci/run use
# torch's CPU wheel is installed first (pinned 2.13.0, which this kind of machine serves locally), so the
# package's open `torch>=2.1` range is already met and pip never pulls a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
  "") target="." ;;
  --test) target=".[test,sumo,zoo,ray,analysis,tensorboard,docs]" ;;
  *) echo "setup: unknown option $1 (use: bash scripts/setup.sh [--test])" >&2; exit 2 ;;
esac
PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
. .venv/bin/activate
python -m pip install --quiet --upgrade pip 2>/dev/null || true
if ! python -c "import torch" 2>/dev/null; then
  python -m pip install --quiet "torch==2.13.0" \
    || echo "setup: torch==2.13.0 is not available here; pip will pick a torch build for the package" >&2
fi
python -m pip install --quiet -e "$target"
# The batched backend's kernels compile once per install (~3 min): now, so that no first training or evaluation
# pays it (and parallel test workers do not each compile them). --portable: for any x86-64 CPU, into
# highway_lc/backends/batched/kernels/ (a wheel built from this tree ships them; an empty kernel cache installs
# them instead of compiling), kept until the kernels' sources change. They run as fast as a host compile
# (benchmarks/PROFILE.md, section 7). SETUP_NO_COMPILE=1 skips it.
if [ -z "${SETUP_NO_COMPILE:-}" ]; then
  highway-lc compile --portable
fi

#!/usr/bin/env bash
# Set up (if needed), then the main job: one episode of the change-at-once policy, its metrics as JSON.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
highway-lc run --action 2 --seed 0

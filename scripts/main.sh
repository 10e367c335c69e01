#!/usr/bin/env bash
# Set up (if needed), then the main job: the shipped Safe PPO policy and the rule-based baselines on the
# same 20 seeded episodes (the paper's Table II, small; thresholds tuned by `highway-lc sweep-baseline`, see the
# README), and a GIF of the shipped policy.
# Outputs in results/main/: table2.md, table2.csv, results.json, safe_ppo.gif.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
EPISODES=${EPISODES:-20}
highway-lc compare --policies pretrained+shield ttc:2 gap:5 --episodes "$EPISODES" --jobs 0 --seed 20000000 --out results/main
highway-lc render --policy pretrained --shield --seed 20000022 --max-seconds 12 --out results/main/safe_ppo.gif  # the GIF of the README (made with the 30k model, results/history_30k: its shield aborts the first change)

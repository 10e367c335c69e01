#!/usr/bin/env bash
# The difficulty ladder on the tuning seeds (30,000,000+), per level, into results/levels/LEVEL/ (the
# README's "Difficulty ladder" table):
#   1. on the batched backend (hundreds of episodes a second; the same outcome as highway-env on every seed):
#      keep, change and change+shield (references/), the TTC and gap sweeps (ttc.json, gap.json);
#   2. a highway-env spot check (the reference backend) of the tuned rules and change+shield on the first
#      SPOT seeds, against the batched backend on the same seeds (spot/sim_to_sim.md);
#   3. the table of every level: results/levels/ladder.md (python -m highway_lc.experiments.comparisons.levels).
# Usage: bash scripts/levels.sh [EPISODES] [LEVEL ...]   (default 300 episodes; levels: default hard harder two_changes two_changes_short)
# SPOT=0 skips the spot check; OUT=DIR writes elsewhere; finished steps are skipped (delete a level's directory to rerun it).
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${1:-300}
shift || true
LEVELS=${*:-default hard harder two_changes two_changes_short}
SPOT=${SPOT:-20}
HLC=${HLC:-.venv/bin/highway-lc}
PYTHON=${PYTHON:-.venv/bin/python}
OUT=${OUT:-results/levels}
SEED=30000000
for level in $LEVELS; do
  out=$OUT/$level
  config=configs/levels/$level.yaml
  mkdir -p "$out"
  run=(--config "$config" --episodes "$EPISODES" --seed $SEED --no-progress --backend batched)
  [ -f "$out/references/results.json" ] || $HLC compare --policies keep change change+shield "${run[@]}" \
    --out "$out/references" > /dev/null
  [ -f "$out/ttc.json" ] || $HLC sweep-baseline ttc --thresholds 1 1.5 2 3 4 5 "${run[@]}" --json "$out/ttc.json"
  [ -f "$out/gap.json" ] || $HLC sweep-baseline gap --thresholds 5 10 15 20 25 30 "${run[@]}" --json "$out/gap.json"
  if [ "$SPOT" -gt 0 ] && [ ! -f "$out/spot/sim_to_sim.md" ]; then
    best() { "$PYTHON" -c "import json, sys; print(f\"{json.load(open(sys.argv[1]))['best_threshold']:g}\")" "$1"; }
    policies=(ttc:"$(best "$out/ttc.json")" gap:"$(best "$out/gap.json")" change+shield)
    spot=(--policies "${policies[@]}" --config "$config" --episodes "$SPOT" --seed $SEED --no-progress)
    [ -f "$out/spot/highway_env/results.json" ] || $HLC compare "${spot[@]}" --out "$out/spot/highway_env" > /dev/null
    [ -f "$out/spot/batched/results.json" ] || $HLC compare "${spot[@]}" --backend batched --out "$out/spot/batched" > /dev/null
    $HLC sim-to-sim --highway-env "$out/spot/highway_env/results.json" --batched "$out/spot/batched/results.json" \
      --out "$out/spot" > /dev/null
  fi
done
"$PYTHON" -m highway_lc.experiments.comparisons.levels "$OUT" $LEVELS

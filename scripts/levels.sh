#!/usr/bin/env bash
# The difficulty ladder's rules on the tuning seeds (30,000,000+): keep, change, and the TTC and gap
# thresholds, per level, into results/levels/LEVEL/ (the README's "Difficulty ladder" table).
# Usage: bash scripts/levels.sh [EPISODES] [LEVEL ...]   (default 20 episodes; levels default hard two_changes)
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${1:-20}
shift || true
LEVELS=${*:-default hard two_changes}
HLC=${HLC:-.venv/bin/highway-lc}
for level in $LEVELS; do
  out=results/levels/$level
  mkdir -p "$out"
  for policy in keep change; do
    [ -f "$out/$policy.json" ] || $HLC evaluate --policy $policy --config configs/levels/$level.yaml \
      --episodes "$EPISODES" --seed 30000000 --no-progress --json "$out/$policy.json" > /dev/null
  done
  [ -f "$out/ttc.json" ] || $HLC sweep-baseline ttc --thresholds 1.5 2 3 --config configs/levels/$level.yaml \
    --episodes "$EPISODES" --seed 30000000 --no-progress --json "$out/ttc.json"
  [ -f "$out/gap.json" ] || $HLC sweep-baseline gap --thresholds 5 10 --config configs/levels/$level.yaml \
    --episodes "$EPISODES" --seed 30000000 --no-progress --json "$out/gap.json"
done

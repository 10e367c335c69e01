#!/bin/bash
# Issue 17's small sweep, on training seed 0 (the winner's run is the shield group's seed 0 of
# highway_lc/configs/experiments/paper.yaml), judged on the 200 validation seeds 15,000,000..199
# (batched backend, full episodes to the exit), with and without the shield at test.
# Usage: bash scripts/issue17_sweep.sh [OUT]     (default runs/issue17_sweep; ~17 min per run on 2 idle cores,
# resumable: rerun to continue; finished runs and evaluations are skipped)
set -euo pipefail
OUT=${1:-runs/issue17_sweep}
mkdir -p "$OUT/validation"
COMMON=(--config configs/ppo_paper.yaml --backend batched --timesteps 2000000 --seed 0 --no-progress
        --set env.terminate_on_success=true --set eval_freq=100000 --set checkpoint_freq=100000
        --set n_steps=64 --set batch_size=256)
train() {  # NAME ARGS...: train into OUT/NAME unless finished, resuming from a checkpoint
  local name=$1; shift
  local dir="$OUT/$name" mode=()
  if [ -f "$dir/metrics.json" ] && grep -q '"finished": true' "$dir/metrics.json"; then return; fi
  [ -f "$dir/checkpoint.json" ] && mode=(--resume)
  highway-lc train "${COMMON[@]}" --out "$dir" "${mode[@]}" "$@"
}
train lr1e-4_rp1   --set learning_rate=1e-4 --set shield_penalty=-1
train lr1e-4_rp10  --set learning_rate=1e-4 --set shield_penalty=-10
train lr4e-4_rp10  --set learning_rate=4e-4 --set shield_penalty=-10     # the choice
train lr4e-4_rp100 --set learning_rate=4e-4 --set shield_penalty=-100
train lr4e-4_noshield --set learning_rate=4e-4 --no-shield
for name in lr1e-4_rp1 lr1e-4_rp10 lr4e-4_rp10 lr4e-4_rp100 lr4e-4_noshield; do
  for shield in "" --shield; do
    json="$OUT/validation/${name}${shield:+_shield}.json"
    [ -f "$json" ] || highway-lc evaluate --policy "$OUT/$name/final_model.zip" $shield --episodes 200 \
        --seed 15000000 --backend batched --no-progress --json "$json"
  done
done
for t in 2 3; do
  json="$OUT/validation/ttc$t.json"
  [ -f "$json" ] || highway-lc evaluate --policy ttc --threshold $t --episodes 200 --seed 15000000 --backend batched --no-progress --json "$json"
done

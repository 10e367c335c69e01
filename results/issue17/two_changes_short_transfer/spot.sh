#!/bin/bash
# the level's chosen model on the first 100 test seeds, highway-env and batched, with and without the shield
export PYTHONPATH=/work/wt/exp6 NUMBA_NUM_THREADS=1
cd /work/runs/i17/campaign_tt/two_changes_short
for b in batched highway-env; do
  for sh in "" "--shield"; do
    n=safe_ppo${sh:+_shield}
    /work/main/.venv/bin/python -m highway_lc.cli evaluate --policy safe_ppo.zip $sh --config configs/levels/two_changes_short.yaml --episodes 100 --seed 20000000 --backend $b --no-progress --json spot_highway_env/$b/$n.json > spot_highway_env/$b-$n.log 2>&1
  done
done
(cd spot_highway_env && /work/main/.venv/bin/python -m highway_lc.cli sim-to-sim --highway-env highway-env/*.json --batched batched/*.json --out . > sim.log 2>&1)

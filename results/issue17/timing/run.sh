#!/bin/bash
# A whole 2 M-step run of paper_batched.yaml's default level (training seed 0, with the shield), alone on the idle
# machine (every other job stopped): the argv of Experiment.train for that run. Measured: results/issue17/timing/metrics.json.
rm -rf runs/timing_2m
/usr/bin/time -v highway-lc train --config configs/ppo_paper.yaml --out runs/timing_2m --seed 0 --timesteps 2000000 --backend batched --n-envs 64 \
  --set shield_penalty=-10.0 --set env.terminate_on_success=true --set eval_freq=100000 --set checkpoint_freq=100000 --set n_steps=64 --set batch_size=256 --set learning_rate=4e-4 --no-progress 
echo "rc=$?"

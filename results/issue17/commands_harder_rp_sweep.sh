# Level harder, R_p swept (session 8): training seed 1, the experiment's train argv with shield_penalty changed
# (-30, -100), run in a scratch directory and stopped at 1.43 M steps; then the latest checkpoint on the 200
# validation seeds. The runs are not committed.
for rp in -30 -100; do
  highway-lc train --config configs/ppo_paper.yaml --out runs/rp${rp#-}_seed1 --seed 1 --timesteps 2000000 --backend batched --n-envs 64 \
    --set shield_penalty=$rp --set env.terminate_on_success=true --set eval_freq=100000 --set checkpoint_freq=100000 --set n_steps=64 --set batch_size=256 --set learning_rate=4e-4 \
    --set 'env={"distance_to_exit": 200.0, "traffic_density": 45.0, "onramp_position": 20.0, "missed_exit_reward": -50.0}' --no-progress
  highway-lc evaluate --policy runs/rp${rp#-}_seed1/checkpoints/model_001433600.zip --config configs/levels/harder.yaml --shield --shield-penalty -10 \
    --episodes 200 --seed 15000000 --backend batched --no-progress --json val_rp${rp#-}_seed1_1433600.json
done

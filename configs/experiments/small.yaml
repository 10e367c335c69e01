# Issue 17's experiment with tiny budgets on the highway-env backend (the same stages as paper.yaml; measured
# here: 50-80 minutes a level on a 2-core machine shared at load 8-12, the episodes dominate):
# Usage: highway-lc experiment --spec configs/experiments/small.yaml --out results/experiment_small
# 2,048 timesteps per run teach PPO nothing much: this checks the pipeline end to end and shows the
# levels' difficulty (the rules' rates per level), not what training at scale reaches.

levels:
  default: configs/levels/default.yaml
  hard: configs/levels/hard.yaml
groups:
  shield: {shield: true, seeds: [0, 1]}
  no_shield: {shield: false, seeds: [0]}
shipped_group: shield

train_config: configs/ppo_paper.yaml
train_backend: highway-env
timesteps: 2048
n_envs: 2
shield_penalty: -1.0          # R_p
train_set:
  - env.terminate_on_success=true
  - eval_freq=1024
  - eval_episodes=3
  - checkpoint_freq=1024
  - tensorboard=false

tuning: {episodes: 10, seed: 30000000, ttc: [2, 3], gap: [5, 10]}
validation: {backend: highway-env, episodes: 5, seed: 15000000}
test: {backend: highway-env, episodes: 10, seed: 20000000}
reference:
  - {backend: highway-env, episodes: 10, seed: 20000000}
  - {backend: sumo, episodes: 3, seed: 20000000}
jobs: 1
bootstrap_reps: 2000

# Level harder, Safe PPO with a curriculum on the shield's penalty R_p: stage 1 (group shield) is the
# harder level's PPO run (R_p = -10, the default level's choice: the policy reaches the exit but leaves
# the timing of its change to the shield, 22-33% collisions without it at test); stage 2 (group
# curriculum) continues each seed's stage-1 model for 2 M more steps at R_p = -30, a fresh optimizer and
# learning-rate schedule. Why: from scratch R_p = -30 collapsed to never changing (early on the shield
# replaces often, and each replacement then costs more than a missed exit), but a policy that already
# changes in time pays R_p only where its own timing is wrong, so the larger penalty teaches the timing.
# Every evaluation batched. Each run: 2 M steps, ~14 min with two runs side by side on this 2-core machine
# (runs/*/metrics.json).
# Usage: highway-lc experiment --spec configs/experiments/harder_curriculum.yaml --out results/issue17_curriculum

levels:
  harder: configs/levels/harder.yaml
groups:
  shield: {shield: true, seeds: [0, 1, 2, 3, 4]}
  curriculum: {shield: true, seeds: [0, 1, 2, 3, 4], init_from: shield, shield_penalty: -30.0}
shipped_group: curriculum     # the shipped model is the curriculum group's run with the best validation score

train_config: configs/ppo_paper.yaml   # the paper's Table I, with the overrides of train_set (paper.yaml says why)
train_backend: batched
timesteps: 2000000
n_envs: 64
shield_penalty: -10.0         # R_p of stage 1 (the sweep's choice on the default level)
train_set:
  - env.terminate_on_success=true
  - eval_freq=100000
  - checkpoint_freq=100000
  - n_steps=64
  - batch_size=256
  - learning_rate=4e-4

tuning:
  {backend: batched, episodes: 300, seed: 30000000, ttc: [1, 1.5, 2, 3, 4, 5], gap: [5, 10, 15, 20, 25, 30]}
validation: {backend: batched, episodes: 200, seed: 15000000}
test: {backend: batched, episodes: 1000, seed: 20000000}
reference:
  - {backend: batched, episodes: 1000, seed: 20000000}
jobs: 1
bootstrap_reps: 50000

# The default level with harder_curriculum.yaml's curriculum: stage 1 (group shield) is paper_batched.yaml's
# shielded group (R_p = -10: 100% / 0% with the shield at test, but 1.5-8.4% collisions without it, 2 of 5
# seeds above issue 17's 5%); stage 2 (group curriculum) continues each seed's stage-1 model for 2 M more
# steps at R_p = -30 (fresh optimizer and learning-rate schedule), so that the policy pays more for each
# change the shield has to refuse. Every evaluation batched.
# Usage: highway-lc experiment --spec configs/experiments/default_curriculum.yaml --out results/issue17_default_curriculum

levels:
  default: configs/levels/default.yaml
groups:
  shield: {shield: true, seeds: [0, 1, 2, 3, 4]}
  curriculum: {shield: true, seeds: [0, 1, 2, 3, 4], init_from: shield, shield_penalty: -30.0}
shipped_group: curriculum     # the shipped model is the curriculum group's run with the best validation score

train_config: configs/ppo_paper.yaml   # the paper's Table I, with the overrides of train_set (paper.yaml says why)
train_backend: batched
timesteps: 2000000
n_envs: 64
shield_penalty: -10.0         # R_p of stage 1 (the sweep's choice)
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

# Level two_changes_short (two lane changes in 300 m of dense traffic), Safe PPO fine-tuned from the shipped
# model (the default level's curriculum policy): every run starts from its networks (`init_from: pretrained`),
# a fresh optimizer and learning-rate schedule, and trains 2 M steps on this level at R_p = -10. Why not from
# scratch: from scratch (R_p = -10, 2 seeds, results/issue17/two_changes_short_probe/) PPO collapsed to never
# changing lanes by 0.3 M steps: a random policy starts and aborts changes without completing two of them in
# 300 m, so changing only costs (comfort, shield penalties) and keeping the lane became the optimum. The
# shipped model already changes lanes and times its gaps (75.5% success behind the shield on this level's
# validation seeds, untrained here), so the level's training starts where changes pay.
# Group no_shield is the ablation: the same fine-tuning without the shield in training (3 seeds).
# Every evaluation batched. Each run: 2 M steps, ~12 min on this 2-core machine (runs/*/metrics.json).
# Usage: highway-lc experiment --spec configs/experiments/two_changes_short_transfer.yaml --out results/issue17_two_changes

levels:
  two_changes_short: configs/levels/two_changes_short.yaml
groups:
  transfer: {shield: true, seeds: [0, 1, 2, 3, 4], init_from: pretrained}
  no_shield: {shield: false, seeds: [0, 1, 2], init_from: pretrained}
shipped_group: transfer       # the level's model is the transfer group's run with the best validation score

train_config: configs/ppo_paper.yaml   # the paper's Table I, with the overrides of train_set (paper.yaml says why)
train_backend: batched
timesteps: 2000000
n_envs: 64
shield_penalty: -10.0         # R_p (the sweep's choice on the default level; the curriculum's stage 1)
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
train_jobs: 2

# The partial spec run for results/issue17/harder: paper_batched.yaml's settings on level harder, 2 shielded
# training seeds (the session's compute), every evaluation batched. The trainings ran with the same argv as
# Experiment.train, two side by side (/work/runs/i17/train_harder.sh), then this spec's experiment command.

levels:
  harder: configs/levels/harder.yaml
groups:
  shield: {shield: true, seeds: [0, 1]}
shipped_group: shield         # the shipped model is the shield group's run with the best validation score

train_config: configs/ppo_paper.yaml   # the paper's Table I, with the overrides of train_set (paper.yaml says why)
train_backend: batched
timesteps: 2000000
n_envs: 64
shield_penalty: -10.0         # R_p, chosen by the sweep (scripts/issue17_sweep.sh)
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

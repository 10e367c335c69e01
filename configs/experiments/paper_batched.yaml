# Issue 17 at paper scale on the default level, every evaluation on the batched backend: paper.yaml without
# its other levels and its highway-env and SUMO references (the batched backend gives the same outcome as
# highway-env on every seed of the cross-backend table; the references are what paper.yaml adds). 5
# training seeds with the shield and 3 without, 2 M timesteps each: about 2.5 hours on 2 cores.
# Usage: highway-lc experiment --spec configs/experiments/paper_batched.yaml --out results/issue17
# (rerun the same command to continue after an interruption: finished steps are skipped).

levels:
  default: configs/levels/default.yaml
groups:
  shield: {shield: true, seeds: [0, 1, 2, 3, 4]}
  no_shield: {shield: false, seeds: [0, 1, 2]}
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

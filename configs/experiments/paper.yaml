# Issue 17 at paper scale: every level of the difficulty ladder, 5 training seeds with the shield and 3
# without, >= 2 M timesteps per run on the batched backend, every final model on 1,000 test seeds, the
# chosen model and the tuned rules on 1,000 highway-env and 300 SUMO test seeds.
# Usage: highway-lc experiment --spec configs/experiments/paper.yaml --out results/issue17
# (rerun the same command to continue after an interruption: finished steps are skipped).
# Needs the batched backend's `--backend batched` for train and evaluate (issue 13).

levels:                       # the paper's scenario and the two levels of the ladder where the tuned rules fail
  default: configs/levels/default.yaml
  harder: configs/levels/harder.yaml
  two_changes_short: configs/levels/two_changes_short.yaml
groups:
  shield: {shield: true, seeds: [0, 1, 2, 3, 4]}
  no_shield: {shield: false, seeds: [0, 1, 2]}
shipped_group: shield         # the shipped model is the shield group's run with the best validation score

train_config: configs/ppo_paper.yaml   # the paper's Table I
train_backend: batched
timesteps: 2000000
n_envs: 64                    # envs of the batch (a setting the Table I run does not fix; see issue 17's sweep)
shield_penalty: -10.0         # R_p, the shield's penalty (the paper gives no value): chosen by the sweep (scripts/issue17_sweep.sh)
train_set:                    # --set KEY=VALUE of every run
  - env.terminate_on_success=true   # the paper's code ends a training episode when the change completes
  - eval_freq=100000
  - checkpoint_freq=100000
  # Table I's N*T: 8 workers x 512 = 4,096 samples per update; with 64 envs, 64 steps each (Table I's
  # n_steps 512 with 64 envs gives only 61 updates in 2 M steps), a 256 minibatch (4x fewer, cheaper
  # gradient steps than 64) and the learning rate scaled with it, 4e-4 (linear scaling from 1e-4 at 64):
  # the small sweep of issue 17 (README, "Experiment") chose these; the Table I run is a reported row there.
  - n_steps=64
  - batch_size=256
  - learning_rate=4e-4

tuning:                       # the tuning seeds, on the batched backend (the same outcome as highway-env on every seed)
  {backend: batched, episodes: 300, seed: 30000000, ttc: [1, 1.5, 2, 3, 4, 5], gap: [5, 10, 15, 20, 25, 30]}
validation: {backend: batched, episodes: 200, seed: 15000000}   # chooses the shipped model
test: {backend: batched, episodes: 1000, seed: 20000000}        # every final model (the across-seeds table)
reference:                                                      # the chosen model and the tuned rules
  - {backend: batched, episodes: 1000, seed: 20000000}
  - {backend: highway-env, episodes: 1000, seed: 20000000}
  - {backend: sumo, episodes: 300, seed: 20000000}
jobs: 2
bootstrap_reps: 50000

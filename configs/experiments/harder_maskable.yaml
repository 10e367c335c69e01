# Level harder with MaskablePPO (the shield's masks instead of its replacements): paper_batched.yaml's
# settings plus algo=maskable-ppo, shielded training seeds only (masking needs the shield), every
# evaluation batched. Why: trained with PPO, whose catastrophic actions the shield replaces, the policy
# leaned on the replacements and lost its return on comfort (README, "harder"); with the masks the policy
# only ever chooses among the actions the shield allows, so there is no replacement to lean on.
# (Each run: 2 M steps, 34 min with two runs side by side on this 2-core machine: runs/*/metrics.json.)
# Usage: highway-lc experiment --spec configs/experiments/harder_maskable.yaml --out results/issue17_maskable

levels:
  harder: configs/levels/harder.yaml
groups:
  shield: {shield: true, seeds: [0, 1, 2, 3, 4]}
shipped_group: shield         # the shipped model is the shield group's run with the best validation score

train_config: configs/ppo_paper.yaml   # the paper's Table I, with the overrides of train_set (paper.yaml says why)
train_backend: batched
timesteps: 2000000
n_envs: 64
shield_penalty: -10.0         # R_p: never paid with the masks (the shield never replaces an action)
train_set:
  - algo=maskable-ppo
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

# Domain-randomised training (issue 32): the paper-scale run of configs/experiments/paper_batched.yaml (the
# paper's Table I with its train_set: 64 envs x 64 steps, minibatch 256, lr 4e-4, 2 M timesteps, an episode
# ending at the completed change) without the shield, its traffic at the stress ladders' nominal and middle
# levels (highway_lc/experiments/stress/ladders.py), one level per env of the batch, round-robin.
# Usage: highway-lc train --config configs/ppo_robust.yaml --out runs/robust
# (resume after an interruption: the same command with --resume).
# The periodic evaluation stays on the nominal traffic (the env keys).

total_timesteps: 2000000
n_envs: 64
backend: batched
shield: false                 # the target: the robust model without any shield
n_steps: 64
batch_size: 256
learning_rate: 4.0e-4
eval_freq: 100000
checkpoint_freq: 100000
env:
  terminate_on_success: true
domain_randomization:         # env i of the batch: item i % 7
  - {}                                                                              # nominal
  - {traffic_reaction_delay: 0.3}
  - {traffic_reaction_delay: 0.6}
  - {brake_check_rate: 0.02, brake_check_decel: 6.0, brake_check_duration: 1.5}
  - {brake_check_rate: 0.05, brake_check_decel: 6.0, brake_check_duration: 1.5}
  - {idm_spread: 0.1}
  - {idm_spread: 0.2}

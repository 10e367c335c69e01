# Domain-randomised training as the shipped model was trained (issue 32): its last (curriculum) stage, i.e.
# the shipped model's networks trained on for 2 M more steps behind the shield with R_p = -30 (the
# default_curriculum experiment's second group), with the stress ladders' nominal and middle levels mixed
# into the traffic, one level per env of the batch, round-robin. Evaluated without the shield, it is the
# robust model; configs/ppo_robust.yaml is the same mixture trained from scratch without the shield.
# Usage: highway-lc train --config configs/ppo_robust_shield.yaml --out runs/robust_shield   (--resume continues)

total_timesteps: 2000000
n_envs: 64
backend: batched
init_model: pretrained        # the shipped model's networks (stage 1 + curriculum of default_curriculum.yaml)
shield: true
shield_penalty: -30.0         # R_p of the curriculum stage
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

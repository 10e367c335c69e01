# Trained behind the worst-case shield (issue 32): the shipped model's networks trained on behind
# SafetyShield(mode="worst-case") (compiled in the batched backend), with R_p = -30 as the shipped model's
# curriculum stage, on traffic mixing the nominal level with the stress ladders' reaction latency and brake
# checks. The shipped policy, trained behind the model shield, proposes close merges that the worst-case check
# refuses (results/stress/worst_case/refusals.md); this run is to learn the gaps it accepts.
# Usage: highway-lc train --config configs/ppo_worst_case_shield.yaml --out runs/worst_case_shield   (--resume continues)

total_timesteps: 1000000
n_envs: 64
backend: batched
init_model: pretrained        # the shipped model's networks
shield: true
shield_mode: worst-case
shield_penalty: -30.0         # R_p of the shipped model's curriculum stage
n_steps: 64
batch_size: 256
learning_rate: 4.0e-4
eval_freq: 100000
checkpoint_freq: 100000
env:
  terminate_on_success: true
domain_randomization:         # env i of the batch: item i % 5
  - {}                                                                              # nominal
  - {traffic_reaction_delay: 0.3}
  - {traffic_reaction_delay: 0.6}
  - {brake_check_rate: 0.02, brake_check_decel: 6.0, brake_check_duration: 1.5}
  - {brake_check_rate: 0.05, brake_check_decel: 6.0, brake_check_duration: 1.5}

# Level harder with the paper's reward (no missed-exit term): 2 shielded training seeds at 2 M steps
levels:
  harder_paper_reward: configs/levels/harder_paper_reward.yaml
groups:
  shield: {shield: true, seeds: [0, 1]}
shipped_group: shield
train_config: configs/ppo_paper.yaml
train_backend: batched
timesteps: 2000000
n_envs: 64
shield_penalty: -10.0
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

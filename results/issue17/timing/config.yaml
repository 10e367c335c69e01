total_timesteps: 2000000
n_envs: 64
seed: 0
device: cpu
torch_threads: 1
backend: batched
algo: ppo
net_arch:
  pi:
  - 64
  - 64
  vf:
  - 64
  - 64
activation: tanh
n_steps: 64
batch_size: 256
n_epochs: 10
learning_rate: 0.0004
lr_schedule: linear
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
clip_range_schedule: constant
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
normalize_advantage: true
shield: true
shield_penalty: -10.0
eval_freq: 100000
eval_episodes: 10
eval_seed: 10000000
eval_at_start: true
checkpoint_freq: 100000
progress_bar: false
tensorboard: true
verbose: 0
env:
  terminate_on_success: true

# Safe PPO with the paper's hyperparameters (Ye et al. 2020, section V and Table I).
# Usage: highway-lc train --config configs/ppo_paper.yaml --out runs/safe_ppo
# Every key can be overridden on the command line: --set KEY=VALUE (env keys: --set env.KEY=VALUE),
# and --timesteps / --seed / --n-envs / --no-shield. These values are also the built-in defaults
# (highway_lc.experiments.training.TrainConfig; a test keeps the two in sync).

# --- run
total_timesteps: 500000     # not given in the paper (our choice)
n_envs: null                # null: os.cpu_count(), one env process per core (backend batched: 64 envs in one batch)
seed: 0                     # 0..999; training env seeds: seed*10000 + segment*100 + worker (< 10,000,000)
device: cpu
torch_threads: 1            # torch threads of the learner (the env workers use the other cores); 0: torch's default
backend: batched            # compiled envs in one process (>= 10x highway-env's steps/s); or highway-env (one env process per core); or sumo (pip install "highway-lc[sumo]"): SUMO's traffic, one SUMO per env worker
algo: ppo                   # or maskable-ppo (sb3-contrib): the shield's action masks remove catastrophic actions instead of replacing them
learner: compiled           # PPO's update: compiled (SB3's minibatch steps in one Numba call: the same parameters to float32 rounding, the update ~6.8x faster) or torch (SB3's own); maskable-ppo always runs sb3-contrib's

# --- policy: MlpPolicy. The paper gives no network; OpenAI Baselines' default MLP (whose PPO argument
# names the paper's Table I uses): separate policy and value networks, 2 hidden layers of 64, tanh.
net_arch: {pi: [64, 64], vf: [64, 64]}
activation: tanh
init_model: null            # a saved model (.zip) whose networks start the run (a curriculum); optimizer and schedules afresh

# --- PPO (Table I). "timesteps per actorbatch 512" is Baselines' pposgd_simple per-actor horizon T:
# n_steps is per env, so one update uses n_steps * n_envs samples (the paper's N*T; 1024 with 2 envs).
n_steps: 512
batch_size: 64              # minibatch size
n_epochs: 10                # optim epochs
learning_rate: 1.0e-4       # Adam step size...
lr_schedule: linear         # ...linearly annealed to 0 over total_timesteps (global progress; continues on --resume)
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
clip_range_schedule: constant   # pposgd_simple also anneals the clip range with the lr ("linear"); the paper states 0.2
ent_coef: 0.0               # not in the paper; pposgd_simple's usual entcoeff
vf_coef: 0.5                # not in the paper; SB3's default
max_grad_norm: 0.5          # not in the paper; SB3's default
normalize_advantage: true

# --- safety shield (section IV-C): catastrophic actions are replaced and penalised by R_p
shield: true
shield_penalty: -1.0

# --- periodic evaluation (Fig. 6 b, c): success and collision rate on fixed seeds, with the shield if training uses it
eval_freq: 20000            # timesteps (at the first rollout boundary past each multiple); 0: none
eval_episodes: 10           # the paper's "10 rollouts" in the training phase
eval_seed: 10000000         # episode k uses seed eval_seed + k; must stay in [10,000,000, 20,000,000)
eval_at_start: true         # evaluate the untrained policy too (the curves' first point)

# --- outputs
checkpoint_freq: 20000      # timesteps; also at the end and on Ctrl-C. 0: only those
progress_bar: true
tensorboard: false          # true: SB3 TensorBoard logs in OUT/tensorboard (pip install "highway-lc[tensorboard]")
verbose: 0

# --- env config overrides (flat keys, validated by the env's schema; see README / highway_lc.config)
env: {}

# rl-zoo3 hyperparameters for highway-lc (pip install "highway-lc[zoo]"): the paper's Table I, as
# configs/ppo_paper.yaml and `highway-lc train` use them (a test keeps the two in sync).
#
#   python -m rl_zoo3.train --algo ppo --env exit-lane-change-v0 --gym-packages highway_lc \
#       --conf-file $(python -m highway_lc.integrations.zoo)        # or: --conf-file highway_lc.integrations.zoo
#
# The shield is the zoo's `env_wrapper` (applied around each env's Monitor, so the zoo's episode returns
# are the env's reward without the shield's penalty R_p; the policy learns from the penalised reward).
# `n_steps` is per env (one update: n_steps * n_envs samples, the paper's N*T with N = 2 actors).
exit-lane-change-v0: &safe_ppo
  <<: &table_one
    policy: MlpPolicy
    n_envs: 2
    n_timesteps: !!float 5e5
    n_steps: 512
    batch_size: 64
    n_epochs: 10
    learning_rate: lin_1e-4        # 1e-4 linearly annealed to 0
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    normalize_advantage: true
    policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"
  env_wrapper:
    - highway_lc.policies.shield.SafetyShield:
        penalty: -1.0
# The same for the light-traffic variant.
exit-lane-change-light-v0: *safe_ppo
# The batched backend (Numba kernels, one env per zoo env here): Table I with its own compiled shield,
# an env argument (`shield=True`, the same predictor, replacement rule and R_p as SafetyShield). It sits
# inside the zoo's Monitor, so there the episode returns include R_p. `--env-kwargs` on the command
# line replaces these: pass `shield:True` with it. The first step in a fresh install compiles (minutes).
exit-lane-change-batched-v0:
  <<: *table_one
  env_kwargs:
    shield: true
    shield_penalty: -1.0

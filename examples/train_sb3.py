"""Train Safe PPO with Stable-Baselines3 directly: the shielded scenario and the paper's hyperparameters.

The full pipeline (periodic evaluation, checkpoints, --resume, plots) is ``highway-lc train``; this is the
same learning setup in a page, to read top to bottom::

    python examples/train_sb3.py --timesteps 20000 --out safe_ppo.zip
"""

import argparse
import os
from functools import partial

import gymnasium as gym
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import highway_lc  # noqa: F401  (registers highway_lc:exit-lane-change-v0)
from highway_lc import SafetyShield, quick


# 1. The env: the scenario, the safety shield (replaces catastrophic actions and adds R_p = -1 to the
#    reward), and SB3's Monitor (episode return/length for the logs; is_success -> rollout/success_rate).
def make_env(env_config: dict, shield: bool) -> gym.Env:
    env = gym.make("highway_lc:exit-lane-change-v0", config=env_config)
    if shield:
        env = SafetyShield(env, penalty=-1.0)
    return Monitor(env, info_keywords=("is_success", "crashed"))


# SubprocVecEnv workers import this file to find make_env: the rest runs only in the main process.
if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=4096, help="total env steps (default: a quick 4096)")
    parser.add_argument("--n-envs", type=int, default=os.cpu_count(), help="parallel envs (default: one per core)")
    parser.add_argument("--n-steps", type=int, default=512, help="steps per env per update (the paper's T = 512)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--env", default="{}", help='env config overrides as YAML, e.g. "{traffic_density: 10}"')
    parser.add_argument("--no-shield", action="store_true", help="train without the safety shield")
    parser.add_argument("--out", default="safe_ppo.zip", help="where to save the model")
    args = parser.parse_args()
    # HIGHWAY_LC_QUICK=1 (the test suite runs this script so): a few hundred steps
    args.timesteps, args.n_envs = quick.cap("timesteps", args.timesteps), quick.cap("n_envs", args.n_envs)
    args.n_steps = quick.cap("n_steps", args.n_steps)

    factories = [partial(make_env, yaml.safe_load(args.env) or {}, not args.no_shield)] * args.n_envs
    vec_env = DummyVecEnv(factories) if args.n_envs == 1 else SubprocVecEnv(factories)
    # Worker i's first reset uses seed + i (highway-lc train: seed * 10000 + i; its evaluations use >= 10^7).
    vec_env.seed(args.seed)

    # 2. PPO with Table I of the paper: T = 512 steps per env per update (n_envs * 512 samples), minibatch
    #    64, 10 epochs, Adam 1e-4 linearly annealed to 0 (SB3 passes progress_remaining, 1 -> 0), gamma 0.99,
    #    lambda 0.95, clip 0.2. Network (not in the paper): 2 x 64 tanh, separate policy and value nets.
    model = PPO(
        "MlpPolicy",
        vec_env,
        n_steps=args.n_steps,
        batch_size=64,
        n_epochs=10,
        learning_rate=lambda progress_remaining: 1e-4 * progress_remaining,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.Tanh},
        device="cpu",
        verbose=1,
    )
    torch.manual_seed(args.seed)

    # 3. Train and save.
    model.learn(total_timesteps=args.timesteps)
    model.save(args.out)
    vec_env.close()
    print(f"saved {args.out} after {model.num_timesteps} timesteps")

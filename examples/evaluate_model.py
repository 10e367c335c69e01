"""Load a trained model (.zip) and run N episodes, printing each outcome and the success / collision rates.

    python examples/evaluate_model.py safe_ppo.zip --episodes 50

Seeds from 20,000,000 on are reserved for final evaluations: no training or training-time evaluation
uses them (see highway_lc.experiments.training). ``highway-lc evaluate`` does the same with confidence intervals.
"""

import argparse

import gymnasium as gym
import yaml
from stable_baselines3 import PPO

import highway_lc  # noqa: F401  (registers highway_lc:exit-lane-change-v0)
from highway_lc import SafetyShield, quick

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("model", help="a .zip saved by PPO.save (only load files you trust: they hold pickles)")
parser.add_argument("--episodes", type=int, default=10)
parser.add_argument("--seed", type=int, default=20_000_000, help="seed of the first episode (then +1, ...)")
parser.add_argument("--env", default="{}", help='env config overrides as YAML, e.g. "{traffic_density: 10}"')
parser.add_argument("--no-shield", action="store_true", help="evaluate without the safety shield")
args = parser.parse_args()
args.episodes = quick.cap("episodes", args.episodes)  # HIGHWAY_LC_QUICK=1 (the test suite): a few

model = PPO.load(args.model, device="cpu")
env = gym.make("highway_lc:exit-lane-change-v0", config=yaml.safe_load(args.env) or {})
if not args.no_shield:
    env = SafetyShield(env)

successes = collisions = 0
for episode in range(args.episodes):
    obs, info = env.reset(seed=args.seed + episode)
    done, total, steps, interventions = False, 0.0, 0, 0
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(int(action))
        done = terminated or truncated
        total += reward
        steps += 1
        interventions += int(info.get("shield", {}).get("intervened", False))
    successes += info["is_success"]
    collisions += info["crashed"]
    outcome = "success" if info["is_success"] else "collision" if info["crashed"] else "missed"
    print(
        f"episode {episode:3d} seed {args.seed + episode}: {outcome:9s} return {total:8.2f} steps {steps:3d} shield "
        f"interventions {interventions}"
    )
env.close()

print(
    f"success rate {successes / args.episodes:.1%}, collision rate {collisions / args.episodes:.1%} over "
    f"{args.episodes} episodes"
)

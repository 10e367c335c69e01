"""Record the shipped model's deterministic actions on 1,000 fixed observations (tests/data/pretrained_actions.npz).

Three fifths of the observations are those of seeded episodes on the light env (driven by the model with a
seeded 30% of random actions), two fifths uniform in the observation space: the model almost always keeps
its lane on the driven ones, the uniform ones reach all its actions.
Run from the repository root: ``python tests/data/make_pretrained_actions.py``; tests/test_pretrained.py
checks the shipped model against the file.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from highway_lc.policies.loading import PRETRAINED_MODEL, resolve_policy

OUT = Path(__file__).with_name("pretrained_actions.npz")


def main(count: int = 1000, seed: int = 7) -> None:
    """:param count: observations to record
    :param seed: the first episode's seed (then seed + 1, ...) and the random actions' seed"""
    model = resolve_policy("pretrained")
    rng = np.random.default_rng(seed)
    env = gym.make("highway_lc:exit-lane-change-light-v0")
    observations: list[np.ndarray] = []
    episode = 0
    driven = count * 3 // 5
    while len(observations) < driven:
        obs, _ = env.reset(seed=seed + episode)
        episode += 1
        done = False
        while not done and len(observations) < driven:
            observations.append(np.asarray(obs, dtype=np.float32))
            action = int(model.predict(obs, deterministic=True)[0])
            if rng.random() < 0.3:
                action = int(rng.integers(env.action_space.n))
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    space = env.observation_space
    uniform = rng.uniform(space.low, space.high, size=(count - driven, *space.shape)).astype(np.float32)
    stacked = np.concatenate([np.stack(observations), uniform])
    actions = model.predict(stacked, deterministic=True)[0].astype(np.int8)
    np.savez_compressed(OUT, observations=stacked, actions=actions, model=str(PRETRAINED_MODEL.name))
    print(f"{OUT}: {len(stacked)} observations from {episode} episodes, actions {np.bincount(actions, minlength=6)}")


if __name__ == "__main__":
    main()

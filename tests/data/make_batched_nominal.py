"""Record the batched backend's final state after a fixed nominal run (tests/data/batched_nominal.npz).

Four envs, seeds 0..3, 60 decisions of seeded random actions (an env stops when its episode ends), the
default config (inflows on). Recorded by the kernels before the traffic perturbations existed:
tests/test_batched_drivers.py checks that at the stress keys' defaults the kernels still end in exactly
that state (the same kernels on the same machine: bit for bit).
Run from the repository root: ``python tests/data/make_batched_nominal.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from highway_lc.backends.batched.batch import BatchSimulator

OUT = Path(__file__).with_name("batched_nominal.npz")
#: The recorded fields of the state (per slot), then the per-env outputs.
FIELDS = ("x", "y", "heading", "speed", "acceleration", "steering", "lane", "target_lane", "alive", "crashed")


def run(num_envs: int = 4, decisions: int = 60, seed: int = 5) -> dict[str, np.ndarray]:
    """The final arrays of the fixed run.

    :param num_envs: envs (seeds 0..num_envs-1)
    :param decisions: decisions of every env still in its episode
    :param seed: the random actions' seed
    """
    sim = BatchSimulator(num_envs, {}, parallel=False)
    sim.reset_envs(range(num_envs), list(range(num_envs)))
    rng = np.random.default_rng(seed)
    active = np.ones(num_envs, dtype=bool)
    for _ in range(decisions):
        sim.step(rng.integers(0, 6, size=num_envs).astype(np.int64), active)
        active &= ~(sim.terminated() | sim.truncated())
    out = {name: getattr(sim.state, name).copy() for name in FIELDS}
    out.update(count=sim.state.count.copy(), obs=sim.obs.copy(), rewards=sim.rewards.copy(), active=active)
    return out


if __name__ == "__main__":
    np.savez_compressed(OUT, **run())
    print(f"wrote {OUT}")

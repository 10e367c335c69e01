"""Evaluation episodes on Ray workers (``highway-lc evaluate|compare --executor ray [--address A]``).

The same chunks of seeds as the process pool of ``--jobs``, as Ray tasks of one CPU each, spread over
every CPU of the Ray cluster (a local one by default). Every episode is reset with its own seed, so
the per-episode results are those of a serial run. An SB3 model travels as the bytes of its save file
(workers on other machines cannot read the driver's files); rule-based policies travel pickled.

Every worker needs the same highway-lc (and the policy's packages: torch, stable-baselines3,
sb3-contrib for a MaskablePPO model, SUMO for ``--backend sumo``) in the same Python version; a
cluster of mixed CPU types may differ in the last floating-point digits (FMA) and so, rarely, in an
episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

#: ``--executor`` names: worker processes on this machine (``--jobs``), or Ray tasks.
EXECUTORS = ("process", "ray")


def require_ray():
    """Import Ray, or fail with one line naming the extra."""
    from highway_lc.extras import require

    return require("ray", "ray", "--executor ray")


def connect(address: str | None = None):
    """Ray, initialised: the running instance if there is one, else ``address`` (``None``: a new local Ray).

    :param address: a cluster's address (``ray://HOST:10001`` or ``HOST:6379``), or ``auto`` for the
        cluster this machine belongs to
    :raises ImportError: Ray is not installed
    :raises ConnectionError: no Ray at ``address``
    """
    ray = require_ray()
    if not ray.is_initialized():
        try:
            ray.init(address=address, log_to_driver=False, include_dashboard=False)
        except ConnectionError as error:
            raise ConnectionError(f"cannot connect to Ray at {address}: {error}".splitlines()[0]) from None
    return ray


def _episodes_task(
    policy: Any,
    model_bytes: bytes | None,
    env_config,
    seeds: list[int],
    shield: bool,
    shield_penalty: float,
    backend: str,
):
    """One chunk of episodes in a Ray worker (the model rebuilt from its bytes)."""
    import tempfile
    from pathlib import Path

    from highway_lc.experiments.evaluation import rollouts
    from highway_lc.policies.loading import load_model

    rollouts._worker_init()
    if model_bytes is not None:
        with tempfile.TemporaryDirectory(prefix="highway_lc_ray_") as tmp:
            file = Path(tmp) / "policy.zip"
            file.write_bytes(model_bytes)
            policy = load_model(file)
    return rollouts._run_episodes(policy, env_config, seeds, shield, shield_penalty, backend=backend)


def run_episodes_ray(
    policy: Any,
    env_config: dict | None,
    seeds: list[int],
    shield: bool,
    shield_penalty: float,
    on_episode=None,
    backend: str = "highway-env",
    address: str | None = None,
) -> list:
    """Episodes of ``seeds`` on Ray workers; :class:`EpisodeResult` rows sorted by seed.

    :param policy: a policy object (SB3 model or rule-based)
    :param on_episode: called with each finished episode's result (optional)
    :param address: the Ray cluster (see :func:`connect`)
    :raises EvaluationInterrupted: on Ctrl-C, with the finished chunks' episodes (the others are cancelled)
    """
    import io

    from highway_lc.experiments.evaluation.rollouts import EvaluationInterrupted
    from highway_lc.policies.loading import _is_sb3_model

    ray = connect(address)
    cpus = max(int(ray.cluster_resources().get("CPU", 1)), 1)
    chunk = max(1, math.ceil(len(seeds) / (4 * cpus)))  # several chunks per CPU balance uneven episodes
    model_bytes = None
    if _is_sb3_model(policy):
        buffer = io.BytesIO()
        policy.save(buffer)
        model_bytes, policy = buffer.getvalue(), None
    task = ray.remote(num_cpus=1)(_episodes_task)
    shared = ray.put(model_bytes)
    pending = [
        task.remote(policy, shared, env_config, seeds[i : i + chunk], shield, shield_penalty, backend)
        for i in range(0, len(seeds), chunk)
    ]
    results = []
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            chunk_results = ray.get(done[0])
            results.extend(chunk_results)
            if on_episode is not None:
                for result in chunk_results:
                    on_episode(result)
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise EvaluationInterrupted(sorted(results, key=lambda r: r.seed)) from None
    return sorted(results, key=lambda r: r.seed)


@dataclass(frozen=True)
class RayExecutor:
    """``evaluate_policy(executor=RayExecutor(address))``: the episodes as Ray tasks
    (:func:`run_episodes_ray`); an :class:`~highway_lc.experiments.evaluation.rollouts.EpisodeExecutor`.

    :param address: the Ray cluster (see :func:`connect`)
    """

    address: str | None = None
    name: str = "ray"

    def __call__(
        self,
        policy: Any,
        env_config: dict | None,
        seeds: list[int],
        shield: bool,
        shield_penalty: float,
        on_episode=None,
        backend: str = "highway-env",
    ) -> list:
        """The episodes of ``seeds`` on Ray workers, sorted by seed."""
        return run_episodes_ray(
            policy, env_config, seeds, shield, shield_penalty, on_episode, backend=backend, address=self.address
        )

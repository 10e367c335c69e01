"""Seeded rollouts of a policy: one episode, a list of episodes in this process or in a pool of worker
processes (every episode reset with its own seed, so the results do not depend on the pool), and
:func:`evaluate_policy`, which runs them and summarises. Models act deterministically.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from highway_lc.experiments.env_factory import make_env, shield_mode
from highway_lc.experiments.evaluation.statistics import EpisodeAccumulator, EpisodeResult, summarize
from highway_lc.policies.loading import EvaluationError, _is_sb3_model, load_model, resolve_policy

#: Most episodes of one evaluation (their per-episode results are kept in memory and in the JSON).
MAX_EPISODES = 1_000_000
#: Most worker processes of one evaluation.
MAX_JOBS = 256
#: Seeds must be below this (gymnasium and numpy seed with a 64-bit value).
SEED_LIMIT = 2**63


class EvaluationInterrupted(KeyboardInterrupt):
    """Ctrl-C during an evaluation; carries the episodes that finished.

    :param results: the finished episodes, by seed
    """

    def __init__(self, results: list[EpisodeResult]):
        super().__init__()
        self.results = results
        self.metrics: dict | None = None  # set by evaluate_policy: the summary of ``results``


class EpisodeExecutor(Protocol):
    """Runs episodes somewhere other than this process's pool (``evaluate_policy(executor=...)``), e.g.
    :class:`highway_lc.integrations.ray_executor.RayExecutor`. The caller builds it, so this layer needs
    none of the runners' packages; every episode is reset with its own seed, so the results must be those
    of a serial run, sorted by seed.
    """

    #: The name ``--executor`` gives it (in error messages).
    name: str

    def __call__(
        self,
        policy: Any,
        env_config: dict | None,
        seeds: list[int],
        shield: bool | str,
        shield_penalty: float,
        on_episode: Callable[[EpisodeResult], None] | None = None,
        backend: str = "highway-env",
    ) -> list[EpisodeResult]:
        """The episodes of ``seeds``; :class:`EvaluationInterrupted` on Ctrl-C with the finished ones."""
        ...


#: Envs of one batched evaluation by default (fewer when there are fewer episodes), and at most.
BATCHED_NUM_ENVS = 64
MAX_BATCHED_ENVS = 4096


def _mask_kwargs(policy: Any, shielded) -> dict:
    """``action_masks`` for a maskable model (or a rule that uses masks, ``uses_action_masks``) behind a
    shield (``shielded``: the env or batch, or None)."""
    masks = getattr(shielded, "action_masks", None)
    if masks is not None and (type(policy).__name__ == "MaskablePPO" or getattr(policy, "uses_action_masks", False)):
        return {"action_masks": masks()}
    return {}


def act(policy: Any, obs: np.ndarray, env) -> int:
    """The policy's deterministic action; a maskable model behind a shield gets the shield's mask."""
    action, _ = policy.predict(obs, deterministic=True, **_mask_kwargs(policy, env))
    return int(np.asarray(action).reshape(-1)[0])


def run_episode(env, policy: Any, seed: int) -> EpisodeResult:
    """Run one episode of ``policy`` in ``env`` (reset with ``seed``)."""
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    sums = EpisodeAccumulator(info, 1.0 / base.config["policy_frequency"])
    done = False
    while not done:
        action = act(policy, obs, env)
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        sums.add(action, reward, info)
    return sums.result(seed, info, base.time)


def run_constant_action(env, action: int, seed: int) -> dict:
    """One episode of ``env`` (reset with ``seed``) taking ``action`` at every decision (``highway-lc run``).

    :return: ``seed``, ``action``, ``steps``, ``return``, ``is_success``, ``crashed``, ``ego_at_fault`` (the
        responsibility rule blames the ego's collision), ``distance_to_exit``, ``episode_time``
    """
    obs, info = env.reset(seed=seed)
    total, steps = 0.0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
    return {
        "seed": seed,
        "action": action,
        "steps": steps,
        "return": round(total, 3),
        "is_success": info["is_success"],
        "crashed": info["crashed"],
        "ego_at_fault": bool(info["ego_at_fault"]),
        "distance_to_exit": round(info["distance_to_exit"], 2),
        "episode_time": round(env.unwrapped.time, 2),
    }


def _run_episodes(
    policy: Any,
    env_config: dict | None,
    seeds: list[int],
    shield: bool | str,
    shield_penalty: float,
    on_episode=None,
    backend: str = "highway-env",
) -> list[EpisodeResult]:
    """The episodes of ``seeds`` in this process.

    :param on_episode: called with each finished episode's :class:`EpisodeResult`
    :raises EvaluationInterrupted: on Ctrl-C, with the episodes that finished
    """
    env = make_env(backend, env_config, shield, shield_penalty)
    results = []
    try:
        for seed in seeds:
            results.append(run_episode(env, policy, seed))
            if on_episode is not None:
                on_episode(results[-1])
    except KeyboardInterrupt:
        raise EvaluationInterrupted(results) from None
    finally:
        env.close()
    return results


def _run_batched(policy: Any, sim, seeds: list[int], shield: bool | str, on_episode=None) -> list[EpisodeResult]:
    """The episodes of ``seeds`` in one :class:`~highway_lc.backends.batched.batch.BatchSimulator` (``sim``).

    Every env starts the next unassigned seed when its episode ends, and every episode is reset with its
    own seed, so the results do not depend on the number of envs. The policy acts on the batch of observations.

    :param shield: ``sim`` was built with the shield (a maskable model gets its masks)
    :param on_episode: called with each finished episode's :class:`EpisodeResult`
    :raises EvaluationInterrupted: on Ctrl-C, with the episodes that finished
    """
    from highway_lc.backends.batched.info import env_info, info_columns
    from highway_lc.backends.batched.simulation import E_TIME

    n = sim.num_envs
    shielded = sim if shield else None
    results: list[EpisodeResult] = []
    running = list(seeds[:n])  # the seed of each env's episode (None: idle)
    period = 1.0 / sim.config["policy_frequency"]
    upcoming = iter(seeds[n:])
    try:
        sim.reset_envs(range(n), running)
        sums = [EpisodeAccumulator(sim.info(e), period) for e in range(n)]
        active = np.ones(n, dtype=np.bool_)
        while active.any():
            actions, _ = policy.predict(sim.observations(), deterministic=True, **_mask_kwargs(policy, shielded))
            actions = np.where(active, np.asarray(actions, dtype=np.int64).reshape(n), 0)
            sim.step(actions, active)
            rewards, done = sim.reward(), sim.terminated() | sim.truncated()
            columns = info_columns(sim)  # every env's info at once (sim.info(e) builds one env's)
            for e in np.flatnonzero(active):
                info = env_info(columns, int(e))
                sums[e].add(int(actions[e]), rewards[e], info)
                if not done[e]:
                    continue
                results.append(sums[e].result(running[e], info, sim.episode[e, E_TIME]))
                if on_episode is not None:
                    on_episode(results[-1])
                running[e] = next(upcoming, None)
                if running[e] is None:
                    active[e] = False
                else:
                    sim.reset_envs([int(e)], [running[e]])
                    sums[e] = EpisodeAccumulator(sim.info(int(e)), period)
    except KeyboardInterrupt:
        raise EvaluationInterrupted(sorted(results, key=lambda r: r.seed)) from None
    return sorted(results, key=lambda r: r.seed)


def _worker_init() -> None:
    import signal

    # Ctrl-C reaches the whole process group: only the parent handles it (and terminates the workers), so
    # that a worker does not turn it into a failed episode and carry on with the next one.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import torch

        torch.set_num_threads(1)  # one core per worker: the workers are the parallelism
    except ImportError:  # rule-based policies do not need torch
        pass


#: A worker's env and model, kept across its episodes: ``(key, env, model path, model)``.
_worker_state: dict = {}


def _worker_episode(
    policy: Any, env_config: dict | None, shield: bool | str, shield_penalty: float, backend: str, seed: int
) -> EpisodeResult:
    """One episode in a worker process, in the env (and with the model) of the worker's previous one."""
    import json
    import multiprocessing.util

    state = _worker_state
    key = (json.dumps(env_config, sort_keys=True, default=str), shield, shield_penalty, backend)
    if state.get("key") != key:
        if state.get("env") is not None:
            state["env"].close()
        state.update(key=key, env=make_env(backend, env_config, shield, shield_penalty))
        multiprocessing.util.Finalize(
            None, state["env"].close, exitpriority=10
        )  # closed at the worker's exit (SUMO's logs)
    if isinstance(policy, Path):
        if state.get("model_path") != policy:
            state.update(model_path=policy, model=load_model(policy))
        policy = state["model"]
    return run_episode(state["env"], policy, seed)


def _run_parallel(
    policy: Any,
    env_config,
    seeds: list[int],
    shield: bool | str,
    shield_penalty: float,
    jobs: int,
    on_episode=None,
    backend: str = "highway-env",
) -> list[EpisodeResult]:
    """Episodes in ``jobs`` worker processes, one task per episode; each episode's result does not depend on its worker.

    :param on_episode: called with each finished episode's :class:`EpisodeResult` (in the order they finish)
    :raises EvaluationInterrupted: on Ctrl-C (the workers are terminated at once), with the episodes that finished
    """
    import multiprocessing
    import tempfile
    from functools import partial

    results: list[EpisodeResult] = []
    with tempfile.TemporaryDirectory(prefix="highway_lc_eval_") as tmp:
        if _is_sb3_model(policy):
            # SB3 models travel as their own save file (a model object does not pickle reliably).
            file = Path(tmp) / "policy.zip"
            policy.save(file)
            policy = file
        pool = multiprocessing.get_context("spawn").Pool(jobs, initializer=_worker_init)
        try:
            for result in pool.imap_unordered(
                partial(_worker_episode, policy, env_config, shield, shield_penalty, backend), seeds
            ):
                results.append(result)
                if on_episode is not None:
                    on_episode(result)
        except KeyboardInterrupt:
            pool.terminate()
            pool.join()
            raise EvaluationInterrupted(sorted(results, key=lambda r: r.seed)) from None
        except BaseException:
            pool.terminate()
            pool.join()
            raise
        pool.close()
        pool.join()
    return sorted(results, key=lambda r: r.seed)


def evaluate_policy(
    policy: Any,
    env_config: dict | None = None,
    episodes: int = 50,
    seed: int = 0,
    shield: bool | str = False,
    shield_penalty: float = -1.0,
    progress: bool = False,
    description: str = "evaluate",
    jobs: int = 1,
    backend: str = "highway-env",
    executor: str | EpisodeExecutor = "process",
    num_envs: int | None = None,
    finished: Mapping[int, EpisodeResult] | None = None,
    on_episode: Callable[[EpisodeResult], None] | None = None,
    predictor: Any = None,
) -> dict:
    """Evaluate ``policy`` on ``episodes`` episodes seeded ``seed``, ``seed + 1``, ...

    :param policy: anything with SB3's ``predict``; or a name / model path for :func:`resolve_policy`
    :param env_config: config overrides of the scenario
    :param episodes: number of episodes (>= 1)
    :param seed: seed of the first episode
    :param shield: wrap the env in :class:`highway_lc.SafetyShield`: True or ``"model"``, or ``"worst-case"``
        (its worst-case mode)
    :param shield_penalty: the shield's penalty R_p
    :param progress: show a progress bar on stderr
    :param description: progress bar label
    :param jobs: worker processes (1: in this process; 0: one per core). The results are the same for
        any number of jobs: every episode is reset with its own seed.
    :param backend: simulation backend, ``highway-env`` or ``sumo`` (libsumo: one simulation per worker process)
    :param executor: ``process`` (``jobs`` worker processes here) or an :class:`EpisodeExecutor` (``jobs``
        unused), e.g. Ray tasks over a cluster's CPUs (:class:`highway_lc.integrations.ray_executor.RayExecutor`):
        the same per-episode results
    :param num_envs: ``batched`` only: envs of the one batch that runs every episode (default
        ``min(episodes, 64)``); the results do not depend on it. The batched backend takes ``jobs=1`` only.
    :param finished: episodes of this evaluation already run, by seed (an interrupted run's
        :class:`~highway_lc.experiments.evaluation.episode_log.EpisodeLog`): only the other seeds run, and the results
        are those of running them all, since every episode is reset with its own seed
    :param on_episode: called with each episode's :class:`EpisodeResult` as it finishes (not those of ``finished``)
    :param predictor: ``batched`` only: the shield's predictor (``BatchSimulator``'s ``predictor``, e.g. a
        worst-case one with other bounds); default: the ``shield`` mode's
    :return: :func:`summarize`'s metrics, plus ``seed``, ``shield`` and ``shield_penalty`` (``None`` unshielded)
    :raises ValueError: ``episodes`` not in [1, MAX_EPISODES], ``jobs`` not in [0, MAX_JOBS], a seed < 0, an
        invalid config, a ``shield_penalty`` outside [-1e6, 0]; :class:`EvaluationError` for a bad policy
    :raises EvaluationInterrupted: on Ctrl-C, with the finished episodes and their summary (``metrics``)
    """
    check_evaluation_size(episodes, seed, jobs)
    check_shield_penalty(shield_penalty)
    if isinstance(executor, str) and executor != "process":
        raise ValueError(f"executor must be 'process' or an EpisodeExecutor (e.g. a RayExecutor), got {executor!r}")
    executor_name = executor if isinstance(executor, str) else executor.name
    num_envs = check_batched_options(backend, num_envs, jobs, executor_name, episodes)
    if predictor is not None and backend != "batched":
        raise ValueError(f"a predictor is taken by the batched backend only, not {backend}")
    if isinstance(policy, (str, Path)):
        policy = resolve_policy(str(policy), env_config=env_config)
    if getattr(policy, "uses_action_masks", False) and not shield:
        raise EvaluationError(
            f"{getattr(policy, 'name', 'this policy')} needs the shield's action masks: evaluate it with --shield"
        )
    from tqdm import tqdm

    seeds = [int(seed) + i for i in range(int(episodes))]
    finished = finished or {}
    done = [finished[s] for s in seeds if s in finished]
    todo = [s for s in seeds if s not in finished]
    jobs = min(int(jobs) or (os.cpu_count() or 1), max(len(todo), 1))
    head = {
        "seed": int(seed),
        "shield": bool(shield),
        "shield_mode": shield_mode(shield) if shield else None,
        "shield_penalty": float(shield_penalty) if shield else None,  # R_p: in the returns only when shielded
        "backend": backend,
    }
    batch = None
    if backend == "batched":  # built before the progress bar: what it refuses is one clean error
        from highway_lc.backends.batched.batch import BatchSimulator

        # A resumed evaluation's batch has no more envs than seeds left (the results do not depend on it).
        size = max(min(num_envs, len(todo)), 1)
        batch = BatchSimulator(size, env_config, shield=shield, shield_penalty=shield_penalty, predictor=predictor)
        head["num_envs"] = num_envs

    def record(result: EpisodeResult) -> None:
        bar.update(1)
        if on_episode is not None:
            on_episode(result)

    with tqdm(
        total=len(seeds), initial=len(done), desc=description, unit="ep", disable=not progress, leave=False
    ) as bar:
        try:
            if not todo:
                results = []
            elif batch is not None:
                results = _run_batched(policy, batch, todo, shield, on_episode=record)
            elif not isinstance(executor, str):
                results = executor(policy, env_config, todo, shield, shield_penalty, record, backend=backend)
            elif jobs <= 1:
                results = _run_episodes(
                    policy, env_config, todo, shield, shield_penalty, on_episode=record, backend=backend
                )
            else:
                results = _run_parallel(policy, env_config, todo, shield, shield_penalty, jobs, record, backend=backend)
        except EvaluationInterrupted as stop:
            stop.results = sorted(done + stop.results, key=lambda r: r.seed)
            stop.metrics = {**head, "interrupted": True, "episodes_planned": len(seeds), **summarize(stop.results)}
            raise
    return {**head, **summarize(sorted(done + results, key=lambda r: r.seed))}


def check_shield_penalty(value: Any, name: str = "shield_penalty") -> float:
    """The shield's penalty R_p, checked as ``train`` checks its ``shield_penalty`` key.

    :param value: R_p (a number in [-1e6, 0])
    :param name: what the message calls it (a config key, a command-line option)
    :raises ValueError: naming ``name`` and the allowed range
    """
    from highway_lc import config as env_schema
    from highway_lc.experiments.training.train_config import TRAIN_KEYS

    try:
        env_schema.check_value("shield_penalty", TRAIN_KEYS["shield_penalty"], value)
    except ValueError as error:
        raise ValueError(str(error).replace("config key 'shield_penalty'", name, 1)) from None
    return float(value)


def check_evaluation_size(episodes: int, seed: int, jobs: int = 1) -> None:
    """Check an evaluation's episodes, first seed and jobs before anything runs.

    :raises ValueError: naming the bad value and its allowed range
    """
    if not 1 <= int(episodes) <= MAX_EPISODES:
        raise ValueError(f"episodes must be in [1, {MAX_EPISODES:,}], got {episodes}")
    if not 0 <= int(seed) <= SEED_LIMIT - int(episodes):
        raise ValueError(f"seed must be in [0, 2**63 - episodes], got {seed}")
    if not 0 <= int(jobs) <= MAX_JOBS:
        raise ValueError(f"jobs must be in [0, {MAX_JOBS}] (0: one per core), got {jobs}")


def check_batched_options(backend: str, num_envs: int | None, jobs: int, executor: str, episodes: int) -> int:
    """``num_envs`` of an evaluation (0 unless batched), checked with ``jobs`` and ``executor``.

    :raises ValueError: ``num_envs`` without the batched backend or not in [1, 4096]; the batched backend with
        ``jobs`` other than 1 or with Ray (its envs run in one process, over Numba's threads)
    """
    if backend != "batched":
        if num_envs is not None:
            raise ValueError(f"num_envs is an option of the batched backend only (backend {backend!r})")
        return 0
    why = "its envs run in one process, over Numba's threads; set num_envs instead"
    if executor != "process":
        raise ValueError(f"executor {executor!r} does not run the batched backend ({why})")
    if int(jobs) != 1:
        raise ValueError(f"jobs must be 1 with the batched backend ({why}), got {jobs}")
    if num_envs is None:
        return min(int(episodes), BATCHED_NUM_ENVS)
    if isinstance(num_envs, bool) or not 1 <= int(num_envs) <= MAX_BATCHED_ENVS:
        raise ValueError(f"num_envs must be in [1, {MAX_BATCHED_ENVS}], got {num_envs}")
    return min(int(num_envs), int(episodes))

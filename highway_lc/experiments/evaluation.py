"""Evaluation of a policy on seeded episodes: success and collision rates with confidence intervals.

Episode ``i`` of an evaluation with seed ``S`` is reset with seed ``S + i``, so two policies evaluated
with the same seed meet the same initial traffic (the traffic then reacts to each policy differently).
Models act deterministically (``deterministic=True``).

A *policy* is anything with Stable-Baselines3's ``predict(observation, deterministic=True)``: a
:mod:`highway_lc.policies.baselines` policy or an SB3 model. :func:`resolve_policy` builds one from a name
(``keep``, ``change``, ``gap``, ``ttc``, ``pretrained``) or a model file.

SB3 model files are pickles: loading one runs code from it, so load only files you trust.
"""

from __future__ import annotations

import math
import os
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from highway_lc.envs.action import ACTIONS_COUNT
from highway_lc.policies.baselines import POLICIES, make_policy
from highway_lc.envs.observation import OBSERVATION_SIZE

#: The model shipped with the package (trained by ``highway-lc train``).
PRETRAINED_MODEL = Path(__file__).resolve().parent.parent / "policies" / "models" / "safe_ppo.zip"
#: Reward components summed over an episode and averaged over episodes.
REWARD_COMPONENTS = ("comfort", "efficiency", "safety")


#: Most episodes of one evaluation (their per-episode results are kept in memory and in the JSON).
MAX_EPISODES = 1_000_000
#: Most worker processes of one evaluation.
MAX_JOBS = 256
#: Seeds must be below this (gymnasium and numpy seed with a 64-bit value).
SEED_LIMIT = 2**63


class EvaluationError(ValueError):
    """A policy or model that cannot be evaluated (unknown name, missing or incompatible model file)."""


class EvaluationInterrupted(KeyboardInterrupt):
    """Ctrl-C during an evaluation; carries the episodes that finished.

    :param results: the finished episodes, by seed
    """

    def __init__(self, results: list["EpisodeResult"]):
        super().__init__()
        self.results = results
        self.metrics: dict | None = None  # set by evaluate_policy: the summary of ``results``


# --- policies and models
def _is_sb3_model(policy: Any) -> bool:
    return hasattr(policy, "policy") and hasattr(policy, "observation_space") and hasattr(policy, "action_space")


def check_model_spaces(model: Any, source: str = "model") -> None:
    """Check that a model was trained on this scenario's spaces: ``Box(21,)`` in, ``Discrete(6)`` out.

    :raises EvaluationError: naming the mismatch
    """
    obs_shape = getattr(model.observation_space, "shape", None)
    n_actions = getattr(model.action_space, "n", None)
    if obs_shape != (OBSERVATION_SIZE,):
        raise EvaluationError(f"{source} expects observations of shape {obs_shape}, this env gives ({OBSERVATION_SIZE},)")
    if n_actions is None or int(n_actions) != ACTIONS_COUNT:
        raise EvaluationError(f"{source} has action space {model.action_space}, this env has Discrete({ACTIONS_COUNT})")


def load_model(path: str | Path):
    """Load a Stable-Baselines3 PPO model (or sb3-contrib MaskablePPO) and check its spaces.

    Only load trusted files: SB3 model files contain pickles.

    :param path: a ``.zip`` saved by ``model.save``
    :raises EvaluationError: missing file, not an SB3 model, or incompatible spaces
    """
    file = Path(path)
    if not file.is_file():
        raise EvaluationError(f"model file not found: {path}")
    if not zipfile.is_zipfile(file):
        raise EvaluationError(f"{path} is not a Stable-Baselines3 model (not a zip file)")
    from stable_baselines3 import PPO

    errors = []
    loaders = [PPO]
    try:
        from sb3_contrib import MaskablePPO

        loaders.append(MaskablePPO)
    except ImportError:  # sb3-contrib is optional: plain PPO models still load
        pass
    for loader in loaders:
        try:
            model = loader.load(file, device="cpu")
            break
        except Exception as error:  # noqa: BLE001 - SB3 raises many kinds for a foreign zip
            errors.append(f"{loader.__name__}: {type(error).__name__}: {error}".splitlines()[0])
    else:
        raise EvaluationError(f"{path} is not a loadable Stable-Baselines3 PPO model ({'; '.join(errors)})")
    check_model_spaces(model, f"model {path}")
    return model


def resolve_policy(spec: str, threshold: float | None = None, env_config: dict | None = None):
    """A policy from its command-line name or a model path.

    :param spec: ``keep``, ``change``, ``gap``, ``ttc``, ``pretrained`` or a path to an SB3 ``.zip``
    :param threshold: threshold of ``gap`` [m] / ``ttc`` [s]
    :param env_config: config overrides of the evaluation env (rule-based agents de-normalise with it)
    :raises EvaluationError: unknown name, missing or incompatible model
    """
    if spec in POLICIES:
        try:
            return make_policy(spec, threshold, env_config)
        except ValueError as error:
            raise EvaluationError(str(error)) from None
    if spec == "pretrained":
        if not PRETRAINED_MODEL.is_file():
            raise EvaluationError(f"no pretrained model shipped yet: {PRETRAINED_MODEL} does not exist (train one, or pass a PATH.zip)")
        return load_model(PRETRAINED_MODEL)
    if spec.endswith(".zip") or Path(spec).exists():
        return load_model(spec)
    raise EvaluationError(f"unknown policy {spec!r}; choose one of {', '.join([*POLICIES, 'pretrained'])} or a model PATH.zip")


def policy_label(spec: str, threshold: float | None = None, shield: bool = False) -> str:
    """Display name of an evaluated policy, e.g. ``gap(15)+shield``."""
    label = spec if threshold is None or spec not in ("gap", "ttc") else f"{spec}({threshold:g})"
    return label + ("+shield" if shield else "")


def make_eval_env(env_config: dict | None = None, shield: bool = False, shield_penalty: float = -1.0, render_mode: str | None = None, backend: str = "highway-env"):
    """The scenario with ``env_config`` overrides on a simulation ``backend``, wrapped in the safety shield if asked."""
    import gymnasium as gym

    import highway_lc  # noqa: F401  (registers the ids, also in worker processes)
    from highway_lc.envs.registration import env_id_for

    env = gym.make(env_id_for(backend), config=dict(env_config or {}), render_mode=render_mode)
    if shield:
        from highway_lc.policies.shield import SafetyShield

        env = SafetyShield(env, penalty=shield_penalty)
    return env


def act(policy: Any, obs: np.ndarray, env) -> int:
    """The policy's deterministic action; a maskable model behind a shield gets the shield's mask."""
    kwargs = {}
    masks = getattr(env, "action_masks", None)
    if masks is not None and type(policy).__name__ == "MaskablePPO":
        kwargs["action_masks"] = masks()
    action, _ = policy.predict(obs, deterministic=True, **kwargs)
    return int(np.asarray(action).reshape(-1)[0])


# --- episodes and statistics
@dataclass
class EpisodeResult:
    """Outcome of one episode."""

    seed: int
    episode_return: float
    success: bool
    collision: bool
    episode_time: float  # simulated seconds
    decisions: int
    interventions: int
    rewards: dict[str, float] = field(default_factory=dict)  # components summed over the episode
    aborts: int = 0  # lane changes the ego reversed back to its lane


def run_episode(env, policy: Any, seed: int) -> EpisodeResult:
    """Run one episode of ``policy`` in ``env`` (reset with ``seed``)."""
    obs, info = env.reset(seed=seed)
    total, decisions, interventions = 0.0, 0, 0
    sums = dict.fromkeys(REWARD_COMPONENTS, 0.0)
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(act(policy, obs, env))
        done = terminated or truncated
        total += float(reward)
        decisions += 1
        interventions += int(bool(info.get("shield", {}).get("intervened", False)))
        for key in REWARD_COMPONENTS:
            sums[key] += float(info["rewards"][key])
    return EpisodeResult(
        seed=int(seed),
        episode_return=total,
        success=bool(info["is_success"]),
        collision=bool(info["crashed"]),
        episode_time=float(env.unwrapped.time),
        decisions=decisions,
        interventions=interventions,
        rewards=sums,
        aborts=int(info.get("completed_aborts", 0)),
    )


def read_evaluation_json(path: str | Path) -> Any:
    """The content of a saved evaluation (``evaluate --json``, ``compare``'s ``results.json``).

    :raises EvaluationError: the file is missing or not JSON (naming it)
    """
    import json

    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise EvaluationError(f"evaluation file not found: {path}") from None
    except (OSError, json.JSONDecodeError) as error:
        raise EvaluationError(f"cannot read evaluation file {path}: {error}") from None


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default); (0, 1) for no trials.

    :param successes: number of positive outcomes
    :param trials: number of trials
    :param z: normal quantile of the confidence level
    """
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    denominator = 1 + z**2 / trials
    centre = (p + z**2 / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z**2 / (4 * trials**2)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize(results: list[EpisodeResult]) -> dict:
    """Aggregate metrics of episodes (rates in [0, 1], 95% Wilson intervals, per-episode averages)."""
    n = len(results)
    successes = sum(r.success for r in results)
    collisions = sum(r.collision for r in results)
    decisions = sum(r.decisions for r in results)
    interventions = sum(r.interventions for r in results)
    returns = np.array([r.episode_return for r in results], dtype=float)
    return {
        "episodes": n,
        "success_rate": successes / n if n else 0.0,
        "success_rate_ci95": list(wilson_interval(successes, n)),
        "collision_rate": collisions / n if n else 0.0,
        "collision_rate_ci95": list(wilson_interval(collisions, n)),
        "average_return": float(returns.mean()) if n else 0.0,
        "return_std": float(returns.std()) if n else 0.0,
        "mean_episode_time": float(np.mean([r.episode_time for r in results])) if n else 0.0,
        "decisions": decisions,
        "shield_interventions": interventions,
        "shield_intervention_rate": interventions / decisions if decisions else 0.0,
        "episodes_with_abort": sum(r.aborts > 0 for r in results),
        "reward_components": {k: float(np.mean([r.rewards[k] for r in results])) if n else 0.0 for k in REWARD_COMPONENTS},
        "per_episode": [asdict(r) for r in results],
    }


def _run_episodes(policy: Any, env_config: dict | None, seeds: list[int], shield: bool, shield_penalty: float, on_episode=None, backend: str = "highway-env") -> list[EpisodeResult]:
    """The episodes of ``seeds`` in this process.

    :raises EvaluationInterrupted: on Ctrl-C, with the episodes that finished
    """
    env = make_eval_env(env_config, shield, shield_penalty, backend=backend)
    results = []
    try:
        for seed in seeds:
            results.append(run_episode(env, policy, seed))
            if on_episode is not None:
                on_episode()
    except KeyboardInterrupt:
        raise EvaluationInterrupted(results) from None
    finally:
        env.close()
    return results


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


def _worker_episode(policy: Any, env_config: dict | None, shield: bool, shield_penalty: float, backend: str, seed: int) -> EpisodeResult:
    """One episode in a worker process, in the env (and with the model) of the worker's previous one."""
    import json
    import multiprocessing.util

    state = _worker_state
    key = (json.dumps(env_config, sort_keys=True, default=str), shield, shield_penalty, backend)
    if state.get("key") != key:
        if state.get("env") is not None:
            state["env"].close()
        state.update(key=key, env=make_eval_env(env_config, shield, shield_penalty, backend=backend))
        multiprocessing.util.Finalize(None, state["env"].close, exitpriority=10)  # closed at the worker's exit (SUMO's logs)
    if isinstance(policy, Path):
        if state.get("model_path") != policy:
            state.update(model_path=policy, model=load_model(policy))
        policy = state["model"]
    return run_episode(state["env"], policy, seed)


def _run_parallel(policy: Any, env_config, seeds: list[int], shield: bool, shield_penalty: float, jobs: int, progress, backend: str = "highway-env") -> list[EpisodeResult]:
    """Episodes in ``jobs`` worker processes, one task per episode; each episode's result does not depend on its worker.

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
            for result in pool.imap_unordered(partial(_worker_episode, policy, env_config, shield, shield_penalty, backend), seeds):
                results.append(result)
                progress.update(1)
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
    shield: bool = False,
    shield_penalty: float = -1.0,
    progress: bool = False,
    description: str = "evaluate",
    jobs: int = 1,
    backend: str = "highway-env",
    executor: str = "process",
    address: str | None = None,
) -> dict:
    """Evaluate ``policy`` on ``episodes`` episodes seeded ``seed``, ``seed + 1``, ...

    :param policy: anything with SB3's ``predict``; or a name / model path for :func:`resolve_policy`
    :param env_config: config overrides of the scenario
    :param episodes: number of episodes (>= 1)
    :param seed: seed of the first episode
    :param shield: wrap the env in :class:`highway_lc.SafetyShield`
    :param shield_penalty: the shield's penalty R_p
    :param progress: show a progress bar on stderr
    :param description: progress bar label
    :param jobs: worker processes (1: in this process; 0: one per core). The results are the same for
        any number of jobs: every episode is reset with its own seed.
    :param backend: simulation backend, ``highway-env`` or ``sumo`` (libsumo: one simulation per worker process)
    :param executor: ``process`` (``jobs`` worker processes here) or ``ray`` (Ray tasks over the cluster's
        CPUs, ``jobs`` unused; :mod:`highway_lc.integrations.ray_executor`): the same per-episode results
    :param address: the Ray cluster of ``executor="ray"`` (default: the running Ray, else a new local one)
    :return: :func:`summarize`'s metrics, plus ``seed`` and ``shield``
    :raises ValueError: ``episodes`` not in [1, MAX_EPISODES], ``jobs`` not in [0, MAX_JOBS], a seed < 0, an
        invalid config; :class:`EvaluationError` for a bad policy
    :raises EvaluationInterrupted: on Ctrl-C, with the finished episodes and their summary (``metrics``)
    """
    check_evaluation_size(episodes, seed, jobs)
    from highway_lc.integrations.ray_executor import EXECUTORS, run_episodes_ray

    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if isinstance(policy, (str, Path)):
        policy = resolve_policy(str(policy), env_config=env_config)
    from tqdm import tqdm

    seeds = [int(seed) + i for i in range(int(episodes))]
    jobs = min(int(jobs) or (os.cpu_count() or 1), len(seeds))
    head = {"seed": int(seed), "shield": bool(shield), "backend": backend}
    with tqdm(total=len(seeds), desc=description, unit="ep", disable=not progress, leave=False) as bar:
        try:
            if executor == "ray":
                results = run_episodes_ray(policy, env_config, seeds, shield, shield_penalty, bar, backend=backend, address=address)
            elif jobs <= 1:
                results = _run_episodes(policy, env_config, seeds, shield, shield_penalty, on_episode=lambda: bar.update(1), backend=backend)
            else:
                results = _run_parallel(policy, env_config, seeds, shield, shield_penalty, jobs, bar, backend=backend)
        except EvaluationInterrupted as stop:
            stop.metrics = {**head, "interrupted": True, "episodes_planned": len(seeds), **summarize(stop.results)}
            raise
    return {**head, **summarize(results)}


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


# --- reports
def format_summary(name: str, metrics: dict) -> str:
    """A short human-readable table of one evaluation."""
    s_lo, s_hi = metrics["success_rate_ci95"]
    c_lo, c_hi = metrics["collision_rate_ci95"]
    comps = metrics["reward_components"]
    rows = [
        ("policy", name),
        ("episodes", f"{metrics['episodes']} of {metrics['episodes_planned']} (interrupted)" if metrics.get("interrupted")
         else f"{metrics['episodes']} (seeds {metrics['seed']}..{metrics['seed'] + metrics['episodes'] - 1})"),
        ("success rate", f"{100 * metrics['success_rate']:.1f}%  [95% CI {100 * s_lo:.1f}, {100 * s_hi:.1f}]"),
        ("collision rate", f"{100 * metrics['collision_rate']:.1f}%  [95% CI {100 * c_lo:.1f}, {100 * c_hi:.1f}]"),
        ("average return", f"{metrics['average_return']:.2f}  (std {metrics['return_std']:.2f})"),
        ("  comfort / efficiency / safety", f"{comps['comfort']:.2f} / {comps['efficiency']:.2f} / {comps['safety']:.2f}"),
        ("mean episode time", f"{metrics['mean_episode_time']:.1f} s"),
        ("shield interventions", f"{100 * metrics['shield_intervention_rate']:.2f}% of {metrics['decisions']} decisions"),
        ("episodes with an abort", str(metrics.get("episodes_with_abort", 0))),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def _pct_ci(rate: float, ci: list[float]) -> str:
    return f"{100 * rate:.2f} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def table_rows(results: dict[str, dict]) -> list[dict]:
    """Rows of the paper's Table II (rates in %, 95% Wilson intervals) from ``{label: metrics}``."""
    return [
        {
            "policy": label,
            "episodes": m["episodes"],
            "average_return": round(m["average_return"], 2),
            "collision_rate_pct": round(100 * m["collision_rate"], 2),
            "collision_ci95_low_pct": round(100 * m["collision_rate_ci95"][0], 2),
            "collision_ci95_high_pct": round(100 * m["collision_rate_ci95"][1], 2),
            "success_rate_pct": round(100 * m["success_rate"], 2),
            "success_ci95_low_pct": round(100 * m["success_rate_ci95"][0], 2),
            "success_ci95_high_pct": round(100 * m["success_rate_ci95"][1], 2),
            "shield_intervention_rate_pct": round(100 * m["shield_intervention_rate"], 3),
        }
        for label, m in results.items()
    ]


def table_markdown(results: dict[str, dict]) -> str:
    """The paper's Table II as Markdown: average return, collision rate (%), success rate (%) with CIs."""
    lines = [
        "| policy | average return | collision rate (%) [95% CI] | success rate (%) [95% CI] | episodes |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, m in results.items():
        lines.append(
            f"| {label} | {m['average_return']:.2f} | {_pct_ci(m['collision_rate'], m['collision_rate_ci95'])} "
            f"| {_pct_ci(m['success_rate'], m['success_rate_ci95'])} | {m['episodes']} |"
        )
    return "\n".join(lines)


def table_csv(results: dict[str, dict]) -> str:
    """:func:`table_rows` as CSV text."""
    import csv
    import io

    rows = table_rows(results)
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(rows[0]) if rows else ["policy"])
    writer.writeheader()
    writer.writerows(rows)
    return text.getvalue()


def write_table_csv(results: dict[str, dict], path: str | Path) -> None:
    """Write :func:`table_rows` as CSV."""
    with open(path, "w", newline="") as file:
        file.write(table_csv(results))


def best_threshold(sweep: dict[float, dict]) -> float:
    """The best threshold of a sweep: highest ``success_rate - collision_rate``.

    Success and collision are not complementary (an episode can also end without either, e.g. by timeout
    or missing the exit), so the score rewards reaching the exit lane and penalises crashing equally.
    Ties: higher success rate, then the smaller threshold. This reproduces the paper's choice of the gap
    baseline (10 m: 90.5% success, 7.1% collisions, over larger thresholds with no collisions but < 70%
    success).

    :param sweep: ``{threshold: metrics}``
    """
    if not sweep:
        raise ValueError("empty sweep")
    return max(sweep, key=lambda t: (sweep[t]["success_rate"] - sweep[t]["collision_rate"], sweep[t]["success_rate"], -t))


def sweep_baseline(
    name: str,
    thresholds: list[float],
    env_config: dict | None = None,
    episodes: int = 50,
    seed: int = 0,
    shield: bool = False,
    progress: bool = False,
    jobs: int = 1,
) -> dict:
    """Evaluate a rule-based baseline at each threshold, on the same seeds, and pick the best.

    :param name: ``gap`` or ``ttc``
    :param thresholds: thresholds to try (m for gap, s for ttc)
    :param jobs: worker processes of each evaluation (see :func:`evaluate_policy`)
    :return: ``{"policy", "thresholds": {t: metrics}, "best_threshold", "rule"}``
    """
    if name not in ("gap", "ttc"):
        raise EvaluationError(f"sweep-baseline takes gap or ttc, got {name!r}")
    if not thresholds:
        raise EvaluationError("give at least one threshold")
    policies = {float(t): resolve_policy(name, float(t), env_config) for t in thresholds}  # validate all first
    results = {}
    for t, policy in policies.items():
        results[t] = evaluate_policy(policy, env_config, episodes, seed, shield, progress=progress, description=f"{name} {t:g}", jobs=jobs)
    return {
        "policy": name,
        "shield": shield,
        "episodes": episodes,
        "seed": seed,
        "thresholds": results,
        "best_threshold": best_threshold(results),
        "rule": "max success_rate - collision_rate; ties: higher success, then smaller threshold",
    }

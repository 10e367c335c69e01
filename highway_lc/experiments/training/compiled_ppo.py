"""``CompiledPPO``: SB3's PPO whose update runs compiled (:mod:`.compiled_update`), for ``learner: compiled``.

Everything but ``train`` is SB3's PPO (rollouts, GAE, saving and loading: a saved model is a PPO model). ``train``
draws the same permutations from NumPy's global generator as SB3's rollout buffer, steps the same parameters
and Adam moments (read from the policy and its optimizer, written back after each epoch, so a checkpoint holds
them), and logs SB3's ``train/*`` values. A policy it does not cover (not two plain MLPs on a flat observation
and a discrete action, another optimizer, a clipped value function, a GPU) runs SB3's own ``train``.
"""

from __future__ import annotations

import numba
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import explained_variance

from highway_lc.backends.batched import kernel_cache
from highway_lc.backends.batched.threads import pool
from highway_lc.experiments.training import compiled_update as cu

#: Seconds the update's compile takes on 2 shared cores (``highway-lc compile --variants ppo-update``: 10.3 s): the
#: estimate a first update announces when no compile of it on this machine was timed.
COMPILE_S = 15
_ACTIVATIONS = {torch.nn.Tanh: cu.TANH, torch.nn.ReLU: cu.RELU}
_BUFFER_ARRAYS = ("observations", "actions", "values", "log_probs", "advantages", "returns")


def _mlp_rows(modules: list[torch.nn.Module], head: torch.nn.Linear) -> list[tuple[torch.nn.Linear, int]] | None:
    """(layer, activation) of ``Linear, activation, ...`` then the head; None for anything else."""
    rows = []
    for k in range(0, len(modules), 2):
        linear, act = modules[k], modules[k + 1] if k + 1 < len(modules) else None
        if type(linear) is not torch.nn.Linear or type(act) not in _ACTIVATIONS:
            return None
        rows.append((linear, _ACTIVATIONS[type(act)]))
    return [*rows, (head, cu.IDENTITY)] if type(head) is torch.nn.Linear else None


def layer_table(model: PPO) -> tuple[np.ndarray, np.ndarray, list[torch.Tensor]] | None:
    """The compiled update's layer table of ``model``'s policy, its net bounds and the parameters in its flat
    order; None if the compiled update does not cover the model (then SB3's ``train`` runs)."""
    policy, opt = model.policy, model.policy.optimizer
    if (
        policy.device.type != "cpu"
        or not isinstance(model.action_space, spaces.Discrete)
        or not isinstance(model.observation_space, spaces.Box)
        or len(model.observation_space.shape) != 1
        or type(policy.features_extractor) is not FlattenExtractor
        or getattr(policy, "use_sde", False)
        or model.clip_range_vf is not None
        or type(opt) is not torch.optim.Adam
        or len(opt.param_groups) != 1
        or any(opt.param_groups[0].get(k) for k in ("amsgrad", "weight_decay", "maximize"))
    ):
        return None
    extractor = policy.mlp_extractor
    nets = [
        _mlp_rows(list(extractor.policy_net), policy.action_net),
        _mlp_rows(list(extractor.value_net), policy.value_net),
    ]
    if nets[0] is None or nets[1] is None:
        return None
    rows, params, offset, work = [], [], 0, 0
    for linear, act in nets[0] + nets[1]:
        n_out, n_in = linear.weight.shape
        rows.append((offset, offset + n_out * n_in, n_out, n_in, act, work))
        params += [linear.weight, linear.bias]
        offset += n_out * n_in + n_out
        work += model.batch_size * n_out
    order = {id(p) for p in params}
    if len(order) != len(params) or order != {id(p) for p in policy.parameters()}:
        return None  # (a parameter outside the two MLPs and their heads)
    bounds = np.array([0, len(nets[0]), len(nets[0]) + len(nets[1])], dtype=np.int64)
    return np.array(rows, dtype=np.int64), bounds, params


class CompiledPPO(PPO):
    """SB3's :class:`~stable_baselines3.PPO` with its minibatch update compiled (see the module docstring)."""

    def train(self) -> None:
        """Update the policy on the rollout buffer: SB3's ``PPO.train``, its minibatch loop compiled."""
        layout = layer_table(self)
        if layout is None:
            return super().train()
        layers, nets, params = layout
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)
        buffer, opt = self.rollout_buffer, self.policy.optimizer
        group = opt.param_groups[0]
        flat = np.concatenate([p.detach().numpy().ravel() for p in params]).astype(np.float32)
        state = [opt.state.get(p, {}) for p in params]
        step = int(state[0]["step"]) if "step" in state[0] else 0
        moments = [
            np.concatenate([_state_of(s, key, p) for s, p in zip(state, params, strict=True)])
            for key in ("exp_avg", "exp_avg_sq")
        ]
        target_kl = np.inf if self.target_kl is None else float(self.target_kl)
        hyper = np.array(
            [group["lr"], clip_range, self.ent_coef, self.vf_coef, self.max_grad_norm, float(self.normalize_advantage)]
            + [*group["betas"], group["eps"], target_kl]
        )
        n = buffer.buffer_size * buffer.n_envs
        per_epoch = -(-n // self.batch_size)
        stats, done, stopped = np.zeros((self.n_epochs * per_epoch, 6)), 0, False
        last_epoch = slice(0, 0)
        if not buffer.generator_ready:  # (as the buffer's get() flattens it; that draws nothing)
            for name in _BUFFER_ARRAYS:
                buffer.__dict__[name] = buffer.swap_and_flatten(buffer.__dict__[name])
            buffer.generator_ready = True
        # Once an update: flattened (n x 1) columns, contiguous float32 and int64 (the types cu.warm_up compiles for).
        col = {k: np.ascontiguousarray(buffer.__dict__[k].reshape(n, -1)[:, 0]) for k in _BUFFER_ARRAYS[1:]}
        obs, actions = np.ascontiguousarray(buffer.observations, np.float32), col["actions"].astype(np.int64)
        # (one line, if it is not cached: a first update compiles, for this CPU: it is never shipped)
        kernel_cache.announce_cold_compile(cu.VARIANT, "training's PPO update", COMPILE_S)
        for _ in range(self.n_epochs):
            perm = np.random.permutation(n)  # as the buffer's get() draws it, one an epoch
            count = run_epoch(
                (flat, *moments, step, layers, nets, obs, actions, col["log_probs"], col["advantages"], col["returns"],
                 perm, self.batch_size, hyper, stats[done:]),
                update_threads(),
            )  # fmt: skip
            stopped = stats[done + count - 1, cu.S_KL] > 1.5 * target_kl
            step += count - stopped
            last_epoch = slice(done, done + count)
            done += count
            self._n_updates += 1
            if stopped:
                break
        cu.total_loss(stats, hyper)
        _write_back(flat, moments, step, params, opt)
        kernel_cache.mark_warm(cu.VARIANT)
        ran = stats[:done]
        self.logger.record("train/entropy_loss", float(np.mean(ran[:, cu.S_ENTROPY])))
        self.logger.record("train/policy_gradient_loss", float(np.mean(ran[:, cu.S_PG])))
        self.logger.record("train/value_loss", float(np.mean(ran[:, cu.S_VALUE])))
        self.logger.record("train/approx_kl", float(np.mean(stats[last_epoch, cu.S_KL])))
        self.logger.record("train/clip_fraction", float(np.mean(ran[:, cu.S_CLIP])))
        self.logger.record("train/loss", float(ran[-1, cu.S_LOSS]))
        values, returns = buffer.values.flatten(), buffer.returns.flatten()
        self.logger.record("train/explained_variance", explained_variance(values, returns))
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)


def update_threads() -> int:
    """Threads of the compiled update: one per net (two), or one if Numba runs one (``NUMBA_NUM_THREADS=1``)."""
    return min(2, numba.get_num_threads())


def run_epoch(args: tuple, threads: int) -> int:
    """:func:`~.compiled_update.ppo_epoch` of ``args`` (its arguments up to ``stats``) on ``threads`` threads: with
    two, the value net's on the ``update`` pool's thread beside the policy net's on this one (the same bits as one
    thread).

    :return: the minibatches done
    """
    meet, shares = np.zeros(2, np.int64), np.zeros((2, 2))
    if threads == 1:
        return cu.ppo_epoch(*args, 0, 1, meet, shares)  # type: ignore[call-arg]
    value_net = pool(1, "update").submit(cu.ppo_epoch, *args, 1, 2, meet, shares)  # type: ignore[call-arg]
    done = cu.ppo_epoch(*args, 0, 2, meet, shares)  # type: ignore[call-arg]
    if value_net.result() != done:
        raise RuntimeError("the compiled update's two nets ended at different minibatches")
    return done


def _state_of(state: dict, key: str, param: torch.nn.Parameter) -> np.ndarray:
    """Adam's ``key`` moment of ``param``, flat (zeros before its first step)."""
    return state[key].numpy().ravel() if key in state else np.zeros(param.numel(), np.float32)


def _write_back(flat: np.ndarray, moments: list[np.ndarray], step: int, params: list, opt) -> None:
    """The updated parameters into the policy, and Adam's moments and step count into its optimizer's state."""
    offset = 0
    with torch.no_grad():
        for p in params:
            n = p.numel()
            p.copy_(torch.from_numpy(flat[offset : offset + n].reshape(p.shape)))
            state = opt.state[p]
            state["step"] = torch.tensor(float(step), dtype=torch.float32)
            for key, values in zip(("exp_avg", "exp_avg_sq"), moments, strict=True):
                state[key] = torch.from_numpy(values[offset : offset + n].reshape(p.shape).copy())
            offset += n

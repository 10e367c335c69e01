"""PPO's update compiled: the minibatch steps of SB3's ``PPO.train`` for an ``MlpPolicy`` as one Numba call an epoch.

SB3 spends ~6 ms of Python and PyTorch dispatch per minibatch on this scenario's small networks (two MLPs of
64 units, 64 samples), so with Table I's 10 epochs of 64-sample minibatches the update took three quarters of
a paper-config training (``benchmarks/bench_training.py``). :func:`ppo_epoch` computes the same steps: the
forward pass of the policy and value MLPs, the clipped surrogate, value and entropy losses with
per-minibatch advantage normalisation, their gradients by hand (backpropagation through the linear layers
and their tanh or ReLU), the global gradient-norm clipping and Adam, on the same parameters, in the same
order of minibatches (the permutations SB3's buffer draws).

It computes in float32, as PyTorch does, with plain loops instead of a BLAS (Numba's ``np.dot`` would need
SciPy, which the core install lacks): the products are summed in another order than PyTorch's, and tanh is a
rational approximation (:func:`_tanh`, within 3.5e-7 of tanh; libm's would be most of the update's time), so a
parameter differs from PyTorch's by float32 roundings (``tests/test_compiled_update.py``: within 2e-5 of the
update's change). The losses' scalars and Adam's step are computed in float64 and rounded once.

The two nets share nothing but the gradient norm, so on two threads (:func:`ppo_epoch`'s ``parts``,
``compiled_ppo.run_epoch``) each runs one net's epoch and the two meet once a minibatch
(:mod:`highway_lc.backends.batched.atomics`): the same bits as one thread in about 0.6x its wall time and 1.1x its
CPU time (``benchmarks/ab_update.py --threads 2``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from highway_lc.backends.batched.atomics import load_acquire, store_release, yield_cpu

#: Columns of a layer's row in the layer table: offsets of its weight and bias in the flat parameters,
#: its output and input sizes, its activation, and its offset in the work buffers.
L_W, L_B, L_OUT, L_IN, L_ACT, L_WORK = range(6)
#: Activations.
IDENTITY, TANH, RELU = 0, 1, 2
#: Columns of the per-minibatch statistics (SB3's ``train/*`` logs before their means).
S_PG, S_VALUE, S_ENTROPY, S_CLIP, S_KL, S_LOSS = range(6)

#: This update's name among the cached kernel variants (``highway-lc compile --variants``, ``warm-*`` markers).
VARIANT = "ppo-update"
#: Compiled once and cached; without the GIL (the batched envs' threads may run beside an update).
kernel = njit(cache=True, nogil=True)
F32 = np.float32
#: tanh(x) = x P(x^2) / Q(x^2) on [-CLAMP, CLAMP] (then +-1 in float32): the odd numerator's and the even
#: denominator's coefficients, lowest degree first (the float32 approximation of Eigen's ``ptanh``).
TANH_CLAMP = 7.90531110763549805
TANH_P = (4.89352455891786e-03, 6.37261928875436e-04, 1.48572235717979e-05, 5.12229709037114e-08,
          -8.60467152213735e-11, 2.00018790482477e-13, -2.76076847742355e-16)  # fmt: skip
TANH_Q = (4.89352518554385e-03, 2.26843463243900e-03, 1.18534705686654e-04, 1.19825839466702e-06)


@kernel
def _tanh(x):
    """tanh of a float32 without a libm call (which no loop can vectorise): |error| < 3.5e-7."""
    x = min(max(x, F32(-TANH_CLAMP)), F32(TANH_CLAMP))
    x2 = x * x
    p = F32(TANH_P[6])
    for k in range(5, -1, -1):
        p = p * x2 + F32(TANH_P[k])
    q = F32(TANH_Q[3])
    for k in range(2, -1, -1):
        q = q * x2 + F32(TANH_Q[k])
    return x * p / q


@kernel
def _matmul(a, m, out) -> None:
    """``out = a @ m`` for a row-major ``m``: rows of ``m`` scaled and added (contiguous, so vectorised), four
    rows of ``a`` at a time (each row of ``m`` loaded once for four)."""
    n, inner, width = a.shape[0], a.shape[1], out.shape[1]
    i = 0
    while i + 4 <= n:
        r0, r1, r2, r3 = out[i], out[i + 1], out[i + 2], out[i + 3]
        r0[:], r1[:], r2[:], r3[:] = 0.0, 0.0, 0.0, 0.0
        for k in range(inner):
            s0, s1, s2, s3, row = a[i, k], a[i + 1, k], a[i + 2, k], a[i + 3, k], m[k]
            for j in range(width):
                v = row[j]
                r0[j] += s0 * v
                r1[j] += s1 * v
                r2[j] += s2 * v
                r3[j] += s3 * v
        i += 4
    for rest in range(i, n):
        r0 = out[rest]
        r0[:] = 0.0
        for k in range(inner):
            s0, row = a[rest, k], m[k]
            for j in range(width):
                r0[j] += s0 * row[j]


@kernel
def _forward(layers, first: int, last: int, theta, theta_t, x, acts, b: int) -> None:
    """The MLP of ``layers[first:last]`` on the minibatch ``x`` (``b`` rows): each layer's outputs into ``acts``
    (``theta_t``: the parameters with each weight matrix transposed)."""
    inp = x[:b]
    for lyr in range(first, last):
        w_off, b_off, n_out, n_in, act, work = layers[lyr]
        out = acts[work : work + b * n_out].reshape((b, n_out))
        _matmul(inp, theta_t[w_off : w_off + n_out * n_in].reshape((n_in, n_out)), out)
        bias = theta[b_off : b_off + n_out]
        for i in range(b):  # (one loop per activation: each vectorised)
            row = out[i]
            if act == TANH:
                for j in range(n_out):
                    row[j] = _tanh(row[j] + bias[j])
            elif act == RELU:
                for j in range(n_out):
                    row[j] = max(row[j] + bias[j], F32(0.0))
            else:
                for j in range(n_out):
                    row[j] += bias[j]
        inp = out


@kernel
def _backward(layers, first: int, last: int, theta, x, acts, deltas, grads, b: int) -> None:
    """Gradients of ``layers[first:last]`` from the loss's gradient on the last layer's outputs (in ``deltas``)."""
    for lyr in range(last - 1, first - 1, -1):
        w_off, b_off, n_out, n_in, act, work = layers[lyr]
        d = deltas[work : work + b * n_out].reshape((b, n_out))
        if lyr > first:
            inp = acts[layers[lyr - 1, L_WORK] : layers[lyr - 1, L_WORK] + b * n_in].reshape((b, n_in))
        else:
            inp = x[:b]
        gw = grads[w_off : w_off + n_out * n_in].reshape((n_out, n_in))
        _matmul(d.T, inp, gw)
        for j in range(n_out):
            s = F32(0.0)
            for i in range(b):
                s += d[i, j]
            grads[b_off + j] = s
        if lyr > first:
            below = layers[lyr - 1]
            w = theta[w_off : w_off + n_out * n_in].reshape((n_out, n_in))
            prev = deltas[below[L_WORK] : below[L_WORK] + b * n_in].reshape((b, n_in))
            _matmul(d, w, prev)
            for i in range(b):
                for j in range(n_in):
                    y = inp[i, j]
                    if below[L_ACT] == TANH:
                        prev[i, j] *= F32(1.0) - y * y
                    elif below[L_ACT] == RELU and y <= 0.0:
                        prev[i, j] = 0.0


@kernel
def _policy_loss(logits, actions, old_log_prob, adv, d_logits, hyper, b: int, stats) -> None:
    """The clipped surrogate and entropy losses of a minibatch (``stats``) and their gradient on the logits."""
    clip, ent_coef, normalize = hyper[1], hyper[2], hyper[5] > 0
    n_act = logits.shape[1]
    mean, std = 0.0, 1.0
    if normalize and b > 1:
        for i in range(b):
            mean += adv[i]
        mean /= b
        var = 0.0
        for i in range(b):
            var += (adv[i] - mean) ** 2
        std = np.sqrt(var / (b - 1)) + 1e-8  # torch's std is the unbiased one
    pg = entropy = clipped = kl = 0.0
    lp = np.empty(n_act)
    for i in range(b):
        a = (adv[i] - mean) / std
        top = logits[i, 0]
        for k in range(1, n_act):
            top = max(top, logits[i, k])
        s = 0.0
        for k in range(n_act):
            s += np.exp(logits[i, k] - top)
        lse = top + np.log(s)
        h = 0.0
        for k in range(n_act):
            lp[k] = logits[i, k] - lse
            h -= np.exp(lp[k]) * lp[k]
        log_ratio = lp[actions[i]] - old_log_prob[i]
        ratio = np.exp(log_ratio)
        inside = 1.0 - clip <= ratio <= 1.0 + clip
        unclipped, clipped_term = a * ratio, a * min(max(ratio, 1.0 - clip), 1.0 + clip)
        # d(-min(unclipped, clipped))/d log_prob: the clamp passes the gradient only inside its bounds
        g = -a * ratio / b if (unclipped <= clipped_term or inside) else 0.0
        pg -= min(unclipped, clipped_term)
        clipped += abs(ratio - 1.0) > clip
        kl += (ratio - 1.0) - log_ratio
        entropy -= h
        for k in range(n_act):
            p = np.exp(lp[k])
            d_logits[i, k] = g * ((1.0 if k == actions[i] else 0.0) - p) + ent_coef / b * p * (lp[k] + h)
    stats[S_PG], stats[S_ENTROPY], stats[S_CLIP], stats[S_KL] = pg / b, entropy / b, clipped / b, kl / b


@kernel
def _value_loss(values, returns, d_values, hyper, b: int, stats) -> None:
    """The value loss of a minibatch (``stats``) and its gradient on the values."""
    value = 0.0
    for i in range(b):
        err = values[i, 0] - returns[i]
        value += err * err
        d_values[i, 0] = hyper[3] * 2.0 * err / b
    stats[S_VALUE] = value / b


def total_loss(stats: np.ndarray, hyper: np.ndarray) -> None:
    """SB3's logged loss of each minibatch (``S_LOSS``) from its terms (the two nets' threads each log theirs)."""
    stats[:, S_LOSS] = stats[:, S_PG] + hyper[2] * stats[:, S_ENTROPY] + hyper[3] * stats[:, S_VALUE]


@kernel
def _squares(grads, lo: int, hi: int) -> float:
    """The sum of squares of ``grads[lo:hi]`` (one net's share of the gradient norm)."""
    total = 0.0
    for j in range(lo, hi):
        total += grads[j] * grads[j]
    return total


@kernel
def _adam(params, grads, exp_avg, exp_avg_sq, step: int, hyper, squares: float, lo: int, hi: int) -> None:
    """``clip_grad_norm_`` (``squares``: the sum of squares of every gradient) then one ``torch.optim.Adam`` step of
    the parameters ``lo:hi`` (float32 moments and parameters, as torch's)."""
    lr, max_norm, beta1, beta2, eps = hyper[0], hyper[4], hyper[6], hyper[7], hyper[8]
    coef = min(max_norm / (np.sqrt(squares) + 1e-6), 1.0)
    step_size = lr / (1.0 - beta1**step)
    root = np.sqrt(1.0 - beta2**step)
    for j in range(lo, hi):
        g = np.float32(grads[j] * coef)
        m = exp_avg[j] + (g - exp_avg[j]) * np.float32(1.0 - beta1)  # torch's lerp_
        v = exp_avg_sq[j] * np.float32(beta2) + np.float32(1.0 - beta2) * g * g
        exp_avg[j], exp_avg_sq[j] = m, v
        params[j] = np.float32(params[j] - step_size * m / (np.sqrt(v) / root + eps))


#: Loads of the other thread's counter before each further one yields the core
#: (:func:`highway_lc.backends.batched.atomics.yield_cpu`).
SPINS = 2000


@kernel
def _meet(meet, shares, part: int, done: int, share: float, stop: bool):
    """Hand this thread's minibatch ``done`` share (the gradient's sum of squares, and the policy net's target-KL
    stop) to the other thread and wait for its; returns (the policy net's share, the value net's, stop).

    ``meet[part]`` counts the minibatches a thread has handed over (2 per minibatch, +1 for a stop): the other
    thread reads ``shares`` after the counter's acquire load, and the two alternate rows by the minibatch's
    parity, so a thread a minibatch ahead does not overwrite a share before it is read."""
    row = done % 2
    shares[row, part] = share
    store_release(meet, part, 2 * done + (1 if stop else 0))  # type: ignore[call-arg]
    other = 1 - part
    seen, spins = load_acquire(meet, other), 0
    while seen < 2 * done:
        spins += 1
        if spins > SPINS:  # (a wait past a few microseconds: the other thread may need this core)
            yield_cpu()
        seen = load_acquire(meet, other)
    # (A policy thread that stopped hands over no later minibatch; one that did not may be a minibatch ahead.)
    return shares[row, 0], shares[row, 1], (seen == 2 * done + 1) if other == 0 else stop


@kernel
def ppo_epoch(
    params, exp_avg, exp_avg_sq, step: int, layers, nets, obs, actions, old_log_prob, advantages, returns, perm,
    batch_size: int, hyper, stats, part: int, parts: int, meet, shares,
) -> int:  # fmt: skip
    """One epoch of SB3's ``PPO.train`` minibatch loop, over the permutation ``perm`` of the samples (SB3 draws one
    an epoch, and none after the target KL stopped it: so its caller draws them), on one thread or on two.

    The two nets share nothing but the gradient norm (and the policy's target-KL stop), so with ``parts == 2`` a
    call runs net ``part`` (0: the policy, 1: the value), and two calls on two threads meet once a minibatch
    (:func:`_meet`); their parameters, moments and ``stats`` columns are disjoint. The norm is summed per net and
    then added in either case, so one thread and two compute the same bits. ``S_LOSS`` is left to
    :func:`total_loss`.

    :param params: every parameter, flat float32 in the policy's ``parameters()`` order (updated in place)
    :param exp_avg: Adam's first moments, likewise (updated)
    :param exp_avg_sq: Adam's second moments, likewise (updated)
    :param step: Adam's step count before this call
    :param layers: the layer table (rows: columns ``L_*``): the policy MLP and its action head, then the value
        MLP and its value head
    :param nets: the first row of each net, and the end: ``[0, policy end, value end]``
    :param hyper: learning rate, clip range, entropy and value coefficients, max gradient norm, normalise the
        advantage (1/0), Adam's betas and eps, the target KL (inf: none)
    :param stats: per minibatch, columns ``S_*`` (written)
    :param part: the net this call runs when ``parts == 2``
    :param parts: 1 (this call runs both nets) or 2
    :param meet: the two threads' counters, int64, zeros before the epoch (:func:`_meet`)
    :param shares: their handed-over values, float64, shape (2, 2)
    :return: the minibatches done (fewer than all when the target KL stopped the update)
    """
    n = obs.shape[0]
    work = 0
    for lyr in range(layers.shape[0]):
        work = max(work, layers[lyr, L_WORK] + batch_size * layers[lyr, L_OUT])
    acts, deltas = np.empty(work, F32), np.empty(work, F32)
    grads, theta_t = np.empty(params.shape[0], F32), np.empty(params.shape[0], F32)
    x = np.empty((batch_size, obs.shape[1]), F32)
    act = np.empty(batch_size, np.int64)
    old, adv, ret = np.empty(batch_size), np.empty(batch_size), np.empty(batch_size)
    pi_head, vf_head = layers[nets[1] - 1], layers[nets[2] - 1]
    split, end = layers[nets[1], L_W], params.shape[0]  # the value net's parameters are split:end
    run_pi, run_vf = parts == 1 or part == 0, parts == 1 or part == 1
    first_row, last_row = (0, layers.shape[0]) if parts == 1 else (nets[part], nets[part + 1])
    lo, hi = (0 if run_pi else split), (end if run_vf else split)  # the parameters this call steps
    done = 0
    for start in range(0, n, batch_size):
        b = min(batch_size, n - start)
        for i in range(b):
            k = perm[start + i]
            x[i] = obs[k]
            act[i], old[i], adv[i], ret[i] = actions[k], old_log_prob[k], advantages[k], returns[k]
        for lyr in range(first_row, last_row):  # the weights transposed, for the forward pass's row-major products
            w_off, n_out, n_in = layers[lyr, L_W], layers[lyr, L_OUT], layers[lyr, L_IN]
            for j in range(n_out):
                for k in range(n_in):
                    theta_t[w_off + k * n_out + j] = params[w_off + j * n_in + k]
        stop = False
        squares_pi = squares_vf = 0.0
        if run_pi:
            _forward(layers, nets[0], nets[1], params, theta_t, x, acts, b)
            logits = acts[pi_head[L_WORK] : pi_head[L_WORK] + b * pi_head[L_OUT]].reshape((b, pi_head[L_OUT]))
            d_logits = deltas[pi_head[L_WORK] : pi_head[L_WORK] + b * pi_head[L_OUT]].reshape((b, pi_head[L_OUT]))
            _policy_loss(logits, act, old, adv, d_logits, hyper, b, stats[done])
            stop = stats[done, S_KL] > 1.5 * hyper[9]  # SB3's early stop: logged, not stepped
        if run_vf:
            _forward(layers, nets[1], nets[2], params, theta_t, x, acts, b)
            values = acts[vf_head[L_WORK] : vf_head[L_WORK] + b].reshape((b, 1))
            d_values = deltas[vf_head[L_WORK] : vf_head[L_WORK] + b].reshape((b, 1))
            _value_loss(values, ret, d_values, hyper, b, stats[done])
        done += 1
        if run_pi and not stop:
            _backward(layers, nets[0], nets[1], params, x, acts, deltas, grads, b)
            squares_pi = _squares(grads, 0, split)
        if run_vf and not (parts == 1 and stop):
            _backward(layers, nets[1], nets[2], params, x, acts, deltas, grads, b)
            squares_vf = _squares(grads, split, end)
        if parts == 2:
            squares_pi, squares_vf, stop = _meet(meet, shares, part, done, squares_vf if part else squares_pi, stop)
        if stop:
            return done
        _adam(params, grads, exp_avg, exp_avg_sq, step + done, hyper, squares_pi + squares_vf, lo, hi)
    return done


def warm_up() -> None:
    """Compile :func:`ppo_epoch` for the argument types :class:`~.compiled_ppo.CompiledPPO` passes (or load it
    from the cache): a tiny update of a one-layer net (``highway-lc compile`` runs it)."""
    layers = np.array([[0, 4, 2, 2, TANH, 0], [6, 12, 3, 2, IDENTITY, 4], [15, 17, 1, 2, IDENTITY, 10]], np.int64)
    params, obs, f32 = np.zeros(18, np.float32), np.zeros((4, 2), np.float32), np.zeros(4, np.float32)
    hyper = np.array([1e-4, 0.2, 0.0, 0.5, 0.5, 1.0, 0.9, 0.999, 1e-5, np.inf])
    perm, nets = np.arange(4, dtype=np.int64), np.array([0, 2, 3], np.int64)
    ppo_epoch(
        params, params.copy(), params.copy(), 0, layers, nets, obs, np.zeros(4, np.int64), f32, f32.copy(), f32.copy(),
        perm, 2, hyper, np.zeros((2, 6)), 0, 1, np.zeros(2, np.int64), np.zeros((2, 2)),
    )  # fmt: skip

"""Atomic loads, stores and additions for Numba kernels that run on several threads at once.

The batched backend's threads (:mod:`.threads`) run one compiled call each over the same envs and take the next
env from a shared counter (:func:`fetch_add`), so a thread that comes free takes over the work of one that is
busy, env by env.

Training's compiled update (``experiments/training/compiled_update.py``) runs its two networks on two threads that
meet once a minibatch (the gradient norm is over both). A kernel launch per minibatch costs more than a minibatch
(Numba's ``prange`` on its ``workqueue`` layer: ~0.1 ms against ~0.3 ms of work, measured), so each thread runs a
whole epoch and they exchange a minibatch's values through a shared array: the writer stores the values, then a
counter with release order (:func:`store_release`); the reader waits until the counter's acquire load
(:func:`load_acquire`) reaches the minibatch, and then reads the values. LLVM's atomic orderings make the stores
before the release visible after the acquire, and keep the compiler from moving the loads out of the wait (plain
array reads would allow both).

A wait that lasts yields the core (:func:`yield_cpu`): when more threads want the cores than there are (two
trainings on two cores), the thread it waits for may be the one it keeps off the core.
``benchmarks/update_contended.py`` runs two updates at once on two threads each, against one thread each in the
same run (``results/bench/update_contended_spin.json``: waits that only spun; ``update_contended.json``: these).
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic


def _item_pointer(context, builder, array_type, array, index):
    """The LLVM pointer to ``array[index]``."""
    view = context.make_array(array_type)(context, builder, array)
    return cgutils.get_item_pointer(context, builder, array_type, view, [index])


@intrinsic
def load_acquire(typingctx, array, index):
    """``array[index]`` (a contiguous 1-d int64 array), loaded with acquire order."""
    if not (isinstance(array, types.Array) and array.ndim == 1 and array.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        pointer = _item_pointer(context, builder, signature.args[0], args[0], args[1])
        return builder.load_atomic(pointer, ordering="acquire", align=8)

    return types.int64(array, index), codegen


@intrinsic
def store_release(typingctx, array, index, value):
    """``array[index] = value`` (a contiguous 1-d int64 array, an int64 value), stored with release order."""
    if not (isinstance(array, types.Array) and array.ndim == 1 and array.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        pointer = _item_pointer(context, builder, signature.args[0], args[0], args[1])
        value = context.cast(builder, args[2], signature.args[2], types.int64)
        builder.store_atomic(value, pointer, ordering="release", align=8)
        return context.get_dummy_value()

    return types.none(array, index, value), codegen


@intrinsic
def fetch_add(typingctx, array, index, value):
    """``array[index] += value`` as one atomic step (a contiguous 1-d int64 array, an int64 value), sequentially
    consistent; returns the value before (a thread's share of a counter no other thread gets)."""
    if not (isinstance(array, types.Array) and array.ndim == 1 and array.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        pointer = _item_pointer(context, builder, signature.args[0], args[0], args[1])
        value = context.cast(builder, args[2], signature.args[2], types.int64)
        return builder.atomic_rmw("add", pointer, value, "seq_cst")

    return types.int64(array, index, value), codegen


@intrinsic
def yield_cpu(typingctx):
    """``sched_yield()``: let another runnable thread have this core (the C library's, resolved at load time)."""

    def codegen(context, builder, signature, args):
        function = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(32), []), "sched_yield")
        builder.call(function, [])
        return context.get_dummy_value()

    return types.none(), codegen


@njit(cache=True, inline="always")
def take(queue) -> int:
    """The next env of a queue of envs that several threads take from at once (:mod:`.threads`): ``queue[0]``,
    advanced by one in the same atomic step, so that no other thread takes it."""
    return fetch_add(queue, 0, 1)  # type: ignore[call-arg]

"""Opt-in threads for large batches: disjoint runs of cars stepped at the same time.

The compiled step (:func:`mr_suspension_env._core.step_cars`) holds no GIL and touches only
its own cars' columns, so a batch can be split into runs of whole blocks of cars, one per
thread, with the same result as a single call, bit for bit. The calling thread steps the
first run and a ``concurrent.futures.ThreadPoolExecutor`` the others.

One thread is the default: on a machine whose cores are busy with other work (several
training processes, say) extra threads only compete for them. ``set_num_threads(n)`` or
``MR_SUSPENSION_ENV_THREADS=n`` in the environment opts in; the pool is started on the first
split step. Threads do not survive a fork, so a process whose id is not the one that started
the pool starts its own.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor, wait

from . import _core

__all__ = ["get_num_threads", "run_steps", "set_num_threads", "split"]


def _default_threads() -> int:
    value = os.environ.get("MR_SUSPENSION_ENV_THREADS")
    if value is None:
        return 1
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"MR_SUSPENSION_ENV_THREADS must be an integer >= 1, got {value!r}")
    return n


_num_threads = _default_threads()


def set_num_threads(n: int) -> None:
    """Use at most ``n`` threads (an integer >= 1) to step a large vector env. Default 1, or
    ``MR_SUSPENSION_ENV_THREADS``. Results do not depend on it."""
    global _num_threads
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n (threads) must be an integer >= 1, got {n!r}")
    _num_threads = n


def get_num_threads() -> int:
    """The most threads a vector env's step may use (see :func:`set_num_threads`)."""
    return _num_threads


def split(n_cars: int, block: int) -> list[tuple[int, int]]:
    """The runs of whole blocks a batch of ``n_cars`` is stepped in, one per thread: one run
    below two blocks, else one per thread up to one per block."""
    blocks = -(-n_cars // block)
    parts = 1 if n_cars < 2 * block else min(_num_threads, blocks)
    cut = [min(n_cars, (t * blocks // parts) * block) for t in range(parts + 1)]
    return list(zip(cut[:-1], cut[1:], strict=True))


# (process id, workers, pool). No lock: two threads that both start a pool at once each use
# their own, and the one not kept shuts its workers down once it is garbage.
_pool: tuple[int, int, ThreadPoolExecutor] | None = None


def _workers(n: int) -> ThreadPoolExecutor:
    """A pool of ``n`` worker threads of this process (started on first use)."""
    global _pool
    key = (os.getpid(), n)
    if _pool is None or _pool[:2] != key:
        _pool = (*key, ThreadPoolExecutor(n, thread_name_prefix="mr_suspension_env"))
    return _pool[2]


def run_steps(arrays: tuple, n_steps: int, ahead: int, ranges: list[tuple[int, int]]) -> int:
    """``sum(step_cars(c, n_steps, ahead, actions, *rest, a, b) for a, b in ranges)`` with
    ``arrays = (c, actions, *rest)``: the first run on this thread and the others on the
    pool's workers at the same time."""
    c, actions, *rest = arrays
    # one pool for every batch size (and enough workers should the count change meanwhile)
    pool = _workers(max(_num_threads, len(ranges)) - 1)
    futures = [
        pool.submit(_core.step_cars, c, n_steps, ahead, actions, *rest, a, b) for a, b in ranges[1:]
    ]
    try:
        total = _core.step_cars(c, n_steps, ahead, actions, *rest, *ranges[0])
    finally:  # the workers write the batch's arrays: none is left running when this returns
        wait(futures)
    return total + sum(f.result() for f in futures)

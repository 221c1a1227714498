"""Threads for large batches: disjoint runs of cars stepped at the same time.

The compiled step (:func:`mr_suspension_env._core.step_cars`) holds no GIL and touches only
its own cars' columns, so a batch can be split into runs of whole blocks of cars, one per
thread, with the same result as a single call, bit for bit. The calling thread steps the
first run and a few long-lived worker threads the others.

Why not a library: with ``concurrent.futures.ThreadPoolExecutor`` a 1024-car step took 284
instead of 204 us (its futures); numba's ``parallel=True`` ran the same kernel 1.5-1.7x
slower per car (both measured on 1024 cars with random commands, 2 cores), and its
default threading layer on Linux (GNU OpenMP) aborts a process that forks after using it.
The workers here are plain ``threading`` threads, each with an inbox and an outbox. They are
started on first use, and again in a forked child (threads do not survive a fork).

``set_num_threads(1)`` (or ``MR_SUSPENSION_ENV_THREADS=1`` in the environment) keeps every
step on the calling thread.
"""

from __future__ import annotations

import os
import queue
import threading

__all__ = ["get_num_threads", "run_split", "set_num_threads", "split"]


def _default_threads() -> int:
    value = os.environ.get("MR_SUSPENSION_ENV_THREADS")
    if value is not None:
        try:
            n = int(value)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"MR_SUSPENSION_ENV_THREADS must be an integer >= 1, got {value!r}")
        return n
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


_num_threads = _default_threads()


def set_num_threads(n: int) -> None:
    """Use at most ``n`` threads (>= 1) to step a large vector env (default: the CPUs this
    process may run on, or ``MR_SUSPENSION_ENV_THREADS``). Results do not depend on it."""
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


class _Worker:
    """A daemon thread that runs the calls put in its inbox, one at a time.

    The hand-offs are ``queue.SimpleQueue`` (implemented in C: a hand-off to a worker and
    back took 22-31 us against 33-53 us with a pair of ``threading.Event``, two runs side by
    side). The outbox only wakes the caller: the outcome and the count of finished calls are
    attributes, so a KeyboardInterrupt that arrives as the caller takes the wake-up cannot
    lose the outcome, and the caller still waits for a worker that is writing its cars."""

    def __init__(self) -> None:
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.outbox: queue.SimpleQueue = queue.SimpleQueue()
        self.started = 0  # calls handed to the worker
        self.finished = 0  # calls it has finished
        self.outcome: tuple = (True, None)
        threading.Thread(target=self._loop, name="mr_suspension_env", daemon=True).start()

    def _loop(self) -> None:
        while True:
            fn, args = self.inbox.get()
            try:
                outcome = (True, fn(*args))
            except BaseException as e:  # handed to the caller, which raises it
                outcome = (False, e)
            self.outcome = outcome
            self.finished += 1
            self.outbox.put(None)

    def start(self, fn, args) -> None:
        self.started += 1
        self.inbox.put((fn, args))

    def join(self):
        interrupted = None
        while self.finished < self.started:
            try:
                self.outbox.get()  # a wake-up left by an interrupted join only loops once more
            except BaseException as e:  # e.g. Ctrl-C: wait for the worker all the same
                interrupted = e
        if interrupted is not None:
            raise interrupted
        ok, value = self.outcome
        if not ok:
            raise value
        return value


_workers: list[_Worker] = []
_busy = threading.Lock()  # one split step at a time: the workers serve one caller


def _after_fork() -> None:  # a forked child has none of its parent's threads
    global _busy
    _workers.clear()
    _busy = threading.Lock()


os.register_at_fork(after_in_child=_after_fork)


def run_split(fn, args: tuple, ranges: list[tuple[int, int]]) -> list:
    """``[fn(*args, a, b) for a, b in ranges]``, the first on this thread and the others on
    workers at the same time. Runs them one after another here instead while another thread
    is using the workers."""
    if len(ranges) < 2 or not _busy.acquire(blocking=False):
        return [fn(*args, a, b) for a, b in ranges]
    try:
        while len(_workers) < len(ranges) - 1:
            _workers.append(_Worker())
        for w, (a, b) in zip(_workers, ranges[1:], strict=False):
            w.start(fn, (*args, a, b))
        outcomes = []
        try:
            out = [fn(*args, *ranges[0])]
        finally:  # every worker is waited for, whatever failed, before anything is raised
            for w in _workers[: len(ranges) - 1]:
                try:
                    outcomes.append((True, w.join()))
                except BaseException as e:
                    outcomes.append((False, e))
        for ok, value in outcomes:
            if not ok:
                raise value
        return out + [value for _, value in outcomes]
    finally:
        _busy.release()

"""Threads for large batches: disjoint runs of cars stepped at the same time.

The compiled step (:func:`mr_suspension_env._core.step_cars`) holds no GIL and touches only
its own cars' columns, so a batch can be split into runs of whole blocks of cars, one per
thread, with the same result as a single call, bit for bit. The calling thread steps the
first run and a few long-lived worker threads the others.

Why not a library: with ``concurrent.futures.ThreadPoolExecutor`` a 1024-car step took 284
instead of 204 us (its futures); numba's ``parallel=True`` ran the same kernel 1.5-1.7x
slower per car (both measured on 1024 cars with random commands, 2 cores), and its
default threading layer on Linux (GNU OpenMP) aborts a process that forks after using it.
The workers here are plain ``threading`` threads, started on first use, and again in a
forked child (threads do not survive a fork). A step is handed to a worker that spins in
compiled code between steps (:class:`_Worker`): handing it on through a queue, which wakes
a sleeping thread and has it take the GIL, cost 22-36 us a split step here
(``python -m benchmarks.core_costs``), about a tenth of a 1024-car step.

``set_num_threads(1)`` (or ``MR_SUSPENSION_ENV_THREADS=1`` in the environment) keeps every
step on the calling thread.
"""

from __future__ import annotations

import operator
import os
import queue
import threading
import time

import numpy as np

from . import _core

__all__ = ["get_num_threads", "run_split", "run_steps", "set_num_threads", "split"]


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
    """A daemon thread that runs the calls handed to it, one at a time.

    Two kinds of call. A step call (:meth:`start_step`) runs
    :func:`mr_suspension_env._core.step_cars` natively on the arrays the worker was last
    bound to (:meth:`bind`); the worker stays in compiled code from one step call to the
    next, so it never waits for the GIL. Binding is a call of the other kind, which costs a
    wake-up through the operating system: stepping two large envs in turn rebinds at every
    step. The worker holds the arrays it is bound to until it is bound to others. Any other
    call (:meth:`start`) runs in the worker's Python loop.

    Between calls the worker spins for a while (``_core.handoff_wait_call``: about
    :data:`WORKER_SPIN` seconds, yielding the CPU at every turn), so that the next call of a
    stepping loop reaches it within a microsecond; then it sleeps on its inbox, a
    ``queue.SimpleQueue`` that the caller wakes it through. The caller spins for a step call
    to finish; it sleeps on the outbox for a Python call. The outbox only wakes the caller:
    the outcome and the count of finished calls are attributes, so a KeyboardInterrupt that
    arrives as the caller takes the wake-up cannot lose the outcome, and the caller still
    waits for a worker that is writing its cars."""

    def __init__(self) -> None:
        self.ctl = np.zeros(_core.HANDOFF.size, dtype=np.int64)  # shared with the worker
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.outbox: queue.SimpleQueue = queue.SimpleQueue()
        self.call: tuple | None = None
        self.bound: tuple = ()  # the arrays step calls run on
        self.started = 0  # calls handed to the worker
        self.outcome: tuple = (True, None)
        self.turns = _turns(WORKER_SPIN)
        threading.Thread(target=self._loop, name="mr_suspension_env", daemon=True).start()

    @property
    def finished(self) -> int:
        return int(self.ctl[_core.HANDOFF.done])

    def _loop(self) -> None:
        taken = False  # a call has been taken and waits to be run
        while True:
            if not taken and not _core.handoff_wait_call(self.ctl, self.turns):
                self.inbox.get()  # asleep until the caller hands it a call
            taken = True
            if self.ctl[_core.HANDOFF.call] == _core.CALL_STEP:
                try:
                    serving = _core.handoff_serve(self.ctl, self.turns, *self.bound)
                except BaseException as e:  # not compiled for these arrays: the caller raises
                    self.outcome = (False, e)
                    self.ctl[_core.HANDOFF.result] = _FAILED
                    _core.handoff_finish(self.ctl)
                    taken = False
                    continue
                if not serving:
                    self.inbox.get()  # it went to sleep; woken with a call taken
                continue
            fn, args = self.call
            try:
                outcome = (True, fn(*args))
            except BaseException as e:  # handed to the caller, which raises it
                outcome = (False, e)
            self.call = None
            self.outcome = outcome
            _core.handoff_finish(self.ctl)
            self.outbox.put(None)
            taken = False

    def _post(self, kind: int) -> None:
        self.started += 1
        self.ctl[_core.HANDOFF.call] = kind
        if not _core.handoff_post(self.ctl):  # asleep: wake it
            _core.handoff_set(self.ctl, _core.EMPTY)
            self.inbox.put(None)

    def start(self, fn, args) -> None:
        """Hand ``fn(*args)`` to the worker's Python loop (:meth:`join` waits for it)."""
        self.call = (fn, args)
        self._post(_core.CALL_PYTHON)

    def bind(self, arrays: tuple) -> None:
        """Step calls run on ``arrays`` from now on (``step_cars``'s array arguments)."""
        if len(arrays) == len(self.bound) and all(map(operator.is_, arrays, self.bound)):
            return
        self.start(setattr, (self, "bound", arrays))
        self.join()

    def start_step(self, n_steps: int, ahead: int, i0: int, i1: int) -> None:
        """Hand ``step_cars(..., i0, i1)`` on the bound arrays to the worker (wait for it
        with :meth:`join_step`)."""
        ctl, h = self.ctl, _core.HANDOFF
        ctl[h.n_steps], ctl[h.ahead], ctl[h.i0], ctl[h.i1] = n_steps, ahead, i0, i1
        self._post(_core.CALL_STEP)

    def join_step(self) -> int:
        """The result of the step call handed on last, once it has finished. The worker runs
        it natively and it takes about as long as the caller's own share, so the caller spins
        for it (an interrupt is taken after it). Raises what the worker raised if the step
        could not be called on the bound arrays."""
        _core.handoff_wait_done(self.ctl, self.started, 2**62)
        result = int(self.ctl[_core.HANDOFF.result])
        if result == _FAILED:
            raise self.outcome[1]
        return result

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


WORKER_SPIN = 5e-4  # s a worker spins after a call before it sleeps
_FAILED = -(2**62)  # HANDOFF.result of a step call the worker could not make
_turn_seconds: list[float] = []  # one spin turn, timed once per process


def _turns(seconds: float) -> int:
    """About how many turns of a spin loop take ``seconds``."""
    if not _turn_seconds:
        _core.handoff_turns(10)  # compiled (or loaded from the cache) first
        n = 2000
        t = time.perf_counter()
        _core.handoff_turns(n)
        _turn_seconds.append(max((time.perf_counter() - t) / n, 1e-8))
    return max(1, int(seconds / _turn_seconds[0]))


_workers: list[_Worker] = []
_busy = threading.Lock()  # one split step at a time: the workers serve one caller


def _after_fork() -> None:  # a forked child has none of its parent's threads
    global _busy
    _workers.clear()
    _turn_seconds.clear()
    _busy = threading.Lock()


os.register_at_fork(after_in_child=_after_fork)


def _hire(n: int) -> list[_Worker]:
    """The first ``n`` workers, started as needed (call with ``_busy`` held)."""
    while len(_workers) < n:
        _workers.append(_Worker())
    return _workers[:n]


def run_split(fn, args: tuple, ranges: list[tuple[int, int]]) -> list:
    """``[fn(*args, a, b) for a, b in ranges]``, the first on this thread and the others on
    workers at the same time. Runs them one after another here instead while another thread
    is using the workers."""
    if len(ranges) < 2 or not _busy.acquire(blocking=False):
        return [fn(*args, a, b) for a, b in ranges]
    try:
        workers = _hire(len(ranges) - 1)
        for w, (a, b) in zip(workers, ranges[1:], strict=True):
            w.start(fn, (*args, a, b))
        outcomes = []
        try:
            out = [fn(*args, *ranges[0])]
        finally:  # every worker is waited for, whatever failed, before anything is raised
            for w in workers:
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


def run_steps(arrays: tuple, n_steps: int, ahead: int, ranges: list[tuple[int, int]]) -> int:
    """``sum(step_cars(c, n_steps, ahead, actions, *rest, a, b) for a, b in ranges)`` with
    ``arrays = (c, actions, *rest)``: the first run on this thread and the others on workers
    at the same time, natively (see :class:`_Worker`). One after another here instead while
    another thread is using the workers."""
    c, actions, *rest = arrays
    if len(ranges) < 2 or not _busy.acquire(blocking=False):
        return sum(_core.step_cars(c, n_steps, ahead, actions, *rest, a, b) for a, b in ranges)
    try:
        workers = _hire(len(ranges) - 1)
        for w in workers:
            w.bind(arrays)
        for w, (a, b) in zip(workers, ranges[1:], strict=True):
            w.start_step(n_steps, ahead, a, b)
        total, failed = 0, None
        try:
            total += _core.step_cars(c, n_steps, ahead, actions, *rest, *ranges[0])
        finally:  # every worker is waited for (it is writing its cars) before a raise
            for w in workers:
                try:
                    total += w.join_step()
                except BaseException as e:
                    failed = failed or e
        if failed is not None:
            raise failed
        return total
    finally:
        _busy.release()

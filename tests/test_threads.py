"""A large vector env is stepped on several threads, runs of whole blocks of cars each: the
result must be the single-threaded one bit for bit, in every autoreset mode, after partial
resets, with observation noise and a road preview, also from two Python threads at once and
in a forked child."""

from __future__ import annotations

import _thread
import multiprocessing
import signal
import threading
import time

import numba
import numpy as np
import pytest

import mr_suspension_env
from mr_suspension_env import _core, _threads
from mr_suspension_env.env import INFO_KEYS, MRQuarterCarVectorEnv

N = 2 * _core.BLOCK + 44  # two whole blocks and a partial one
KW = dict(episode_seconds=0.3, observation_noise=0.05)  # 60 periods of 5 ms


@pytest.fixture
def threads():
    """Set the thread count for a test, then restore it."""
    before = mr_suspension_env.get_num_threads()
    yield mr_suspension_env.set_num_threads
    mr_suspension_env.set_num_threads(before)


def _trajectory(n_threads, mode="NextStep", n_steps=150, dtype=np.float64, pause=0.0, **kwargs):
    """obs, rewards, truncations and info of a vector env under fixed commands, with car 5
    restarted at step 20 (so episodes end at different steps); ``pause`` s between steps
    from step 30 on."""
    mr_suspension_env.set_num_threads(n_threads)
    env = MRQuarterCarVectorEnv(num_envs=N, autoreset_mode=mode, **KW, **kwargs)
    obs, _ = env.reset(seed=11)
    rng = np.random.default_rng(3)
    actions = rng.uniform(-200.0, 3200.0, size=(n_steps, N, 1)).astype(dtype)
    out = [obs.copy()]
    for t, a in enumerate(actions):
        if t >= 30 and pause > 0.0:
            time.sleep(pause)
        if t == 20:
            mask = np.zeros(N, dtype=bool)
            mask[5] = True
            obs, _ = env.reset(options={"reset_mask": mask})
            out.append(obs.copy())
        obs, rew, term, trunc, info = env.step(a)
        out += [obs.copy(), rew.copy(), term.copy(), trunc.copy()]
        out += [np.array(info[k]) for k in INFO_KEYS]
    return out


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_threaded_steps_are_the_single_threaded_ones_bit_for_bit(threads, mode):
    one = _trajectory(1, mode)
    two = _trajectory(2, mode)
    three = _trajectory(3, mode)  # uneven runs: 3 blocks on 3 threads
    assert len(one) == len(two) == len(three)
    for a, b, c in zip(one, two, three, strict=True):
        assert np.array_equal(a, b) and np.array_equal(a, c)


def test_float32_actions_and_sleeping_workers_give_the_same_steps(threads):
    """A split step copies the command into the simulator's own float64 array (exact for
    float32); a worker that went to sleep between steps (pauses longer than its spin) is
    woken through its inbox and steps the same cars."""
    assert 2 * _threads.WORKER_SPIN < 0.01
    one = _trajectory(1, n_steps=40, dtype=np.float32)
    two = _trajectory(2, n_steps=40, dtype=np.float32, pause=0.01)
    for a, b in zip(one, two, strict=True):
        assert np.array_equal(a, b)


def _observations(envs, actions):
    out = [[] for _ in envs]
    for a in actions:
        for k, env in enumerate(envs):
            out[k].append(env.step(a)[0].copy())
    return out


def test_a_worker_sleeps_when_idle_and_serves_each_env_it_is_handed(threads):
    """Idle, a worker stops spinning (it would hold a CPU); two envs stepped in turn on one
    thread each get their own results (the worker is bound to each one's arrays in turn)."""
    actions = np.random.default_rng(3).uniform(-200.0, 3200.0, size=(30, N, 1))
    threads(1)
    alone = MRQuarterCarVectorEnv(num_envs=N, **KW)
    alone.reset(seed=11)
    (expected,) = _observations([alone], actions)
    threads(2)
    envs = [MRQuarterCarVectorEnv(num_envs=N, **KW) for _ in range(2)]
    for env in envs:
        env.reset(seed=11)
    outs = _observations(envs, actions)
    for out in outs:
        for a, b in zip(expected, out, strict=True):
            assert np.array_equal(a, b)
    worker = _threads._workers[0]
    deadline = time.monotonic() + 30.0  # its spin is about WORKER_SPIN, longer under load
    while worker.ctl[_core.HANDOFF.state] != _core.PARKED and time.monotonic() < deadline:
        time.sleep(0.01)
    assert worker.ctl[_core.HANDOFF.state] == _core.PARKED
    assert worker.finished == worker.started


def test_threaded_preview_matches_single_threaded(threads):
    one = _trajectory(1, n_steps=70, preview_points=3, preview_distance=1.0)
    two = _trajectory(2, n_steps=70, preview_points=3, preview_distance=1.0)
    for a, b in zip(one, two, strict=True):
        assert np.array_equal(a, b)


def test_two_python_threads_stepping_two_envs_get_their_own_results(threads):
    """The workers serve one caller at a time; the other steps on its own thread."""
    expected = _trajectory(1, n_steps=60)
    threads(2)
    results = [None, None]

    def run(k):
        results[k] = _trajectory(2, n_steps=60)

    workers = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join(timeout=120)
    for res in results:
        assert res is not None
        for a, b in zip(expected, res, strict=True):
            assert np.array_equal(a, b)


def _child(queue):
    env = MRQuarterCarVectorEnv(num_envs=N, **KW)
    env.reset(seed=1)
    obs = env.step(np.full((N, 1), 500.0))[0]
    queue.put(float(np.abs(obs).sum()))


def test_a_forked_child_steps_on_threads_of_its_own(threads):
    """Threads do not survive a fork: a child of a process that stepped on workers starts
    its own instead of waiting for its parent's."""
    threads(2)
    _trajectory(2, n_steps=5)
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_child, args=(queue,))
    child.start()
    child.join(timeout=120)
    if child.is_alive():
        child.kill()
        pytest.fail("the forked child hung")
    assert child.exitcode == 0
    env = MRQuarterCarVectorEnv(num_envs=N, **KW)
    env.reset(seed=1)
    expected = float(np.abs(env.step(np.full((N, 1), 500.0))[0]).sum())
    assert queue.get(timeout=10) == expected


def test_an_error_on_a_worker_reaches_the_caller_and_the_workers_go_on():
    def part(tag, a, b):
        if a > 0 and tag == "bad":
            raise RuntimeError(f"cars {a}..{b}")
        return b - a

    with pytest.raises(RuntimeError, match="cars 10..20"):
        _threads.run_split(part, ("bad",), [(0, 10), (10, 20)])
    # the first failing worker's error is raised after the other workers have finished
    with pytest.raises(RuntimeError, match="cars 10..20"):
        _threads.run_split(part, ("bad",), [(0, 10), (10, 20), (20, 30)])
    assert all(w.finished == w.started for w in _threads._workers)
    assert _threads.run_split(part, ("good",), [(0, 10), (10, 25), (25, 26)]) == [10, 15, 1]


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2", True])
def test_set_num_threads_rejects_bad_counts_by_name(bad):
    with pytest.raises(ValueError, match=r"n \(threads\) must be an integer >= 1"):
        mr_suspension_env.set_num_threads(bad)


@pytest.mark.parametrize("value", ["0", "two", "-3"])
def test_a_bad_thread_count_in_the_environment_is_rejected_by_name(monkeypatch, value):
    monkeypatch.setenv("MR_SUSPENSION_ENV_THREADS", value)
    with pytest.raises(ValueError, match="MR_SUSPENSION_ENV_THREADS must be an integer >= 1"):
        _threads._default_threads()


def test_the_thread_count_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv("MR_SUSPENSION_ENV_THREADS", "3")
    assert _threads._default_threads() == 3


def test_the_runs_are_whole_blocks_one_per_thread(threads):
    env = MRQuarterCarVectorEnv(num_envs=N, **KW)
    threads(3)
    b = _core.BLOCK
    assert env.sim._thread_ranges() == [(0, b), (b, 2 * b), (2 * b, N)]
    threads(2)
    assert env.sim._thread_ranges() == [(0, b), (b, N)]
    threads(8)  # no more runs than blocks
    assert len(env.sim._thread_ranges()) == 3
    assert _threads.split(2 * b - 1, b) == [(0, 2 * b - 1)]  # below two blocks: one run


def test_an_interrupt_while_waiting_leaves_no_stale_result_behind():
    """Ctrl-C while the caller waits for a worker: the caller still waits for the worker to
    finish (it is writing its cars), then raises; the next call gets its own results."""

    def part(delay, a, b):
        time.sleep(delay if a > 0 else 0.0)
        return (delay, a, b)

    # interrupt_main does nothing where SIGINT is ignored, as it is for a background job of a
    # non-interactive shell (`make test &`): Python's own handler for the test's duration
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        timer = threading.Timer(0.1, _thread.interrupt_main)
        timer.start()
        t0 = time.perf_counter()
        with pytest.raises(KeyboardInterrupt):
            _threads.run_split(part, (0.5,), [(0, 1), (1, 2)])
    finally:
        signal.signal(signal.SIGINT, previous)
    assert time.perf_counter() - t0 >= 0.45  # it waited for the worker
    assert _threads.run_split(part, (0.0,), [(0, 1), (1, 2)]) == [(0.0, 0, 1), (0.0, 1, 2)]


def test_a_step_the_worker_cannot_make_is_raised_and_the_worker_goes_on(threads):
    """Arrays the compiled step does not take: the caller raises numba's typing error (its
    own or the worker's) instead of waiting for ever, and the worker steps the next good
    batch."""
    threads(2)
    env = MRQuarterCarVectorEnv(num_envs=N, **KW)
    env.reset(seed=11)
    sim = env.sim
    b = _core.BLOCK
    good = sim._split_arrays()
    bad = (*good[:2], "not an array", *good[3:])
    with pytest.raises(numba.core.errors.TypingError):
        _threads.run_steps(bad, sim.n_steps, sim.ahead, [(0, b), (b, N)])
    worker = _threads._workers[0]
    assert worker.finished == worker.started
    sim._command[:] = 500.0
    assert _threads.run_steps(good, sim.n_steps, sim.ahead, [(0, b), (b, N)]) == 0
    threads(1)
    alone = MRQuarterCarVectorEnv(num_envs=N, **KW)
    alone.reset(seed=11)
    expected = alone.step(np.full((N, 1), 500.0))[0]
    assert np.array_equal(sim.obs, expected)

"""Threads are opt-in: one by default; with more, a large vector env is stepped in runs of
whole blocks of cars, one per thread, and the result must be the single-threaded one bit for
bit, in every autoreset mode, after partial resets, with observation noise and a road
preview, also from two Python threads at once and in a forked child."""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import threading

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


def _trajectory(n_threads, mode="NextStep", n_steps=150, dtype=np.float64, **kwargs):
    """obs, rewards, truncations and info of a vector env under fixed commands, with car 5
    restarted at step 20 (so episodes end at different steps)."""
    mr_suspension_env.set_num_threads(n_threads)
    env = MRQuarterCarVectorEnv(num_envs=N, autoreset_mode=mode, **KW, **kwargs)
    obs, _ = env.reset(seed=11)
    rng = np.random.default_rng(3)
    actions = rng.uniform(-200.0, 3200.0, size=(n_steps, N, 1)).astype(dtype)
    out = [obs.copy()]
    for t, a in enumerate(actions):
        if t == 20:
            mask = np.zeros(N, dtype=bool)
            mask[5] = True
            obs, _ = env.reset(options={"reset_mask": mask})
            out.append(obs.copy())
        obs, rew, term, trunc, info = env.step(a)
        out += [obs.copy(), rew.copy(), term.copy(), trunc.copy()]
        out += [np.array(info[k]) for k in INFO_KEYS]
    return out


def _assert_same(expected, got):
    assert len(expected) == len(got)
    for a, b in zip(expected, got, strict=True):
        assert np.array_equal(a, b)


def test_one_thread_is_the_default():
    code = "import mr_suspension_env as m; print(m.get_num_threads())"
    env = {k: v for k, v in os.environ.items() if k != "MR_SUSPENSION_ENV_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1"


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_threaded_steps_are_the_single_threaded_ones_bit_for_bit(threads, mode):
    one = _trajectory(1, mode)
    _assert_same(one, _trajectory(2, mode))
    _assert_same(one, _trajectory(3, mode))  # uneven runs: 3 blocks on 3 threads


def test_float32_actions_give_the_same_steps(threads):
    """A split step copies the command into the simulator's own float64 array (exact for
    float32)."""
    _assert_same(
        _trajectory(1, n_steps=40, dtype=np.float32), _trajectory(2, n_steps=40, dtype=np.float32)
    )


def test_threaded_preview_matches_single_threaded(threads):
    kw = dict(n_steps=70, preview_points=3, preview_distance=1.0)
    _assert_same(_trajectory(1, **kw), _trajectory(2, **kw))


def test_two_python_threads_stepping_two_envs_get_their_own_results(threads):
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
        _assert_same(expected, res)


def _child(queue):
    env = MRQuarterCarVectorEnv(num_envs=N, **KW)
    env.reset(seed=1)
    obs = env.step(np.full((N, 1), 500.0))[0]
    queue.put(float(np.abs(obs).sum()))


def test_a_forked_child_steps_on_threads_of_its_own(threads):
    """Threads do not survive a fork: a child of a process that stepped on a pool starts
    its own instead of handing its steps to its parent's (absent) workers."""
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


def test_imports_and_steps_threaded_without_register_at_fork():
    """Where ``os.register_at_fork`` does not exist (not every platform has it). ``os.fork``
    goes too, as on such a platform: the standard library's ``random`` registers a fork hook
    wherever ``os.fork`` exists."""
    code = (
        "import os; del os.register_at_fork, os.fork\n"
        "import numpy as np, mr_suspension_env\n"
        "from mr_suspension_env.env import MRQuarterCarVectorEnv\n"
        "mr_suspension_env.set_num_threads(2)\n"
        f"env = MRQuarterCarVectorEnv(num_envs={N})\n"
        "env.reset(seed=1)\n"
        f"obs = env.step(np.full(({N}, 1), 500.0))[0]\n"
        "print(bool(np.isfinite(obs).all()))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"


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
    threads(1)
    assert env.sim._thread_ranges() == [(0, N)]

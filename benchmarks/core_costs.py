"""Where the vector env's time goes: the cost of each piece of ``_core.step``, measured alone.

    python -m benchmarks.core_costs
    PYTHONPATH=<older checkout> python -m benchmarks.core_costs   # the same on older code

At N = 1024 cars with random commands (uniform over the action space, as ``make bench``):
ns per normal of a road stream, ns per car for a control period of the substep first pass
(zero command: no event), the share of car-substeps with an event, the cost of one event
substep (the recorded definite event substeps replayed, each with the end state that the
first pass hands on), a split step's hand-off to a worker thread and back (with nothing to
do; and, for comparison, a Python call handed to a worker, for which the caller sleeps and
is woken by the operating system), and one Bouc-Wen damper integration over a 1 ms sample.
CPU time of this thread (``time.thread_time``), the best of several repetitions, so that
other jobs on the machine disturb it little; the hand-offs are wall time.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numba
import numpy as np

import mr_suspension_env  # noqa: F401  (registers MRQuarterCar-v0)
from mr_suspension_env import _core, _threads
from mr_suspension_env.dampers import BoucWen

N = 1024
B = _core.BLOCK


def _best(fn, reps=5, clock=time.thread_time) -> float:
    times = []
    for _ in range(reps):
        t = clock()
        fn()
        times.append(clock() - t)
    return min(times)


@numba.njit
def _record_events(c, buf, ring, step_index, n_sub, out, n_out, counts):  # pragma: no cover
    """One period of every car, one substep at a time through ``_core._period``; counts the
    substeps' event codes and records the start of each definite event substep."""
    src, dst = np.empty((6, B)), np.empty((6, B))
    wfy, wcmd, wev = np.empty(B), np.empty(B), np.empty(B)
    wy, tmp = np.empty((2, B)), np.empty(12)
    r, n = ring.shape[0], buf.shape[1]
    for b0 in range(0, n, B):
        m = min(B, n - b0)
        for k in range(m):
            for j in range(6):
                src[j, k] = buf[j, b0 + k]
            wfy[k] = buf[_core.CAR.yield_force, b0 + k]
            wcmd[k] = buf[_core.CAR.command, b0 + k]
        for s in range(n_sub):
            for k in range(m):
                g = step_index[b0 + k] * n_sub + s
                wy[0, k] = ring[g % r, b0 + k]
                wy[1, k] = ring[(g + 1) % r, b0 + k]
            x0 = src.copy()
            _core._period(c, 1, m, src, dst, wfy, wcmd, wev, wy, tmp)
            for k in range(m):
                counts[int(wev[k])] += 1
                if wev[k] == 2.0 and n_out < out.shape[0]:
                    for j in range(6):
                        out[n_out, j] = x0[j, k]
                    out[n_out, 6] = wfy[k]
                    out[n_out, 7], out[n_out, 8] = wy[0, k], wy[1, k]
                    n_out += 1
    return n_out


@numba.njit
def _end_states(c, cases, out):  # pragma: no cover - compiled
    """The substep's end state in its start mode, as the first pass hands it on."""
    for q in range(cases.shape[0]):
        x, fy, y0, y1 = cases[q, :6], cases[q, 6], cases[q, 7], cases[q, 8]
        mode = _core._mode_at(c, x, y0, fy)[0]
        _core._chunk(c, 0, mode, fy, x, y0, y1, out[q])
        if mode == _core._STICK:
            _core._equalise(c, out[q])


@numba.njit
def _replay_events(c, cases, ends):  # pragma: no cover - compiled
    x, tmp, acc = np.empty(6), np.empty(12), 0.0
    for q in range(cases.shape[0]):
        for j in range(6):
            x[j] = cases[q, j]
        _core._event_substep(c, cases[q, 6], cases[q, 7], cases[q, 8], x, tmp, ends[q])
        acc += x[0]
    return acc


@numba.njit(nogil=True)
def _nothing(a, b):  # pragma: no cover - compiled
    return 0


@numba.njit
def _bouc_wen_run(x, v, p, nb):  # pragma: no cover - compiled
    y, z, u, acc = x[0], 0.0, 0.0, 0.0
    for k in range(x.size - 1):
        y, z, u, _, fm = _core.bouc_wen_step(y, z, u, x[k], x[k + 1], 1e-3, v[k], p, nb)
        acc += fm
    return acc


def main() -> dict:
    env = gym.make_vec(
        "MRQuarterCar-v0", num_envs=N, vectorization_mode="vector_entry_point", episode_seconds=60
    )
    env.reset(seed=0)
    sim = env.sim
    c, n_sub = sim.coef, sim.config.n_sub
    fmax = float(env.single_action_space.high[0])
    rng = np.random.default_rng(0)
    out = {}

    streams = np.zeros((_core.STREAM.size, 1), dtype=np.uint64)
    z = np.empty(1_000_000)
    _core.normals(streams, 0, 0, z[:10])
    out["ns per normal"] = _best(lambda: _core.normals(streams, 0, 0, z)) / z.size * 1e9

    road = np.cumsum(rng.normal(0.0, 1e-4, (n_sub * 300 + 1, N)), axis=0)
    buf = sim.buf.copy()
    buf[_core.CAR.command] = 0.0
    start = np.zeros(N, dtype=np.int64)

    def zero_periods():
        for k in range(300):
            start[:] = k * n_sub
            _core.advance_given_road(c, buf, road, start)

    zero_periods()
    out["ns per car and period, first pass (zero command)"] = _best(zero_periods) / 300 / N * 1e9

    cases, n_cases, counts = np.empty((20_000, 9)), 0, np.zeros(3)
    for _ in range(400):
        if n_cases >= len(cases):
            break
        sim.step(rng.uniform(0.0, fmax, N).astype(np.float32))
        work = sim.buf.copy()
        work[_core.CAR.command] = rng.uniform(0.0, fmax, N)
        n_cases = _record_events(c, work, sim.ring, sim.step_index, n_sub, cases, n_cases, counts)
    cases = cases[:n_cases]
    out["events per car and period (random commands)"] = n_sub * counts[1:].sum() / counts.sum()
    out["  of them definite"] = n_sub * counts[2] / counts.sum()
    ends = np.empty((len(cases), 6))
    _end_states(c, cases, ends)
    _replay_events(c, cases[:10], ends)
    out["us per event substep"] = _best(lambda: _replay_events(c, cases, ends)) / len(cases) * 1e6

    # A split step of two blocks of cars that all hold still: the hand-off to a worker and
    # back, with next to nothing to do. Steps follow each other as in a stepping loop (the
    # worker spins between them), against Python calls (the worker sleeps on its inbox).
    idle = gym.make_vec("MRQuarterCar-v0", num_envs=2 * B, vectorization_mode="vector_entry_point")
    idle.reset(seed=0)
    isim = idle.sim
    isim.flags[0] = False
    arrays = isim._split_arrays()
    halves = [(0, B), (B, 2 * B)]

    def step_hand_offs():
        for _ in range(200):
            _threads.run_steps(arrays, isim.n_steps, isim.ahead, halves)

    def python_hand_offs():
        for _ in range(200):
            _threads.run_split(_nothing, (), [(0, 1), (1, 2)])

    step_hand_offs()
    python_hand_offs()
    out["us per split step with nothing to do (worker spinning)"] = (
        _best(step_hand_offs, clock=time.perf_counter) / 200 * 1e6
    )
    out["us per Python call handed to a worker and back"] = (
        _best(python_hand_offs, clock=time.perf_counter) / 200 * 1e6
    )

    bw = BoucWen()
    t = np.arange(20_000) * 1e-3
    x = 0.01 * np.sin(2 * np.pi * 1.5 * t) + 0.003 * np.sin(2 * np.pi * 11 * t)
    volts = rng.uniform(0.0, 2.25, x.size)
    p, nb = bw.as_array(), bw.substeps(1e-3)
    _bouc_wen_run(x[:10], volts, p, nb)
    out["us per Bouc-Wen damper integration (1 ms)"] = (
        _best(lambda: _bouc_wen_run(x, volts, p, nb)) / x.size * 1e6
    )

    print(f"# Costs of the core's pieces, N = {N} (CPU time, best of 5)\n")
    print("| piece | cost |\n|---|---:|")
    for key, value in out.items():
        print(f"| {key} | {value:.3g} |")
    return out


if __name__ == "__main__":
    main()

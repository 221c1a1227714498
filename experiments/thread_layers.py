"""Two threads at N = 1024 cars, three ways: one thread (the default), the package's opt-in
thread pool (``set_num_threads(2)``), and numba's own threading layer (a ``parallel=True``
``prange`` over the same runs of blocks, calling the same compiled ``step_cars``).

    python -m experiments.thread_layers [--n 1024] [--rounds 2]
    python -m experiments.thread_layers --handoff


Prints the median microseconds per ``env.step`` of each, alternating them ``--rounds``
times in fresh processes (each way in its own process, so numba's layer is started only
where it is measured), and checks that the ``prange`` variant steps bit for bit as one
thread. The ``prange`` variant is not the package's: numba's default layer on Linux is GNU
OpenMP, whose workers spin between parallel regions and which cannot be used again in a
forked child, and its ``workqueue`` layer refuses concurrent calls from two Python threads.

``--handoff`` measures what a split step pays to hand half of its work to the pool: the
median time of one compiled GIL-free loop of about 170 us (the length of half a 1024-car
step) on this thread, two of them one after the other, and two at once (one handed to a
pooled worker, as ``run_steps`` does), in three rounds. "At once" minus "one" is the hand-off.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

import numpy as np

MODES = ("one", "pool", "prange")


def _prange_steps():
    import numba

    from mr_suspension_env import _core

    @numba.njit(parallel=True, nogil=True)
    def step_runs(c, n_steps, ahead, actions, buf, step_index, rng, ring, replay, flags, envk,
                  obs, info, bounds):  # fmt: skip
        ended = np.zeros(bounds.shape[0] - 1, dtype=np.int64)
        for t in numba.prange(bounds.shape[0] - 1):
            a, b = bounds[t], bounds[t + 1]
            ended[t] = _core.step_cars(c, n_steps, ahead, actions, buf, step_index, rng, ring,
                                       replay, flags, envk, obs, info, a, b)  # fmt: skip
        return ended.sum()

    def run_steps(arrays, n_steps, ahead, ranges):
        c, actions, *rest = arrays
        bounds = np.array([a for a, _ in ranges] + [ranges[-1][1]], dtype=np.int64)
        return step_runs(c, n_steps, ahead, actions, *rest, bounds)

    return run_steps


def _env(mode: str, n: int):
    import gymnasium as gym

    import mr_suspension_env
    from mr_suspension_env import _threads

    if mode == "prange":
        import numba

        _threads.run_steps = _prange_steps()
        numba.set_num_threads(2)
    mr_suspension_env.set_num_threads(1 if mode == "one" else 2)
    return gym.make_vec("MRQuarterCar-v0", num_envs=n, vectorization_mode="vector_entry_point")


def measure(mode: str, n: int) -> float:
    env = _env(mode, n)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(0, 2000, (300, n)).astype(np.float32)
    for a in actions[:50]:
        env.step(a)
    times = []
    for _ in range(7):
        t = time.perf_counter()
        for a in actions:
            env.step(a)
        times.append((time.perf_counter() - t) / len(actions))
    return 1e6 * statistics.median(times)


def same_steps(mode: str, n: int = 300) -> bool:
    env = _env(mode, n)
    obs, _ = env.reset(seed=3)
    out = [obs.copy()]
    rng = np.random.default_rng(1)
    for _ in range(100):
        o, r, *_ = env.step(rng.uniform(0, 3000, n).astype(np.float32))
        out += [o.copy(), r.copy()]
    return np.concatenate([x.ravel() for x in out]).tobytes()


def _handoff_times(n_iter: int, reps: int = 300) -> dict[str, float]:
    """Median us of one loop, two in sequence and two at once (this thread and a worker)."""
    from concurrent.futures import ThreadPoolExecutor

    import numba

    @numba.njit(nogil=True)
    def work(x, n):
        s = 0.0
        for i in range(n):
            s = s * 0.999999 + np.sin(x + i)
        return s

    work(1.0, 10)
    pool = ThreadPoolExecutor(1)
    out = {"one": [], "two in sequence": [], "two at once": []}
    for _ in range(reps):
        t = time.perf_counter()
        work(1.0, n_iter)
        out["one"].append(time.perf_counter() - t)
        t = time.perf_counter()
        work(1.0, n_iter)
        work(2.0, n_iter)
        out["two in sequence"].append(time.perf_counter() - t)
        t = time.perf_counter()
        f = pool.submit(work, 2.0, n_iter)
        work(1.0, n_iter)
        f.result()
        out["two at once"].append(time.perf_counter() - t)
    pool.shutdown()
    return {k: 1e6 * statistics.median(v) for k, v in out.items()}


def handoff(n_iter: int = 9000, rounds: int = 3) -> None:
    """Print :func:`_handoff_times` ``rounds`` times, with the hand-off's cost."""
    for r in range(rounds):
        t = _handoff_times(n_iter)
        print(
            f"round {r + 1}: "
            + ", ".join(f"{k} {v:.0f} us" for k, v in t.items())
            + f"; hand-off {t['two at once'] - t['one']:.0f} us"
        )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--handoff", action="store_true", help="the cost of a hand-off to the pool")
    ap.add_argument("--worker", choices=(*MODES, "check"), help=argparse.SUPPRESS)
    ap.add_argument("--mode", choices=MODES, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker == "check":
        sys.stdout.buffer.write(same_steps(args.mode))
        return
    if args.worker:
        print(f"{measure(args.worker, args.n):.1f}")
        return
    if args.handoff:
        handoff()
        return
    me = [sys.executable, "-m", "experiments.thread_layers", "--n", str(args.n)]
    out = {m: [] for m in MODES}
    for _ in range(args.rounds):
        for m in MODES:
            run = subprocess.run([*me, "--worker", m], capture_output=True, text=True, check=True)
            out[m].append(float(run.stdout))
    for m, us in out.items():
        print(f"{m}: {', '.join(f'{u:.0f}' for u in us)} us per step at N = {args.n}")
    ref, par = (
        subprocess.run(
            [*me, "--worker", "check", "--mode", m], capture_output=True, check=True
        ).stdout
        for m in ("one", "prange")
    )
    print(f"prange steps bit for bit as one thread: {ref == par}")


if __name__ == "__main__":
    main()

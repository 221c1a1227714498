"""What the hand-off of a split step to a worker thread costs, and what two threads buy.

    python -m benchmarks.handoff [--reps 7]

1. ``env.step`` of the vector env (N = 1024 with 10 s episodes, N = 4096 with 2 s episodes,
   random actions, autoresets), with the split step handed to the worker in two ways,
   alternately in one process (medians of ``--reps`` runs of whole episodes): the worker
   spinning in compiled code between steps (``_threads.run_steps``, what the env does) and
   the worker sleeping on a queue, woken for each step as a Python call
   (``_threads.run_split`` of ``_core.step_cars``, the hand-off of earlier revisions).
2. The compiled step of one half of the 1024-car batch on this thread alone, against both
   halves on two threads: how much two threads running together slow each other.

Wall time; other jobs on the machine disturb it, so compare only numbers of one run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym

import mr_suspension_env  # noqa: F401  (registers MRQuarterCar-v0)
from mr_suspension_env import _core, _threads
from mr_suspension_env.simulator import Simulator


def _queue_split(self, command):
    """``Simulator._step_split`` with the earlier hand-off (a Python call through a queue)."""
    status = _core.check_step(self.n_steps, command, self.step_index, self.flags[0])
    if status != 0:
        return status
    args = (self.coef, self.n_steps, self.ahead, command, *self._arrays())
    return sum(_threads.run_split(_core.step_cars, args, self._thread_ranges()))


def _per_step(fn, steps: int) -> float:
    t = time.perf_counter()
    for k in range(steps):
        fn(k)
    return (time.perf_counter() - t) / steps * 1e6


def hand_offs(reps: int) -> dict:
    out = {}
    native = Simulator._step_split
    try:
        for n, seconds, steps in [(1024, 10.0, 2001), (4096, 2.0, 401)]:
            env = gym.make_vec(
                "MRQuarterCar-v0",
                num_envs=n,
                vectorization_mode="vector_entry_point",
                episode_seconds=seconds,
            )
            env.action_space.seed(0)
            pool = [env.action_space.sample() for _ in range(64)]
            times = {"spinning worker": [], "queue": []}
            for _ in range(reps):
                for name, split in [("queue", _queue_split), ("spinning worker", native)]:
                    Simulator._step_split = split
                    env.reset(seed=0)
                    step = env.step
                    times[name].append(_per_step(lambda k, s=step, p=pool: s(p[k % 64]), steps))
            out[n] = {k: statistics.median(v) for k, v in times.items()}
    finally:
        Simulator._step_split = native
    return out


def halves(reps: int) -> dict:
    n = 1024
    env = gym.make_vec("MRQuarterCar-v0", num_envs=n, vectorization_mode="vector_entry_point")
    env.action_space.seed(0)
    pool = [env.action_space.sample().reshape(n).astype("float64") for _ in range(64)]
    sim = env.sim
    h = n // 2

    def one_half(k):
        sim._command[:] = pool[k % 64]
        _core.step_cars(sim.coef, sim.n_steps, sim.ahead, sim._command, *sim._arrays(), 0, h)

    def both(k):
        sim._command[:] = pool[k % 64]
        _threads.run_steps(sim._split_arrays(), sim.n_steps, sim.ahead, [(0, h), (h, n)])

    times = {"one half, one thread": [], "both halves, two threads": []}
    for _ in range(reps):
        for name, fn in [("one half, one thread", one_half), ("both halves, two threads", both)]:
            env.reset(seed=0)
            times[name].append(_per_step(fn, 300))
    return {k: statistics.median(v) for k, v in times.items()}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--reps", type=int, default=7, help="repetitions (default 7)")
    args = ap.parse_args(argv)
    if args.reps < 1:
        ap.error(f"--reps must be >= 1, got {args.reps}")
    if mr_suspension_env.get_num_threads() < 2:
        ap.error("needs two threads (set_num_threads / MR_SUSPENSION_ENV_THREADS)")
    res = {"env.step": hand_offs(args.reps), "halves": halves(args.reps)}
    print(f"# Split-step hand-off, us per env.step (medians of {args.reps})\n")
    print("| N | worker spinning (now) | worker woken through a queue | saved |")
    print("|---:|---:|---:|---:|")
    for n, t in res["env.step"].items():
        spin, queue = t["spinning worker"], t["queue"]
        print(f"| {n} | {spin:.1f} | {queue:.1f} | {queue - spin:.1f} |")
    print("\n# The compiled step of a 1024-car batch, us\n")
    print("| one half on one thread | both halves on two threads |\n|---:|---:|")
    a, b = res["halves"].values()
    print(f"| {a:.1f} | {b:.1f} |")
    return res


if __name__ == "__main__":
    main()

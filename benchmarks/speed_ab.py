"""Steps/s of ``MRQuarterCar-v0`` as a ratio to CartPole's, for before/after comparisons.

Self-contained (Gymnasium and the env only), so it also runs against an older checkout of
the package: ``git worktree add /tmp/old <commit>`` then
``PYTHONPATH=/tmp/old python benchmarks/speed_ab.py`` for "before" and
``python benchmarks/speed_ab.py`` for "after", back to back. Each ratio is measured in one
process, both envs timed alternately (medians of ``--reps``), actions from
``action_space.sample()``, whole episodes with autoresets.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym

import mr_suspension_env  # noqa: F401  (registers MRQuarterCar-v0)

OURS, CARTPOLE = "MRQuarterCar-v0", "CartPole-v1"


def _scalar(env_id: str, n_steps: int):
    env = gym.make(env_id)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    env.reset(seed=0)

    def run() -> float:
        env.reset()
        t = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return n_steps / (time.perf_counter() - t)

    run()  # warm-up
    return run


def _vector(env_id: str, n: int, n_steps: int, **kwargs):
    env = gym.make_vec(env_id, num_envs=n, **kwargs)
    env.action_space.seed(0)
    pool = [env.action_space.sample() for _ in range(64)]
    env.reset(seed=0)
    for a in pool:
        env.step(a)

    def run() -> float:
        env.reset(seed=0)
        t = time.perf_counter()
        for k in range(n_steps):
            env.step(pool[k % 64])
        return n * n_steps / (time.perf_counter() - t)

    return run


def ratio(ours, ref, reps: int) -> float:
    a, b = [], []
    for _ in range(reps):
        a.append(ours())
        b.append(ref())
    return statistics.median(a) / statistics.median(b)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--reps", type=int, default=5, help="repetitions per env (default 5)")
    args = ap.parse_args(argv)
    print(f"{mr_suspension_env.__file__}")
    r = ratio(_scalar(OURS, 20_000), _scalar(CARTPOLE, 20_000), args.reps)
    print(f"gym.make, scalar: {r:.2f}x CartPole-v1")
    cases = [(1024, 10.0, 2001), (4096, 2.0, 401)]
    for n, seconds, steps in cases:
        ours = _vector(OURS, n, steps, episode_seconds=seconds)
        ref = _vector(CARTPOLE, n, steps, vectorization_mode="vector_entry_point")
        r = ratio(ours, ref, args.reps)
        print(f"gym.make_vec, N = {n}, {seconds:g} s episodes: {r:.2f}x CartPole's vector env")


if __name__ == "__main__":
    main()

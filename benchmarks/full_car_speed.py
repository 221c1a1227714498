"""Speed of ``MRFullCar-v0`` next to CartPole's, side by side in one process.

Run ``python -m benchmarks.full_car_speed`` (part of ``make bench``); ``--quick`` for a short
run. As :mod:`benchmarks.env_speed` (whose helpers it uses): repetitions alternate our env
and the reference so both see the same load, and the table gives medians.

1. Scalar env: steps/s of ``gym.make("MRFullCar-v0")`` and ``gym.make("CartPole-v1")``, with
   actions from ``action_space.sample()`` (yield forces uniform in ``[0, Fy_max]``: most
   dampers stuck most of the time) and with a sky-hook-sized command (uniform in 0-1000 N,
   where the dampers switch most: the event-heavy case).
2. Vector env: car-steps/s of ``gym.make_vec("MRFullCar-v0", 1024)`` and CartPole's
   ``vector_entry_point`` env with 1024 cars, one thread, the same two action sets.

Prints the targets (scalar >= 0.5x CartPole; 1024 cars >= 0.1x CartPole's vector env) with
whether each was met, and writes ``results/bench/full_car_speed.json``.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import mr_suspension_env  # noqa: F401 - registers the envs
from benchmarks.env_speed import CARTPOLE, OUT_DIR, alternate, machine, summary

FULL = "MRFullCar-v0"


def _scalar(env_id, n_steps, actions_of):
    env = gym.make(env_id)
    env.action_space.seed(0)
    actions = actions_of(env, n_steps)
    env.reset(seed=0)
    for a in actions[:100]:
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()

    def run():
        env.reset()
        t = time.perf_counter()
        for a in actions:
            _, _, te, tr, _ = env.step(a)
            if te or tr:
                env.reset()
        return n_steps / (time.perf_counter() - t)

    return run


def _vector(env_id, n, n_steps, actions_of):
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    env.action_space.seed(0)
    pool = actions_of(env, 16)
    env.reset(seed=0)
    for a in pool:
        env.step(a)

    def run():
        env.reset(seed=0)
        t = time.perf_counter()
        for k in range(n_steps):
            env.step(pool[k % 16])
        return n * n_steps / (time.perf_counter() - t)

    return run


def _sampled(env, n):
    return [env.action_space.sample() for _ in range(n)]


def _moderate(env, n):
    """Uniform 0-1000 N (CartPole: its sampled actions)."""
    if env.spec.id == CARTPOLE:
        return _sampled(env, n)
    rng = np.random.default_rng(0)
    shape = env.action_space.shape
    return [rng.uniform(0, 1000, shape).astype(np.float32) for _ in range(n)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repetitions")
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 7
    n_scalar = 1000 if args.quick else 4000
    n_vec = 20 if args.quick else 100
    rows = {}
    for label, actions_of in (("sampled actions", _sampled), ("0-1000 N", _moderate)):
        runs = {
            FULL: _scalar(FULL, n_scalar, actions_of),
            CARTPOLE: _scalar(CARTPOLE, n_scalar, actions_of),
        }
        rows[f"scalar, {label}"] = summary(alternate(runs, reps), FULL, CARTPOLE)
        runs = {
            FULL: _vector(FULL, 1024, n_vec, actions_of),
            CARTPOLE: _vector(CARTPOLE, 1024, n_vec, actions_of),
        }
        rows[f"1024 cars, {label}"] = summary(alternate(runs, reps), FULL, CARTPOLE)
    print(f"| benchmark | {FULL} steps/s | {CARTPOLE} steps/s | ratio |")
    print("|---|---|---|---|")
    for name, r in rows.items():
        ours, ref = r["ours_steps_per_s"], r["ref_steps_per_s"]
        print(f"| {name} | {ours:,.0f} | {ref:,.0f} | {r['ratio']:.3f} |")
    targets = [
        (
            "scalar >= 0.5x CartPole-v1 (sampled actions)",
            rows["scalar, sampled actions"]["ratio"],
            0.5,
        ),
        (
            "1024 cars >= 0.1x CartPole's vector env (sampled)",
            rows["1024 cars, sampled actions"]["ratio"],
            0.1,
        ),
    ]
    for text, ratio, goal in targets:
        print(f"{text}: {ratio:.3f}x {'met' if ratio >= goal else 'NOT met'}")
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    (OUT_DIR / "full_car_speed.json").write_text(
        json.dumps({"machine": machine(), "rows": rows}, indent=1, default=float)
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

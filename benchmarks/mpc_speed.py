"""Decision time of :class:`agents.controllers.mpc.MPC`: one car, and a batch of 20 cars.

    python -m benchmarks.mpc_speed [n_steps]   # default 10000 decisions, ~3 min; one core

The observations are those of a validation-road episode (seed ``VALIDATION_SEED``, clipped LQR
driving, with the shipped preview's road ahead), so the active sets and sign changes are the
ones a real decision meets. Per setting it prints the median, 99th and 99.9th percentiles and
the maximum wall time of one ``predict`` for one car (the control period is 5 ms), the QP
solves per decision, the decisions whose SQP signs had not settled within the fixed budget
(``MPC.budget_hits``: the answer is then the last QP's force) and the box QPs handed to OSQP
(``MPC.fallbacks``), and for the batch of 20 the median time of one batched ``predict``
divided by 20. ``solver="osqp"`` rows time the same decisions
with OSQP (one solver per car, warm-started) in place of the dense active-set method.
"""

from __future__ import annotations

import os

# one core: BLAS threads would only add overhead to 40 x 40 solves, and time the machine
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import mr_suspension_env  # noqa: E402
from agents.controllers.baselines import ClippedLQR  # noqa: E402
from agents.controllers.mpc import MPC, SHIPPED_PREVIEW  # noqa: E402
from agents.seeds import VALIDATION_SEED  # noqa: E402

SETTINGS = {
    "causal, sqp, h=10 (MPC())": {},
    "preview, sqp, h=40 (MPC(preview=True))": {"preview": True},
    "causal, clipped": {"formulation": "clipped"},
    "preview, clipped, h=40": {"preview": True, "formulation": "clipped"},
    "causal, sqp, h=10, OSQP": {"solver": "osqp"},
    "preview, sqp, h=40, OSQP": {"preview": True, "solver": "osqp"},
}


def observations(n_cars: int, n_steps: int) -> np.ndarray:
    """(n_steps, n_cars, 9 + P) observations of clipped LQR on validation roads."""
    envs = gym.make_vec(mr_suspension_env.ENV_ID, num_envs=n_cars, **SHIPPED_PREVIEW)
    obs, _ = envs.reset(seed=VALIDATION_SEED)
    lqr, out = ClippedLQR(), []
    for _ in range(n_steps):
        out.append(obs.astype(np.float64))
        obs, *_ = envs.step(lqr.predict(obs)[0])
    envs.close()
    return np.stack(out)


def main(n_steps: int = 10_000, batch: int = 20) -> None:
    single = observations(1, n_steps)[:, 0]
    many = observations(batch, n_steps // 10)
    print(f"{n_steps} single-car decisions; {len(many)} batched decisions of {batch} cars\n")
    print(
        "| setting | one car: median (ms) | p99 (ms) | p99.9 (ms) | max (ms) "
        "| QP solves per decision | budget hits | OSQP fallbacks "
        f"| batch of {batch}: median per car (ms) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for label, kw in SETTINGS.items():
        mpc = MPC(**kw)
        width = 9 + (mpc.preview_points if mpc.preview else 0)
        for o in single[:20]:  # warm-up: caches, solver setup
            mpc.predict(o[:width])
        mpc.qp_solves = mpc.budget_hits = mpc.fallbacks = 0
        times = np.empty(n_steps)
        for i, o in enumerate(single):
            t = time.perf_counter()
            mpc.predict(o[:width])
            times[i] = time.perf_counter() - t
        solves, hits, fallbacks = mpc.qp_solves / n_steps, mpc.budget_hits, mpc.fallbacks
        per_batch = np.empty(len(many))
        for i, o in enumerate(many):
            t = time.perf_counter()
            mpc.predict(o[:, :width])
            per_batch[i] = time.perf_counter() - t
        ms = 1e3 * np.percentile(times, [50, 99, 99.9, 100])
        per_car = 1e3 * np.median(per_batch) / batch
        cells = [*(f"{t:.3f}" for t in ms), f"{solves:.2f}", hits, fallbacks, f"{per_car:.3f}"]
        print(f"| {label} | " + " | ".join(map(str, cells)) + " |", flush=True)


if __name__ == "__main__":
    import sys

    main(*(int(a) for a in sys.argv[1:2]))

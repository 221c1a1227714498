"""How fast the vector env could be if the MR damper never switched: a ceiling for speed work.

With the yield force commanded to 0 there is no damper event at all (no stick/slip
transition, so no event substep): every substep is the first pass alone, on SIMD lanes. The
env stepped that way, side by side with ``make bench``'s random actions and with CartPole's
vector env, bounds what any speed-up of the event handling can give: it cannot make the env
faster than its zero-command self.

    python -m benchmarks.speed_ceiling            # N = 1024 (10 s episodes), 4096 (2 s)
    python -m benchmarks.speed_ceiling --reps 9

The three runs alternate repetition by repetition in one process (the harness of
:mod:`benchmarks.env_speed`, whole episodes with autoresets, pre-sampled actions);
medians. Also timed on one thread, since the split over threads gains little on a loaded
machine.
"""

from __future__ import annotations

import argparse

from mr_suspension_env.simulator import EnvConfig

from .env_speed import CARTPOLE, _alternate, _summary, _vector_run

ENV = "MRQuarterCar-v0"
CASES = ((1024, 10.0), (4096, 2.0))


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=5, help="repetitions (default 5)")
    args = ap.parse_args(argv)
    if args.reps < 1:
        raise SystemExit(f"--reps must be >= 1, got {args.reps}")
    rows = []
    print("| N | episode (s) | random actions / CartPole | zero command / CartPole |"
          " random, 1 thread | zero, 1 thread |")  # fmt: skip
    print("|---:|---:|---:|---:|---:|---:|")
    for n, seconds in CASES:
        steps = EnvConfig(episode_seconds=seconds).n_steps + 1
        kw = {"episode_seconds": seconds}
        runs = {
            "random": _vector_run(ENV, n, steps, 0, **kw),
            "zero": _vector_run(ENV, n, steps, 0, zero_actions=True, **kw),
            "random1": _vector_run(ENV, n, steps, 0, threads=1, **kw),
            "zero1": _vector_run(ENV, n, steps, 0, threads=1, zero_actions=True, **kw),
            CARTPOLE: _vector_run(CARTPOLE, n, steps, 0, vectorization_mode="vector_entry_point"),
        }
        samples = _alternate(runs, args.reps)
        ratios = {k: _summary(samples, k, CARTPOLE)["ratio"] for k in runs if k != CARTPOLE}
        rows.append({"num_envs": n, "episode_seconds": seconds, **ratios})
        print(
            f"| {n} | {seconds:g} | {ratios['random']:.2f}× | {ratios['zero']:.2f}× | "
            f"{ratios['random1']:.2f}× | {ratios['zero1']:.2f}× |",
            flush=True,
        )
    return rows


if __name__ == "__main__":
    main()

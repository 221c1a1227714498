"""Speed of ``MRQuarterCar-v0`` with the Bouc-Wen damper next to the Bingham damper.

Run ``python -m benchmarks.bouc_wen_speed`` (``--quick`` for a short run). Both dampers are
measured in one process, alternating repetition by repetition so both see the same machine
load (the harness of :mod:`benchmarks.env_speed`); medians over repetitions. Scalar env
(``gym.make``, uniform random actions over the action space, resets at episode ends) and
vector env (``gym.make_vec``, N = 1024). The random commands switch the damper every period,
the expensive case for the Bouc-Wen damper (yield transitions, voltage steps).
"""

from __future__ import annotations

import argparse

import mr_suspension_env  # noqa: F401  (registers MRQuarterCar-v0)

from .env_speed import alternate, scalar_run, summary, vector_run

ENV = "MRQuarterCar-v0"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer and shorter repetitions")
    args = ap.parse_args(argv)
    reps, scalar_steps, vector_steps = (3, 2000, 40) if args.quick else (5, 10000, 200)
    res = {}
    runs = {d: scalar_run(ENV, scalar_steps, 0, damper=d) for d in ("bingham", "bouc_wen")}
    res["scalar"] = summary(alternate(runs, reps), "bouc_wen", "bingham")
    runs = {d: vector_run(ENV, 1024, vector_steps, 0, damper=d) for d in ("bingham", "bouc_wen")}
    res["vector_1024"] = summary(alternate(runs, reps), "bouc_wen", "bingham")
    print("| env | Bingham steps/s | Bouc-Wen steps/s | Bouc-Wen / Bingham |")
    print("|---|---:|---:|---:|")
    for name, r in res.items():
        print(
            f"| {name} | {r['ref_steps_per_s']:,.0f} | {r['ours_steps_per_s']:,.0f} | "
            f"{r['ratio']:.3f} |"
        )
    return res


if __name__ == "__main__":
    main()

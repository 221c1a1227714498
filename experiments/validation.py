"""Validation-road measurements behind the training choices in the README.

    python -m experiments.validation lqr-sweep          # the BC teacher's weights (~1 min)
    python -m experiments.validation checkpoints DIR    # a run's checkpoints, e.g. the SAC budget

Both score on the validation roads (``--seed``, default ``agents.training.tuning.VALIDATION_SEED``;
``--n-roads``, default 40), never on the evaluation seeds, with the env's default reward.
"""

from __future__ import annotations

import argparse
import functools
import itertools
from collections.abc import Callable
from pathlib import Path

from agents.controllers.baselines import ClippedLQR, Skyhook
from agents.evaluation.episodes import evaluate
from agents.evaluation.tables import CORE_METRICS as KEYS
from benchmarks.generalist import checkpoint_policies

from . import common


def lqr_sweep(score: Callable[..., dict]) -> None:
    """Clipped-LQR weights (q_body, q_travel, r) against sky-hook: the teacher is the weight set
    within 0.1 % of the best return that Pareto-dominates sky-hook with the largest smallest
    margin."""
    sky = score(Skyhook())
    rows = []
    for qb, qs, r in itertools.product([1.0, 1.5], [1.5, 2.0, 2.5, 3.0], [1.0, 2.0, 3.0, 5.0]):
        res = score(ClippedLQR(qb, 1.0, qs, r))
        margins = [-pct for pct in common.pct_vs(res, sky, KEYS)]
        rows.append(((qb, qs, r), res["mean_return"], margins))
        better = ", ".join(f"{k} {m:+.2f} %" for k, m in zip(KEYS, margins, strict=True))
        print(f"q_body {qb} q_travel {qs} r {r}: return {res['mean_return']:.1f}; "
              f"better than sky-hook by: {better}")  # fmt: skip
    best = max(ret for _, ret, _ in rows)
    near = [r for r in rows if r[1] >= best * 1.001 and min(r[2]) > 0]  # returns are negative
    choice = max(near, key=lambda r: min(r[2]))
    print(f"sky-hook return {sky['mean_return']:.1f}; chosen teacher {choice[0]}")


def checkpoints(run_dir: Path, score: Callable[..., dict]) -> None:
    """Score every checkpoint of a run on the validation roads."""
    for steps, policy in checkpoint_policies(run_dir):
        res = score(policy)
        print(f"{steps} steps: return {res['mean_return']:.1f}, "
              + ", ".join(f"{k} {res[k]:.5g}" for k in KEYS))  # fmt: skip
    for name, p in (("skyhook", Skyhook()), ("clipped_lqr", ClippedLQR())):
        print(f"{name}: return {score(p)['mean_return']:.1f}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    lq = sub.add_parser("lqr-sweep")
    ck = sub.add_parser("checkpoints")
    ck.add_argument("run_dir", type=Path)
    for parser in (lq, ck):
        common.add_road_flags(parser, n_roads=40)
    args = ap.parse_args(argv)
    common.check_roads(args)
    score = functools.partial(evaluate, n_roads=args.n_roads, seed=args.seed)
    if args.what == "lqr-sweep":
        lqr_sweep(score)
    else:
        checkpoints(args.run_dir, score)


if __name__ == "__main__":
    main()

"""Validation-road measurements behind the training choices in the README.

    python -m benchmarks.validation lqr-sweep          # the BC teacher's weights (~1 min)
    python -m benchmarks.validation checkpoints DIR    # a run's checkpoints, e.g. the SAC budget

Both score on the validation roads (``agents.tuning.VALIDATION_SEED`` …, 40 roads), never on
the evaluation seeds, with the env's default reward.
"""

from __future__ import annotations

import argparse
import itertools
import pickle
from pathlib import Path

import yaml

from agents.baselines import ClippedLQR, Skyhook
from agents.evaluate import evaluate
from agents.sb3 import LearnedPolicy, YieldForceMap
from agents.training import _algo_class
from agents.tuning import VALIDATION_SEED

KEYS = ("rms_body_acc", "rms_tire_load", "rms_susp_defl")


def _score(policy) -> dict:
    return evaluate(policy, n_roads=40, seed=VALIDATION_SEED)


def lqr_sweep() -> None:
    """Clipped-LQR weights (q_body, q_travel, r) against sky-hook: the teacher is the weight set
    within 0.1 % of the best return that Pareto-dominates sky-hook with the largest smallest
    margin."""
    sky = _score(Skyhook())
    rows = []
    for qb, qs, r in itertools.product([1.0, 1.5], [1.5, 2.0, 2.5, 3.0], [1.0, 2.0, 3.0, 5.0]):
        res = _score(ClippedLQR(qb, 1.0, qs, r))
        margins = [100 * (1 - res[k] / sky[k]) for k in KEYS]
        rows.append(((qb, qs, r), res["mean_return"], margins))
        better = ", ".join(f"{k} {m:+.2f} %" for k, m in zip(KEYS, margins, strict=True))
        print(f"q_body {qb} q_travel {qs} r {r}: return {res['mean_return']:.1f}; "
              f"better than sky-hook by: {better}")  # fmt: skip
    best = max(ret for _, ret, _ in rows)
    near = [r for r in rows if r[1] >= best * 1.001 and min(r[2]) > 0]  # returns are negative
    choice = max(near, key=lambda r: min(r[2]))
    print(f"sky-hook return {sky['mean_return']:.1f}; chosen teacher {choice[0]}")


def checkpoint_policies(run_dir: Path):
    """``(steps, policy)`` for every checkpoint of a run (model_*_steps.zip + its
    VecNormalize statistics), oldest first."""
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    algo = _algo_class(config["algo"])
    force_map = YieldForceMap(**config["force_map"])
    ckpts = sorted(
        (run_dir / "checkpoints").glob("model_*_steps.zip"),
        key=lambda p: int(p.stem.split("_")[-2]),
    )
    for ckpt in ckpts:
        steps = ckpt.stem.split("_")[-2]
        stats = run_dir / "checkpoints" / f"model_vecnormalize_{steps}_steps.pkl"
        with open(stats, "rb") as f:
            policy = LearnedPolicy.from_vec_normalize(
                algo.load(str(ckpt), device="cpu"),
                pickle.load(f),
                force_map,
                config.get("observation", "raw"),
            )
        yield int(steps), policy


def checkpoints(run_dir: Path) -> None:
    """Score every checkpoint of a run on the validation roads."""
    for steps, policy in checkpoint_policies(run_dir):
        res = _score(policy)
        print(f"{steps} steps: return {res['mean_return']:.1f}, "
              + ", ".join(f"{k} {res[k]:.5g}" for k in KEYS))  # fmt: skip
    for name, p in (("skyhook", Skyhook()), ("clipped_lqr", ClippedLQR())):
        print(f"{name}: return {_score(p)['mean_return']:.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    sub.add_parser("lqr-sweep")
    ck = sub.add_parser("checkpoints")
    ck.add_argument("run_dir", type=Path)
    args = ap.parse_args()
    if args.what == "lqr-sweep":
        lqr_sweep()
    else:
        checkpoints(args.run_dir)


if __name__ == "__main__":
    main()

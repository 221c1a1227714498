"""Would a shorter training budget do? The policy each seed run of ``train.py seeds`` would
have kept had it stopped after fewer steps, scored like the multi-seed table, without
training again.

    python -m experiments.shorter_budget results/seeds-ppo --seed 2100 --n-roads 100 \
        --budgets 1500000 1750000 2000000

A run's training is deterministic and its learning rate constant (``make run``'s recipe), so
a run stopped at budget B would have made the same evaluations up to B: its kept policy is
the one ``keep_best`` picks (:func:`agents.evaluation.verdict.selection_rank` with the run's
``best_by``) among the learning-curve rows up to B, and that evaluation's checkpoint (model
and VecNormalize statistics, ``checkpoint_freq`` equal to the evaluation interval) is that
policy. Each budget's runs are rebuilt as run folders stopped there (config, the kept
checkpoint, the learning curve up to the budget) and scored by the multi-seed table's own
code (:func:`agents.training.seed_runs.seed_rows`) on the validation roads given (``--seed``,
``--n-roads``), as ``train.py seeds --validation`` scores the kept ones.
"""

from __future__ import annotations

import argparse
import csv
import shutil
import tempfile
from pathlib import Path

from agents.evaluation.verdict import selection_rank
from agents.training.config import SCHEDULES, load_run_config
from agents.training.curves import CURVE_COLUMNS, read_learning_curve
from agents.training.policy import one_torch_thread
from agents.training.seed_runs import format_seed_table, seed_rows, summary

from . import common


def curve_up_to(run_dir: Path, budget: int) -> list[dict]:
    """The learning-curve rows a run stopped at ``budget`` steps would have written (its
    last rollout ends at most one rollout past the budget). Refuses (``SystemExit``) a run
    whose learning rate or clip range follows a schedule over its budget: a shorter run would
    have trained otherwise."""
    config = load_run_config(run_dir)
    kwargs = config["algo_kwargs"]
    scheduled = [k for k in SCHEDULES if str(kwargs.get(k, "")).startswith("lin_")]
    if scheduled:
        raise SystemExit(f"{run_dir}: {', '.join(scheduled)} follow a schedule over the budget")
    rollout = config["n_envs"] * int(kwargs.get("n_steps", 1))  # one env step each (SAC)
    curve = read_learning_curve(run_dir / "learning_curve.csv")
    return [r for r in curve if r["timesteps"] < budget + rollout]


def kept_at(run_dir: Path, budget: int) -> dict:
    """The learning-curve row ``keep_best`` would have kept had the run stopped at
    ``budget`` steps (:func:`agents.evaluation.verdict.selection_rank` with the run's
    ``best_by``)."""
    best_by = load_run_config(run_dir)["best_by"]
    return max(curve_up_to(run_dir, budget), key=lambda r: selection_rank(r, best_by))


def stopped_run(run_dir: Path, budget: int, out: Path) -> tuple[Path, int]:
    """``run_dir`` as a run folder that stopped at ``budget``, written to ``out``: its
    config, the checkpoint :func:`kept_at` keeps as ``model.zip`` (and its VecNormalize
    statistics) and the learning curve up to the budget. Returns the folder and the kept
    step count."""
    steps = int(kept_at(run_dir, budget)["timesteps"])
    ckpt = run_dir / "checkpoints"
    model = ckpt / f"model_{steps}_steps.zip"
    norm = ckpt / f"model_vecnormalize_{steps}_steps.pkl"
    if not model.is_file():
        raise SystemExit(f"{model} is missing: the run kept no checkpoint at that evaluation")
    out.mkdir(parents=True)
    shutil.copy(run_dir / "config.yml", out / "config.yml")
    shutil.copy(model, out / "model.zip")
    if norm.is_file():
        shutil.copy(norm, out / "vecnormalize.pkl")
    with open(out / "learning_curve.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CURVE_COLUMNS)
        writer.writeheader()
        writer.writerows(curve_up_to(run_dir, budget))
    return out, steps


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("seeds_dir", type=Path, help="a train.py seeds folder (seed0/, seed1/, ...)")
    ap.add_argument("--budgets", type=int, nargs="+", required=True, help="steps")
    common.add_road_flags(ap, 100)
    args = ap.parse_args(argv)
    common.check_roads(args)
    if min(args.budgets) < 1:
        raise SystemExit(f"--budgets must be step counts >= 1, got {args.budgets}")
    one_torch_thread()
    runs = sorted(
        (d for d in args.seeds_dir.glob("seed*") if d.is_dir()), key=lambda d: int(d.name[4:])
    )
    if not runs:
        raise SystemExit(f"no seed runs (seed0/, seed1/, ...) in {args.seeds_dir}")
    roads = f"validation roads {args.seed}-{args.seed + args.n_roads - 1}"
    with tempfile.TemporaryDirectory() as tmp:
        for budget in args.budgets:
            stopped = {
                int(run.name[4:]): stopped_run(run, budget, Path(tmp) / str(budget) / run.name)
                for run in runs
            }
            rows, _ = seed_rows({s: d for s, (d, _) in stopped.items()}, args.n_roads,
                                args.seed, log=lambda _: None)  # fmt: skip
            kept = ", ".join(f"seed {s} at {steps}" for s, (_, steps) in stopped.items())
            stats = summary(rows)
            print(f"\n## {args.seeds_dir.name} stopped at {budget} steps, {roads}\n")
            print(f"kept: {kept}\n")
            print(format_seed_table(rows, stats))
            print(f"\nbudget {budget}: {stats['dominating']}/{stats['runs']} dominate "
                  f"sky-hook, {stats['beating_every_baseline']}/{stats['runs']} beat every "
                  "baseline", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()

"""Would a shorter training budget do? The policy each seed run of ``train.py seeds`` would
have kept had it stopped after fewer steps, scored like the multi-seed table, without
training again.

    python -m experiments.shorter_budget results/seeds-ppo --seed 2100 --n-roads 100 \
        --budgets 1500000 1750000 2000000

A run's training is deterministic and its learning rate constant (``make run``'s recipe), so
a run stopped at budget B would have made the same evaluations up to B: its kept policy is
the one ``keep_best`` picks (:func:`agents.multiseed.selection_rank` with the run's
``best_by``) among the learning-curve rows up to B, and that evaluation's checkpoint (model
and VecNormalize statistics, ``checkpoint_freq`` equal to the evaluation interval) is that
policy. Each is scored on the validation roads given (``--seed``, ``--n-roads``) against
sky-hook and every baseline, as ``train.py seeds --validation`` scores the kept ones.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from agents.callbacks import read_learning_curve
from agents.config import SCHEDULES, load_run_config
from agents.evaluate import CORE_METRICS, all_baselines, evaluate
from agents.multiseed import selection_rank
from agents.runs import load_policy
from agents.training import one_torch_thread

from . import common


def kept_at(run_dir: Path, budget: int) -> dict:
    """The learning-curve row ``keep_best`` would have kept had the run stopped at
    ``budget`` steps (its last rollout ends at most one rollout past it)."""
    config = load_run_config(run_dir)
    kwargs = config["algo_kwargs"]
    scheduled = [k for k in SCHEDULES if str(kwargs.get(k, "")).startswith("lin_")]
    if scheduled:  # a schedule over the budget: a shorter run would have trained otherwise
        raise SystemExit(f"{run_dir}: {', '.join(scheduled)} follow a schedule over the budget")
    rollout = config["n_envs"] * int(kwargs.get("n_steps", 1))  # one env step each (SAC)
    rows = [
        r
        for r in read_learning_curve(run_dir / "learning_curve.csv")
        if r["timesteps"] < budget + rollout
    ]
    return max(rows, key=lambda r: selection_rank(r, config.get("best_by", "return")))


def checkpoint_policy(run_dir: Path, steps: int, scratch: Path):
    """The policy of ``run_dir``'s checkpoint at ``steps``, loaded like a run folder."""
    ckpt = run_dir / "checkpoints"
    model = ckpt / f"model_{steps}_steps.zip"
    norm = ckpt / f"model_vecnormalize_{steps}_steps.pkl"
    if not model.is_file():
        raise SystemExit(f"{model} is missing: the run kept no checkpoint at that evaluation")
    folder = scratch / f"{run_dir.name}_{steps}"
    folder.mkdir()
    shutil.copy(run_dir / "config.yml", folder / "config.yml")
    shutil.copy(model, folder / "model.zip")
    if norm.is_file():
        shutil.copy(norm, folder / "vecnormalize.pkl")
    return load_policy(folder)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("seeds_dir", type=Path, help="a train.py seeds folder (seed0/, seed1/, ...)")
    ap.add_argument("--budgets", type=int, nargs="+", required=True, help="steps")
    common.add_road_flags(ap, 100)
    args = ap.parse_args(argv)
    common.check_roads(args)
    one_torch_thread()
    runs = sorted(
        (d for d in args.seeds_dir.glob("seed*") if d.is_dir()), key=lambda d: int(d.name[4:])
    )
    if not runs:
        raise SystemExit(f"no seed runs (seed0/, seed1/, ...) in {args.seeds_dir}")
    base = {k: evaluate(p, args.n_roads, args.seed) for k, p in all_baselines().items()}
    sky = base["skyhook"]
    best = max(b["mean_return"] for b in base.values())
    print(
        f"validation roads {args.seed}-{args.seed + args.n_roads - 1}: sky-hook "
        f"{sky['mean_return']:.1f}, best baseline {best:.1f}"
    )
    scored: dict[tuple[str, int], dict] = {}  # a checkpoint kept under several budgets
    with tempfile.TemporaryDirectory() as tmp:
        for budget in args.budgets:
            dominate = beat = 0
            print(f"\n| {args.seeds_dir.name}, budget {budget} | kept at | body / tire / travel "
                  "vs sky-hook (%) | return | dominates | beats every baseline |")  # fmt: skip
            print("|---|---:|---|---:|:-:|:-:|")
            for run in runs:
                row = kept_at(run, budget)
                steps = int(row["timesteps"])
                if (run.name, steps) not in scored:
                    policy = checkpoint_policy(run, steps, Path(tmp))
                    scored[run.name, steps] = evaluate(policy, args.n_roads, args.seed)
                scores = scored[run.name, steps]
                pct = [100.0 * (scores[k] / sky[k] - 1.0) for k in CORE_METRICS]
                ok = all(p < 0 for p in pct)
                wins = scores["mean_return"] > best
                dominate += ok
                beat += wins
                print(
                    f"| {run.name} | {steps} | "
                    + " / ".join(f"{p:+.2f}" for p in pct)
                    + f" | {scores['mean_return']:.1f} | {'yes' if ok else 'no'} | "
                    f"{'yes' if wins else 'no'} |",
                    flush=True,
                )
            print(f"\nbudget {budget}: {dominate}/{len(runs)} dominate sky-hook, "
                  f"{beat}/{len(runs)} beat every baseline")  # fmt: skip


if __name__ == "__main__":
    main()

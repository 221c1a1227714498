"""Learning curves of PPO and SAC over several training seeds: train each algorithm's
shipped recipe for a given budget on seeds 0..n-1, scoring the policy on validation roads
along the way, and plot the mean return over seeds with its 95 % bootstrap band, sky-hook,
passive and the clairvoyant bound on the same roads (each algorithm's own) as lines, and the
share of seeds that dominate sky-hook.

    python -m benchmarks.learning_curves                    # 5 seeds of each, both cores
    python -m benchmarks.learning_curves --sac-steps 0      # PPO only
    python -m benchmarks.learning_curves --figure docs/figures/learning_curves.png
    python -m benchmarks.learning_curves --ppo-steps 0   # SAC, drawn beside an earlier PPO

PPO reads ``hyperparams/ppo.yml``, SAC ``hyperparams/sac.yml``; only ``n_timesteps`` (PPO:
the recipe's own unless ``--ppo-steps``) and the evaluation interval (``eval_freq``,
``--points`` evaluations per run) change. The runs go to ``OUT/<algo>/seed<S>/`` (a fresh
``OUT/<algo>`` is required; a group an earlier call trained into ``OUT`` is drawn beside the
new one), each with its ``learning_curve.csv`` (:class:`agents.training.callbacks.
BenchmarkCallback`: ``eval_roads`` validation roads from ``agents.seeds.VALIDATION_SEED``, the
env's default reward). ``python train.py report`` draws the groups it finds in
``results/curves/``. Prints per algorithm the IQM of the final validation return with its 95 %
bootstrap interval, the share of seeds dominating sky-hook at the end, and the steps and
training seconds to each seed's first dominance. Nothing here reads the evaluation roads.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from agents import seeds
from agents.evaluation.statistics import interval, iqm
from agents.evaluation.verdict import dominates_skyhook, first_dominance
from agents.report import plot_learning_curves
from agents.training.config import resolve_config
from agents.training.curves import read_learning_curve
from agents.training.seed_runs import train_seeds


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    parser.add_argument("--seeds", type=int, default=5, help="seeds per algorithm (default: 5)")
    parser.add_argument(
        "--ppo-steps",
        type=int,
        default=None,
        help="PPO budget (default: hyperparams/ppo.yml's n_timesteps; 0 skips)",
    )
    parser.add_argument(
        "--sac-steps", type=int, default=300_000, help="SAC budget (default: 300000; 0 skips)"
    )
    parser.add_argument(
        "--points", type=int, default=10, help="evaluations per run after the first (default: 10)"
    )
    parser.add_argument("--jobs", type=int, default=None, help="trainings at once (default: CPUs)")
    parser.add_argument(
        "--out", default="results/curves", help="folder of the runs (default: results/curves)"
    )
    parser.add_argument(
        "--no-bound", action="store_true", help="no clairvoyant-bound line (default: drawn)"
    )
    parser.add_argument("--figure", default=None, help="PNG (default: OUT/learning_curves.png)")
    args = parser.parse_args(argv)
    for name in ("seeds", "points"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    seeds.check("training", 0, args.seeds, name="--seeds")
    budgets = {
        "ppo": resolve_config("ppo")["n_timesteps"] if args.ppo_steps is None else args.ppo_steps,
        "sac": args.sac_steps,
    }
    if any(v < 0 for v in budgets.values()):
        parser.error(f"budgets must be >= 0, got {budgets}")
    out = Path(args.out)
    if not any(budgets.values()) and not any(out.glob("*/seed*/learning_curve.csv")):
        parser.error(f"nothing to train (--ppo-steps and --sac-steps are 0) or draw in {out}/")
    taken = [a for a in budgets if budgets[a] and (out / a).exists()]
    if taken:
        parser.error(f"{out}/{taken[0]} exists: pick a fresh --out (runs are never overwritten)")
    groups, summary = {}, {}
    for algo, steps in budgets.items():
        if not steps:
            continue
        start = time.perf_counter()
        extra = ["--algo", algo, "--timesteps", str(steps)]
        extra += ["--set", f"eval_freq={max(1, steps // args.points)}"]
        runs = train_seeds(out / algo, list(range(args.seeds)), extra, args.jobs)
        curves = [read_learning_curve(d / "learning_curve.csv") for d in runs.values()]
        finals = [c[-1]["mean_return"] for c in curves]
        firsts = [first_dominance(c) for c in curves]
        reached = [f for f in firsts if f is not None]
        dominating = sum(dominates_skyhook(c[-1]) for c in curves)
        summary[algo] = {
            "seeds": args.seeds,
            "steps": steps,
            "final_return_iqm": iqm(finals),
            "final_return_ci95": interval(finals),
            "dominating_at_end": dominating,
            "first_dominance": firsts,
            "wall_seconds": time.perf_counter() - start,
        }
        lo, hi = summary[algo]["final_return_ci95"]
        median = (
            f"median {statistics.median(f[0] for f in reached) / 1e6:.2f} M steps / "
            f"{statistics.median(f[1] for f in reached):.0f} s of training"
            if reached
            else "none"
        )
        print(
            f"{algo}: {args.seeds} seeds x {steps} steps in {summary[algo]['wall_seconds']:.0f} s; "
            f"final validation return IQM {summary[algo]['final_return_iqm']:.1f} "
            f"[{lo:.1f}, {hi:.1f}] (sky-hook {curves[0][-1]['skyhook_return']:.1f}); "
            f"{dominating}/{args.seeds} dominate sky-hook at the end; first dominance in "
            f"{len(reached)}/{args.seeds} seeds, {median}",
            flush=True,
        )
        groups[algo.upper()] = [d / "learning_curve.csv" for d in runs.values()]
    # a group trained by an earlier call into the same OUT (its budget 0 in this one) is drawn too
    for algo, steps in budgets.items():
        earlier = sorted((out / algo).glob("seed*/learning_curve.csv"))
        if not steps and earlier:
            groups[algo.upper()] = earlier
    groups = dict(sorted(groups.items()))
    references = {}
    if not args.no_bound:
        from agents.evaluation.oracle import bound

        # each group on its own curve's roads (the recipes' eval_roads differ)
        lines = {}
        for label, paths in groups.items():
            first = read_learning_curve(paths[0])[0]
            lines[label] = bound(first["n_roads"], first["seed"])["mean_return"]
            summary.setdefault(label.lower(), {})["bound_return"] = lines[label]
        references["clairvoyant bound"] = lines
    figure = Path(args.figure) if args.figure else out / "learning_curves.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    plot_learning_curves(groups, figure, references)
    path = out / "summary.json"  # an earlier call's groups keep their entries
    merged = json.loads(path.read_text()) if path.is_file() else {}
    merged.pop("bound_return", None)  # an older file's one bound for every group
    for algo, entry in summary.items():
        merged[algo] = {**merged.get(algo, {}), **entry}
    path.write_text(json.dumps(merged, indent=2))
    print(f"figure: {figure}; summary: {out}/summary.json")


if __name__ == "__main__":
    main()

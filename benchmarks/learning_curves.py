"""Learning curves of PPO and SAC: train each with its shipped hyperparameters for a given
budget, scoring the policy on validation roads along the way, and plot return vs steps.

    python -m benchmarks.learning_curves                       # ~10 min on 2 cores
    python -m benchmarks.learning_curves --ppo-steps 1000000 --sac-steps 0
    python -m benchmarks.learning_curves --figure docs/figures/learning_curves.png

PPO reads ``hyperparams/ppo.yml``, SAC ``hyperparams/sac.yml``; only ``n_timesteps`` and the
evaluation interval (``eval_freq``: ``--points`` evaluations per run) change. Each run goes to
``OUT/<algo>/`` (replaced if it exists), its curve to ``OUT/<algo>/learning_curve.csv``
(:class:`agents.callbacks.BenchmarkCallback`: ``eval_roads`` validation roads from seed
``agents.tuning.VALIDATION_SEED``, the env's default reward, sky-hook and passive on the same
roads), the figure to ``--figure``. ``python train.py report`` plots the curves it finds in
``results/curves/``. Prints each run's wall time (training plus its evaluations) and its last
row.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from agents.callbacks import read_learning_curve
from agents.report import plot_learning_curves
from agents.training import resolve_config, train


def run(algo: str, steps: int, points: int, out: Path, seed: int) -> tuple[Path, float]:
    """Train ``algo`` for ``steps`` with ``points`` evaluations; (its CSV, wall seconds)."""
    overrides = {"eval_freq": max(1, steps // points)}
    config = resolve_config(algo, seed=seed, timesteps=steps, overrides=overrides)
    run_dir = out / algo
    start = time.perf_counter()
    train(config, run_dir, overwrite=run_dir.exists(), progress_bar=True)
    return run_dir / "learning_curve.csv", time.perf_counter() - start


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    parser.add_argument(
        "--ppo-steps", type=int, default=3_000_000, help="PPO budget (default: 3000000; 0 skips)"
    )
    parser.add_argument(
        "--sac-steps", type=int, default=200_000, help="SAC budget (default: 200000; 0 skips)"
    )
    parser.add_argument(
        "--points", type=int, default=20, help="evaluations per run after the first (default: 20)"
    )
    parser.add_argument("--seed", type=int, default=0, help="training seed (default: 0)")
    parser.add_argument(
        "--out", default="results/curves", help="folder of the runs (default: results/curves)"
    )
    parser.add_argument(
        "--figure",
        default=None,
        help="PNG to write (default: OUT/learning_curves.png)",
    )
    args = parser.parse_args(argv)
    for name in ("ppo_steps", "sac_steps"):
        if getattr(args, name) < 0:
            parser.error(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")
    if args.points < 1:
        parser.error(f"--points must be >= 1, got {args.points}")
    out = Path(args.out)
    curves = {}
    for algo, steps in (("ppo", args.ppo_steps), ("sac", args.sac_steps)):
        if steps == 0:
            continue
        path, seconds = run(algo, steps, args.points, out, args.seed)
        last = read_learning_curve(path)[-1]
        print(
            f"{algo}: {steps} steps in {seconds:.0f} s; last row at {last['timesteps']} steps: "
            f"return {last['mean_return']:.1f} (sky-hook {last['skyhook_return']:.1f}, passive "
            f"{last['passive_return']:.1f}); vs sky-hook: cost "
            f"{last['return_vs_skyhook_pct']:+.2f} %, body {last['body_acc_vs_skyhook_pct']:+.2f} "
            f"%, tire {last['tire_load_vs_skyhook_pct']:+.2f} %, travel "
            f"{last['susp_defl_vs_skyhook_pct']:+.2f} %",
            flush=True,
        )
        curves[algo.upper()] = path
    if not curves:
        parser.error("nothing to train: --ppo-steps and --sac-steps are both 0")
    figure = Path(args.figure) if args.figure else out / "learning_curves.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    plot_learning_curves(curves, figure)
    print(f"figure: {figure}")


if __name__ == "__main__":
    main()

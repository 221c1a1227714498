"""The clairvoyant bound on the standard benchmark, with its optimality checks.

Prints the optimiser's stages (cost vs iterations), the bound, sky-hook and the shipped policy
relative to passive on the same roads, the share of the sky-hook -> bound gap each closes, and
a local perturbation test: random small perturbations of the bound's forces, replayed in the
env, must not lower any road's cost.

    python -m benchmarks.oracle_bound [--n-roads 20] [--seed 10000] [--no-cache]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from agents import EVAL_SEED, Passive, Skyhook, evaluate, load_pretrained
from agents.oracle import bound, replay_costs


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-roads", type=int, default=20)
    parser.add_argument("--seed", type=int, default=EVAL_SEED)
    parser.add_argument("--no-cache", action="store_true", help="recompute (no results/ cache)")
    parser.add_argument("--perturbations", type=int, default=8)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    n, seed = args.n_roads, args.seed
    t0 = time.perf_counter()
    b = bound(n, seed, cache_dir=None if args.no_cache else "results/oracle", verbose=True)
    print(f"bound() wall time {time.perf_counter() - t0:.1f} s (optimisation {b['seconds']:.1f} s)")
    print(
        "per-road source of the kept forces:",
        dict(zip(*np.unique(b["source"], return_counts=True), strict=True)),
    )
    cost = {
        "passive": -evaluate(Passive(), n, seed)["mean_return"],
        "skyhook": -evaluate(Skyhook(), n, seed)["mean_return"],
        "generalist": -evaluate(load_pretrained(), n, seed)["mean_return"],
        "specialist": -evaluate(load_pretrained("specialist"), n, seed)["mean_return"],
        "bound": -b["mean_return"],
    }
    gap = cost["skyhook"] - cost["bound"]
    for name, c in cost.items():
        closed = (cost["skyhook"] - c) / gap
        print(
            f"{name:15s} cost {c:9.1f}  / passive {c / cost['passive']:.4f}  "
            f"gap closed {closed:+.3f}"
        )
    # local optimality in the env: multiplicative and additive perturbations of the forces
    rng = np.random.default_rng(0)
    fmax = 12_900.0
    base = b["road_cost"]
    worst = np.inf
    for k in range(args.perturbations):
        size = (0.01, 0.03, 0.1)[k % 3] * fmax
        trial = np.clip(b["forces"] + size * rng.standard_normal(b["forces"].shape), 0.0, None)
        worst = min(worst, float(np.min(replay_costs(trial, seed) - base)))
        print(
            f"perturbation {k}: sigma {size:.0f} N, min over roads of cost change "
            f"{np.min(replay_costs(trial, seed) - base):+.2f}"
        )
    print(
        f"smallest cost change over all perturbations and roads: {worst:+.2f} "
        f"({'no perturbation lowers the cost' if worst >= 0 else 'a perturbation LOWERS it'})"
    )


if __name__ == "__main__":
    main()

"""The clairvoyant bound on the standard benchmark, with its optimality checks.

Prints the optimiser's stages (cost vs iterations), the bound, sky-hook and the shipped policy
relative to passive on the same roads, the share of the sky-hook -> bound gap each closes, and
local-optimality evidence that tells the bound from a controller's own sequence
(:func:`agents.evaluation.oracle.local_optimality`: the projected gradient of the smoothed model's
cost, and the best cost decrease of a descent line search replayed in the env, for the bound,
sky-hook and clipped LQR).

    python -m benchmarks.oracle_bound [--n-roads 20] [--seed 10000] [--no-cache]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from agents import EVAL_SEED, Passive, Skyhook, all_baselines, evaluate, load_pretrained
from agents.evaluation.episodes import run_episode
from agents.evaluation.oracle import DEFAULT_CACHE_DIR, bound, local_optimality


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-roads", type=int, default=20)
    parser.add_argument("--seed", type=int, default=EVAL_SEED)
    parser.add_argument("--no-cache", action="store_true", help="recompute (no results/ cache)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    n, seed = args.n_roads, args.seed
    t0 = time.perf_counter()
    b = bound(n, seed, cache_dir=None if args.no_cache else DEFAULT_CACHE_DIR, verbose=True)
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
    sequences = {"bound": b["forces"]}
    for name, policy in (("skyhook", Skyhook()), ("clipped_lqr", all_baselines()["clipped_lqr"])):
        sequences[name] = run_episode(policy, n, seed)["commanded_yield_force"]
    print("local optimality (median over roads [min, max]):")
    for name, forces in sequences.items():
        ev = local_optimality(forces, seed)
        cells = [
            f"{key} {np.median(v):.3g} [{v.min():.3g}, {v.max():.3g}]" for key, v in ev.items()
        ]
        print(f"  {name:12s} " + "  ".join(cells))


if __name__ == "__main__":
    main()

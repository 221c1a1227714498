"""How much a robustness cell's verdict depends on which roads it is scored on.

A cell of the robustness table compares a policy with ``Skyhook()`` on 20 roads. Suspension
travel RMS, in particular, is dominated by a few large excursions, so the margin measured on
20 roads scatters around the margin over many roads. This script drives the policy and
sky-hook over ``--n-roads`` validation roads in each cell of :mod:`benchmarks.generalist`
(:func:`distinct_cells`), then draws ``--draws`` random subsets of ``--subset`` of those roads
(without replacement) and recomputes each margin on every subset (pooled RMS, as the
benchmark does).

    python -m experiments.road_sampling shipped                   # 200 roads, subsets of 20
    python -m experiments.road_sampling RUN_DIR@STEPS --n-roads 400

Per cell and metric it prints the margin over all roads (% vs sky-hook, negative: better),
the standard deviation of the subset margins, the share of subsets on which the policy is
worse than sky-hook, and the range of the margins on the disjoint blocks of consecutive
seeds (2000-2019, 2020-2039, ...): road sets such as the benchmark's own. Over the
robustness cells (all but the lag and Bouc-Wen cells) it prints the smallest margin in units
of its standard deviation, and the share of the road sets (the same sets in every cell) on
which the policy is no worse than sky-hook in every one of them. Validation roads
only (seeds 2000 and up): it is a tool for choosing, not for reporting.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from agents.controllers.baselines import Skyhook
from agents.evaluation.episodes import run_episode
from agents.training.policy import one_torch_thread
from benchmarks.generalist import DAMPER_CELLS, LABELS, cells, policies

from . import common

SIGNALS = ("body_acc", "tire_load", "susp_defl")


def distinct_cells() -> dict[str, dict]:
    """:func:`benchmarks.generalist.cells` less those that change the road class or speed: by
    the model's homogeneity their percentages are the nominal cell's exactly
    (tests/test_generalist.py)."""
    return {k: kw for k, kw in cells().items() if not {"road_class", "speed"} & kw.keys()}


def per_road_squares(policy, n_roads: int, seed: int, **env_kwargs) -> np.ndarray:
    """(3, n_roads): each road's sum of squares of body acceleration, dynamic tire load and
    suspension travel over its episode."""
    trace = run_episode(policy, n_roads, seed, **env_kwargs)
    return np.stack([np.sum(np.square(trace[k]), axis=1) for k in SIGNALS])


def draws_of(n_roads: int, subset: int, draws: int, seed: int = 0) -> np.ndarray:
    """(draws, subset): random sets of ``subset`` of the ``n_roads`` roads, without
    replacement within a set; the same sets for every cell and policy (fixed ``seed``)."""
    if not 1 <= subset <= n_roads:
        raise ValueError(f"subset must be in [1, {n_roads}] (the roads scored), got {subset}")
    rng = np.random.default_rng(seed)
    return np.stack([rng.choice(n_roads, size=subset, replace=False) for _ in range(draws)])


def subset_margins(mine: np.ndarray, sky: np.ndarray, picks: np.ndarray) -> np.ndarray:
    """(3, draws): the margins (% vs sky-hook) of pooled RMS on each road set of ``picks``
    (:func:`draws_of`), from the per-road sums of squares ``mine`` and ``sky`` (3, n_roads)
    on the same roads."""
    return margin(mine[:, picks], sky[:, picks])


def block_margins(mine: np.ndarray, sky: np.ndarray, subset: int) -> np.ndarray:
    """(3, n_roads // subset): the margins on consecutive blocks of ``subset`` roads."""
    n = mine.shape[1] // subset * subset
    shape = (mine.shape[0], -1, subset)
    return margin(mine[:, :n].reshape(shape), sky[:, :n].reshape(shape))


def margin(mine: np.ndarray, sky: np.ndarray) -> np.ndarray:
    """(3,): the margins (% vs sky-hook) of pooled RMS over all roads (the last axis)."""
    return 100.0 * (np.sqrt(mine.sum(-1) / sky.sum(-1)) - 1.0)


def margin_in_sds(m: float, sd: float) -> float:
    """A margin (% vs sky-hook, negative: better) in units of its scatter, signed so that
    larger is safer. A margin that does not scatter counts as 0 when it is 0 (a tie, e.g.
    sky-hook against itself) and as +-inf otherwise."""
    if sd > 0:
        return -m / sd
    return 0.0 if m == 0 else (math.inf if m < 0 else -math.inf)


def add_road_flags(ap: argparse.ArgumentParser) -> None:
    """The validation road set and its subsets: ``--seed``, ``--n-roads``
    (:func:`experiments.common.add_road_flags`), ``--subset``, ``--draws``."""
    common.add_road_flags(ap, n_roads=200)
    ap.add_argument("--subset", type=int, default=20, help="roads per draw (default 20)")
    ap.add_argument("--draws", type=int, default=4000, help="random subsets (default 4000)")


def road_draws(args: argparse.Namespace) -> np.ndarray:
    """:func:`draws_of` for the flags of :func:`add_road_flags`, refused by name when out of
    range (validation roads only: below the evaluation seeds)."""
    common.check_roads(args)
    if args.draws < 1:
        raise SystemExit(f"--draws must be >= 1, got {args.draws}")
    if not 1 <= args.subset <= args.n_roads:
        raise SystemExit(f"--subset must be in [1, --n-roads = {args.n_roads}], got {args.subset}")
    return draws_of(args.n_roads, args.subset, args.draws)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="RUN_DIR[@STEPS], shipped, specialist or skyhook")
    add_road_flags(ap)
    args = ap.parse_args(argv)
    picks = road_draws(args)
    one_torch_thread()
    sky = {label: per_road_squares(Skyhook(), args.n_roads, args.seed, **kw)
           for label, kw in distinct_cells().items()}  # fmt: skip
    for name, policy in (item for run in args.runs for item in policies(run)):
        print(
            f"\n{name}: {args.n_roads} roads (seeds {args.seed}-{args.seed + args.n_roads - 1}); "
            f"{args.draws} draws of {args.subset} roads; % vs sky-hook"
        )
        heads = [f"{lab}: all / sd / worse / blocks" for lab in LABELS]
        print("| cell | " + " | ".join(heads) + " |")
        print("|---|" + "---:|" * len(LABELS))
        z, worse_any = [], np.zeros(args.draws, dtype=bool)
        for label, kw in distinct_cells().items():
            mine = per_road_squares(policy, args.n_roads, args.seed, **kw)
            full = margin(mine, sky[label])
            sub = subset_margins(mine, sky[label], picks)
            blocks = block_margins(mine, sky[label], args.subset)
            parts = [
                f"{full[j]:+.2f} / {sub[j].std():.2f} / {100 * np.mean(sub[j] > 0):.0f} % / "
                f"{blocks[j].min():+.2f} … {blocks[j].max():+.2f}"
                for j in range(len(LABELS))
            ]
            print(f"| {label} | " + " | ".join(parts) + " |", flush=True)
            if label in DAMPER_CELLS:
                continue
            z += [
                (margin_in_sds(full[j], sub[j].std()), label, lab) for j, lab in enumerate(LABELS)
            ]
            worse_any |= (sub > 0).any(axis=0)
        score, cell, metric = min(z)
        print(
            f"robustness cells: smallest margin / sd {score:.2f} ({metric}, {cell}); "
            f"draws no worse than sky-hook in all of them: {100 * np.mean(~worse_any):.1f} %"
        )


if __name__ == "__main__":
    main()

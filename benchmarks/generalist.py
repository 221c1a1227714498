"""The generalist's test: a policy against sky-hook in every robustness cell and on the
dampers it may meet.

Cells (each one change from the standard scenario, class C at 20 m/s, nominal car): road
classes A, B, D, E; 10 and 30 m/s; all masses x0.8 and x1.2; all stiffnesses x0.8 and x1.2;
plus the nominal scenario with a 15 ms response lag (``mr_time_constant``) and with the
Bouc-Wen damper. In each cell the policy and ``Skyhook()`` (its default gains: a model
mismatch in the scaled cars) drive the same roads; the table shows body acceleration, dynamic
tire load and suspension travel RMS relative to sky-hook (negative: better) and the smallest
margin over all cells and metrics.

    python -m benchmarks.generalist RUN_DIR [RUN_DIR ...]     # validation roads 2000-2039
    python -m benchmarks.generalist shipped --seed 10000 --n-roads 20   # reported numbers
    python -m benchmarks.generalist shipped --seed 10000 --n-roads 20 --ood  # untrained cells

``RUN_DIR`` is a ``train.py`` run folder (``RUN_DIR@1000000`` one of its checkpoints,
``RUN_DIR@all`` every one), ``shipped`` / ``specialist`` for the shipped policies, or
``skyhook`` (the reference against itself: every entry 0, a check of the harness).
Settings are chosen with the default seed (validation roads); ``--seed 10000`` is for the
README's numbers only. Margins on 40 roads, travel's above all, still depend on the road
set: the shipped generalist was chosen with :mod:`experiments.road_sampling` (200 validation
roads, each margin weighed by its scatter over 20-road sets).
"""

from __future__ import annotations

import argparse
import pickle
import time
from pathlib import Path

import yaml

from agents import load_pretrained
from agents.controllers.baselines import Skyhook
from agents.evaluation.scenarios import (
    SIM_TO_REAL,
    out_of_distribution_scenarios,
    robustness_scenarios,
    versus_skyhook,
)
from agents.training.algorithms import algo_class
from agents.training.policy import LearnedPolicy, one_torch_thread
from agents.training.runs import load_policy
from agents.training.tuning import VALIDATION_SEED
from mr_suspension_env.wrappers import YieldForceMap

LABELS = ("body acc", "tire load", "travel")


DAMPER_CELLS = {"15 ms lag": SIM_TO_REAL["bingham_lag"], "Bouc-Wen": SIM_TO_REAL["bouc_wen"]}
"""The sim-to-real cells (:data:`agents.evaluation.scenarios.SIM_TO_REAL` but the Bingham one): the
nominal car on dampers the policies were not made for."""


def cells() -> dict[str, dict]:
    """The 11 robustness cells, then the two damper cells."""
    return {**robustness_scenarios(road_classes=("A", "B", "C", "D", "E")), **DAMPER_CELLS}


def cell_versus_skyhook(policy, n_roads: int, seed: int, **env_kwargs) -> list[float]:
    """:func:`agents.evaluation.scenarios.versus_skyhook` in one cell."""
    return versus_skyhook(policy, {"cell": env_kwargs}, n_roads, seed)["cell"]


def policies(name: str):
    """``(label, policy)``: a shipped policy by name, ``skyhook`` (the reference itself), a
    run folder, or ``RUN_DIR@steps`` for one of its checkpoints."""
    if name == "skyhook":
        return [(name, Skyhook())]
    if name in ("shipped", "generalist", "specialist", "preview"):
        pol = load_pretrained() if name in ("shipped", "generalist") else load_pretrained(name)
        return [(name, pol)]
    if "@" in name:
        run, steps = name.split("@")
        return [(f"{run} at {s} steps", p) for s, p in checkpoint_policies(Path(run))
                if steps == "all" or s == int(steps)]  # fmt: skip
    return [(name, load_policy(Path(name)))]


def checkpoint_policies(run_dir: Path):
    """``(steps, policy)`` for every checkpoint of a run (model_*_steps.zip + its
    VecNormalize statistics), oldest first."""
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    algo = algo_class(config["algo"])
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


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders, or shipped / specialist / skyhook")
    ap.add_argument("--seed", type=int, default=VALIDATION_SEED, help="first road seed")
    ap.add_argument("--n-roads", type=int, default=40, help="roads per cell (default 40)")
    ap.add_argument(
        "--ood",
        action="store_true",
        help="the cells outside the generalist's training ranges "
        "(agents.evaluation.scenarios.out_of_distribution_scenarios) instead of the robustness "
        "cells",
    )
    args = ap.parse_args(argv)
    one_torch_thread()
    for name, policy in (item for run in args.runs for item in policies(run)):
        start = time.perf_counter()
        scenarios = out_of_distribution_scenarios() if args.ood else cells()
        table = versus_skyhook(policy, scenarios, args.n_roads, args.seed)
        print(f"\n{name} (seeds {args.seed}-{args.seed + args.n_roads - 1}), % vs sky-hook")
        print("| cell | " + " | ".join(LABELS) + " | cost |")
        print("|---|---:|---:|---:|---:|")
        for label, pct in table.items():
            print(f"| {label} | " + " | ".join(f"{p:+.2f}" for p in pct) + " |")
        worst = {
            lab: max((pct[j], cell) for cell, pct in table.items()) for j, lab in enumerate(LABELS)
        }
        text = ", ".join(f"{lab} {v:+.2f} % ({cell})" for lab, (v, cell) in worst.items())
        print(f"worst cell per metric: {text}")
        n_ok = sum(all(p <= 0 for p in pct[:3]) for pct in table.values())
        seconds = time.perf_counter() - start
        print(f"cells no worse than sky-hook: {n_ok}/{len(table)} ({seconds:.0f} s)")


if __name__ == "__main__":
    main()

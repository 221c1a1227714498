"""Choosing the prediction horizon of :class:`agents.controllers.compensation.StatePredictor` for a
damper.

For each damper cell (the nominal car with a 15 ms response lag, the Bouc-Wen damper, the
prompt Bingham damper for what prediction costs there, and any ``--lag-ms`` lags) and each
horizon, the policy runs behind the predictor and ``Skyhook()`` (plain, no prediction) on
the same 200 validation roads. The margins (% vs sky-hook, negative: better) are also
recomputed on 4000 random sets of 20 of those roads, as :mod:`experiments.road_sampling`
does, and each is divided by its standard deviation over those sets. A horizon's score in a
cell is its smallest margin / sd over body acceleration, dynamic tire load and suspension
travel (the rule that chose the shipped generalist's checkpoint). The script prints the best
horizon per cell and the one for every late damper at once: the largest smallest score over
the two sim-to-real cells (the 15 ms lag and the Bouc-Wen damper on the nominal car; the
extra cells of ``--lag-ms`` and ``--car-cells`` are shown, not used). For the shipped
generalist that is :data:`agents.controllers.compensation.LATE_DAMPER_HORIZON`.

    python -m experiments.prediction                          # the shipped generalist
    python -m experiments.prediction skyhook --horizons 0 2 4 6
    python -m experiments.prediction --lag-ms 5 10 20 30      # how the horizon scales with tau
    python -m experiments.prediction --car-cells --horizons 0 6   # late dampers on other cars

Validation roads (seeds 2000 and up): a tool for choosing, not for reporting.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from agents.controllers.baselines import Skyhook
from agents.controllers.compensation import StatePredictor
from agents.evaluation.scenarios import robustness_scenarios
from agents.training.policy import one_torch_thread
from benchmarks.generalist import DAMPER_CELLS, LABELS, policies
from mr_suspension_env import QuarterCarParams

from . import common
from .road_sampling import (
    add_road_flags,
    margin,
    margin_in_sds,
    per_road_squares,
    road_draws,
    subset_margins,
)

HORIZONS_MS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10)


def damper_cells(lags_ms=(), car_cells: bool = False) -> dict[str, dict]:
    """The damper cells of :mod:`benchmarks.generalist`, the prompt damper, a Bingham cell for
    each extra lag (ms), and with ``car_cells`` the 15 ms lag and the Bouc-Wen damper on the
    scaled cars of the robustness table (all masses or all stiffnesses x0.8 and x1.2)."""
    out = {**DAMPER_CELLS, "prompt damper": {}}
    for lag in lags_ms:
        out[f"{lag:g} ms lag"] = {"params": QuarterCarParams(mr_time_constant=lag * 1e-3)}
    if car_cells:
        for car_label, kw in robustness_scenarios(road_classes=(), speeds=()).items():
            car = kw.get("params")
            if car is None:  # the nominal car: the cells above
                continue
            for label, damper in DAMPER_CELLS.items():
                tau = damper.get("params", QuarterCarParams()).mr_time_constant
                cell = {**damper, "params": dataclasses.replace(car, mr_time_constant=tau)}
                out[f"{car_label}, {label}"] = cell
    return out


def score(full: np.ndarray, sub: np.ndarray) -> tuple[float, str]:
    """The smallest margin / sd over the three metrics (larger: safer), and its metric
    (:func:`experiments.road_sampling.margin_in_sds`)."""
    return min((margin_in_sds(full[j], sub[j].std()), lab) for j, lab in enumerate(LABELS))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    common.add_policy_arg(ap)
    ap.add_argument("--horizons", type=float, nargs="+", default=list(HORIZONS_MS),
                    help="prediction horizons, ms (0: none)")  # fmt: skip
    ap.add_argument("--lag-ms", type=float, nargs="*", default=[],
                    help="extra Bingham cells with these response lags, ms")  # fmt: skip
    ap.add_argument("--car-cells", action="store_true",
                    help="also the lag and Bouc-Wen cells on the scaled cars")  # fmt: skip
    add_road_flags(ap)
    args = ap.parse_args(argv)
    picks = road_draws(args)
    if any(not 0 <= h <= 100 for h in args.horizons):
        raise SystemExit("--horizons must be in [0, 100] (ms)")
    if any(not 0 < lag <= 1000 for lag in args.lag_ms):
        raise SystemExit("--lag-ms must be in (0, 1000] (ms)")
    one_torch_thread()
    cells = damper_cells(args.lag_ms, args.car_cells)
    chosen = {}
    for name, base in policies(args.policy):
        scores = {}
        print(
            f"\n{name} behind StatePredictor: {args.n_roads} roads (seeds {args.seed}-"
            f"{args.seed + args.n_roads - 1}), % vs plain sky-hook on the same damper; "
            f"margin / sd over {args.draws} sets of {args.subset} roads"
        )
        for label, kw in cells.items():
            sky = per_road_squares(Skyhook(), args.n_roads, args.seed, **kw)
            heads = " | ".join((*LABELS, "smallest margin / sd"))
            print(f"\n{label}\n\n| horizon (ms) | {heads} |")
            print("|---:|" + "---:|" * (len(LABELS) + 1))
            best = None
            for h in args.horizons:
                policy = StatePredictor(base, h * 1e-3)
                mine = per_road_squares(policy, args.n_roads, args.seed, **kw)
                full = margin(mine, sky)
                sub = subset_margins(mine, sky, picks)
                z, metric = score(full, sub)
                parts = [f"{full[j]:+.2f} ± {sub[j].std():.2f}" for j in range(len(LABELS))]
                print(f"| {h:g} | " + " | ".join(parts) + f" | {z:.2f} ({metric}) |", flush=True)
                scores[label, h] = z
                if best is None or z > best[0]:
                    best = (z, h)
            chosen[(name, label)] = best[1]
            print(f"\nchosen for {label}: {best[1]:g} ms (smallest margin / sd {best[0]:.2f})")
        late = list(DAMPER_CELLS)
        joint = max((min(scores[label, h] for label in late), h) for h in args.horizons)
        chosen[(name, "late dampers")] = joint[1]
        print(
            f"\nchosen for every late damper ({', '.join(late)}): {joint[1]:g} ms "
            f"(smallest margin / sd over them {joint[0]:.2f})"
        )
    return chosen


if __name__ == "__main__":
    main()

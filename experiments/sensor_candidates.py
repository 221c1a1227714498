"""Sensor-policy candidates against the Kalman sky-hook on validation roads: the rule the
shipped sensor policy must pass, applied to run folders before one is shipped.

    python -m experiments.sensor_candidates RUN_DIR [RUN_DIR ...] [--seed 2000] [--n-roads 20]

For each candidate (a run folder trained behind the Kalman filter, ``estimator: kalman``;
``generalist`` for the shipped full-state generalist behind the filter) and each of the 11
robustness cells (:func:`agents.evaluation.scenarios.robustness_scenarios`), on the default sensors
and on sensors twice as noisy and late (``Sensors().scaled(2, 2)``): body acceleration, tire
load and travel RMS in % of ``Estimated(Skyhook(2000))``'s on the same sensors and roads.
Prints one table per candidate, the cells where it is worse and its largest excess over
the 22 cells. Validation roads only (``--seed`` below 10000).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents import Skyhook
from agents.controllers.estimators import Estimated
from agents.evaluation.episodes import evaluate
from agents.evaluation.scenarios import robustness_scenarios
from agents.evaluation.tables import CORE_METRICS
from agents.training.policy import one_torch_thread
from agents.training.runs import load_policy, load_pretrained
from mr_suspension_env.sensors import Sensors

from . import common

SETTINGS = {"default sensors": None, "2x noise and delay": Sensors().scaled(2.0, 2.0)}


def controller(name: str):
    """The full-state controller a candidate runs behind the filter."""
    if name == "generalist":
        return load_pretrained()
    policy = load_policy(Path(name))
    if not isinstance(policy, Estimated):
        raise SystemExit(f"{name} was not trained behind the Kalman filter (estimator: kalman)")
    return policy.controller


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders, or generalist")
    common.add_road_flags(ap, 20)
    args = ap.parse_args(argv)
    common.check_roads(args)
    one_torch_thread()
    cells = {"nominal": {}, **{k: v for k, v in robustness_scenarios().items() if k != "nominal"}}
    nets = {name: controller(name) for name in args.runs}
    worst = {name: [] for name in nets}
    for setting, sensors in SETTINGS.items():
        s = None if sensors is None else sensors.as_dict()
        print(f"\n## {setting} (validation roads {args.seed}-{args.seed + args.n_roads - 1})\n")
        print("| cell | " + " | ".join(nets) + " |")
        print("|---|" + "---:|" * len(nets))
        for cell, kwargs in cells.items():
            ref = evaluate(Estimated(Skyhook(2000), sensors=s), args.n_roads, args.seed, **kwargs)
            cols = []
            for name, net in nets.items():
                res = evaluate(Estimated(net, sensors=s), args.n_roads, args.seed, **kwargs)
                pcts = common.pct_vs(res, ref, CORE_METRICS)
                worst[name] += [
                    (p, f"{setting}, {cell}, {m}") for p, m in zip(pcts, CORE_METRICS, strict=True)
                ]
                cols.append(" / ".join(f"**{p:+.2f}**" if p > 0 else f"{p:+.2f}" for p in pcts))
            print(f"| {cell} | " + " | ".join(cols) + " |", flush=True)
    print()
    for name, entries in worst.items():
        bad = [f"{where} {p:+.2f} %" for p, where in entries if p > 0]
        top = max(entries)
        print(f"{name}: worse in {len(bad)} of {len(entries)} cell metrics; largest excess "
              f"{top[0]:+.2f} % ({top[1]})")  # fmt: skip
        for line in bad:
            print(f"  {line}")


if __name__ == "__main__":
    main()

"""Sensor faults against the estimators' detection: ``python -m benchmarks.sensor_faults``.

Prints (1) the statistics the :class:`agents.controllers.detection.FaultDetector` thresholds
were chosen on (Kalman sky-hook, nominal sensors, the 20 validation roads, seeds 2000-2019,
and each robustness cell there), and (2) the fault table of ``docs/sensors.md``
(:func:`agents.evaluation.faults.fault_table`, 8 evaluation roads, seeds 10000-10007): each
fault on each sensor, with the repeat test alone and with the detector.
"""

from __future__ import annotations

import argparse

from agents.controllers.detection import FaultDetector
from agents.evaluation.faults import fault_table, fault_table_markdown, nominal_statistics
from agents.evaluation.scenarios import robustness_scenarios
from agents.seeds import EVAL_SEED, VALIDATION_SEED


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", action="store_true", help="the statistics in every cell too")
    args = ap.parse_args(argv)
    cells = {"nominal": {}}
    if args.cells:
        cells.update({k: v for k, v in robustness_scenarios().items() if k != "nominal"})
    print("| cell (validation roads) | CUSUM max, ride height | CUSUM max, momentum | "
          "stuck ratio min, body | stuck ratio min, wheel | false alarms, detector |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|")
    probe = FaultDetector(threshold=(1e6, 1e6), stuck_ratio=1e-9)  # statistics, no alarms
    for label, kw in cells.items():
        r = nominal_statistics(probe, seed=VALIDATION_SEED, **kw)
        fa = nominal_statistics(seed=VALIDATION_SEED, **kw)["false_alarm_share"]
        g, q = r["cusum_max"], r["stuck_ratio_min"]
        print(f"| {label} | {g[0]:.1f} | {g[1]:.1f} | {q[0]:.1f} | {q[1]:.1f} | "
              f"{100 * fa:.2f} % |")  # fmt: skip
    ev = nominal_statistics(seed=EVAL_SEED)["false_alarm_share"]
    print(f"\nfalse alarms on the evaluation roads (seeds 10000-10019): {100 * ev:.2f} %\n")
    print(fault_table_markdown(fault_table(None), fault_table()))


if __name__ == "__main__":
    main()

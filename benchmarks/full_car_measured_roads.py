"""The four-corner car's baselines (and the quarter car's generalist at each corner) on the
measured roads and events of :mod:`mr_suspension_env.roads`.

Scenarios as :mod:`benchmarks.measured_roads`: the Belgian block passage at 10, 15 and
20 m/s (its two wheel tracks at +-0.75 m under the left and right wheels), the looped block
at 20 m/s (10 s, measured after its 2 s lead-in), and the speed hump, pothole, kerb and level
crossing (across the lane: both tracks) at 8 and 14 m/s. One car per scenario; the roads
are deterministic.

Per run: peak heave, pitch and roll accelerations; the peak suspension travel of any corner;
the smallest wheel load of any corner relative to its static load (``1 + min(tire_load) /
static``; 0 or below is lift-off, which the linear tire does not enforce) and the time any
wheel spends there; ISO 2631-1's vibration total value ``a_v`` (Wk on heave, We on pitch and
roll, the seated axis factors) and the heave's VDV. The full car has no clairvoyant bound
yet.

    python -m benchmarks.full_car_measured_roads [--no-generalist] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from agents.controllers.full_car import PerCorner
from agents.evaluation.full_car import full_car_baselines
from benchmarks.measured_roads import CONTROL_DT
from benchmarks.measured_roads import scenarios as quarter_car_scenarios
from mr_suspension_env import metrics
from mr_suspension_env.full_car import FullCarParams
from mr_suspension_env.full_car.env import MRFullCarEnv
from mr_suspension_env.params import GRAVITY

COLUMNS = (
    ("peak_heave", "peak heave m/s2", "{:.2f}"),
    ("peak_pitch", "peak pitch rad/s2", "{:.2f}"),
    ("peak_roll", "peak roll rad/s2", "{:.2f}"),
    ("peak_travel_mm", "peak travel mm", "{:.1f}"),
    ("min_load", "min load /static", "{:.3f}"),
    ("lift_off_ms", "lift-off ms", "{:.0f}"),
    ("a_v", "a_v m/s2", "{:.3f}"),
    ("vdv", "VDV m/s1.75", "{:.3f}"),
)


def scenarios() -> list[dict]:
    """The quarter car's measured-road scenarios (:func:`benchmarks.measured_roads.scenarios`),
    each ``{"name", "road", "speed", "seconds", "skip"}``."""
    return [
        {
            "name": f"{case['name']} m/s",
            "road": case["road"],
            "speed": case["speed"],
            "seconds": case["env"]["episode_seconds"],
            "skip": case["skip"],
        }
        for case in quarter_car_scenarios()
    ]


def static_loads(p: FullCarParams) -> np.ndarray:
    """Each wheel's static load, N: its share of the body plus its wheel and motor."""
    L = p.wheelbase
    body = p.body_mass * np.array([p.b, p.b, p.a, p.a]) / (2 * L)
    own = np.array([p.corner(i).m1 + p.corner(i).m3 for i in range(4)])
    return (body + own) * GRAVITY


def run(controller, case: dict) -> dict:
    env = MRFullCarEnv(road=case["road"], speed=case["speed"], episode_seconds=case["seconds"])
    obs, _ = env.reset(seed=0)
    acc, load, defl = [], [], []
    truncated = False
    while not truncated:
        action, _ = controller.predict(obs)
        obs, _, _, truncated, info = env.step(action)
        acc.append(info["body_acc"])
        load.append(info["tire_load"])
        defl.append(info["susp_defl"])
    k = case["skip"]
    acc, load, defl = (np.array(v)[k:] for v in (acc, load, defl))
    fs = 1.0 / CONTROL_DT
    rel = 1.0 + load / static_loads(env.config.params)
    f = metrics.AXIS_FACTORS
    a_v = np.sqrt(
        metrics.wk_rms(acc[:, 0], fs) ** 2
        + (f["pitch"] * metrics.we_rms(acc[:, 1], fs)) ** 2
        + (f["roll"] * metrics.we_rms(acc[:, 2], fs)) ** 2
    )
    return {
        "peak_heave": float(np.abs(acc[:, 0]).max()),
        "peak_pitch": float(np.abs(acc[:, 1]).max()),
        "peak_roll": float(np.abs(acc[:, 2]).max()),
        "peak_travel_mm": float(1e3 * np.abs(defl).max()),
        "min_load": float(rel.min()),
        "lift_off_ms": float(1e3 * CONTROL_DT * np.count_nonzero((rel <= 0).any(axis=1))),
        "a_v": float(a_v),
        "vdv": float(metrics.vdv(acc[:, 0], fs)),  # (Wk-weighted inside)
    }


def markdown(rows: dict[str, dict]) -> str:
    head = "| controller | " + " | ".join(c[1] for c in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for name, r in rows.items():
        lines.append(f"| {name} | " + " | ".join(fmt.format(r[k]) for k, _, fmt in COLUMNS) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-generalist", action="store_true", help="leave out the generalist")
    ap.add_argument("--json", default=None, help="also write the numbers to this file")
    args = ap.parse_args(argv)
    controllers = full_car_baselines()
    if not args.no_generalist:
        from agents import load_pretrained

        controllers["generalist (per corner)"] = PerCorner(
            load_pretrained("generalist"), name="generalist"
        )
    start = time.perf_counter()
    out = {}
    for case in scenarios():
        rows = {name: run(c, case) for name, c in controllers.items()}
        out[case["name"]] = rows
        print(f"\n### {case['name']}\n")
        print(markdown(rows))
    print(f"\n{time.perf_counter() - start:.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The price of partial observability: every controller on what a car measures.

Tables (the standard benchmark's 20 evaluation roads, seeds 10000-10019, unless ``--seed``):

1. **Standard benchmark** (ISO 8608 class C, 20 m/s): full-state sky-hook and the shipped
   generalist against their sensor counterparts on the production sensors
   (``observation="sensors"``, :class:`mr_suspension_env.sensors.Sensors` defaults): sky-hook
   and the generalist behind the Kalman filter (:class:`agents.controllers.estimators.Estimated`),
   the shipped sensor policy (``load_pretrained("sensors")``), sky-hook on band-limited
   integrated acceleration (:func:`agents.controllers.estimators.integrated_skyhook`), and the
   passive car; with the share of the gap between full-state sky-hook and the clairvoyant bound
   (:func:`agents.evaluation.oracle.bound`) each closes, in cost (-return).
2. **Robustness** (the 11 cells of :func:`agents.evaluation.scenarios.robustness_scenarios`, the
   estimators keeping the nominal car and road): the sensor policy against the Kalman
   sky-hook, body acceleration / tire load / travel RMS in % of the latter's; then the same
   with twice the sensor noise and twice the delay (``Sensors().scaled(2, 2)``) in the env,
   the estimators still those of the default sensors (a car's filter is tuned for its
   nominal parts, not for the degraded ones it meets).
3. **Estimation errors** per entry, against ``info["true_observation"]`` (RMS error in % of
   the true signal's RMS), under the Kalman sky-hook and the integrated sky-hook, on the
   standard road and in each cell.
4. **Faults**: the return with seeded sensor faults (1 per sensor per second, 0.2 s each:
   the fallback force, 0 N, while any reading is invalid) against the fault-free return.

Run ``python -m benchmarks.partial_observability``; writes
``results/bench/partial_observability.md`` and ``.json``. ``--seed 2000`` gives the same on
validation roads (what settings were chosen on).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from agents import Skyhook
from agents.controllers.estimators import Estimated, integrated_skyhook
from agents.evaluation.episodes import evaluate
from agents.evaluation.partial_observability import (
    estimation_errors,
    partial_observability,
    partial_observability_table,
    sensor_controllers,
)
from agents.evaluation.scenarios import robustness_scenarios
from agents.seeds import EVAL_SEED
from agents.training.policy import one_torch_thread
from agents.training.runs import load_pretrained
from mr_suspension_env.sensors import Sensors

METRICS = ("rms_body_acc", "rms_tire_load", "rms_susp_defl")
FAULTS = Sensors(fault_rate=1.0, fault_duration=0.2)


def standard(n_roads: int, seed: int, with_bound: bool) -> list[dict]:
    bound_return = None
    if with_bound:
        from agents.evaluation.oracle import bound

        bound_return = bound(n_roads, seed)["mean_return"]
    return partial_observability(load_pretrained, n_roads, seed, bound_return)


def robustness(n_roads: int, seed: int, sensors: Sensors | None) -> dict[str, dict]:
    """The robustness cells on the env's ``sensors`` (default the defaults), every estimator
    tuned for the default sensors: a car's filter is designed for its nominal parts."""
    pols = sensor_controllers(load_pretrained)
    env = {} if sensors is None else {"sensors": Sensors.coerce(sensors).as_dict()}
    out = {}
    cells = {"nominal": {}, **{k: v for k, v in robustness_scenarios().items() if k != "nominal"}}
    for label, kwargs in cells.items():
        out[label] = {name: evaluate(p, n_roads, seed, **kwargs, **env) for name, p in pols.items()}
    return out


def errors(n_roads: int, seed: int) -> dict[str, dict]:
    cells = {"standard": {}, **robustness_scenarios()}
    cells.pop("nominal", None)
    pols = {
        "Kalman": Estimated(Skyhook(2000)),
        "integrated": integrated_skyhook(),
    }
    return {
        label: {name: estimation_errors(p, n_roads, seed, **kw) for name, p in pols.items()}
        for label, kw in cells.items()
    }


def faults(n_roads: int, seed: int) -> dict[str, dict]:
    out = {}
    for name, p in sensor_controllers(load_pretrained).items():
        # the same controller and estimator design; the env's sensors now fail
        faulty = Estimated(p.controller, type(p.estimator)(sensors=FAULTS))
        out[name] = {
            "clean": evaluate(p, n_roads, seed)["mean_return"],
            "faults": evaluate(faulty, n_roads, seed)["mean_return"],
        }
    return out


def _pct(a: float, b: float) -> str:
    x = 100.0 * (a / b - 1.0)
    return f"**{x:+.2f}**" if x > 0 else f"{x:+.2f}"


def markdown(res: dict) -> str:
    lines: list[str] = []
    if res.get("standard"):
        lines += ["## Standard benchmark", "", partial_observability_table(res["standard"])]
    for key, title in (
        ("robustness", "Robustness (default sensors)"),
        ("robustness_x2", "Robustness, twice the noise and the delay"),
    ):
        table = res.get(key)
        if not table:
            continue
        ref = "sky-hook, Kalman filter"
        others = [n for n in next(iter(table.values())) if n != ref]
        lines += ["", f"## {title}", ""] if lines else [f"## {title}", ""]
        lines.append(
            "Body acceleration / tire load / travel RMS in % of the Kalman sky-hook's "
            "(**bold**: worse)."
        )
        lines.append("")
        lines.append("| cell | " + " | ".join(others) + " |")
        lines.append("|---|" + "---:|" * len(others))
        for cell, d in table.items():
            cols = [" / ".join(_pct(d[n][m], d[ref][m]) for m in METRICS) for n in others]
            lines.append(f"| {cell} | " + " | ".join(cols) + " |")
    err = res.get("errors")
    if err:
        lines += ["", "## Estimation errors (RMS error, % of the true RMS)", ""]
        kf_keys = list(err["standard"]["Kalman"])
        head = " | ".join(f"KF {k}" for k in kf_keys)
        lines.append(f"| cell | {head} | integ. body_vel | integ. susp_vel |")
        lines.append("|---|" + "---:|" * (len(kf_keys) + 2))
        for cell, d in err.items():
            kf = " | ".join(f"{100 * d['Kalman'][k]['relative']:.1f}" for k in kf_keys)
            ig = " | ".join(
                f"{100 * d['integrated'][k]['relative']:.1f}" for k in ("body_vel", "susp_vel")
            )
            lines.append(f"| {cell} | {kf} | {ig} |")
    f = res.get("faults")
    if f:
        lines += ["", "## Faults (1 per sensor per second, 0.2 s each)", ""]
        lines.append("| policy | return, no faults | return, faults | change |")
        lines.append("|---|---:|---:|---:|")
        for name, d in f.items():
            change = _pct(-d["faults"], -d["clean"])
            lines.append(f"| {name} | {d['clean']:.5g} | {d['faults']:.5g} | {change} % |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-roads", type=int, default=20)
    ap.add_argument("--seed", type=int, default=EVAL_SEED)
    ap.add_argument("--no-bound", action="store_true", help="skip the clairvoyant bound")
    ap.add_argument(
        "--only", choices=("standard", "robustness", "errors", "faults"), action="append"
    )
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    args = ap.parse_args(argv)
    one_torch_thread()  # SB3 inference on a shared machine
    only = set(args.only or ("standard", "robustness", "errors", "faults"))
    t = time.perf_counter()
    res: dict = {"seed": args.seed, "n_roads": args.n_roads}
    if "standard" in only:
        res["standard"] = standard(args.n_roads, args.seed, not args.no_bound)
    if "robustness" in only:
        res["robustness"] = robustness(args.n_roads, args.seed, None)
        res["robustness_x2"] = robustness(args.n_roads, args.seed, Sensors().scaled(2.0, 2.0))
    if "errors" in only:
        res["errors"] = errors(args.n_roads, args.seed)
    if "faults" in only:
        res["faults"] = faults(args.n_roads, args.seed)
    md = markdown(res)
    print(md)
    print(f"\n({time.perf_counter() - t:.0f} s, seeds {args.seed}-{args.seed + args.n_roads - 1})")
    args.out.mkdir(parents=True, exist_ok=True)
    stem = "partial_observability" + ("" if args.seed == EVAL_SEED else f"_seed{args.seed}")
    (args.out / f"{stem}.md").write_text(md + "\n")
    (args.out / f"{stem}.json").write_text(json.dumps(res, indent=1, default=float))
    return res


if __name__ == "__main__":
    main()

"""Sim-to-real table: every controller designed or trained on the Bingham damper, on dampers
it was not designed for.

Scenarios, each on the standard benchmark (ISO 8608 class C at 20 m/s, 20 roads of 10 s,
evaluation seeds 10000-10019, :func:`agents.evaluate.compare`):

* ``bingham``: the Bingham damper the controllers were made for;
* ``bingham_lag``: the same with a 15 ms first-order lag between command and yield force
  (``QuarterCarParams(mr_time_constant=0.015)``);
* ``bouc_wen``: the modified Bouc-Wen damper (``damper="bouc_wen"``, the car's default scaling,
  see ``docs/bouc_wen.md``): hysteresis, pre-yield stiffness, a 5.3 ms voltage filter.

Policies: every baseline of :func:`agents.all_baselines` with its default gains, and the
shipped policies (:func:`agents.load_pretrained`: the generalist and the specialist). Each
metric (RMS body acceleration, dynamic tire load, suspension travel) is shown relative to the
passive car and to sky-hook on the same roads and damper (negative: better).

Run ``python -m benchmarks.sim_to_real``; writes ``results/bench/sim_to_real.md`` and
``.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from agents import all_baselines, load_pretrained
from agents.evaluate import EVAL_SEED, compare
from agents.training import one_torch_thread
from mr_suspension_env import QuarterCarParams

SCENARIOS = {
    "bingham": {},
    "bingham_lag": {"params": QuarterCarParams(mr_time_constant=0.015)},
    "bouc_wen": {"damper": "bouc_wen"},
}
LABELS = {
    "bingham": "(a) Bingham",
    "bingham_lag": "(b) Bingham, 15 ms lag",
    "bouc_wen": "(c) Bouc-Wen",
}
METRICS = {
    "rms_body_acc": ("body acc", 1.0, "m/s²"),
    "rms_tire_load": ("tire load", 1.0, "N"),
    "rms_susp_defl": ("travel", 1e3, "mm"),
}


def policies() -> dict:
    one_torch_thread()  # SB3 inference on a shared machine
    out = dict(all_baselines())
    out["shipped generalist"] = load_pretrained()
    out["shipped specialist (SAC)"] = load_pretrained("specialist")
    return out


def run(n_roads: int = 20, seed: int = EVAL_SEED) -> dict[str, list[dict]]:
    pols = policies()
    return {name: compare(pols, n_roads=n_roads, seed=seed, **kw) for name, kw in SCENARIOS.items()}


def _pct(value: float, ref: float) -> str:
    return f"{100.0 * (value / ref - 1.0):+.1f} %"


def to_markdown(results: dict[str, list[dict]]) -> str:
    head = "| damper | policy | " + " | ".join(
        f"{label} RMS ({unit}) | vs passive | vs sky-hook" for label, _, unit in METRICS.values()
    )
    lines = [head + " |", "|" + "---|" * (2 + 3 * len(METRICS))]
    for scen, rows in results.items():
        by = {r["policy"]: r for r in rows}
        for r in rows:
            cells = [LABELS[scen], r["policy"]]
            for key, (_, scale, _) in METRICS.items():
                cells += [
                    f"{scale * r[key]:.4g}",
                    _pct(r[key], by["passive"][key]),
                    _pct(r[key], by["skyhook"][key]),
                ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-roads", type=int, default=20)
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    args = ap.parse_args(argv)
    t = time.perf_counter()
    results = run(args.n_roads)
    md = to_markdown(results)
    print(md)
    print(f"\n({time.perf_counter() - t:.0f} s)")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sim_to_real.md").write_text(md + "\n")
    (args.out / "sim_to_real.json").write_text(json.dumps(results, indent=1, default=float))
    return results


if __name__ == "__main__":
    main()

"""Sim-to-real table: every controller designed or trained on the Bingham damper, on dampers
it was not designed for.

Scenarios (:data:`agents.evaluation.scenarios.SIM_TO_REAL`), each on the standard benchmark (ISO
8608 class C at 20 m/s, 20 roads of 10 s, evaluation seeds 10000-10019,
:func:`agents.evaluation.scenarios.sim_to_real`):

* ``bingham``: the Bingham damper the controllers were made for;
* ``bingham_lag``: the same with a 15 ms first-order lag between command and yield force
  (``QuarterCarParams(mr_time_constant=0.015)``);
* ``bouc_wen``: the modified Bouc-Wen damper (``damper="bouc_wen"``, the car's default scaling,
  see ``docs/bouc_wen.md``): hysteresis, pre-yield stiffness, a 5.3 ms voltage filter.

Policies: every baseline of :func:`agents.all_baselines` with its default gains, the
shipped policies (:func:`agents.load_pretrained`: the generalist, the specialist and the
preview policy, the last with the road preview it was trained with), and
the generalist behind :class:`agents.controllers.compensation.StatePredictor` with its horizon for
late dampers (:data:`agents.controllers.compensation.LATE_DAMPER_HORIZON`, chosen on validation
roads by ``experiments.prediction``; on the prompt damper (a) it is meant to run without it, and the
row shows what prediction would cost there). Each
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
from agents.controllers.compensation import LATE_DAMPER_HORIZON, StatePredictor
from agents.evaluation.scenarios import sim_to_real
from agents.evaluation.tables import sim_to_real_table
from agents.seeds import EVAL_SEED
from agents.training.policy import one_torch_thread


def policies() -> dict:
    one_torch_thread()  # SB3 inference on a shared machine
    out = dict(all_baselines())
    out["shipped generalist"] = load_pretrained()
    horizon_ms = round(LATE_DAMPER_HORIZON * 1e3, 3)
    out[f"shipped generalist, {horizon_ms:g} ms prediction"] = StatePredictor(load_pretrained())
    out["shipped specialist (SAC)"] = load_pretrained("specialist")
    out["shipped preview policy"] = load_pretrained("preview")  # reads the road 4 m ahead
    return out


def run(n_roads: int = 20, seed: int = EVAL_SEED) -> dict[str, list[dict]]:
    return sim_to_real(policies(), n_roads=n_roads, seed=seed)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-roads", type=int, default=20)
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    args = ap.parse_args(argv)
    t = time.perf_counter()
    results = run(args.n_roads)
    md = sim_to_real_table(results)
    print(md)
    print(f"\n({time.perf_counter() - t:.0f} s)")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sim_to_real.md").write_text(md + "\n")
    (args.out / "sim_to_real.json").write_text(json.dumps(results, indent=1, default=float))
    return results


if __name__ == "__main__":
    main()

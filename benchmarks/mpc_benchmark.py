"""MPC on the standard benchmark, in the robustness cells and on the mismatched dampers.

    python -m benchmarks.mpc_benchmark [n_roads]     # default 20 evaluation roads; ~10 min

Policies: passive, sky-hook, clipped LQR, ``MPC()`` (causal), ``MPC(preview=True)``, and the
shipped ``load_pretrained("preview")`` and ``load_pretrained("generalist")``, all through
:func:`agents.evaluation.episodes.compare` on the same evaluation roads (seeds ``EVAL_SEED`` + i).
Prints

1. the standard benchmark with the clairvoyant bound's row (:func:`agents.evaluation.oracle.bound`,
read
   from ``results/oracle`` when cached) and the share of the sky-hook -> bound gap each policy
   closes; body acceleration, tire load and travel RMS in % of sky-hook's;
2. the robustness cells (:func:`agents.evaluation.scenarios.robustness_scenarios`): per cell the
   cost
   (``-mean_return``) in % of sky-hook's in that cell, every controller keeping its design;
3. the dampers of :data:`agents.evaluation.scenarios.SIM_TO_REAL` (Bingham, 15 ms lag, Bouc-Wen):
the same
   cost ratio and :func:`agents.evaluation.tables.sim_to_real_table`.

Writes the rows to ``results/mpc/`` (CSV and JSON).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import sys  # noqa: E402
import time  # noqa: E402

from agents import seeds  # noqa: E402
from agents.controllers.baselines import ClippedLQR, Passive, Skyhook  # noqa: E402
from agents.controllers.mpc import benchmark_policies  # noqa: E402
from agents.evaluation.episodes import compare  # noqa: E402
from agents.evaluation.scenarios import (  # noqa: E402
    SIM_TO_REAL,
    robustness,
    robustness_scenarios,
)
from agents.evaluation.tables import (  # noqa: E402
    CORE_METRICS,
    save_results,  # noqa: E402
    sim_to_real_table,
)

OUT = "results/mpc"


def policies() -> dict:
    from agents.training.policy import one_torch_thread
    from agents.training.runs import load_pretrained

    one_torch_thread()
    return {
        "passive": Passive(),
        "skyhook": Skyhook(),
        "clipped_lqr": ClippedLQR(),
        **benchmark_policies(),
        "learned_preview": load_pretrained("preview"),
        "learned_generalist": load_pretrained("generalist"),
    }


def vs_skyhook_table(rows: list[dict], gap: bool) -> str:
    sky = next(r for r in rows if r["policy"] == "skyhook")
    head = "| policy | body acc | tire load | travel | return |" + (" gap closed |" if gap else "")
    lines = [
        head + "\n|---|" + "---:|" * (5 if gap else 4) + "\n"
        "| (vs sky-hook, %) | RMS | RMS | RMS | (cost vs sky-hook) |" + (" |" if gap else "")
    ]
    for r in rows:
        cells = [f"{100 * (r[k] / sky[k] - 1):+.1f}" for k in CORE_METRICS]
        cells.append(
            f"{r['mean_return']:.1f} ({100 * (r['mean_return'] / sky['mean_return'] - 1):+.1f})"
        )
        if gap:
            cells.append(f"{r['gap_closed']:.3f}")
        lines.append(f"| {r['policy']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def cost_pivot(rows: list[dict]) -> str:
    """Scenario x policy: cost (-return) in % of sky-hook's in the same scenario."""
    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    names = [n for n in dict.fromkeys(r["policy"] for r in rows) if n != "skyhook"]
    by = {(r["scenario"], r["policy"]): r["mean_return"] for r in rows}
    lines = ["| cost vs sky-hook (%) | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for s in scen:
        sky = by[s, "skyhook"]
        lines.append(
            f"| {s} | " + " | ".join(f"{100 * (by[s, n] / sky - 1):+.1f}" for n in names) + " |"
        )
    return "\n".join(lines)


def main(n_roads: int = 20) -> None:
    from agents.evaluation.oracle import bound, bound_rows

    seed = seeds.check("evaluation", seeds.EVAL_SEED, n_roads, name="n_roads")
    pols = policies()
    t0 = time.perf_counter()
    rows = bound_rows(compare(pols, n_roads=n_roads, seed=seed), bound(n_roads, seed))
    save_results(rows, OUT, "benchmark")
    print(f"## Standard benchmark (class C, 20 m/s, {n_roads} evaluation roads, seeds {seed}+)\n")
    print(vs_skyhook_table(rows, gap=True))
    print(f"\n({time.perf_counter() - t0:.0f} s)\n", flush=True)

    t0 = time.perf_counter()
    rob = robustness(pols, n_roads=n_roads, seed=seed, scenarios=robustness_scenarios())
    save_results(rob, OUT, "robustness")
    print("## Robustness cells (each controller keeps its design)\n")
    print(cost_pivot(rob))
    print(f"\n({time.perf_counter() - t0:.0f} s)\n", flush=True)

    t0 = time.perf_counter()
    dampers = {
        name: compare(pols, n_roads=n_roads, seed=seed, **kw) for name, kw in SIM_TO_REAL.items()
    }
    flat = [{"scenario": name, **r} for name, rs in dampers.items() for r in rs]
    save_results(flat, OUT, "dampers")
    print("## Damper mismatch\n")
    print(cost_pivot(flat))
    print()
    print(sim_to_real_table(dampers))
    print(f"\n({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))

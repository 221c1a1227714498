"""The benchmark's tables: metric columns, Markdown formatting and the CSV/JSON files of
:mod:`agents.evaluation.episodes`'s rows (re-exported there)."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mr_suspension_env.layout import METRICS

__all__ = [
    "BENCHMARK_METRICS",
    "BUMP_METRICS",
    "CORE_METRICS",
    "SIM_TO_REAL_LABELS",
    "format_pivot",
    "format_table",
    "save_results",
    "sim_to_real_table",
]

# The three costs a controller trades against each other (comfort, road holding, travel): the
# Pareto test, the robustness pivots and the sim-to-real table are over these.
CORE_METRICS = tuple(f"rms_{m}" for m in METRICS)  # the reward's outputs, in its order

# metric key -> column label (with unit) of the benchmark table
BENCHMARK_METRICS = {
    "rms_body_acc": "body acc RMS (m/s²)",
    "rms_body_acc_wk": "body acc Wk RMS (m/s²)",
    "rms_tire_load": "dyn. tire load RMS (N)",
    "tire_load_ratio": "tire load ratio (-)",
    "rms_susp_defl": "susp. defl. RMS (mm)",
    "peak_susp_defl": "susp. defl. peak (mm)",
    "rms_wheel_acc": "wheel acc RMS (m/s²)",
    "mean_return": "mean return (-)",
}
BUMP_METRICS = {
    "peak_body_acc": "peak body acc (m/s²)",
    "peak_susp_defl": "peak susp. defl. (mm)",
    "peak_tire_load": "peak dyn. tire load (N)",
    "settling_time": "settling time (s)",
}
# shown in mm in the tables (values stay in m in the rows)
_MM = {"rms_susp_defl", "peak_susp_defl"}

SIM_TO_REAL_LABELS = {
    "bingham": "(a) Bingham",
    "bingham_lag": "(b) Bingham, 15 ms lag",
    "bouc_wen": "(c) Bouc-Wen",
}


_SIM_TO_REAL_METRICS = dict(
    zip(
        CORE_METRICS,
        (("body acc", 1.0, "m/s²"), ("tire load", 1.0, "N"), ("travel", 1e3, "mm")),
        strict=True,
    )
)


def sim_to_real_table(results: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    """Markdown of :func:`sim_to_real`: per damper and policy the RMS of body acceleration,
    dynamic tire load and suspension travel, each relative to passive and to sky-hook on the
    same damper and roads (negative: better)."""

    head = "| damper | policy | " + " | ".join(
        f"{label} RMS ({unit}) | vs passive | vs sky-hook"
        for label, _, unit in _SIM_TO_REAL_METRICS.values()
    )
    lines = [head + " |", "|" + "---|" * (2 + 3 * len(_SIM_TO_REAL_METRICS))]
    for scen, rows in results.items():
        by = {r["policy"]: r for r in rows}
        for r in rows:
            cells = [SIM_TO_REAL_LABELS.get(scen, scen), r["policy"]]
            for key, (_, scale, _) in _SIM_TO_REAL_METRICS.items():
                cells += [
                    f"{scale * r[key]:.4g}",
                    f"{r[f'{key}_vs_passive_pct']:+.1f} %",  # compare()'s, against "passive"
                    f"{100.0 * (r[key] / by['skyhook'][key] - 1.0):+.1f} %",
                ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(row: Mapping[str, Any], key: str) -> str:
    value = row[key]
    scale = 1e3 if key in _MM else 1.0
    text = "inf" if math.isinf(value) else f"{value * scale:.4g}"
    pct = row.get(f"{key}_vs_passive_pct")
    if pct is not None and math.isfinite(pct) and row.get("policy") != "passive":
        text += f" ({pct:+.1f} %)"
    return text


def format_table(
    rows: Sequence[Mapping[str, Any]], columns: Mapping[str, str] | None = None
) -> str:
    """Markdown table, one row per policy; cells ``value (+x.x % vs passive)``.

    ``columns`` maps row keys to headers (default :data:`BENCHMARK_METRICS`, or
    :data:`BUMP_METRICS` for :func:`bump_test` rows). Deflections are shown in mm.
    """
    if columns is None:
        columns = BENCHMARK_METRICS if "rms_body_acc" in rows[0] else BUMP_METRICS
    lines = [
        "| policy | " + " | ".join(columns.values()) + " |",
        "|---|" + "---:|" * len(columns),
    ]
    for row in rows:
        cells = [_cell(row, k) for k in columns]
        lines.append(f"| {row['policy']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_pivot(rows: Sequence[Mapping[str, Any]], metric: str) -> str:
    """Markdown table of :func:`robustness` rows: scenario x policy, cells ``metric`` in % vs
    passive in the same scenario."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    names = [n for n in dict.fromkeys(r["policy"] for r in rows) if n != "passive"]
    cell = {(r["scenario"], r["policy"]): r[f"{metric}_vs_passive_pct"] for r in rows}
    lines = [
        f"| {metric} vs passive (%) | " + " | ".join(names) + " |",
        "|---|" + "---:|" * len(names),
    ]
    for s in scenarios:
        lines.append(f"| {s} | " + " | ".join(f"{cell[s, n]:+.1f}" for n in names) + " |")
    return "\n".join(lines)


def save_results(rows: Sequence[Mapping[str, Any]], directory, name: str = "benchmark") -> Path:
    """Write ``rows`` to ``directory/name.csv`` and ``directory/name.json``; returns the
    directory."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / f"{name}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    with open(out / f"{name}.json", "w") as f:
        # inf (a bump that never settles) is not JSON: store it as null
        clean = [{k: _json_value(v) for k, v in r.items()} for r in rows]
        json.dump(clean, f, indent=2)
    return out


def _json_value(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v

"""Verdicts: whether a policy beats another (Pareto on the three costs), its margins over
sky-hook and the best baseline in a learning-curve row, and the rank by which a run keeps its
best evaluation. Plain data in, numbers out: no torch, no SB3."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from agents.evaluation.episodes import all_baselines
from agents.evaluation.tables import CORE_METRICS

__all__ = [
    "BEST_BY",
    "SHORT",
    "check_best_by",
    "dominates_skyhook",
    "first_dominance",
    "pareto_dominates",
    "return_margin",
    "selection_rank",
    "smallest_margin",
    "verdict",
]

# How keep_best ranks a run's evaluations (agents.evaluation.verdict.selection_rank), the first the
# default.
BEST_BY = ("return", "margin")
# metric key -> the short name of its "% vs sky-hook" column in a learning curve
SHORT = {key: key.removeprefix("rms_") for key in CORE_METRICS}


def check_best_by(best_by: Any) -> None:
    """``ValueError`` unless ``best_by`` is one of :data:`BEST_BY`."""
    if best_by not in BEST_BY:
        raise ValueError(f"best_by must be one of {', '.join(BEST_BY)}, got {best_by!r}")


def dominates_skyhook(row: Mapping[str, float]) -> bool:
    """Whether a learning-curve row's policy is better than sky-hook on all three metrics
    (every ``*_vs_skyhook_pct`` below 0)."""
    return all(row[f"{short}_vs_skyhook_pct"] < 0 for short in SHORT.values())


def smallest_margin(row: Mapping[str, float]) -> float:
    """The least of a learning-curve row's three improvements over sky-hook, in % (positive
    when it :func:`dominates_skyhook`: the metric it beats sky-hook on by the least)."""
    return -max(row[f"{short}_vs_skyhook_pct"] for short in SHORT.values())


def return_margin(row: Mapping[str, float]) -> float:
    """How far a learning-curve row's return is above the best baseline's on the same roads
    (``best_baseline_return``), in % of that baseline's cost (-return); NaN for a curve
    written before the column existed."""
    best = row.get("best_baseline_return", math.nan)
    return 100.0 * (1.0 - row["mean_return"] / best)  # both returns are negative


def selection_rank(row: Mapping[str, float], best_by: str = "return") -> tuple[int, float]:
    """The key keep_best maximises over a run's evaluations (learning-curve rows).

    ``best_by="return"``: one that :func:`dominates_skyhook` before one that does not, then
    the higher mean return. ``"margin"``: the largest of the smallest of four margins, the
    three of :func:`smallest_margin` (each metric against sky-hook) and the
    :func:`return_margin` (the return against the best baseline's): the policy furthest
    inside the region where it beats sky-hook on all three metrics *and* every baseline's
    return, the two things the multi-seed table checks (a curve without the baselines'
    column: the three metric margins alone)."""
    check_best_by(best_by)
    if best_by == "return":
        return int(dominates_skyhook(row)), row["mean_return"]
    margin = smallest_margin(row)
    ret = return_margin(row)
    if not math.isnan(ret):
        margin = min(margin, ret)
    return int(margin > 0), margin


def first_dominance(curve: Sequence[Mapping[str, float]]) -> tuple[int, float] | None:
    """``(timesteps, train_seconds)`` of the first learning-curve row that
    :func:`dominates_skyhook`, or None."""
    for row in curve:
        if dominates_skyhook(row):
            return int(row["timesteps"]), float(row["train_seconds"])
    return None


def pareto_dominates(row: Mapping[str, float], other: Mapping[str, float]) -> bool:
    """Whether ``row`` is no worse than ``other`` on every :data:`CORE_METRICS` cost and
    better on at least one."""
    return all(row[k] <= other[k] for k in CORE_METRICS) and any(
        row[k] < other[k] for k in CORE_METRICS
    )


def verdict(rows: Sequence[Mapping[str, Any]], name: str) -> str:
    """Pareto check of ``name`` against sky-hook and the return ranking against the baselines
    among ``rows``; a behaviour-cloning teacher (row ``"bc_teacher"``) on its own line."""
    by = {r["policy"]: r for r in rows}
    me, sky = by[name], by["skyhook"]
    baselines = [by[b] for b in all_baselines() if b in by]
    best = max(baselines, key=lambda r: r["mean_return"])
    higher = me["mean_return"] > best["mean_return"]
    dominates = pareto_dominates(me, sky)
    lines = [
        f"{name} vs skyhook: "
        + ", ".join(f"{k} {100 * (me[k] / sky[k] - 1):+.2f} %" for k in CORE_METRICS)
        + f" -> {'Pareto-dominates' if dominates else 'does NOT Pareto-dominate'}",
        f"{name} mean return {me['mean_return']:.1f}; best of the {len(baselines)} baselines "
        f"{best['policy']} {best['mean_return']:.1f} -> "
        + ("higher than every baseline" if higher else "NOT higher than every baseline"),
        f"{name} vs passive: body acc {me['rms_body_acc_vs_passive_pct']:+.2f} %, "
        f"susp. defl. {me['rms_susp_defl_vs_passive_pct']:+.2f} % (skyhook "
        f"{sky['rms_susp_defl_vs_passive_pct']:+.2f} %)",
    ]
    if "bc_teacher" in by:
        t = by["bc_teacher"]
        lines.append(
            f"{name} vs its behaviour-cloning teacher: cost (-return) "
            f"{100 * (me['mean_return'] / t['mean_return'] - 1):+.2f} %, "
            + ", ".join(f"{k} {100 * (me[k] / t[k] - 1):+.2f} %" for k in CORE_METRICS)
        )
    return "\n".join(lines)

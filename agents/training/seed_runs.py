"""Results over many training seeds, reported the way deep-RL results now must be (Agarwal et
al. 2021, "Deep Reinforcement Learning at the Edge of the Statistical Precipice"): the
interquartile mean (IQM) of the final scores with a 95 % bootstrap confidence interval, the
share of seeds that reach a goal (here: Pareto-dominating sky-hook), and learning curves as
the mean over seeds with a 95 % bootstrap band.

For one task, rliable's IQM and its stratified bootstrap reduce to ``scipy.stats.trim_mean``
(25 % cut at each end) and ``scipy.stats.bootstrap`` over the runs (percentile intervals), which
is what this module calls: the same statistics without rliable's extra dependencies.

``train.py seeds`` drives :func:`train_seeds` (one subprocess per seed, ``jobs`` at a time,
each with one torch thread) and :func:`seed_rows` (the standard benchmark of every seed's
final policy). The training and its learning curves use training and validation roads only;
the evaluation roads are read once, by :func:`seed_rows`, after every seed has finished.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import scipy.stats

from . import seeds
from .config import REPO_ROOT, check_best_by
from .errors import UserError
from .tables import CORE_METRICS

__all__ = [
    "SHORT",
    "curve_band",
    "dominates_skyhook",
    "first_dominance",
    "format_seed_table",
    "interval",
    "iqm",
    "return_margin",
    "run_seeds",
    "seed_rows",
    "selection_rank",
    "smallest_margin",
    "summary",
    "train_seeds",
]

# metric key -> the short name of its "% vs sky-hook" column in a learning curve
SHORT = {key: key.removeprefix("rms_") for key in CORE_METRICS}


def iqm(values: Sequence[float]) -> float:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        raise ValueError("iqm of no values")
    return float(scipy.stats.trim_mean(values, 0.25))


_VECTORISED: dict[Callable, Callable] = {
    iqm: lambda x, axis: scipy.stats.trim_mean(x, 0.25, axis=axis),
    np.mean: lambda x, axis: np.mean(x, axis=axis),
}


def interval(
    values: Sequence[float],
    statistic: Callable[[np.ndarray], float] = iqm,
    confidence: float = 0.95,
    n_resamples: int = 10_000,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of ``statistic`` over ``values`` (the runs),
    resampled with ``scipy.stats.bootstrap``; ``(nan, nan)`` for fewer than two values or when
    every value is the same (no spread to resample)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    values = np.asarray(values, dtype=float)
    if values.size < 2 or np.all(values == values[0]):
        return math.nan, math.nan
    # the two statistics used here have a vectorised form over the resamples, the same
    # numbers 100x faster than one call per resample; any other is called per resample
    vectorised = _VECTORISED.get(statistic)
    res = scipy.stats.bootstrap(
        (values,),
        statistic if vectorised is None else vectorised,
        vectorized=vectorised is not None,
        confidence_level=confidence,
        n_resamples=n_resamples,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def curve_band(
    curves: Sequence[Sequence[Mapping[str, float]]],
    key: str,
    confidence: float = 0.95,
    n_resamples: int = 2_000,
) -> dict[str, np.ndarray]:
    """Mean over runs of column ``key`` of learning curves (rows of ``learning_curve.csv``) at
    the steps every curve has, with a bootstrap band of the mean at each step.

    Returns arrays ``timesteps``, ``mean``, ``low``, ``high``.
    """
    if not curves:
        raise ValueError("curve_band needs at least one learning curve")
    common = set.intersection(*({int(r["timesteps"]) for r in c} for c in curves))
    steps = np.array(sorted(common))
    table = np.array([[{int(r["timesteps"]): r[key] for r in c}[s] for s in steps] for c in curves])
    low, high = [], []
    for column in table.T:
        lo, hi = interval(column, np.mean, confidence, n_resamples)
        low.append(column.mean() if math.isnan(lo) else lo)
        high.append(column.mean() if math.isnan(hi) else hi)
    return {
        "timesteps": steps,
        "mean": table.mean(axis=0),
        "low": np.array(low),
        "high": np.array(high),
    }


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


def train_seeds(
    out: Path,
    seed_list: Sequence[int],
    train_args: Sequence[str] = (),
    jobs: int | None = None,
    log: Callable[[str], None] = print,
) -> dict[int, Path]:
    """Train one run per seed, ``python train.py --seed S --run-dir out/seedS`` plus
    ``train_args``, ``jobs`` processes at a time (default: one per CPU, at most one per seed).
    Each run's output goes to ``out/seedS.log``. Raises :class:`UserError` naming the seeds
    whose training failed (their logs say why); the others are kept."""
    for s in seed_list:
        seeds.check("training", s, name="--seed")
    jobs = min(len(seed_list), jobs or os.cpu_count() or 1)
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

    def one(seed: int) -> tuple[int, int, float]:
        run_dir = out / f"seed{seed}"
        cmd = [sys.executable, str(REPO_ROOT / "train.py"), "--seed", str(seed)]
        cmd += ["--run-dir", str(run_dir), "--no-progress", "--no-benchmark", *train_args]
        start = time.perf_counter()
        with open(out / f"seed{seed}.log", "w") as f:
            rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=env).returncode
        return seed, rc, time.perf_counter() - start

    failed = []
    with ThreadPoolExecutor(jobs) as pool:
        for seed, rc, seconds in pool.map(one, seed_list):
            log(f"seed {seed}: {'done' if rc == 0 else f'FAILED (exit {rc})'} in {seconds:.0f} s")
            if rc != 0:
                failed.append(seed)
    if failed:
        raise UserError(
            f"training failed for seed(s) {failed}; see {out}/seed<S>.log (the other runs are kept)"
        )
    return {s: out / f"seed{s}" for s in seed_list}


def seed_rows(
    run_dirs: Mapping[int, Path],
    n_roads: int = 20,
    seed: int = seeds.EVAL_SEED,
    log: Callable[[str], None] = print,
) -> tuple[list[dict[str, Any]], dict[str, dict[str, float]]]:
    """Every run's policy (its ``best/`` one when the run kept one, else its final one) and
    every baseline on the standard benchmark (``n_roads``
    roads from ``seed``, default the evaluation roads), one row per run: its metrics, each in
    % against sky-hook, its mean return, whether it Pareto-dominates sky-hook, whether its
    return beats every baseline's, and the steps and training seconds to its first dominance
    on its validation learning curve. Returns ``(rows, baseline scores)``."""
    from .callbacks import read_learning_curve
    from .evaluate import all_baselines, evaluate
    from .runs import load_policy

    baselines = {
        name: evaluate(p, n_roads=n_roads, seed=seed) for name, p in all_baselines().items()
    }
    sky = baselines["skyhook"]
    best_baseline = max(b["mean_return"] for b in baselines.values())
    rows = []
    for s, run_dir in run_dirs.items():
        # the policy the run kept (its best validation evaluation) when it kept one
        chosen = run_dir / "best" if (run_dir / "best" / "model.zip").is_file() else run_dir
        scores = evaluate(load_policy(chosen), n_roads=n_roads, seed=seed)
        row: dict[str, Any] = {"seed": s}
        for key, short in SHORT.items():
            row[f"{short}_vs_skyhook_pct"] = 100.0 * (scores[key] / sky[key] - 1.0)
        row["mean_return"] = scores["mean_return"]
        row["dominates_skyhook"] = all(scores[k] < sky[k] for k in CORE_METRICS)
        row["beats_every_baseline"] = scores["mean_return"] > best_baseline
        curve_path = run_dir / "learning_curve.csv"
        curve = read_learning_curve(curve_path) if curve_path.exists() else []
        first = first_dominance(curve)
        row["steps_to_dominance"] = None if first is None else first[0]
        row["seconds_to_dominance"] = None if first is None else first[1]
        row["train_seconds"] = curve[-1]["train_seconds"] if curve else math.nan
        rows.append(row)
        log(
            f"seed {s}: return {row['mean_return']:.1f}, "
            f"{'dominates' if row['dominates_skyhook'] else 'does not dominate'} sky-hook"
        )
    return rows, baselines


def summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Across the runs: the share that dominate sky-hook and that beat every baseline's
    return, and the IQM with its 95 % bootstrap interval of the return and of each metric's %
    against sky-hook."""
    out: dict[str, Any] = {
        "runs": len(rows),
        "dominating": sum(bool(r["dominates_skyhook"]) for r in rows),
        "beating_every_baseline": sum(bool(r["beats_every_baseline"]) for r in rows),
    }
    for key in ("mean_return", *(f"{s}_vs_skyhook_pct" for s in SHORT.values())):
        values = [r[key] for r in rows]
        out[key] = {"iqm": iqm(values), "ci95": interval(values)}
    return out


def format_seed_table(rows: Sequence[Mapping[str, Any]], stats: Mapping[str, Any]) -> str:
    """Markdown: one row per seed, then the IQM [95 % CI] row and the shares."""

    def pct(v: float) -> str:
        return f"{v:+.2f}"

    def ci(entry: Mapping[str, Any], fmt: Callable[[float], str]) -> str:
        lo, hi = entry["ci95"]
        band = "" if math.isnan(lo) else f" [{fmt(lo)}, {fmt(hi)}]"
        return f"{fmt(entry['iqm'])}{band}"

    def steps(r: Mapping[str, Any]) -> str:
        if r["steps_to_dominance"] is None:
            return "never"
        return f"{r['steps_to_dominance'] / 1e6:.2f} M / {r['seconds_to_dominance']:.0f} s"

    cols = [f"{s}_vs_skyhook_pct" for s in SHORT.values()]
    lines = [
        "| seed | body acc vs sky-hook (%) | tire load vs sky-hook (%) | travel vs sky-hook (%) "
        "| return | dominates sky-hook | beats every baseline | first dominance (validation) "
        "| training (s) |",
        "|---|---:|---:|---:|---:|:-:|:-:|---:|---:|",
    ]
    for r in rows:
        cells = [pct(r[c]) for c in cols] + [f"{r['mean_return']:.1f}"]
        cells += ["yes" if r["dominates_skyhook"] else "**no**"]
        cells += ["yes" if r["beats_every_baseline"] else "**no**", steps(r)]
        cells += [f"{r['train_seconds']:.0f}"]
        lines.append(f"| {r['seed']} | " + " | ".join(cells) + " |")
    iqm_cells = [ci(stats[c], pct) for c in cols] + [ci(stats["mean_return"], lambda v: f"{v:.1f}")]
    n = stats["runs"]
    lines.append(
        "| **IQM [95 % CI]** | "
        + " | ".join(iqm_cells)
        + f" | {stats['dominating']}/{n} | {stats['beating_every_baseline']}/{n} | | |"
    )
    return "\n".join(lines)


def run_seeds(
    out: str | Path | None,
    seed_list: Sequence[int],
    algo: str,
    train_args: Sequence[str],
    jobs: int | None,
    n_roads: int,
    kind: str = "evaluation",
    no_train: bool = False,
    log: Callable[[str], None] = print,
    first_road: int | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """``train.py seeds``: train ``seed_list`` into ``out`` (default a fresh
    ``results/seeds-<algo>_N``; with ``no_train`` the runs already there), then benchmark each
    run's policy on ``n_roads`` roads of ``kind`` (``"validation"`` or ``"evaluation"``)
    from ``first_road`` (default the range's first), write ``out/seeds_<kind>.{csv,json,md}``
    (``seeds_<kind>_<first_road>`` from another first road) and log the table. Returns
    ``(rows, summary)``."""
    import json

    from .runs import fresh_run_dir
    from .tables import save_results

    default_road = seeds.RANGES[kind][0]
    first_road = default_road if first_road is None else first_road
    seeds.check(kind, first_road, n_roads, name="first_road")  # before any training
    start = time.perf_counter()
    if no_train:
        if out is None:
            raise UserError("--no-train needs --out, the folder of the seed runs")
        out = Path(out)
        run_dirs = {s: out / f"seed{s}" for s in seed_list}
        missing = [s for s, d in run_dirs.items() if not (d / "model.zip").is_file()]
        if missing:
            raise UserError(f"--no-train: no finished run of seed(s) {missing} in {out}/")
    else:
        out = Path(out) if out else fresh_run_dir(f"results/seeds-{algo}")
        if out.exists() and any(out.glob("seed*")):
            raise UserError(f"{out} already holds seed runs; pick another --out or --no-train")
        log(f"training {algo} seeds {seed_list[0]}-{seed_list[-1]} into {out}/")
        run_dirs = train_seeds(out, seed_list, train_args, jobs, log)
        log(f"trained {len(seed_list)} seeds in {time.perf_counter() - start:.0f} s")
    rows, baselines = seed_rows(run_dirs, n_roads, first_road, log)
    stats = summary(rows)
    table = format_seed_table(rows, stats)
    name = f"seeds_{kind}" + ("" if first_road == default_road else f"_{first_road}")
    save_results(rows, out, name)
    (out / f"{name}.json").write_text(json.dumps({"rows": rows, "summary": stats}, indent=2))
    (out / f"{name}.md").write_text(table + "\n")
    best = max(baselines, key=lambda b: baselines[b]["mean_return"])
    log(
        f"\n{algo}, {len(rows)} seeds, standard benchmark on {n_roads} {kind} roads "
        f"(seeds {first_road}-{first_road + n_roads - 1}):\n\n{table}\n\non these roads "
        f"sky-hook's return is {baselines['skyhook']['mean_return']:.1f}, the best "
        f"baseline's ({best}) {baselines[best]['mean_return']:.1f}"
    )
    log(f"\nresults in {out}/ (total {time.perf_counter() - start:.0f} s)")
    return rows, stats

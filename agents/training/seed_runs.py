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

from agents import seeds
from agents.errors import UserError
from agents.evaluation.statistics import interval, iqm
from agents.evaluation.tables import CORE_METRICS
from agents.evaluation.verdict import SHORT, first_dominance
from agents.training.config import REPO_ROOT

__all__ = [
    "format_seed_table",
    "run_seeds",
    "seed_rows",
    "summary",
    "train_seeds",
]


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
    from agents.evaluation.episodes import all_baselines, evaluate
    from agents.training.curves import read_learning_curve
    from agents.training.runs import load_policy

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

    from agents.evaluation.tables import save_results
    from agents.training.runs import fresh_run_dir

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

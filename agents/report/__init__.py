"""Figures and a Markdown report of a policy against the paper's passive and sky-hook cars.

``python train.py report [--model PATH]`` calls :func:`make_report`, which writes
``out_dir/report.md`` with PNG figures, the data behind the paper's Fig. 3 (``fig3_bode.csv``)
and a GIF of the env. Every number and curve is computed in the run by the project's own core,
env and controllers (nothing is copied from the paper), so the report is also a regression check
of the physics:

- ``fig3_bode.png``: ``|H1| = |X1/Y|`` and ``|H2| = |X2/Y|`` of the ideal linear sky-hook car
  for ``C_sky`` in :data:`C_SKY_BODE` (paper eqs. 14-15, Fig. 3), from
  :func:`mr_suspension_env.analysis.frequency_response`;
- ``fig5_8_time.png``: body acceleration, suspension deflection, dynamic tire load and tire
  run-out of passive, sky-hook (paper eq. 17, 2000 N s/m) and the policy on one road (seed
  Figs. 5-8);
- ``psd_body_acc.png`` and ``rms_bars.png``: body-acceleration PSD with the ISO 2631-1 Wk
  weighting, and RMS / Wk-RMS bars, on the standard benchmark roads;
- ``pareto.png``: comfort against suspension travel for every baseline, the policy, a sweep
  of the sky-hook gain and the clairvoyant bound of :mod:`agents.evaluation.oracle` (the best
  yield-force sequence of each road, the road known in advance), which is also a row of the
  benchmark table with the share of the sky-hook → bound gap each controller closes;
- ``learning_curves.png``: validation return against environment steps of training runs
  (their ``learning_curve.csv``, :class:`agents.training.callbacks.BenchmarkCallback`), with
  sky-hook and passive on the same roads as lines;
- ``bump.png``: response to the 5 cm 1-cos bump of :func:`agents.evaluation.scenarios.bump_test`;
- ``bouc_wen_loops.png``: force-displacement and force-velocity loops of the modified Bouc-Wen
  MR damper (:class:`mr_suspension_env.dampers.BoucWen`) for the 2.5 Hz, 1.5 cm sine of
  Spencer et al. 1997 at 0, 0.75, 1.5 and 2.25 V;
- ``animation.gif``: the rendered env (``render_mode="rgb_array"``) driven by the policy.

The report also holds the sim-to-real table (:func:`agents.evaluation.scenarios.sim_to_real`): every
baseline and the policy, made for the Bingham damper, on that damper, with a 15 ms response
lag and on the Bouc-Wen damper, with the policy also behind
:class:`agents.controllers.compensation.StatePredictor` at its horizon for late dampers.

Three steps, one module each: :mod:`agents.report.simulate` runs every episode once and keeps
the traces (the PSD, the sky-hook sweep's 2000 N s/m point and the sim-to-real table's
Bingham damper reuse the benchmark's), :mod:`agents.report.draw` draws the figures from them
and :mod:`agents.report.write` writes the captions and the Markdown
(``tests/test_report.py::test_every_episode_runs_once`` counts the episodes).
"""

from __future__ import annotations

import shlex
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluation.episodes import all_baselines
from agents.report.draw import plot_learning_curves
from agents.report.simulate import BUMP, C_SKY_BODE, C_SKY_SWEEP, Budget
from agents.seeds import EVAL_SEED
from mr_suspension_env import EnvConfig

from . import draw, simulate, write

__all__ = [
    "BUMP",
    "C_SKY_BODE",
    "C_SKY_SWEEP",
    "find_learning_curves",
    "make_report",
    "plot_learning_curves",
]


def make_report(
    policy,
    out_dir: str | Path,
    n_roads: int = 20,
    policy_name: str = "learned",
    seconds: float | None = None,
    fast: bool = False,
    source: str | None = None,
    command: str | None = None,
    bound: bool | Mapping[str, Any] | None = None,
    curves: Mapping[str, str | Path | list] | None = None,
    curve_references: Mapping[str, float] | None = None,
) -> Path:
    """Write ``out_dir/report.md`` with its figures, all computed in this run.

    Parameters
    ----------
    policy
        Anything with SB3's ``predict(obs, state, episode_start, deterministic)`` taking raw
        observations ``(N, 9)`` and returning yield forces in N, ``(N, 1)``: the learned policy
        (:func:`agents.training.runs.load_policy`) or any controller of
        :mod:`agents.controllers.baselines`.
    out_dir : str or Path
        Created if missing; existing files of the same names are overwritten.
    n_roads : int
        Benchmark roads (ISO 8608 class C, 20 m/s, seeds ``EVAL_SEED + i``); 20 is the
        standard benchmark. At most 2 with ``fast``.
    policy_name : str
        Label of ``policy`` in figures and tables; must differ from the baselines' names.
    seconds : float, optional
        Length of each benchmark road, s. Default: the standard 10 s (2 s with ``fast``).
    fast : bool
        Tiny budget for tests: few, short roads, 3 sweep points, a coarse frequency grid, a
        1 s time window and a 0.4 s GIF. The numbers are then *not* the standard benchmark.
    source : str, optional
        Where ``policy`` came from (e.g. the ``--model`` directory), for the report's header.
        Default: the policy's class (and its SB3 model's).
    command : str, optional
        The command that produced the report. Default: this process's ``sys.argv``.
    bound : bool or mapping, optional
        The clairvoyant bound (:func:`agents.evaluation.oracle.bound`) as a benchmark row, a column
        of the share of the sky-hook → bound gap each controller closes, and a point of the Pareto
        figure. True: computed on the benchmark roads (minutes the first time for 20 roads,
        then read from its cache in ``results/oracle``); a mapping: a :func:`bound` result on
        exactly those roads (``n_roads`` roads of ``seconds`` from ``EVAL_SEED``); False: left
        out. Default: True, False with ``fast``.
    curves : mapping, optional
        Label (e.g. ``"PPO"``) → a ``learning_curve.csv``, the run folder holding one, or a
        list of them (the seeds of one recipe, drawn as their mean with a 95 % band), for the
        learning-curve figure (:func:`find_learning_curves` gathers them). Default: none; the
        report then says that it has no learning curve.
    curve_references : mapping, optional
        Name → return on the curves' validation roads, drawn as lines (e.g. the clairvoyant
        bound, from ``benchmarks.learning_curves``'s ``summary.json``).

    Returns
    -------
    Path
        ``out_dir/report.md``.
    """
    import matplotlib

    # Before pyplot is imported anywhere below: no display on the training machines.
    matplotlib.use("Agg")

    if policy_name in all_baselines():
        raise ValueError(f"policy_name must differ from the baselines' names, got {policy_name!r}")
    plan = simulate.budget(n_roads, seconds, fast)
    start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    optimum = _bound(not fast if bound is None else bound, plan)
    learning = {
        label: [_curve_file(p) for p in path]
        if isinstance(path, list | tuple)
        else _curve_file(path)
        for label, path in (curves or {}).items()
    }

    results = simulate.run(policy, policy_name, plan, optimum)

    draw.bode(out, results.bode)
    draw.time_responses(out, results)
    draw.psd(out, results)
    draw.rms_bars(out, results)
    draw.pareto(out, results)
    draw.bump(out, results)
    facts = {}
    if learning:
        facts = plot_learning_curves(learning, out / "learning_curves.png", curve_references)
    draw.bouc_wen(out, results.loops)
    draw.animation(out, results.animation)

    figures = [
        write.bode(results),
        write.time_responses(results),
        write.psd(results),
        write.rms_bars(results),
        write.pareto(results),
        write.bump(results),
        write.learning_curves(facts, learning),
        write.bouc_wen(results),
        write.animation(results),
    ]
    text = write.markdown(
        results,
        figures=figures,
        source=source or _describe(policy),
        command=command or "python " + shlex.join(sys.argv),
        fast=fast,
        seconds=time.perf_counter() - start,
    )
    path = out / "report.md"
    path.write_text(text)
    return path


def _bound(bound: bool | Mapping[str, Any], plan: Budget) -> Mapping[str, Any] | None:
    """The bound on the benchmark roads of ``plan``, or None; a given result is checked to
    be on those roads (a bound of other roads would be no bound of these)."""
    if bound is False:
        return None
    steps = round(plan.seconds / EnvConfig().control_dt)
    if bound is True:
        from agents.evaluation.oracle import (
            bound as compute,  # imports torch: only for a report with the bound
        )

        return compute(plan.n_roads, EVAL_SEED, episode_seconds=plan.seconds)
    if not isinstance(bound, Mapping):
        raise TypeError(
            f"bound must be a bool or an agents.evaluation.oracle.bound() result, got {bound!r}"
        )
    shape = np.shape(bound.get("forces"))
    if bound.get("n_roads") != plan.n_roads or shape != (plan.n_roads, steps):
        raise ValueError(
            f"bound must be computed on the report's {plan.n_roads} road(s) of "
            f"{plan.seconds:g} s ({steps} steps), got n_roads={bound.get('n_roads')!r} and "
            f"forces of shape {shape}"
        )
    return bound


def _curve_file(path: str | Path) -> Path:
    path = Path(path)
    if path.is_dir():
        path = path / "learning_curve.csv"
    if not path.is_file():
        raise ValueError(f"curves: {path} is not a learning_curve.csv (train with eval_freq > 0)")
    return path


def find_learning_curves(folder: str | Path) -> dict[str, Path | list[Path]]:
    """The learning curves under ``folder`` (e.g. ``results/curves``, written by
    ``benchmarks/learning_curves.py``): a run folder directly under it gives one
    ``learning_curve.csv``; a folder of seed runs (``<name>/seed<S>/``, as ``train.py seeds``
    writes them) gives the list of its seeds' curves. Labelled by the runs' algorithm
    (``"PPO"``, ``"SAC"``; the folder name when two share one). Empty when ``folder`` holds
    none."""
    import yaml

    def label_of(run: Path) -> str:
        config = run / "config.yml"
        algo = (yaml.safe_load(config.read_text()) or {}).get("algo") if config.is_file() else None
        return str(algo).upper() if algo else run.name

    found: dict[str, Path | list[Path]] = {}
    for entry in sorted(p for p in Path(folder).glob("*") if p.is_dir()):
        if (entry / "learning_curve.csv").is_file():
            label, value = label_of(entry), entry / "learning_curve.csv"
        else:
            seeds = sorted(entry.glob("seed*/learning_curve.csv"), key=lambda q: q.parent.name)
            if not seeds:
                continue
            label, value = label_of(seeds[0].parent), seeds
        found[label if label not in found else entry.name] = value
    return found


def _describe(policy) -> str:
    model = getattr(policy, "model", None)  # LearnedPolicy wraps an SB3 model
    if model is not None:
        return f"{type(model).__name__} model behind {type(policy).__name__}"
    return repr(policy)

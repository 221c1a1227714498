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
  of the sky-hook gain and the clairvoyant bound of :mod:`agents.oracle` (the best yield-force
  sequence of each road, the road known in advance), which is also a row of the benchmark
  table with the share of the sky-hook → bound gap each controller closes;
- ``learning_curves.png``: validation return against environment steps of training runs
  (their ``learning_curve.csv``, :class:`agents.callbacks.BenchmarkCallback`), with sky-hook
  and passive on the same roads as lines;
- ``bump.png``: response to the 5 cm 1-cos bump of :func:`agents.evaluate.bump_test`;
- ``bouc_wen_loops.png``: force-displacement and force-velocity loops of the modified Bouc-Wen
  MR damper (:class:`mr_suspension_env.dampers.BoucWen`) for the 2.5 Hz, 1.5 cm sine of
  Spencer et al. 1997 at 0, 0.75, 1.5 and 2.25 V;
- ``animation.gif``: the rendered env (``render_mode="rgb_array"``) driven by the policy.

The report also holds the sim-to-real table (:func:`agents.evaluate.sim_to_real`): every
baseline and the policy, made for the Bingham damper, on that damper, with a 15 ms response
lag and on the Bouc-Wen damper, with the policy also behind
:class:`agents.compensation.StatePredictor` at its horizon for late dampers.
"""

from __future__ import annotations

import csv
import datetime
import math
import shlex
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import mr_suspension_env
from mr_suspension_env import metrics
from mr_suspension_env.analysis import frequency_response
from mr_suspension_env.params import QuarterCarParams
from mr_suspension_env.simulator import EnvConfig

from .baselines import Passive, Skyhook
from .evaluate import (
    BENCHMARK_METRICS,
    BUMP_METRICS,
    EVAL_SEED,
    all_baselines,
    bump_table,
    bump_trace,
    compare,
    format_table,
    run_episode,
    sim_to_real,
    sim_to_real_table,
)

__all__ = [
    "BUMP",
    "C_SKY_BODE",
    "C_SKY_SWEEP",
    "find_learning_curves",
    "make_report",
    "plot_learning_curves",
]

C_SKY_BODE = (0.0, 1000.0, 2000.0, 3000.0, 4000.0)
"""Sky-hook coefficients of the Fig. 3 curves, N s/m (the paper picks 2000 among them)."""
C_SKY_SWEEP = (0.0, 250.0, 500.0, 1000.0, 1500.0, 2000.0, 3000.0, 4000.0, 6000.0)
"""Sky-hook coefficients of the Pareto sweep, N s/m (0 is the passive car)."""
BUMP = {
    "height": 0.05,
    "length": 0.5,
    "speed": 10.0,
    "start_time": 0.5,
    "episode_seconds": 4.0,
    "settle_threshold": 0.1,
}
"""The bump scenario (:func:`agents.evaluate.bump_test` arguments): its defaults, spelled out so
that the figure can mark the bump and the table and the curves come from the same runs."""

_STANDARD_ROADS = 20  # the standard benchmark (README "Results")
_BOUND = "bound"  # the clairvoyant bound's row (agents.oracle.bound_rows)
_SKY_C = 2000.0  # the paper's compromise gain (Fig. 3), N s/m
_FREQ_RANGE = (0.1, 50.0)  # Hz, the paper's Fig. 3 axis
_PSD_RANGE = (0.5, 50.0)  # Hz: below 0.5 Hz a 10 s record holds too few cycles to resolve
_PSD_SEGMENT = 5.0  # s per Welch segment: 0.2 Hz bins, 3 segments per 10 s road
_GIF_FPS = 25.0
_COLOURS = ("0.2", "tab:blue", "tab:orange")  # passive, sky-hook, policy in every figure
_STYLES = ("-", "--", "-")


@dataclass(frozen=True)
class _Budget:
    """How much the report computes: the standard benchmark, or a tiny one for tests."""

    n_roads: int
    seconds: float  # benchmark episode length, s
    window: float  # time-response window, s
    n_freqs: int
    sweep: tuple[float, ...]
    gif_seconds: float


def _budget(n_roads: int, seconds: float | None, fast: bool) -> _Budget:
    if int(n_roads) != n_roads or n_roads < 1:
        raise ValueError(f"n_roads must be an integer >= 1, got {n_roads!r}")
    if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be a finite number > 0 s, got {seconds!r}")
    if fast:
        return _Budget(
            n_roads=min(int(n_roads), 2),
            seconds=2.0 if seconds is None else float(seconds),
            window=1.0,
            n_freqs=80,
            sweep=(0.0, _SKY_C, 4000.0),
            gif_seconds=0.4,
        )
    return _Budget(
        n_roads=int(n_roads),
        seconds=EnvConfig().episode_seconds if seconds is None else float(seconds),
        window=3.0,
        n_freqs=600,
        sweep=C_SKY_SWEEP,
        gif_seconds=3.0,
    )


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
    curves: Mapping[str, str | Path] | None = None,
) -> Path:
    """Write ``out_dir/report.md`` with its figures, all computed in this run.

    Parameters
    ----------
    policy
        Anything with SB3's ``predict(obs, state, episode_start, deterministic)`` taking raw
        observations ``(N, 9)`` and returning yield forces in N, ``(N, 1)``: the learned policy
        (:func:`agents.training.load_policy`) or any controller of :mod:`agents.baselines`.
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
        The clairvoyant bound (:func:`agents.oracle.bound`) as a benchmark row, a column of the
        share of the sky-hook → bound gap each controller closes, and a point of the Pareto
        figure. True: computed on the benchmark roads (minutes the first time for 20 roads,
        then read from its cache in ``results/oracle``); a mapping: a :func:`bound` result on
        exactly those roads (``n_roads`` roads of ``seconds`` from ``EVAL_SEED``); False: left
        out. Default: True, False with ``fast``.
    curves : mapping, optional
        Label (e.g. ``"PPO"``) → a ``learning_curve.csv`` or the run folder holding one, for
        the learning-curve figure (:func:`find_learning_curves` gathers them). Default: none;
        the report then says that it has no learning curve.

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
    budget = _budget(n_roads, seconds, fast)
    start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = QuarterCarParams()
    trio = {"passive": Passive(), "skyhook": Skyhook(_SKY_C), policy_name: policy}
    bench = {"n_roads": budget.n_roads, "episode_seconds": budget.seconds}
    optimum = _bound(not fast if bound is None else bound, budget)
    learning = {label: _curve_file(path) for label, path in (curves or {}).items()}

    bode = _fig_bode(out, params, budget.n_freqs)
    timeresp = _fig_time(out, trio, params, budget.window)
    rows = compare({**all_baselines(), policy_name: policy}, **bench)
    if optimum is not None:
        from .oracle import bound_rows

        rows = bound_rows(rows, optimum)
    psd = _fig_psd(out, trio, bench)
    bars = _fig_rms_bars(out, rows, list(trio))
    sweep = compare({f"C_sky={c:g}": Skyhook(c) for c in budget.sweep}, **bench)
    for c, row in zip(budget.sweep, sweep, strict=True):
        row["c_sky"] = c
    pareto = _fig_pareto(out, rows, sweep, policy_name)
    bump_rows, bump = _fig_bump(out, trio, policy_name, policy)
    curve_fig = _fig_learning_curves(out, learning)
    gif = _animation(out, policy, budget.gif_seconds)
    loops = _fig_bouc_wen(out)
    transfer = _sim_to_real(policy, policy_name, bench)

    text = _markdown(
        policy_name=policy_name,
        source=source or _describe(policy),
        command=command or "python " + shlex.join(sys.argv),
        budget=budget,
        fast=fast,
        figures=[bode, timeresp, psd, bars, pareto, bump, curve_fig, loops, gif],
        rows=rows,
        bump_rows=bump_rows,
        transfer=transfer,
        seed_paragraph=_seed_paragraph(bode, psd, rows, policy_name),
        seconds=time.perf_counter() - start,
    )
    path = out / "report.md"
    path.write_text(text)
    return path


def _bound(bound: bool | Mapping[str, Any], budget: _Budget) -> Mapping[str, Any] | None:
    """The bound on the benchmark roads of ``budget``, or None; a given result is checked to
    be on those roads (a bound of other roads would be no bound of these)."""
    if bound is False:
        return None
    steps = round(budget.seconds / EnvConfig().control_dt)
    if bound is True:
        from .oracle import bound as compute

        return compute(budget.n_roads, EVAL_SEED, episode_seconds=budget.seconds)
    if not isinstance(bound, Mapping):
        raise TypeError(f"bound must be a bool or an agents.oracle.bound() result, got {bound!r}")
    shape = np.shape(bound.get("forces"))
    if bound.get("n_roads") != budget.n_roads or shape != (budget.n_roads, steps):
        raise ValueError(
            f"bound must be computed on the report's {budget.n_roads} road(s) of "
            f"{budget.seconds:g} s ({steps} steps), got n_roads={bound.get('n_roads')!r} and "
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


def find_learning_curves(folder: str | Path) -> dict[str, Path]:
    """The ``learning_curve.csv`` of each run folder directly under ``folder`` (e.g.
    ``results/curves``, written by ``benchmarks/learning_curves.py``), labelled by the run's
    algorithm (``"PPO"``, ``"SAC"``; the folder name when two runs share one). Empty when
    ``folder`` holds none."""
    import yaml

    found: dict[str, Path] = {}
    for csv_path in sorted(Path(folder).glob("*/learning_curve.csv")):
        label = csv_path.parent.name
        config = csv_path.parent / "config.yml"
        if config.is_file():
            algo = (yaml.safe_load(config.read_text()) or {}).get("algo")
            label = str(algo).upper() if algo else label
        found[label if label not in found else csv_path.parent.name] = csv_path
    return found


def _describe(policy) -> str:
    model = getattr(policy, "model", None)  # LearnedPolicy wraps an SB3 model
    if model is not None:
        return f"{type(model).__name__} model behind {type(policy).__name__}"
    return repr(policy)


# -- figures ----------------------------------------------------------------------------------
@dataclass
class _Figure:
    """One figure of the report: file name, heading, caption and the numbers measured for it."""

    file: str | None  # None: nothing to draw, the caption says why
    title: str
    caption: str
    facts: dict[str, Any]


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fig_bode(out: Path, params: QuarterCarParams, n_freqs: int) -> _Figure:
    """Paper Fig. 3: ``|H1|``, ``|H2|`` of the ideal linear sky-hook car, and the CSV behind it."""
    import matplotlib.pyplot as plt

    f = np.logspace(*np.log10(_FREQ_RANGE), n_freqs)
    # The passive body resonance, on a fine grid of its own so the number does not depend on
    # the plotting grid: the frequency at which the figure's caption compares the gains.
    fine = np.linspace(0.5, 3.0, 2001)
    f_body = float(fine[np.argmax(np.abs(frequency_response(params, fine, 0.0)[1]))])
    hop = np.linspace(5.0, 50.0, 4501)

    columns: dict[str, np.ndarray] = {"freq_hz": f}
    at_body, hop_peak = {}, {}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(C_SKY_BODE)))
    for c, colour in zip(C_SKY_BODE, colours, strict=True):
        H1, H2 = (np.abs(h) for h in frequency_response(params, f, c))
        columns[f"H1_abs_csky{c:g}"] = H1
        columns[f"H2_abs_csky{c:g}"] = H2
        at_body[c] = float(np.abs(frequency_response(params, [f_body], c)[1][0]))
        hop_h1 = np.abs(frequency_response(params, hop, c)[0])
        hop_peak[c] = (float(hop_h1.max()), float(hop[np.argmax(hop_h1)]))
        label = f"$C_{{sky}}$ = {c:g} N·s/m" + (" (the paper's choice)" if c == _SKY_C else "")
        lw = 2.2 if c == _SKY_C else 1.3
        axes[0].plot(f, H1, color=colour, lw=lw, label=label)
        axes[1].plot(f, H2, color=colour, lw=lw, label=label)
    titles = ("tire  $|H_1| = |X_1/Y|$", "body  $|H_2| = |X_2/Y|$ (log scale)")
    for ax, name in zip(axes, titles, strict=True):
        ax.set_xscale("log")
        ax.set_xlim(*_FREQ_RANGE)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("amplitude ratio (–)")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
        ax.axvline(f_body, color="0.6", lw=0.8, ls=":")
    # |H1| stays within 0.3-1.4 (read on a linear scale); |H2| spans three decades.
    axes[0].set_ylim(bottom=0.0)
    axes[1].set_yscale("log")
    axes[1].set_ylim(bottom=1e-3)
    axes[1].legend(loc="lower left", fontsize=8)
    fig.suptitle("Amplitude–frequency characteristics, ideal sky-hook force (paper eqs. 14–15)")
    fig.tight_layout()
    _save(fig, out / "fig3_bode.png")

    with open(out / "fig3_bode.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        writer.writerows(np.column_stack(list(columns.values())).tolist())

    c_hi = C_SKY_BODE[-1]
    caption = (
        "Paper Fig. 3 recomputed: sky-hook as an ideal force $-C_{sky}\\dot x_2$. "
        f"At the passive "
        f"body resonance ({f_body:.2f} Hz, dotted) $C_{{sky}}$ = {_SKY_C:g} N·s/m lowers |H2| "
        f"from {at_body[0.0]:.2f} to {at_body[_SKY_C]:.2f} ({at_body[c_hi]:.2f} at {c_hi:g}); "
        f"the wheel-hop peak of |H1| ({hop_peak[0.0][1]:.1f} Hz) moves from "
        f"{hop_peak[0.0][0]:.3f} to {hop_peak[_SKY_C][0]:.3f} ({hop_peak[c_hi][0]:.3f} at "
        f"{c_hi:g}). Data: [fig3_bode.csv](fig3_bode.csv)."
    )
    facts = {"f_body": f_body, "h2_at_body": at_body, "h1_hop_peak": hop_peak}
    return _Figure("fig3_bode.png", "Fig. 3: amplitude–frequency characteristics", caption, facts)


def _fig_time(out: Path, trio: Mapping[str, Any], params: QuarterCarParams, window: float):
    """Paper Figs. 5-8: four stacked time responses of the three cars on one road."""
    import matplotlib.pyplot as plt

    traces = {
        name: run_episode(p, 1, EVAL_SEED, episode_seconds=window) for name, p in trio.items()
    }
    # (label, unit, scale, signal): the tire is a linear spring, so its run-out x1 - y is the
    # dynamic load over k1 (the paper plots both, Figs. 7 and 8).
    panels = (
        ("body vertical acceleration", "m/s²", 1.0, "body_acc"),
        ("suspension deflection $x_2-x_1$", "mm", 1e3, "susp_defl"),
        ("dynamic tire load $k_1(x_1-y)$", "N", 1.0, "tire_load"),
        ("tire run-out $x_1-y$", "mm", 1e3 / params.k1, "tire_load"),
    )
    fig, axes = plt.subplots(4, 1, figsize=(9, 9.5), sharex=True)
    rms: dict[str, dict[str, float]] = {name: {} for name in trio}
    for ax, (label, unit, scale, key) in zip(axes, panels, strict=True):
        for (name, tr), colour, ls in zip(traces.items(), _COLOURS, _STYLES, strict=True):
            y = scale * tr[key][0]
            t = tr["control_dt"] * np.arange(1, y.size + 1)
            ax.plot(t, y, color=colour, ls=ls, lw=1.0, label=name)
            rms[name][label] = float(metrics.rms(y))
        ax.set_ylabel(f"{label}\n({unit})", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="0.5", lw=0.6)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(0.0, window)
    fig.suptitle(
        f"Time responses, ISO 8608 class C at 20 m/s, road seed {EVAL_SEED} (paper Figs. 5–8)"
    )
    fig.legend(
        *axes[0].get_legend_handles_labels(),
        loc="upper center",
        ncol=3,
        bbox_to_anchor=(0.5, 0.965),
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    _save(fig, out / "fig5_8_time.png")

    names = list(trio)

    def triple(label: str, fmt: str) -> str:
        return " / ".join(format(rms[n][label], fmt) for n in names)

    caption = (
        f"The same {window:g} s of road for {' / '.join(names)}. RMS over this window: body "
        f"acceleration {triple(panels[0][0], '.2f')} m/s², suspension deflection "
        f"{triple(panels[1][0], '.2f')} mm, dynamic tire load {triple(panels[2][0], '.0f')} N. "
        "The tire is a linear spring, so the bottom two panels differ only by the factor $k_1$."
    )
    return _Figure("fig5_8_time.png", "Figs. 5–8: time responses", caption, {"rms": rms})


def _band_rms(f: np.ndarray, pxx: np.ndarray, lo: float, hi: float) -> float:
    band = (f >= lo) & (f < hi)
    return float(np.sqrt(np.sum(pxx[band]) * (f[1] - f[0])))


def _fig_psd(out: Path, trio: Mapping[str, Any], bench: Mapping[str, Any]) -> _Figure:
    """Body-acceleration PSD of the three cars pooled over the benchmark roads, with Wk."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 4.8))
    spectra = {}
    for (name, p), colour, ls in zip(trio.items(), _COLOURS, _STYLES, strict=True):
        tr = run_episode(p, bench["n_roads"], EVAL_SEED, episode_seconds=bench["episode_seconds"])
        fs = 1.0 / tr["control_dt"]
        n = tr["body_acc"].shape[1]
        f, pxx = metrics.psd(tr["body_acc"], fs, nperseg=min(n, round(_PSD_SEGMENT * fs)))
        # Equal-length records: the mean of the per-road Welch estimates is the pooled one.
        pxx = pxx.mean(axis=0)
        spectra[name] = pxx
        shown = (f >= _PSD_RANGE[0]) & (f <= _PSD_RANGE[1])
        ax.loglog(f[shown], pxx[shown], color=colour, ls=ls, lw=1.4, label=name)
    ax.set_xlim(*_PSD_RANGE)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("PSD of body acceleration ((m/s²)²/Hz)")
    ax.grid(True, which="both", alpha=0.3)
    wk_ax = ax.twinx()
    fw = np.logspace(*np.log10(_PSD_RANGE), 400)
    wk_ax.semilogx(fw, np.abs(metrics.wk_response(fw)), color="tab:green", lw=1.0, ls=":")
    wk_ax.set_ylabel("ISO 2631-1 $|W_k|$ (–), dotted", color="tab:green")
    wk_ax.tick_params(axis="y", colors="tab:green")
    wk_ax.set_ylim(0.0, 1.2)
    ax.legend(loc="lower left", fontsize=9)
    ax.set_title(
        f"Body acceleration PSD, class C at 20 m/s, {bench['n_roads']} roads × "
        f"{bench['episode_seconds']:g} s (Welch)"
    )
    fig.tight_layout()
    _save(fig, out / "psd_body_acc.png")

    bands = {"low": (0.5, 2.0), "high": (2.0, 50.0)}
    band = {
        name: {k: _band_rms(f, pxx, *lim) for k, lim in bands.items()}
        for name, pxx in spectra.items()
    }
    peak = {name: float(f[1:][np.argmax(pxx[1:])]) for name, pxx in spectra.items()}
    sky, pas = band["skyhook"], band["passive"]
    caption = (
        f"Pooled Welch PSD ({f[1] - f[0]:.2f} Hz bins) with the Wk comfort weighting (dotted, "
        f"right axis). Passive peaks at {peak['passive']:.1f} Hz. In 0.5–2 Hz sky-hook "
        f"{_verb(sky['low'], pas['low'])} the band RMS by "
        f"{abs(_pct(sky['low'], pas['low'])):.0f} % ({pas['low']:.2f} → {sky['low']:.2f} m/s²); "
        f"in 2–50 Hz, where Wk is largest, it {_verb(sky['high'], pas['high'])} it by "
        f"{abs(_pct(sky['high'], pas['high'])):.0f} % ({pas['high']:.2f} → "
        f"{sky['high']:.2f} m/s²)."
    )
    return _Figure("psd_body_acc.png", "Body-acceleration PSD", caption, {"band": band})


def _fig_rms_bars(out: Path, rows: Sequence[Mapping[str, Any]], names: Sequence[str]) -> _Figure:
    """RMS and Wk-RMS body acceleration of the three cars, from the benchmark rows."""
    import matplotlib.pyplot as plt

    by = {r["policy"]: r for r in rows}
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(7, 4.2))
    width = 0.38
    for offset, key, label, hatch in (
        (-width / 2, "rms_body_acc", "RMS", None),
        (width / 2, "rms_body_acc_wk", "Wk-weighted RMS (ISO 2631-1)", "//"),
    ):
        values = [by[n][key] for n in names]
        errors = [by[n][f"{key}_std"] for n in names]
        bars = ax.bar(
            x + offset,
            values,
            width,
            yerr=errors,
            capsize=3,
            color=_COLOURS,
            hatch=hatch,
            edgecolor="white",
            label=label,
            alpha=0.9,
        )
        ax.bar_label(
            bars,
            fmt="%.3f",
            fontsize=8,
            label_type="center",
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none"},
        )
    ax.set_xticks(x, names)
    ax.set_ylabel("body acceleration (m/s²)")
    n_roads = int(rows[0]["n_roads"])
    ax.set_title(
        f"Body acceleration on the benchmark ({n_roads} roads; error bars ±1 std over roads)"
    )
    top = max(r["rms_body_acc"] + r["rms_body_acc_std"] for r in rows if r["policy"] in names)
    ax.set_ylim(0.0, 1.2 * top)  # room for the legend above the bars
    ax.legend(loc="upper left", ncol=2, fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    _save(fig, out / "rms_bars.png")

    parts = [
        f"{n} {by[n]['rms_body_acc']:.3f} / {by[n]['rms_body_acc_wk']:.3f} m/s²"
        + ("" if n == "passive" else f" ({by[n]['rms_body_acc_vs_passive_pct']:+.1f} % RMS)")
        for n in names
    ]
    caption = "RMS / Wk-weighted RMS body acceleration: " + "; ".join(parts) + "."
    return _Figure("rms_bars.png", "RMS body acceleration", caption, {})


def _fig_pareto(out: Path, rows, sweep, policy_name: str) -> _Figure:
    """Comfort vs suspension travel, colour = tire load: baselines, policy, sky-hook sweep."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    every = list(rows) + list(sweep)
    norm = Normalize(min(r["rms_tire_load"] for r in every), max(r["rms_tire_load"] for r in every))
    cmap = plt.cm.viridis
    fig, ax = plt.subplots(figsize=(8.5, 6))
    xs = [r["rms_body_acc"] for r in sweep]
    ys = [1e3 * r["rms_susp_defl"] for r in sweep]
    ax.plot(
        xs,
        ys,
        color="0.6",
        lw=1.2,
        zorder=1,
        label="sky-hook $C_{sky}$ sweep, labels in N·s/m (0 = passive)",
    )
    ax.scatter(
        xs,
        ys,
        c=[r["rms_tire_load"] for r in sweep],
        cmap=cmap,
        norm=norm,
        s=28,
        marker="s",
        edgecolors="0.3",
        zorder=2,
    )
    labels = []
    for r in rows:
        mine, oracle = r["policy"] == policy_name, r["policy"] == _BOUND
        x, y = r["rms_body_acc"], 1e3 * r["rms_susp_defl"]
        ax.scatter(
            x,
            y,
            c=[r["rms_tire_load"]],
            cmap=cmap,
            norm=norm,
            s=160 if mine else 120 if oracle else 70,
            marker="*" if mine else "X" if oracle else "o",
            edgecolors="k",
            zorder=3,
            label="clairvoyant bound (road known in advance)" if oracle else None,
        )
        style = {"fontsize": 9, "weight": "bold"} if mine or oracle else {"fontsize": 8}
        labels.append((x, y, r["policy"], style))
    labels.sort(key=lambda label: label[2] != policy_name)  # the policy's label is placed first
    labels += [
        (x, y, f"{r['c_sky']:g}", {"fontsize": 7, "color": "0.35"})
        for r, x, y in zip(sweep, xs, ys, strict=True)
    ]
    fig.colorbar(
        plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="RMS dynamic tire load (N)"
    )
    ax.set_xlabel("RMS body acceleration (m/s²)  → less comfortable")
    ax.set_ylabel("RMS suspension deflection (mm)  → more travel")
    n_roads = int(rows[0]["n_roads"])
    ax.set_title(f"Comfort vs travel on the benchmark ({n_roads} roads); lower left is better")
    ax.grid(True, alpha=0.3)
    ax.margins(0.07)  # room for the labels of the outermost points
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    _place_labels(ax, labels)  # after the layout: it works in display coordinates
    _save(fig, out / "pareto.png")

    by = {r["policy"]: r for r in rows}
    me = by[policy_name]
    keys = ("rms_body_acc", "rms_tire_load", "rms_susp_defl")
    # the bound is no controller (it knows the road): said apart, below
    dominated_by = [
        r["policy"]
        for r in every
        if r["policy"] not in (policy_name, _BOUND)
        and all(r[k] <= me[k] for k in keys)
        and any(r[k] < me[k] for k in keys)
    ]
    lo, hi = sweep[0], sweep[-1]
    caption = (
        f"Each point is one controller on the benchmark roads; squares trace sky-hook from "
        f"$C_{{sky}}$ = {lo['c_sky']:g} to {hi['c_sky']:g} N·s/m, along which body acceleration "
        f"goes {lo['rms_body_acc']:.3f} → {hi['rms_body_acc']:.3f} m/s² and suspension "
        f"deflection {1e3 * lo['rms_susp_defl']:.2f} → {1e3 * hi['rms_susp_defl']:.2f} mm. "
        f"{policy_name}: {me['rms_body_acc']:.3f} m/s², {1e3 * me['rms_susp_defl']:.2f} mm, "
        f"{me['rms_tire_load']:.0f} N; "
        + (
            f"Pareto-dominated by {', '.join(dominated_by)}."
            if dominated_by
            else "no controller shown is better on all three of body acceleration, tire load "
            "and travel."
        )
    )
    if _BOUND in by:
        b = by[_BOUND]
        caption += (
            f" The cross is the clairvoyant bound: {b['rms_body_acc']:.3f} m/s², "
            f"{1e3 * b['rms_susp_defl']:.2f} mm, {b['rms_tire_load']:.0f} N: the least cost "
            "(−return, the env's equal weighting of the three) found with each road known in "
            "advance. It minimises that weighted sum, so it need not beat every controller on "
            "every metric."
        )
    return _Figure("pareto.png", "Comfort vs suspension travel", caption, {})


# Label offsets (points) tried in turn: right, left, above, below of the marker.
_LABEL_SPOTS = (
    ((6, 3), "left", "bottom"),
    ((6, -3), "left", "top"),
    ((-6, 3), "right", "bottom"),
    ((-6, -3), "right", "top"),
    ((0, 7), "center", "bottom"),
    ((0, -7), "center", "top"),
)


def _place_labels(ax, labels, marker_px: float = 7.0) -> None:
    """Annotate ``(x, y, text, style)`` points, each label at the first spot of
    :data:`_LABEL_SPOTS` whose box overlaps no marker and no label placed before it (the
    controllers cluster near passive and sky-hook, where fixed offsets collide). Labels
    listed first get the best spots; one with no free spot takes the first."""
    from matplotlib.transforms import Bbox

    renderer = ax.figure.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    taken = []
    for x, y, _, _ in labels:
        px, py = ax.transData.transform((x, y))
        taken.append(
            Bbox.from_extents(px - marker_px, py - marker_px, px + marker_px, py + marker_px)
        )
    for x, y, text, style in labels:
        for i, (offset, ha, va) in enumerate(_LABEL_SPOTS):
            ann = ax.annotate(
                text, (x, y), xytext=offset, textcoords="offset points", ha=ha, va=va, **style
            )
            box = ann.get_window_extent(renderer)
            own = ax.transData.transform((x, y))
            clash = not frame.contains(box.x0, box.y0) or not frame.contains(box.x1, box.y1)
            clash = clash or any(b.overlaps(box) and not b.contains(*own) for b in taken)
            if not clash or i == len(_LABEL_SPOTS) - 1:
                break
            ann.remove()
        if clash:  # nowhere free: the first spot, overlapping, beats no label
            ann.remove()
            offset, ha, va = _LABEL_SPOTS[0]
            ann = ax.annotate(
                text, (x, y), xytext=offset, textcoords="offset points", ha=ha, va=va, **style
            )
            box = ann.get_window_extent(renderer)
        taken.append(box)


def _fig_bump(out: Path, trio: Mapping[str, Any], policy_name: str, policy):
    """Bump response of the three cars; the table covers every baseline and the policy."""
    import matplotlib.pyplot as plt

    rows = bump_table({**all_baselines(), policy_name: policy}, **BUMP)
    scenario = {k: v for k, v in BUMP.items() if k != "settle_threshold"}
    traces = {name: bump_trace(p, **scenario) for name, p in trio.items()}

    by = {r["policy"]: r for r in rows}
    t_on = BUMP["start_time"]
    t_off = t_on + BUMP["length"] / BUMP["speed"]
    settled = [by[n]["settling_time"] for n in trio if math.isfinite(by[n]["settling_time"])]
    t_end = min(BUMP["episode_seconds"], t_off + max([1.0, *settled]) + 0.4)
    threshold = BUMP["settle_threshold"]
    # The jolt on the bump is tens of m/s^2, the settling tail a fraction of one: the middle
    # panel zooms on the tail, with the settling threshold and each car's settling instant.
    fig, axes = plt.subplots(
        3, 1, figsize=(9, 8.5), sharex=True, gridspec_kw={"height_ratios": (1.2, 1, 1)}
    )
    for (name, tr), colour, ls in zip(traces.items(), _COLOURS, _STYLES, strict=True):
        # the trace holds each control period's end, t = k dt for k = 1 ... n
        acc, defl = tr["body_acc"][0], 1e3 * tr["susp_defl"][0]
        t = tr["control_dt"] * np.arange(1, acc.size + 1)
        for ax, y in zip(axes, (acc, acc, defl), strict=True):
            ax.plot(t, y, color=colour, ls=ls, lw=1.1, label=name)
        if math.isfinite(by[name]["settling_time"]):
            axes[1].axvline(t_off + by[name]["settling_time"], color=colour, ls=":", lw=1.2)
    for ax in axes:
        ax.axvspan(t_on, t_off, color="0.85", zorder=0)
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="0.5", lw=0.6)
    axes[1].axhspan(-threshold, threshold, color="tab:green", alpha=0.15, zorder=0)
    axes[1].set_ylim(-1.0, 1.0)
    axes[0].set_ylabel("body acceleration (m/s²)")
    axes[1].set_ylabel("body acceleration,\nzoom (m/s²)")
    axes[2].set_ylabel("suspension deflection\n$x_2-x_1$ (mm)")
    axes[2].set_xlabel("time (s)")
    axes[2].set_xlim(t_on - 0.2, t_end)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].set_title(
        f"green band: |body acc| < {threshold:g} m/s²; dotted: settled (bump table)", fontsize=9
    )
    fig.suptitle(
        f"{100 * BUMP['height']:g} cm × {BUMP['length']:g} m 1−cos bump at "
        f"{BUMP['speed']:g} m/s (grey: tire on the bump)"
    )
    fig.tight_layout()
    _save(fig, out / "bump.png")

    def settle(n: str) -> str:
        s = by[n]["settling_time"]
        return "never" if math.isinf(s) else f"{s:.2f} s"

    static = QuarterCarParams().static_tire_load
    peak_load = max(by[n]["peak_tire_load"] for n in trio)
    caption = (
        "Starting at rest on a flat road. Peak body acceleration "
        + " / ".join(f"{by[n]['peak_body_acc']:.1f}" for n in trio)
        + f" m/s², settling time after the bump (until |body acc| stays below {threshold:g} "
        "m/s²) "
        + " / ".join(settle(n) for n in trio)
        + f" for {' / '.join(trio)}. "
        + (
            f"The peak dynamic tire load ({peak_load / 1e3:.1f} kN) exceeds the static load "
            f"({static / 1e3:.2f} kN): a real tire could leave the road, the linear tire of the "
            "model does not. "
            if peak_load > static
            else ""
        )
        + "The table below lists every controller."
    )
    return rows, _Figure("bump.png", "Bump response", caption, {})


def plot_learning_curves(curves: Mapping[str, str | Path], path: str | Path) -> dict[str, dict]:
    """Validation return against environment steps, one column per run, saved to ``path``.

    Top row: the return (shared axis), sky-hook and passive on the same roads as horizontal
    lines. Bottom row: the cost and the three RMS metrics in % against sky-hook (0 = sky-hook,
    below is better), the axis cut at the range of the second half of the runs (the first
    evaluations of a run from scratch are tens of % off and would flatten the rest).

    ``curves`` maps a label to a ``learning_curve.csv``. Returns, per label, the final and the
    best row (by return) and the number of evaluations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    from .callbacks import read_learning_curve

    if not curves:
        raise ValueError("curves must name at least one learning_curve.csv")
    data = {label: read_learning_curve(p) for label, p in curves.items()}
    empty = [label for label, rows in data.items() if not rows]
    if empty:
        raise ValueError(f"curves {empty}: the learning_curve.csv holds no evaluation")
    fig, axes = plt.subplots(
        2,
        len(data),
        figsize=(4.8 * len(data) + 1.0, 7.6),
        sharey="row",
        squeeze=False,
        gridspec_kw={"height_ratios": (1.2, 1)},
    )
    metrics_pct = (
        ("return_vs_skyhook_pct", "cost (−return)", "k", "-"),
        ("body_acc_vs_skyhook_pct", "body acc", "tab:red", "--"),
        ("tire_load_vs_skyhook_pct", "tire load", "tab:green", "-."),
        ("susp_defl_vs_skyhook_pct", "travel", "tab:purple", ":"),
    )
    facts, late = {}, [5.0]
    colours = plt.cm.tab10(np.arange(len(data)) % 10)
    for (top, bottom), (label, rows), colour in zip(axes.T, data.items(), colours, strict=True):
        steps = [r["timesteps"] for r in rows]
        top.plot(steps, [r["mean_return"] for r in rows], "o-", color=colour, ms=3.5, label=label)
        # the references of each run's own roads (runs may differ in roads or scenario)
        for key, name, style in (
            ("skyhook_return", "sky-hook", "--"),
            ("passive_return", "passive", ":"),
        ):
            top.axhline(rows[0][key], color="0.3", ls=style, lw=1.2, label=name)
        first = rows[0]
        top.set_title(
            f"{label}: {first['n_roads']} validation roads (seeds {first['seed']}–"
            f"{first['seed'] + first['n_roads'] - 1})",
            fontsize=10,
        )
        for key, name, c, ls in metrics_pct:
            bottom.plot(steps, [r[key] for r in rows], color=c, ls=ls, lw=1.3, label=name)
            late += [abs(r[key]) for r in rows[len(rows) // 2 :]]
        bottom.axhline(0.0, color="0.3", ls="--", lw=1.2)
        bottom.set_xlabel("environment steps")
        for ax in (top, bottom):
            ax.xaxis.set_major_formatter(EngFormatter(sep=""))
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        facts[label] = {
            "final": rows[-1],
            "best": max(rows, key=lambda r: r["mean_return"]),
            "n_evaluations": len(rows),
        }
    limit = 1.3 * max(late)
    axes[1][0].set_ylim(-limit, limit)
    axes[0][0].set_ylabel("mean return, env's default reward\n(higher is better)")
    axes[1][0].set_ylabel("vs sky-hook on the same roads (%)\n(below 0 is better)")
    fig.suptitle("Learning curves: the policy being trained, scored on validation roads")
    fig.tight_layout()
    _save(fig, Path(path))
    return facts


def _fig_learning_curves(out: Path, curves: Mapping[str, Path]) -> _Figure:
    title = "Learning curves"
    if not curves:
        caption = (
            "No learning curve was given to this report, so there is no figure. Train with "
            "`eval_freq` > 0 (the default) to get a run's `learning_curve.csv`, or run "
            "`python -m benchmarks.learning_curves` (PPO and SAC into `results/curves/`, which "
            "`python train.py report` reads)."
        )
        return _Figure(None, title, caption, {})
    facts = plot_learning_curves(curves, out / "learning_curves.png")
    parts = []
    for label, f in facts.items():
        last, best = f["final"], f["best"]
        verdict = "above" if last["mean_return"] > last["skyhook_return"] else "not above"
        parts.append(
            f"{label}: {f['n_evaluations']} evaluations up to {last['timesteps']:,} steps; final "
            f"return {last['mean_return']:.1f} ({verdict} sky-hook's "
            f"{last['skyhook_return']:.1f}; passive {last['passive_return']:.1f}; cost "
            f"{last['return_vs_skyhook_pct']:+.1f} % vs sky-hook, body acc "
            f"{last['body_acc_vs_skyhook_pct']:+.1f} %, tire load "
            f"{last['tire_load_vs_skyhook_pct']:+.1f} %, travel "
            f"{last['susp_defl_vs_skyhook_pct']:+.1f} %), best {best['mean_return']:.1f} at "
            f"{best['timesteps']:,} steps"
        )
    caption = (
        "Each point scores the policy being trained on validation roads (never the evaluation "
        "roads of the tables), as `agents.callbacks.BenchmarkCallback` logged it. Top: the "
        "return, with sky-hook (2000 N·s/m) and passive on the same roads as lines; bottom: "
        "cost and RMS body acceleration, dynamic tire load and suspension travel in % against "
        "sky-hook (the axis cut to the later evaluations' range). "
        + "; ".join(parts)
        + ". Sources: "
        + ", ".join(f"`{p}`" for p in curves.values())
        + "."
    )
    return _Figure("learning_curves.png", title, caption, facts)


def _fig_bouc_wen(out: Path) -> _Figure:
    """Hysteresis loops of the modified Bouc-Wen damper (Spencer et al. 1997)."""
    import matplotlib.pyplot as plt

    from mr_suspension_env.dampers import BoucWen

    damper, dt, amplitude, freq = BoucWen(), 1e-3, 0.015, 2.5
    t = np.arange(0.0, 3.0 / freq + dt / 2, dt)
    x = amplitude * np.sin(2 * np.pi * freq * t)
    cycle = t >= 2.0 / freq - dt / 2  # the third cycle: the start from rest has died out
    velocity = np.gradient(x, dt)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, 4))
    peaks = {}
    for volts, colour in zip((0.0, 0.75, 1.5, 2.25), colours, strict=True):
        f = damper.force_history(x, dt, volts)[cycle]
        peaks[volts] = float(np.abs(f).max())
        label = f"{volts:g} V"
        axes[0].plot(100 * x[cycle], f, color=colour, label=label)
        axes[1].plot(100 * velocity[cycle], f, color=colour, label=label)
    for ax, name in zip(axes, ("displacement (cm)", "velocity (cm/s)"), strict=True):
        ax.set_xlabel(name)
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.axvline(0.0, color="0.5", lw=0.6)
    axes[0].set_ylabel("damper force (N)")
    axes[0].legend(loc="upper left", fontsize=8)
    fig.suptitle(
        f"Modified Bouc-Wen MR damper (Spencer et al. 1997): {freq:g} Hz, "
        f"{100 * amplitude:g} cm sine, constant voltage"
    )
    fig.tight_layout()
    _save(fig, out / "bouc_wen_loops.png")
    caption = (
        "The damper with the paper's parameters (not scaled to this car) driven by its 2.5 Hz, "
        "1.5 cm test; third cycle. Peak force "
        + " / ".join(f"{peaks[v]:.0f}" for v in peaks)
        + " N at "
        + " / ".join(f"{v:g}" for v in peaks)
        + " V. The force-velocity loops do not pass through the origin (hysteresis) and "
        "steepen at low velocity (the roll-off of the c1 dashpot); all loops sit "
        f"{damper.k1 * damper.x0:.0f} N low, the accumulator's preload k1 x0."
    )
    return _Figure("bouc_wen_loops.png", "Bouc-Wen MR damper: hysteresis loops", caption, peaks)


def _animation(out: Path, policy, seconds: float) -> _Figure:
    """GIF of the env's ``rgb_array`` frames with ``policy`` driving, at about 25 fps."""
    from PIL import Image

    env = gym.make(mr_suspension_env.ENV_ID, render_mode="rgb_array", episode_seconds=seconds)
    try:
        dt = env.unwrapped.config.control_dt
        every = max(1, round(1.0 / (_GIF_FPS * dt)))  # control steps per frame
        obs, _ = env.reset(seed=EVAL_SEED)
        frames = [env.render()]
        state, start, truncated, k = None, np.ones(1, dtype=bool), False, 0
        while not truncated:
            action, state = policy.predict(obs[None], state, start, deterministic=True)
            obs, _, _, truncated, _ = env.step(np.asarray(action, dtype=np.float32).reshape(1))
            start[:] = False
            k += 1
            if k % every == 0:
                frames.append(env.render())
    finally:
        env.close()
    # A shared palette keeps the schematic's flat colours identical from frame to frame and
    # the file small (a few tens of kB per frame).
    first = Image.fromarray(frames[0]).quantize(colors=64)
    images = [first] + [Image.fromarray(f).quantize(palette=first) for f in frames[1:]]
    duration = round(1000 * every * dt)
    images[0].save(
        out / "animation.gif",
        save_all=True,
        append_images=images[1:],
        duration=duration,
        loop=0,
        optimize=True,
    )
    caption = (
        f'The env\'s own renderer (`render_mode="rgb_array"`), the policy driving the first '
        f"{seconds:g} s of the road of Figs. 5–8: {len(images)} frames, one every {every} "
        f"control steps ({duration} ms). Vertical motion is drawn ×10; the MR cylinder turns "
        "orange with the damper force."
    )
    return _Figure("animation.gif", "Animation", caption, {})


# -- text -------------------------------------------------------------------------------------
def _pct(value: float, reference: float) -> float:
    return 100.0 * (value / reference - 1.0)


def _verb(value: float, reference: float, up: str = "raises", down: str = "lowers") -> str:
    return up if value > reference else down


def _seed_paragraph(bode: _Figure, psd: _Figure, rows, policy_name: str) -> str:
    """What the paper claims, and what this run measured for each claim."""
    by = {r["policy"]: r for r in rows}
    sky, me = by["skyhook"], by[policy_name]
    h2, hop = bode.facts["h2_at_body"], bode.facts["h1_hop_peak"]
    band = psd.facts["band"]
    acc = sky["rms_body_acc_vs_passive_pct"]
    wk = sky["rms_body_acc_wk_vs_passive_pct"]
    tire = sky["rms_tire_load_vs_passive_pct"]
    defl = sky["rms_susp_defl_vs_passive_pct"]
    c_hi = C_SKY_BODE[-1]
    hop_change = _pct(hop[c_hi][0], hop[0.0][0])
    keys = ("rms_body_acc", "rms_tire_load", "rms_susp_defl")
    dominates = all(me[k] <= sky[k] for k in keys) and any(me[k] < sky[k] for k in keys)
    low, high = (_pct(band["skyhook"][k], band["passive"][k]) for k in ("low", "high"))
    lines = [
        "The paper (Fig. 3) says |H2| approaches the ideal as $C_{sky}$ grows while the tire "
        f"run-out sharpens. Measured: at the body resonance ({bode.facts['f_body']:.2f} Hz) "
        f"|H2| {_verb(h2[c_hi], h2[0.0], 'rises', 'falls')} from {h2[0.0]:.2f} (passive) to "
        f"{h2[_SKY_C]:.2f} at {_SKY_C:g} N·s/m and "
        f"{h2[c_hi]:.2f} at {c_hi:g} N·s/m; the wheel-hop peak of |H1| "
        f"{_verb(hop[c_hi][0], hop[0.0][0], 'rises', 'falls')} by only {abs(hop_change):.1f} % "
        f"over the same range. Those curves are for an *ideal* sky-hook force.",
        "The paper (Figs. 5–8) says the MR sky-hook car improves body acceleration "
        '"apparently" and restrains the tire run-out compared with passive. Measured here with '
        f"the clipped MR sky-hook (paper eq. 17) on the benchmark roads: RMS body acceleration "
        f"{acc:+.1f} % ({wk:+.1f} % Wk-weighted), RMS dynamic tire load {tire:+.1f} % (run-out "
        f"the same, it is load / $k_1$), RMS suspension deflection {defl:+.1f} % vs passive. "
        + f"So in this model sky-hook {'lowers' if acc < 0 else 'does **not** lower'} the body "
        f"acceleration and {'lowers' if tire < 0 else 'does **not** lower'} the tire load; it "
        f"{'cuts' if defl < 0 else 'raises'} the suspension travel.",
        f"In the PSD the clipped sky-hook {_verb(low, 0.0)} the body acceleration in 0.5–2 Hz "
        f"({low:+.0f} %, {'as' if low < 0 else 'unlike'} the ideal curves predict) and "
        f"{_verb(high, 0.0)} it in 2–50 Hz, where Wk weighs most ({high:+.0f} %).",
        f"{policy_name} vs sky-hook: body acceleration "
        f"{_pct(me['rms_body_acc'], sky['rms_body_acc']):+.1f} %, tire load "
        f"{_pct(me['rms_tire_load'], sky['rms_tire_load']):+.1f} %, suspension deflection "
        f"{_pct(me['rms_susp_defl'], sky['rms_susp_defl']):+.1f} % → "
        + ("Pareto-dominates sky-hook." if dominates else "does not Pareto-dominate sky-hook."),
    ]
    return " ".join(lines)


def _benchmark_table(rows, policy_name: str) -> list[str]:
    """The benchmark table, with the bound's row and gap column when the rows hold them, and
    what the gap column means."""
    from .oracle import GAP_COLUMN

    by = {r["policy"]: r for r in rows}
    if _BOUND not in by:
        return [
            format_table(rows),
            "No clairvoyant bound in this report (`python train.py report` adds it; fast mode "
            "leaves it out), so no share of the sky-hook → bound gap is shown.",
        ]
    b, me = by[_BOUND], by[policy_name]
    note = (
        f"Row **bound**: the clairvoyant bound of `agents.oracle` — the cheapest yield-force "
        "sequence its optimiser found for each road with the whole road known in advance, "
        "replayed in the env, and never dearer than any baseline's own sequence on any road: "
        "what a controller that sees the future could reach. Its return is "
        f"{b['mean_return']:.1f} against sky-hook's {by['skyhook']['mean_return']:.1f} and "
        f"passive's {by['passive']['mean_return']:.1f}. The last column is the share of the "
        "sky-hook → bound gap in cost (−return) each controller closes: 0 is sky-hook, 1 the "
        f"bound, below 0 worse than sky-hook. {policy_name} closes {me['gap_closed']:.2f}."
    )
    return [format_table(rows, {**BENCHMARK_METRICS, **GAP_COLUMN}), note]


def _markdown(
    *,
    policy_name: str,
    source: str,
    command: str,
    budget: _Budget,
    fast: bool,
    figures: Sequence[_Figure],
    rows,
    bump_rows,
    transfer: str,
    seed_paragraph: str,
    seconds: float,
) -> str:
    n, s = budget.n_roads, budget.seconds
    standard = n == _STANDARD_ROADS and s == EnvConfig().episode_seconds and not fast
    scenario = (
        f"ISO 8608 class C at 20 m/s, {n} road(s) × {s:g} s (seeds {EVAL_SEED}–"
        f"{EVAL_SEED + n - 1}), control period {1e3 * EnvConfig().control_dt:g} ms"
        + (" — the standard benchmark." if standard else " — **not** the standard benchmark.")
    )
    stamp = datetime.datetime.now().isoformat(timespec="seconds")
    parts = [
        f"# MRQuarterCar-v0: {policy_name} vs the paper's passive and sky-hook cars",
        f"Policy **{policy_name}**: {source}. Produced by `{command}` ({stamp}, "
        f"{seconds:.0f} s{', fast mode' if fast else ''}).",
        f"Scenario: {scenario} Every number below was computed in this run by the project's "
        "core, env and controllers; sky-hook is the paper's eq. 17 with $C_{sky}$ = 2000 N·s/m.",
        "## Compared with the paper",
        seed_paragraph,
    ]
    for fig in figures:
        parts.append(f"## {fig.title}")
        if fig.file is not None:
            parts.append(f"![{fig.title}]({fig.file})")
        parts.append(fig.caption)
        if fig.file == "rms_bars.png":
            parts += ["### Benchmark, every controller", *_benchmark_table(rows, policy_name)]
        if fig.file == "bump.png":
            parts += ["### Bump table", format_table(bump_rows, BUMP_METRICS)]
    parts += ["## Sim-to-real: other dampers", transfer]
    return "\n\n".join(parts) + "\n"


def _sim_to_real(policy, policy_name: str, bench: Mapping[str, Any]) -> str:
    """The sim-to-real table on the report's roads, with a paragraph saying what it holds."""
    from .compensation import LATE_DAMPER_HORIZON, StatePredictor

    predicted = f"{policy_name}, {LATE_DAMPER_HORIZON * 1e3:g} ms prediction"
    pols = {**all_baselines(), policy_name: policy, predicted: StatePredictor(policy)}
    table = sim_to_real_table(sim_to_real(pols, **bench))
    note = (
        "Every controller was made for the Bingham damper (a) and runs unchanged on (b) the "
        "same damper with a 15 ms first-order response lag (`QuarterCarParams("
        "mr_time_constant=0.015)`) and (c) the modified Bouc-Wen damper of Spencer et al. "
        '(1997), scaled to this car (`damper="bouc_wen"`, `docs/bouc_wen.md`). The row '
        f"*{predicted}* is {policy_name} acting on the observation predicted "
        f"{LATE_DAMPER_HORIZON * 1e3:g} ms ahead by the car's linear model "
        "(`agents.compensation.StatePredictor`, the shipped generalist's horizon for late "
        "dampers); on (a) it shows what the prediction costs where the damper is prompt. "
        "RMS values, and each relative to passive and to sky-hook on the same damper and "
        "roads (negative: better)."
    )
    return note + "\n\n" + table

"""The report's Markdown: captions, the comparison with the paper and the tables, from
:class:`agents.report.simulate.Results` and the figures :mod:`agents.report.draw` wrote."""

from __future__ import annotations

import datetime
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from agents.controllers.compensation import LATE_DAMPER_HORIZON
from agents.evaluation.tables import (
    BENCHMARK_METRICS,
    BUMP_METRICS,
    format_table,
    sim_to_real_table,
)
from agents.evaluation.verdict import pareto_dominates
from agents.report.draw import BOUND, time_panels
from agents.report.simulate import BUMP, C_SKY_BODE, SKY_C, Results
from agents.seeds import EVAL_SEED
from mr_suspension_env import EnvConfig, metrics
from mr_suspension_env.params import QuarterCarParams

__all__ = ["Figure", "markdown"]

_STANDARD_ROADS = 20  # the standard benchmark (README "Results")


@dataclass(frozen=True)
class Figure:
    """One section of the report: the figure's file, its heading and caption."""

    file: str | None  # None: nothing drawn, the caption says why
    title: str
    caption: str


def _pct(value: float, reference: float) -> float:
    return 100.0 * (value / reference - 1.0)


def _verb(value: float, reference: float, up: str = "raises", down: str = "lowers") -> str:
    return up if value > reference else down


def bode(r: Results) -> Figure:
    b, c_hi = r.bode, C_SKY_BODE[-1]
    at_body, hop_peak = b.h2_at_body, b.h1_hop_peak
    caption = (
        "Paper Fig. 3 recomputed: sky-hook as an ideal force $-C_{sky}\\dot x_2$. "
        f"At the passive "
        f"body resonance ({b.f_body:.2f} Hz, dotted) $C_{{sky}}$ = {SKY_C:g} N·s/m lowers |H2| "
        f"from {at_body[0.0]:.2f} to {at_body[SKY_C]:.2f} ({at_body[c_hi]:.2f} at {c_hi:g}); "
        f"the wheel-hop peak of |H1| ({hop_peak[0.0][1]:.1f} Hz) moves from "
        f"{hop_peak[0.0][0]:.3f} to {hop_peak[SKY_C][0]:.3f} ({hop_peak[c_hi][0]:.3f} at "
        f"{c_hi:g}). Data: [fig3_bode.csv](fig3_bode.csv)."
    )
    return Figure("fig3_bode.png", "Fig. 3: amplitude–frequency characteristics", caption)


def time_responses(r: Results) -> Figure:
    names = r.trio
    # the RMS of the top three panels as drawn (their units and scales)
    panels = time_panels(QuarterCarParams())[:3]

    def triple(panel: int, fmt: str) -> str:
        _, _, scale, key = panels[panel]
        return " / ".join(format(float(metrics.rms(scale * r.time[n][key][0])), fmt) for n in names)

    acc, defl, load = triple(0, ".2f"), triple(1, ".2f"), triple(2, ".0f")
    caption = (
        f"The same {r.budget.window:g} s of road for {' / '.join(names)}. RMS over this window: "
        f"body acceleration {acc} m/s², suspension deflection {defl} mm, dynamic tire load "
        f"{load} N. The tire is a linear spring, so the bottom two panels differ only by the "
        "factor $k_1$."
    )
    return Figure("fig5_8_time.png", "Figs. 5–8: time responses", caption)


def psd(r: Results) -> Figure:
    f = r.psd_freq
    band = r.band_rms
    peak = float(f[1:][r.psd["passive"][1:].argmax()])
    sky, pas = band["skyhook"], band["passive"]
    caption = (
        f"Pooled Welch PSD ({f[1] - f[0]:.2f} Hz bins) with the Wk comfort weighting (dotted, "
        f"right axis). Passive peaks at {peak:.1f} Hz. In 0.5–2 Hz sky-hook "
        f"{_verb(sky['low'], pas['low'])} the band RMS by "
        f"{abs(_pct(sky['low'], pas['low'])):.0f} % ({pas['low']:.2f} → {sky['low']:.2f} m/s²); "
        f"in 2–50 Hz, where Wk is largest, it {_verb(sky['high'], pas['high'])} it by "
        f"{abs(_pct(sky['high'], pas['high'])):.0f} % ({pas['high']:.2f} → "
        f"{sky['high']:.2f} m/s²)."
    )
    return Figure("psd_body_acc.png", "Body-acceleration PSD", caption)


def rms_bars(r: Results) -> Figure:
    by = {row["policy"]: row for row in r.rows}
    parts = [
        f"{n} {by[n]['rms_body_acc']:.3f} / {by[n]['rms_body_acc_wk']:.3f} m/s²"
        + ("" if n == "passive" else f" ({by[n]['rms_body_acc_vs_passive_pct']:+.1f} % RMS)")
        for n in r.trio
    ]
    caption = "RMS / Wk-weighted RMS body acceleration: " + "; ".join(parts) + "."
    return Figure("rms_bars.png", "RMS body acceleration", caption)


def pareto(r: Results) -> Figure:
    policy_name, sweep = r.policy_name, r.sweep
    by = {row["policy"]: row for row in r.rows}
    me = by[policy_name]
    # the bound is no controller (it knows the road): said apart, below
    dominated_by = [
        row["policy"]
        for row in [*r.rows, *sweep]
        if row["policy"] not in (policy_name, BOUND) and pareto_dominates(row, me)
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
    if BOUND in by:
        b = by[BOUND]
        caption += (
            f" The cross is the clairvoyant bound: {b['rms_body_acc']:.3f} m/s², "
            f"{1e3 * b['rms_susp_defl']:.2f} mm, {b['rms_tire_load']:.0f} N: the least cost "
            "(−return, the env's equal weighting of the three) found with each road known in "
            "advance. It minimises that weighted sum, so it need not beat every controller on "
            "every metric."
        )
    return Figure("pareto.png", "Comfort vs suspension travel", caption)


def bump(r: Results) -> Figure:
    trio = r.trio
    by = {row["policy"]: row for row in r.bump_rows}
    threshold = BUMP["settle_threshold"]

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
    return Figure("bump.png", "Bump response", caption)


def learning_curves(facts: Mapping[str, dict], curves: Mapping[str, Path | list]) -> Figure:
    """The section of :func:`agents.report.draw.plot_learning_curves`'s ``facts`` on
    ``curves``; with none, the section says how to get one."""
    title = "Learning curves"
    if not curves:
        caption = (
            "No learning curve was given to this report, so there is no figure. Train with "
            "`eval_freq` > 0 (the default) to get a run's `learning_curve.csv`, or run "
            "`python -m benchmarks.learning_curves` (PPO and SAC into `results/curves/`, which "
            "`python train.py report` reads)."
        )
        return Figure(None, title, caption)
    parts = []
    for label, f in facts.items():
        last, best = f["final"], f["best"]
        verdict = "above" if last["mean_return"] > last["skyhook_return"] else "not above"
        seeds = ""
        if f.get("seeds", 1) > 1:
            seeds = (
                f" (mean of {f['seeds']} seeds; {last['dominating_share']:.0%} of them dominate "
                "sky-hook at the last evaluation)"
            )
        parts.append(
            f"{label}{seeds}: {f['n_evaluations']} evaluations up to {last['timesteps']:,} "
            f"steps; final return {last['mean_return']:.1f} ({verdict} sky-hook's "
            f"{last['skyhook_return']:.1f}; passive {last['passive_return']:.1f}; cost "
            f"{last['return_vs_skyhook_pct']:+.1f} % vs sky-hook, body acc "
            f"{last['body_acc_vs_skyhook_pct']:+.1f} %, tire load "
            f"{last['tire_load_vs_skyhook_pct']:+.1f} %, travel "
            f"{last['susp_defl_vs_skyhook_pct']:+.1f} %), best {best['mean_return']:.1f} at "
            f"{best['timesteps']:,} steps"
        )
    caption = (
        "Each point scores the policy being trained on validation roads (never the evaluation "
        "roads of the tables), as `agents.training.callbacks.BenchmarkCallback` logged it. Top: "
        "the return, with sky-hook (2000 N·s/m) and passive on the same roads as lines; bottom: "
        "cost and RMS body acceleration, dynamic tire load and suspension travel in % against "
        "sky-hook (the axis cut to the later evaluations' range). "
        + "; ".join(parts)
        + ". Sources: "
        + ", ".join(
            f"`{p[0].parent.parent}/seed*/`" if isinstance(p, list | tuple) else f"`{p}`"
            for p in curves.values()
        )
        + "."
    )
    return Figure("learning_curves.png", title, caption)


def bouc_wen(r: Results) -> Figure:
    peaks = r.loops.peaks
    caption = (
        "The damper with the paper's parameters (not scaled to this car) driven by its 2.5 Hz, "
        "1.5 cm test; third cycle. Peak force "
        + " / ".join(f"{peaks[v]:.0f}" for v in peaks)
        + " N at "
        + " / ".join(f"{v:g}" for v in peaks)
        + " V. The force-velocity loops do not pass through the origin (hysteresis) and "
        "steepen at low velocity (the roll-off of the c1 dashpot); all loops sit "
        f"{r.loops.preload:.0f} N low, the accumulator's preload k1 x0."
    )
    return Figure("bouc_wen_loops.png", "Bouc-Wen MR damper: hysteresis loops", caption)


def animation(r: Results) -> Figure:
    a = r.animation
    caption = (
        f'The env\'s own renderer (`render_mode="rgb_array"`), the policy driving the first '
        f"{a.seconds:g} s of the road of Figs. 5–8: {len(a.frames)} frames, one every {a.every} "
        f"control steps ({a.duration_ms} ms). Vertical motion is drawn ×10; the MR cylinder "
        "turns orange with the damper force."
    )
    return Figure("animation.gif", "Animation", caption)


def seed_paragraph(r: Results) -> str:
    """What the paper claims, and what this run measured for each claim."""
    by = {row["policy"]: row for row in r.rows}
    sky, me = by["skyhook"], by[r.policy_name]
    h2, hop = r.bode.h2_at_body, r.bode.h1_hop_peak
    band = r.band_rms
    acc = sky["rms_body_acc_vs_passive_pct"]
    wk = sky["rms_body_acc_wk_vs_passive_pct"]
    tire = sky["rms_tire_load_vs_passive_pct"]
    defl = sky["rms_susp_defl_vs_passive_pct"]
    c_hi = C_SKY_BODE[-1]
    hop_change = _pct(hop[c_hi][0], hop[0.0][0])
    dominates = pareto_dominates(me, sky)
    low, high = (_pct(band["skyhook"][k], band["passive"][k]) for k in ("low", "high"))
    lines = [
        "The paper (Fig. 3) says |H2| approaches the ideal as $C_{sky}$ grows while the tire "
        f"run-out sharpens. Measured: at the body resonance ({r.bode.f_body:.2f} Hz) "
        f"|H2| {_verb(h2[c_hi], h2[0.0], 'rises', 'falls')} from {h2[0.0]:.2f} (passive) to "
        f"{h2[SKY_C]:.2f} at {SKY_C:g} N·s/m and "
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
        f"{r.policy_name} vs sky-hook: body acceleration "
        f"{_pct(me['rms_body_acc'], sky['rms_body_acc']):+.1f} %, tire load "
        f"{_pct(me['rms_tire_load'], sky['rms_tire_load']):+.1f} %, suspension deflection "
        f"{_pct(me['rms_susp_defl'], sky['rms_susp_defl']):+.1f} % → "
        + ("Pareto-dominates sky-hook." if dominates else "does not Pareto-dominate sky-hook."),
    ]
    return " ".join(lines)


def _benchmark_table(r: Results) -> list[str]:
    """The benchmark table, with the bound's row and gap column when the rows hold them, and
    what the gap column means."""
    by = {row["policy"]: row for row in r.rows}
    if BOUND not in by:
        return [
            format_table(r.rows),
            "No clairvoyant bound in this report (`python train.py report` adds it; fast mode "
            "leaves it out), so no share of the sky-hook → bound gap is shown.",
        ]
    from agents.evaluation.oracle import (
        GAP_COLUMN,  # imports torch: only for a report with the bound
    )

    b, me = by[BOUND], by[r.policy_name]
    note = (
        f"Row **bound**: the clairvoyant bound of `agents.evaluation.oracle` — the cheapest "
        "yield-force sequence its optimiser found for each road with the whole road known in "
        "advance, replayed in the env, and never dearer than any baseline's own sequence on any "
        "road: what a controller that sees the future could reach. Its return is "
        f"{b['mean_return']:.1f} against sky-hook's {by['skyhook']['mean_return']:.1f} and "
        f"passive's {by['passive']['mean_return']:.1f}. The last column is the share of the "
        "sky-hook → bound gap in cost (−return) each controller closes: 0 is sky-hook, 1 the "
        f"bound, below 0 worse than sky-hook. {r.policy_name} closes {me['gap_closed']:.2f}."
    )
    return [format_table(r.rows, {**BENCHMARK_METRICS, **GAP_COLUMN}), note]


def _sim_to_real(r: Results) -> str:
    """The sim-to-real table on the report's roads, with a paragraph saying what it holds."""
    note = (
        "Every controller was made for the Bingham damper (a) and runs unchanged on (b) the "
        "same damper with a 15 ms first-order response lag (`QuarterCarParams("
        "mr_time_constant=0.015)`) and (c) the modified Bouc-Wen damper of Spencer et al. "
        '(1997), scaled to this car (`damper="bouc_wen"`, `docs/bouc_wen.md`). The row '
        f"*{r.predicted}* is {r.policy_name} acting on the observation predicted "
        f"{LATE_DAMPER_HORIZON * 1e3:g} ms ahead by the car's linear model "
        "(`agents.controllers.compensation.StatePredictor`, the shipped generalist's horizon for "
        "late dampers); on (a) it shows what the prediction costs where the damper is prompt. "
        "RMS values, and each relative to passive and to sky-hook on the same damper and "
        "roads (negative: better)."
    )
    return note + "\n\n" + sim_to_real_table(r.transfer)


def _out_of_distribution(r: Results) -> str:
    note = (
        f"{r.policy_name} against sky-hook (its default gain) in cells outside the shipped "
        "generalist's training ranges "
        "(`agents.evaluation.scenarios.out_of_distribution_scenarios`), on the benchmark roads; "
        "RMS in % of sky-hook's (negative: better), **bold** where worse."
    )
    lines = [
        "| cell | body acc | tire load | travel | cost |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, pct in r.ood.items():
        cells = [f"**{p:+.2f}**" if p > 0 else f"{p:+.2f}" for p in pct[:3]]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {pct[3]:+.2f} |")
    return note + "\n\n" + "\n".join(lines)


def _sensors(r: Results) -> str:
    from agents.evaluation.partial_observability import partial_observability_table

    note = (
        'The shipped controllers on what a car measures (`observation="sensors"`: body and '
        "wheel accelerometers, the ride-height sensor, 5 ms late, `docs/sensors.md`) against "
        "the same on the full state, on the report's roads: sky-hook and the shipped "
        "generalist behind the Kalman filter (`agents.controllers.estimators.Estimated`), sky-hook "
        "on band-limited integrated acceleration, and the shipped sensor policy. The last "
        "column, with the bound, is the share of the gap between full-state sky-hook and "
        "the clairvoyant bound each closes."
    )
    return note + "\n\n" + partial_observability_table(r.sensors)


def markdown(
    r: Results, *, figures: list[Figure], source: str, command: str, fast: bool, seconds: float
) -> str:
    """The whole ``report.md``: header, the comparison with the paper, one section per
    figure (the benchmark table after the RMS bars, the bump table after the bump) and the
    sim-to-real table."""
    n, s = r.budget.n_roads, r.budget.seconds
    standard = n == _STANDARD_ROADS and s == EnvConfig().episode_seconds and not fast
    scenario = (
        f"ISO 8608 class C at 20 m/s, {n} road(s) × {s:g} s (seeds {EVAL_SEED}–"
        f"{EVAL_SEED + n - 1}), control period {1e3 * EnvConfig().control_dt:g} ms"
        + (" — the standard benchmark." if standard else " — **not** the standard benchmark.")
    )
    stamp = datetime.datetime.now().isoformat(timespec="seconds")
    parts = [
        f"# MRQuarterCar-v0: {r.policy_name} vs the paper's passive and sky-hook cars",
        f"Policy **{r.policy_name}**: {source}. Produced by `{command}` ({stamp}, "
        f"{seconds:.0f} s{', fast mode' if fast else ''}).",
        f"Scenario: {scenario} Every number below was computed in this run by the project's "
        "core, env and controllers; sky-hook is the paper's eq. 17 with $C_{sky}$ = 2000 N·s/m.",
        "## Compared with the paper",
        seed_paragraph(r),
    ]
    for fig in figures:
        parts.append(f"## {fig.title}")
        if fig.file is not None:
            parts.append(f"![{fig.title}]({fig.file})")
        parts.append(fig.caption)
        if fig.file == "rms_bars.png":
            parts += ["### Benchmark, every controller", *_benchmark_table(r)]
        if fig.file == "bump.png":
            parts += ["### Bump table", format_table(r.bump_rows, BUMP_METRICS)]
    parts += ["## Sim-to-real: other dampers", _sim_to_real(r)]
    parts += ["## Outside the training distribution", _out_of_distribution(r)]
    parts += ["## Production sensors: the price of partial observability", _sensors(r)]
    return "\n\n".join(parts) + "\n"

"""The report's figures, drawn from :class:`agents.report.simulate.Results` (matplotlib and
PIL; nothing is simulated here). Each function writes its file under ``out``; the captions
are :mod:`agents.report.write`'s."""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from agents.report.simulate import (
    BUMP,
    C_SKY_BODE,
    FREQ_RANGE,
    PSD_RANGE,
    SKY_C,
    Animation,
    Bode,
    Loops,
    Results,
)
from agents.seeds import EVAL_SEED
from mr_suspension_env import metrics
from mr_suspension_env.params import QuarterCarParams

__all__ = [
    "BOUND",
    "animation",
    "bode",
    "bouc_wen",
    "bump",
    "pareto",
    "plot_learning_curves",
    "psd",
    "rms_bars",
    "time_panels",
    "time_responses",
]

BOUND = "bound"
"""The clairvoyant bound's row (:func:`agents.evaluation.oracle.bound_rows`)."""

_COLOURS = ("0.2", "tab:blue", "tab:orange")  # passive, sky-hook, policy in every figure
_STYLES = ("-", "--", "-")


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=120)
    plt.close(fig)


def bode(out: Path, b: Bode) -> None:
    """Paper Fig. 3 (``fig3_bode.png``) and the data behind it (``fig3_bode.csv``)."""
    import matplotlib.pyplot as plt

    f = b.columns["freq_hz"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(C_SKY_BODE)))
    for c, colour in zip(C_SKY_BODE, colours, strict=True):
        label = f"$C_{{sky}}$ = {c:g} N·s/m" + (" (the paper's choice)" if c == SKY_C else "")
        lw = 2.2 if c == SKY_C else 1.3
        axes[0].plot(f, b.columns[f"H1_abs_csky{c:g}"], color=colour, lw=lw, label=label)
        axes[1].plot(f, b.columns[f"H2_abs_csky{c:g}"], color=colour, lw=lw, label=label)
    titles = ("tire  $|H_1| = |X_1/Y|$", "body  $|H_2| = |X_2/Y|$ (log scale)")
    for ax, name in zip(axes, titles, strict=True):
        ax.set_xscale("log")
        ax.set_xlim(*FREQ_RANGE)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("amplitude ratio (–)")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
        ax.axvline(b.f_body, color="0.6", lw=0.8, ls=":")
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
        writer.writerow(b.columns)
        writer.writerows(np.column_stack(list(b.columns.values())).tolist())


def time_panels(params: QuarterCarParams) -> tuple[tuple[str, str, float, str], ...]:
    """``(label, unit, scale, signal)`` of the four panels of Figs. 5-8: the tire is a linear
    spring, so its run-out x1 - y is the dynamic load over k1 (the paper plots both, Figs. 7
    and 8)."""
    return (
        ("body vertical acceleration", "m/s²", 1.0, "body_acc"),
        ("suspension deflection $x_2-x_1$", "mm", 1e3, "susp_defl"),
        ("dynamic tire load $k_1(x_1-y)$", "N", 1.0, "tire_load"),
        ("tire run-out $x_1-y$", "mm", 1e3 / params.k1, "tire_load"),
    )


def time_responses(out: Path, r: Results) -> None:
    """Paper Figs. 5-8 (``fig5_8_time.png``): four stacked time responses of the three cars."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(9, 9.5), sharex=True)
    for ax, (label, unit, scale, key) in zip(axes, time_panels(QuarterCarParams()), strict=True):
        for name, colour, ls in zip(r.trio, _COLOURS, _STYLES, strict=True):
            tr = r.time[name]
            y = scale * tr[key][0]
            t = tr["control_dt"] * np.arange(1, y.size + 1)
            ax.plot(t, y, color=colour, ls=ls, lw=1.0, label=name)
        ax.set_ylabel(f"{label}\n({unit})", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="0.5", lw=0.6)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(0.0, r.budget.window)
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


def psd(out: Path, r: Results) -> None:
    """Body-acceleration PSD of the three cars (``psd_body_acc.png``), with Wk."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 4.8))
    f = r.psd_freq
    shown = (f >= PSD_RANGE[0]) & (f <= PSD_RANGE[1])
    for name, colour, ls in zip(r.trio, _COLOURS, _STYLES, strict=True):
        ax.loglog(f[shown], r.psd[name][shown], color=colour, ls=ls, lw=1.4, label=name)
    ax.set_xlim(*PSD_RANGE)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("PSD of body acceleration ((m/s²)²/Hz)")
    ax.grid(True, which="both", alpha=0.3)
    wk_ax = ax.twinx()
    fw = np.logspace(*np.log10(PSD_RANGE), 400)
    wk_ax.semilogx(fw, np.abs(metrics.wk_response(fw)), color="tab:green", lw=1.0, ls=":")
    wk_ax.set_ylabel("ISO 2631-1 $|W_k|$ (–), dotted", color="tab:green")
    wk_ax.tick_params(axis="y", colors="tab:green")
    wk_ax.set_ylim(0.0, 1.2)
    ax.legend(loc="lower left", fontsize=9)
    ax.set_title(
        f"Body acceleration PSD, class C at 20 m/s, {r.budget.n_roads} roads × "
        f"{r.budget.seconds:g} s (Welch)"
    )
    fig.tight_layout()
    _save(fig, out / "psd_body_acc.png")


def rms_bars(out: Path, r: Results) -> None:
    """RMS and Wk-RMS body acceleration of the three cars (``rms_bars.png``)."""
    import matplotlib.pyplot as plt

    names = r.trio
    by = {row["policy"]: row for row in r.rows}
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
    ax.set_title(
        f"Body acceleration on the benchmark ({r.budget.n_roads} roads; error bars ±1 std over "
        "roads)"
    )
    top = max(
        row["rms_body_acc"] + row["rms_body_acc_std"] for row in r.rows if row["policy"] in names
    )
    ax.set_ylim(0.0, 1.2 * top)  # room for the legend above the bars
    ax.legend(loc="upper left", ncol=2, fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    _save(fig, out / "rms_bars.png")


def pareto(out: Path, r: Results) -> None:
    """Comfort vs suspension travel, colour = tire load (``pareto.png``): every benchmark row
    and the sky-hook sweep."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    rows, sweep, policy_name = r.rows, r.sweep, r.policy_name
    every = list(rows) + list(sweep)
    norm = Normalize(
        min(row["rms_tire_load"] for row in every), max(row["rms_tire_load"] for row in every)
    )
    cmap = plt.cm.viridis
    fig, ax = plt.subplots(figsize=(8.5, 6))
    xs = [row["rms_body_acc"] for row in sweep]
    ys = [1e3 * row["rms_susp_defl"] for row in sweep]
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
        c=[row["rms_tire_load"] for row in sweep],
        cmap=cmap,
        norm=norm,
        s=28,
        marker="s",
        edgecolors="0.3",
        zorder=2,
    )
    labels = []
    for row in rows:
        mine, oracle = row["policy"] == policy_name, row["policy"] == BOUND
        x, y = row["rms_body_acc"], 1e3 * row["rms_susp_defl"]
        ax.scatter(
            x,
            y,
            c=[row["rms_tire_load"]],
            cmap=cmap,
            norm=norm,
            s=160 if mine else 120 if oracle else 70,
            marker="*" if mine else "X" if oracle else "o",
            edgecolors="k",
            zorder=3,
            label="clairvoyant bound (road known in advance)" if oracle else None,
        )
        style = {"fontsize": 9, "weight": "bold"} if mine or oracle else {"fontsize": 8}
        labels.append((x, y, row["policy"], style))
    labels.sort(key=lambda label: label[2] != policy_name)  # the policy's label is placed first
    labels += [
        (x, y, f"{row['c_sky']:g}", {"fontsize": 7, "color": "0.35"})
        for row, x, y in zip(sweep, xs, ys, strict=True)
    ]
    fig.colorbar(
        plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="RMS dynamic tire load (N)"
    )
    ax.set_xlabel("RMS body acceleration (m/s²)  → less comfortable")
    ax.set_ylabel("RMS suspension deflection (mm)  → more travel")
    ax.set_title(
        f"Comfort vs travel on the benchmark ({r.budget.n_roads} roads); lower left is better"
    )
    ax.grid(True, alpha=0.3)
    ax.margins(0.07)  # room for the labels of the outermost points
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    _place_labels(ax, labels)  # after the layout: it works in display coordinates
    _save(fig, out / "pareto.png")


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


def bump(out: Path, r: Results) -> None:
    """Bump response of the three cars (``bump.png``), settling instants from the bump table."""
    import matplotlib.pyplot as plt

    by = {row["policy"]: row for row in r.bump_rows}
    t_on = BUMP["start_time"]
    t_off = t_on + BUMP["length"] / BUMP["speed"]
    settled = [by[n]["settling_time"] for n in r.trio if math.isfinite(by[n]["settling_time"])]
    t_end = min(BUMP["episode_seconds"], t_off + max([1.0, *settled]) + 0.4)
    threshold = BUMP["settle_threshold"]
    # The jolt on the bump is tens of m/s^2, the settling tail a fraction of one: the middle
    # panel zooms on the tail, with the settling threshold and each car's settling instant.
    fig, axes = plt.subplots(
        3, 1, figsize=(9, 8.5), sharex=True, gridspec_kw={"height_ratios": (1.2, 1, 1)}
    )
    for name, colour, ls in zip(r.trio, _COLOURS, _STYLES, strict=True):
        tr = r.bump[name]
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


def _mean_curve(runs: list[list[dict]]) -> list[dict]:
    """One curve from the curves of several seeds: at the steps every run has, the mean of
    each column, the 95 % bootstrap band of the mean return and the share of seeds that are
    better than sky-hook on all three metrics."""
    from agents.evaluation.statistics import curve_band
    from agents.evaluation.verdict import dominates_skyhook

    if len(runs) == 1:
        return [{**r, "runs": 1} for r in runs[0]]
    band = curve_band(runs, "mean_return")
    by_step = [{int(r["timesteps"]): r for r in run} for run in runs]
    rows = []
    for i, step in enumerate(band["timesteps"]):
        at = [b[int(step)] for b in by_step]
        row = {k: float(np.mean([r[k] for r in at])) for k in at[0]}
        row["timesteps"], row["n_roads"], row["seed"] = int(step), at[0]["n_roads"], at[0]["seed"]
        row["return_low"], row["return_high"] = band["low"][i], band["high"][i]
        row["dominating_share"] = float(np.mean([dominates_skyhook(r) for r in at]))
        row["runs"] = len(runs)
        rows.append(row)
    return rows


def plot_learning_curves(
    curves: Mapping[str, str | Path | list],
    path: str | Path,
    references: Mapping[str, float | Mapping[str, float]] | None = None,
) -> dict[str, dict]:
    """Validation return against environment steps, one column per label, saved to ``path``.

    ``curves`` maps a label to a ``learning_curve.csv`` or to a list of them (the seeds of one
    recipe: drawn as their mean with a 95 % bootstrap band of the mean return, the metrics as
    the mean over seeds). Top row: the return (shared axis), sky-hook and passive on the same
    roads as horizontal lines, and ``references`` as more lines: name -> return on the roads
    of every column, or name -> {label: return on that column's roads} (e.g. the clairvoyant
    bound of each recipe's validation roads; a column without an entry has no such line).
    Bottom row: the cost and the three RMS metrics in % against sky-hook (0 = sky-hook, below
    is better), the axis cut at the range of the second half of the runs (the first
    evaluations of a run from scratch are tens of % off and would flatten the rest).

    Returns, per label, the final and the best row (by mean return), the number of
    evaluations and of seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    from agents.training.curves import read_learning_curve

    if not curves:
        raise ValueError("curves must name at least one learning_curve.csv")
    runs = {
        label: [read_learning_curve(q) for q in (p if isinstance(p, list | tuple) else [p])]
        for label, p in curves.items()
    }
    empty = [label for label, rs in runs.items() if not rs or not all(rs)]
    if empty:
        raise ValueError(f"curves {empty}: a learning_curve.csv holds no evaluation")
    data = {label: _mean_curve(rs) for label, rs in runs.items()}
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
        n = rows[0]["runs"]
        name = label if n == 1 else f"{label}: mean of {n} seeds, 95 % CI"
        top.plot(steps, [r["mean_return"] for r in rows], "o-", color=colour, ms=3.5, label=name)
        if n > 1:
            low, high = [r["return_low"] for r in rows], [r["return_high"] for r in rows]
            top.fill_between(steps, low, high, color=colour, alpha=0.25, lw=0)
        # the references of each run's own roads (runs may differ in roads or scenario)
        for key, ref, style in (
            ("skyhook_return", "sky-hook", "--"),
            ("passive_return", "passive", ":"),
        ):
            top.axhline(rows[0][key], color="0.3", ls=style, lw=1.2, label=ref)
        for (ref, value), style in zip(
            (references or {}).items(), ("-.", (0, (1, 3))), strict=False
        ):
            if isinstance(value, Mapping):
                value = value.get(label)
            if value is not None:
                top.axhline(value, color="tab:olive", ls=style, lw=1.2, label=ref)
        first = rows[0]
        top.set_title(
            f"{label}: {first['n_roads']} validation roads (seeds {first['seed']}–"
            f"{first['seed'] + first['n_roads'] - 1})",
            fontsize=10,
        )
        for key, metric, c, ls in metrics_pct:
            bottom.plot(steps, [r[key] for r in rows], color=c, ls=ls, lw=1.3, label=metric)
            late += [abs(r[key]) for r in rows[len(rows) // 2 :]]
        if n > 1:
            share = bottom.twinx()
            share.step(
                steps,
                [r["dominating_share"] for r in rows],
                where="post",
                color=colour,
                lw=1.0,
                alpha=0.7,
            )
            share.set_ylim(0, 1.05)
            share.set_ylabel("share of seeds dominating sky-hook", fontsize=8, color=colour)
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
            "seeds": n,
        }
    limit = 1.3 * max(late)
    axes[1][0].set_ylim(-limit, limit)
    # the return axis, likewise, from the second quarter of every curve on, with the lines
    values = [r["mean_return"] for rows in data.values() for r in rows[len(rows) // 4 :]]
    values += [rows[0][k] for rows in data.values() for k in ("skyhook_return", "passive_return")]
    for value in (references or {}).values():
        values += list(value.values()) if isinstance(value, Mapping) else [value]
    span = max(values) - min(values)
    axes[0][0].set_ylim(min(values) - 0.15 * span, max(values) + 0.15 * span)
    axes[0][0].set_ylabel("mean return, env's default reward\n(higher is better)")
    axes[1][0].set_ylabel("vs sky-hook on the same roads (%)\n(below 0 is better)")
    fig.suptitle("Learning curves: the policy being trained, scored on validation roads")
    fig.tight_layout()
    _save(fig, Path(path))
    return facts


def bouc_wen(out: Path, loops: Loops) -> None:
    """Hysteresis loops of the modified Bouc-Wen damper (``bouc_wen_loops.png``)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(loops.forces)))
    for (volts, f), colour in zip(loops.forces.items(), colours, strict=True):
        label = f"{volts:g} V"
        axes[0].plot(100 * loops.x, f, color=colour, label=label)
        axes[1].plot(100 * loops.velocity, f, color=colour, label=label)
    for ax, name in zip(axes, ("displacement (cm)", "velocity (cm/s)"), strict=True):
        ax.set_xlabel(name)
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.axvline(0.0, color="0.5", lw=0.6)
    axes[0].set_ylabel("damper force (N)")
    axes[0].legend(loc="upper left", fontsize=8)
    fig.suptitle(
        f"Modified Bouc-Wen MR damper (Spencer et al. 1997): {loops.freq:g} Hz, "
        f"{100 * loops.amplitude:g} cm sine, constant voltage"
    )
    fig.tight_layout()
    _save(fig, out / "bouc_wen_loops.png")


def animation(out: Path, anim: Animation) -> None:
    """``animation.gif`` of the frames, one every ``anim.duration_ms``."""
    from PIL import Image

    # A shared palette keeps the schematic's flat colours identical from frame to frame and
    # the file small (a few tens of kB per frame).
    first = Image.fromarray(anim.frames[0]).quantize(colors=64)
    images = [first] + [Image.fromarray(f).quantize(palette=first) for f in anim.frames[1:]]
    images[0].save(
        out / "animation.gif",
        save_all=True,
        append_images=images[1:],
        duration=anim.duration_ms,
        loop=0,
        optimize=True,
    )

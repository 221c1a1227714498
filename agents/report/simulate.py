"""Every simulation of the report, each episode run once: :func:`run` returns the traces
and the numbers measured on them (:class:`Results`), which :mod:`agents.report.draw` plots
and :mod:`agents.report.write` describes without running anything again."""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import mr_suspension_env
from agents.controllers.baselines import Skyhook
from agents.controllers.compensation import LATE_DAMPER_HORIZON, StatePredictor
from agents.evaluation.episodes import all_baselines, relative_to, run_episode, score
from agents.evaluation.scenarios import (
    SIM_TO_REAL,
    bump_score,
    bump_trace,
    out_of_distribution_scenarios,
)
from agents.evaluation.tables import BENCHMARK_METRICS, BUMP_METRICS, CORE_METRICS
from agents.seeds import EVAL_SEED
from mr_suspension_env import EnvConfig, metrics
from mr_suspension_env.analysis import frequency_response
from mr_suspension_env.params import QuarterCarParams

__all__ = [
    "BUMP",
    "C_SKY_BODE",
    "C_SKY_SWEEP",
    "SKY_C",
    "Budget",
    "Results",
    "bode",
    "bouc_wen_loops",
    "budget",
    "run",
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
"""The bump scenario (:func:`agents.evaluation.scenarios.bump_test` arguments): its defaults,
spelled out so that the figure can mark the bump and the table and the curves come from the same
runs."""
SKY_C = 2000.0
"""The paper's compromise gain (Fig. 3), N s/m: ``Skyhook()``, the "skyhook" baseline."""
FREQ_RANGE = (0.1, 50.0)
"""Hz, the paper's Fig. 3 axis."""
PSD_RANGE = (0.5, 50.0)
"""Hz: below 0.5 Hz a 10 s record holds too few cycles to resolve."""
PSD_BANDS = {"low": (0.5, 2.0), "high": (2.0, 50.0)}
"""Hz: the body resonance band, and the band where the Wk weighting is largest."""
VOLTAGES = (0.0, 0.75, 1.5, 2.25)
"""Bouc-Wen loop voltages, V (Spencer et al. 1997)."""

_PSD_SEGMENT = 5.0  # s per Welch segment: 0.2 Hz bins, 3 segments per 10 s road
_GIF_FPS = 25.0


@dataclass(frozen=True)
class Budget:
    """How much the report computes: the standard benchmark, or a tiny one for tests."""

    n_roads: int
    seconds: float  # benchmark episode length, s
    window: float  # time-response window, s
    n_freqs: int
    sweep: tuple[float, ...]
    gif_seconds: float


def budget(n_roads: int, seconds: float | None, fast: bool) -> Budget:
    """The standard budget for ``n_roads`` roads of ``seconds`` (default: the env's 10 s), or
    with ``fast`` the tiny one of the tests."""
    if int(n_roads) != n_roads or n_roads < 1:
        raise ValueError(f"n_roads must be an integer >= 1, got {n_roads!r}")
    if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be a finite number > 0 s, got {seconds!r}")
    if fast:
        return Budget(
            n_roads=min(int(n_roads), 2),
            seconds=2.0 if seconds is None else float(seconds),
            window=1.0,
            n_freqs=80,
            sweep=(0.0, SKY_C, 4000.0),
            gif_seconds=0.4,
        )
    return Budget(
        n_roads=int(n_roads),
        seconds=EnvConfig().episode_seconds if seconds is None else float(seconds),
        window=3.0,
        n_freqs=600,
        sweep=C_SKY_SWEEP,
        gif_seconds=3.0,
    )


@dataclass(frozen=True)
class Bode:
    """Paper Fig. 3: ``|H1|``, ``|H2|`` of the ideal linear sky-hook car per ``C_sky``."""

    columns: dict[str, np.ndarray]  # freq_hz, H1_abs_csky{c}, H2_abs_csky{c}
    f_body: float  # passive body resonance, Hz
    h2_at_body: dict[float, float]  # |H2| at f_body per C_sky
    h1_hop_peak: dict[float, tuple[float, float]]  # (peak |H1|, its frequency) in 5-50 Hz


@dataclass(frozen=True)
class Loops:
    """Bouc-Wen damper forces over the third cycle of its 2.5 Hz, 1.5 cm test sine."""

    freq: float  # Hz
    amplitude: float  # m
    x: np.ndarray  # displacement, m
    velocity: np.ndarray  # m/s
    forces: dict[float, np.ndarray]  # volts -> force, N
    preload: float  # the accumulator's k1 x0, N

    @property
    def peaks(self) -> dict[float, float]:
        return {v: float(np.abs(f).max()) for v, f in self.forces.items()}


@dataclass(frozen=True)
class Animation:
    """The env's ``rgb_array`` frames with the policy driving, one every ``every`` steps."""

    frames: list[np.ndarray]
    every: int  # control steps per frame
    control_dt: float  # s
    seconds: float

    @property
    def duration_ms(self) -> int:
        """Display time of one frame, ms."""
        return round(1000 * self.every * self.control_dt)


@dataclass(frozen=True)
class Results:
    """Everything the report shows, from one run of each episode."""

    policy_name: str
    budget: Budget
    bode: Bode
    time: dict[str, dict]  # passive, skyhook, policy: run_episode traces of one road
    bench: dict[str, dict]  # every baseline and the policy: traces on the benchmark roads
    rows: list[dict]  # benchmark rows of bench (and the bound's, given one)
    sweep: list[dict]  # benchmark rows of Skyhook(c) per budget.sweep gain, with c_sky
    bump: dict[str, dict]  # every baseline and the policy: bump traces
    bump_rows: list[dict]
    transfer: dict[str, list[dict]]  # agents.evaluation.scenarios.sim_to_real result
    # agents.evaluation.scenarios.versus_skyhook of the policy in the out-of-distribution cells
    ood: dict[str, list[float]]
    predicted: str  # label of the policy behind StatePredictor in transfer
    sensors: list[dict]  # agents.evaluation.partial_observability.partial_observability rows
    psd_freq: np.ndarray  # Hz
    psd: dict[str, np.ndarray]  # trio: body-acceleration PSD pooled over bench, (m/s²)²/Hz
    loops: Loops
    animation: Animation

    @property
    def trio(self) -> list[str]:
        """The cars of the time, PSD and bump figures: passive, sky-hook and the policy."""
        return ["passive", "skyhook", self.policy_name]

    @property
    def band_rms(self) -> dict[str, dict[str, float]]:
        """RMS body acceleration of each car of :attr:`trio` in each of :data:`PSD_BANDS`."""
        return {
            name: {k: _band_rms(self.psd_freq, pxx, *lim) for k, lim in PSD_BANDS.items()}
            for name, pxx in self.psd.items()
        }


def _spectra(traces: Mapping[str, dict]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Frequencies and the body-acceleration PSD of each trace, pooled over its roads."""
    out = {}
    for name, tr in traces.items():
        fs = 1.0 / tr["control_dt"]
        n = tr["body_acc"].shape[1]
        f, pxx = metrics.psd(tr["body_acc"], fs, nperseg=min(n, round(_PSD_SEGMENT * fs)))
        # Equal-length records: the mean of the per-road Welch estimates is the pooled one.
        out[name] = pxx.mean(axis=0)
    return f, out


def _band_rms(f: np.ndarray, pxx: np.ndarray, lo: float, hi: float) -> float:
    band = (f >= lo) & (f < hi)
    return float(np.sqrt(np.sum(pxx[band]) * (f[1] - f[0])))


def run(
    policy, policy_name: str, budget: Budget, bound: Mapping[str, Any] | None = None
) -> Results:
    """Run every episode of the report once: the baselines and ``policy`` on the benchmark
    roads (``budget.n_roads`` from ``EVAL_SEED``), the sky-hook sweep, the bump, the
    sim-to-real dampers, the out-of-distribution cells, the time window and the animation.
    ``bound``: an :func:`agents.evaluation.oracle.bound` result on the same roads, added as a
    row."""
    bench_kw = {"episode_seconds": budget.seconds}
    from agents.controllers.mpc import benchmark_policies

    policies = {**all_baselines(), policy_name: policy}
    # the benchmark table and the Pareto figure also hold the two MPCs (not the other figures)
    table = {**all_baselines(), **benchmark_policies(), policy_name: policy}
    trio = {name: policies[name] for name in ("passive", "skyhook", policy_name)}

    time_traces = {
        name: run_episode(p, 1, EVAL_SEED, episode_seconds=budget.window)
        for name, p in trio.items()
    }
    bench = {
        name: run_episode(p, budget.n_roads, EVAL_SEED, **bench_kw) for name, p in table.items()
    }
    rows = _rows(bench, score, bench["passive"], BENCHMARK_METRICS)
    if bound is not None:
        from agents.evaluation.oracle import (
            bound_rows,  # imports torch: only for a report with the bound
        )

        rows = bound_rows(rows, bound)
    # Skyhook() is the gain SKY_C: its episodes on these roads are the "skyhook" baseline's.
    sweep_traces = {
        f"C_sky={c:g}": bench["skyhook"]
        if c == SKY_C
        else run_episode(Skyhook(c), budget.n_roads, EVAL_SEED, **bench_kw)
        for c in budget.sweep
    }
    sweep = _rows(sweep_traces, score, bench["passive"], BENCHMARK_METRICS)
    for c, row in zip(budget.sweep, sweep, strict=True):
        row["c_sky"] = c

    scenario = {k: v for k, v in BUMP.items() if k != "settle_threshold"}
    bump = {name: bump_trace(p, **scenario) for name, p in policies.items()}
    t_off = BUMP["start_time"] + BUMP["length"] / BUMP["speed"]
    scorer = functools.partial(bump_score, t_off=t_off, settle_threshold=BUMP["settle_threshold"])
    bump_rows = _rows(bump, scorer, bump["passive"], BUMP_METRICS)

    predicted = f"{policy_name}, {LATE_DAMPER_HORIZON * 1e3:g} ms prediction"
    transfer_policies = {**policies, predicted: StatePredictor(policy)}
    transfer = {}
    for damper, kw in SIM_TO_REAL.items():
        # the damper of every controller's design, {} in SIM_TO_REAL, is the benchmark's
        done = bench if not kw else {}
        traces = {
            name: done[name]
            if name in done
            else run_episode(p, budget.n_roads, EVAL_SEED, **kw, **bench_kw)
            for name, p in transfer_policies.items()
        }
        scorer = functools.partial(score, params=kw.get("params"))
        transfer[damper] = _rows(traces, scorer, traces["passive"], BENCHMARK_METRICS)

    # the out-of-distribution cells; the two dampers' are sim-to-real's (b) and (c)
    ood = {}
    for label, kw in out_of_distribution_scenarios().items():
        done = next((rows for d, rows in transfer.items() if kw and SIM_TO_REAL[d] == kw), None)
        if done is None:
            pair = (("skyhook", trio["skyhook"]), (policy_name, policy))
            cell = {n: run_episode(p, budget.n_roads, EVAL_SEED, **kw, **bench_kw) for n, p in pair}
            done = _rows(
                cell, functools.partial(score, params=kw.get("params")), cell["skyhook"], []
            )
        by = {row["policy"]: row for row in done}
        mine, sky = by[policy_name], by["skyhook"]
        ood[label] = [100.0 * (mine[k] / sky[k] - 1.0) for k in (*CORE_METRICS, "mean_return")]

    psd_freq, psd = _spectra({name: bench[name] for name in trio})
    from agents.evaluation.partial_observability import partial_observability
    from agents.training.runs import load_pretrained

    bound_return = None if bound is None else bound["mean_return"]
    # the passive and sky-hook episodes are the benchmark's
    known = {"passive": score(bench["passive"]), "sky-hook, full state": score(bench["skyhook"])}
    sensors = partial_observability(
        load_pretrained, budget.n_roads, EVAL_SEED, bound_return, known, **bench_kw
    )
    return Results(
        policy_name=policy_name,
        budget=budget,
        bode=bode(QuarterCarParams(), budget.n_freqs),
        time=time_traces,
        bench=bench,
        rows=rows,
        sweep=sweep,
        bump=bump,
        bump_rows=bump_rows,
        transfer=transfer,
        ood=ood,
        predicted=predicted,
        sensors=sensors,
        psd_freq=psd_freq,
        psd=psd,
        loops=bouc_wen_loops(),
        animation=_animation(policy, budget.gif_seconds),
    )


def _rows(traces: Mapping[str, dict], scorer, passive: dict, keys) -> list[dict]:
    """The rows of :func:`agents.evaluation.episodes.compare` (``scorer``
    :func:`agents.evaluation.episodes.score`) or :func:`agents.evaluation.scenarios.bump_table`
    (:func:`agents.evaluation.scenarios.bump_score`) from the ``traces`` of each policy,
    ``*_vs_passive_pct`` relative to the ``passive`` trace."""
    rows = [{"policy": name, **scorer(tr)} for name, tr in traces.items()]
    return relative_to(rows, scorer(passive), list(keys))


def bode(params: QuarterCarParams, n_freqs: int) -> Bode:
    """Paper Fig. 3 on ``n_freqs`` log-spaced frequencies of :data:`FREQ_RANGE`."""
    f = np.logspace(*np.log10(FREQ_RANGE), n_freqs)
    # The passive body resonance, on a fine grid of its own so the number does not depend on
    # the plotting grid: the frequency at which the figure's caption compares the gains.
    fine = np.linspace(0.5, 3.0, 2001)
    f_body = float(fine[np.argmax(np.abs(frequency_response(params, fine, 0.0)[1]))])
    hop = np.linspace(5.0, 50.0, 4501)
    columns: dict[str, np.ndarray] = {"freq_hz": f}
    at_body, hop_peak = {}, {}
    for c in C_SKY_BODE:
        H1, H2 = (np.abs(h) for h in frequency_response(params, f, c))
        columns[f"H1_abs_csky{c:g}"] = H1
        columns[f"H2_abs_csky{c:g}"] = H2
        at_body[c] = float(np.abs(frequency_response(params, [f_body], c)[1][0]))
        hop_h1 = np.abs(frequency_response(params, hop, c)[0])
        hop_peak[c] = (float(hop_h1.max()), float(hop[np.argmax(hop_h1)]))
    return Bode(columns, f_body, at_body, hop_peak)


def bouc_wen_loops() -> Loops:
    """The modified Bouc-Wen damper (paper parameters) on Spencer et al.'s 2.5 Hz, 1.5 cm sine
    at each of :data:`VOLTAGES`; the third cycle, once the start from rest has died out."""
    from mr_suspension_env.dampers import BoucWen

    damper, dt, amplitude, freq = BoucWen(), 1e-3, 0.015, 2.5
    t = np.arange(0.0, 3.0 / freq + dt / 2, dt)
    x = amplitude * np.sin(2 * np.pi * freq * t)
    cycle = t >= 2.0 / freq - dt / 2
    velocity = np.gradient(x, dt)
    forces = {v: damper.force_history(x, dt, v)[cycle] for v in VOLTAGES}
    return Loops(freq, amplitude, x[cycle], velocity[cycle], forces, damper.k1 * damper.x0)


def _animation(policy, seconds: float) -> Animation:
    """The env's ``rgb_array`` frames with ``policy`` driving, at about 25 fps."""
    env = gym.make(mr_suspension_env.ENV_ID, render_mode="rgb_array", episode_seconds=seconds)
    try:
        dt = env.unwrapped.config.control_dt
        every = max(1, round(1.0 / (_GIF_FPS * dt)))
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
    return Animation(frames, every, dt, seconds)

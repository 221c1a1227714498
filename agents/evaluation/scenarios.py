"""Scenarios beyond the standard benchmark, on the same roads for every policy: the bump test,
the robustness table (one-at-a-time departures from the standard scenario), the
out-of-distribution cells, the sim-to-real dampers, and :func:`benchmark`, which prints and
saves the tables of ``train.py evaluate``, ``train.py baselines`` and the validation benchmark
that ends a training run."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from agents import seeds
from agents.controllers.baselines import Skyhook
from agents.evaluation.episodes import Policy, _score_all, compare, run_episode
from agents.evaluation.tables import (
    BENCHMARK_METRICS,
    BUMP_METRICS,
    CORE_METRICS,
    format_pivot,
    format_table,
    save_results,
)
from agents.evaluation.verdict import verdict
from mr_suspension_env import metrics, road
from mr_suspension_env.params import QuarterCarParams

__all__ = [
    "SIM_TO_REAL",
    "benchmark",
    "bump_score",
    "bump_table",
    "bump_test",
    "bump_trace",
    "out_of_distribution_scenarios",
    "robustness",
    "robustness_scenarios",
    "sim_to_real",
    "versus_skyhook",
]


def bump_trace(
    policy: Policy,
    height: float = 0.05,
    length: float = 0.5,
    speed: float = 10.0,
    shape: str = "cosine",
    start_time: float = 0.5,
    episode_seconds: float = 4.0,
    **env_kwargs,
) -> dict[str, np.ndarray]:
    """The :func:`run_episode` trace (one car) of the bump scenario of :func:`bump_test`."""
    spacing = 0.01  # m between profile samples; the tire moves 0.01-0.03 m per physics step
    distance = speed * episode_seconds + 1.0
    n_points = math.ceil(distance / spacing) + 1
    # road.bump samples in time; with dt = spacing and unit speed its samples are metres.
    profile = road.bump(
        spacing, n_points, 1.0, height=height, length=length, start=speed * start_time, shape=shape
    )
    return run_episode(
        policy,
        1,
        seed=None,
        options={"road_profile": profile, "road_spacing": spacing, "speed": speed},
        episode_seconds=episode_seconds,
        speed=speed,
        **env_kwargs,
    )


def bump_test(
    policy: Policy,
    height: float = 0.05,
    length: float = 0.5,
    speed: float = 10.0,
    shape: str = "cosine",
    start_time: float = 0.5,
    episode_seconds: float = 4.0,
    settle_threshold: float = 0.1,
    **env_kwargs,
) -> dict[str, float]:
    """Drive once over a single bump from rest (static equilibrium on a flat road).

    The bump (:func:`mr_suspension_env.road.bump`, ``height`` and ``length`` in m, ``shape``
    ``"cosine"`` or ``"half-sine"``) starts ``start_time`` s into the episode, at ``speed`` m/s;
    the env replays it through its ``road_profile`` reset option. Default: a 5 cm, 0.5 m
    speed bump at 36 km/h.

    Returns
    -------
    dict
        ``peak_body_acc`` (m/s^2), ``peak_susp_defl`` (m), ``peak_tire_load`` (N, dynamic; above
        the static load the real tire would leave the road, the linear model does not),
        ``settling_time`` (s): from the instant the tire leaves the bump until ``|x2''|`` stays
        below ``settle_threshold`` (m/s^2; default 0.1, about the threshold of perception in
        ISO 2631-1 Annex C) for the rest of the record (``inf`` if it never does). A threshold
        relative to the peak would not do: the peak is a jolt during the bump, tens of m/s^2.
    """
    tr = bump_trace(policy, height, length, speed, shape, start_time, episode_seconds, **env_kwargs)
    return bump_score(tr, start_time + length / speed, settle_threshold)


def bump_score(tr: Mapping[str, Any], t_off: float, settle_threshold: float = 0.1) -> dict:
    """The :func:`bump_test` result of a :func:`bump_trace`, the tire leaving the bump at
    ``t_off`` s."""
    acc = np.abs(tr["body_acc"][0])
    t = tr["control_dt"] * np.arange(1, acc.size + 1)
    peak = float(acc.max())
    above = np.flatnonzero(acc >= settle_threshold)
    if above.size and above[-1] == acc.size - 1:
        settling = math.inf
    else:
        settling = max(0.0, float(t[above[-1]] - t_off)) if above.size else 0.0
    return {
        "peak_body_acc": peak,
        "peak_susp_defl": float(metrics.peak(tr["susp_defl"][0])),
        "peak_tire_load": float(metrics.peak(tr["tire_load"][0])),
        "settling_time": settling,
    }


def bump_table(policies: Mapping[str, Policy], **bump_kwargs) -> list[dict]:
    """:func:`bump_test` for every policy, with ``*_vs_passive_pct`` columns."""
    return _score_all(
        policies,
        lambda p: bump_test(p, **bump_kwargs),
        BUMP_METRICS,
        bump_kwargs.get("params"),
    )


def robustness_scenarios(
    road_classes: Sequence[str] = ("A", "B", "C", "D", "E"),
    speeds: Sequence[float] = (10.0, 20.0, 30.0),
    scales: Sequence[float] = (0.8, 1.2),
) -> dict[str, dict]:
    """One-at-a-time departures from the standard scenario (class C, 20 m/s, nominal car):
    each road class, each speed, all masses times each scale, all stiffnesses times each
    scale. Keys are scenario labels, values the ``env_kwargs`` of :func:`evaluate`."""
    nominal = QuarterCarParams()
    scenarios: dict[str, dict] = {"nominal": {}}
    for c in road_classes:
        scenarios.setdefault(f"class {c}", {"road_class": c})
    for v in speeds:
        scenarios.setdefault(f"{v:g} m/s", {"speed": float(v)})
    for s in scales:
        scenarios[f"mass x{s:g}"] = {"params": nominal.scaled(mass=s)}
        scenarios[f"stiffness x{s:g}"] = {"params": nominal.scaled(stiffness=s)}
    # the standard scenario appears once, whatever the lists hold
    return {k: v for k, v in scenarios.items() if k not in ("class C", "20 m/s")}


def robustness(
    policies: Mapping[str, Policy],
    n_roads: int = 20,
    seed: int = seeds.EVAL_SEED,
    scenarios: Mapping[str, dict] | None = None,
) -> list[dict]:
    """The benchmark under departures from the standard scenario (:func:`robustness_scenarios`
    by default), the controllers keeping the gains they were designed with (a model
    mismatch for the parameter scalings). One row per (scenario, policy): the benchmark
    metrics and their ``*_vs_passive_pct`` against the passive car *in the same scenario*."""
    rows = []
    for label, kwargs in (scenarios or robustness_scenarios()).items():
        for row in compare(policies, n_roads=n_roads, seed=seed, **kwargs):
            rows.append({"scenario": label, **row})
    return rows


SIM_TO_REAL = {
    "bingham": {},
    "bingham_lag": {"params": QuarterCarParams(mr_time_constant=0.015)},
    "bouc_wen": {"damper": "bouc_wen"},
}
"""The sim-to-real dampers: (a) the Bingham damper every controller was made for, (b) the
same with a 15 ms first-order lag between command and yield force, (c) the modified
Bouc-Wen damper (``docs/bouc_wen.md``)."""


def out_of_distribution_scenarios() -> dict[str, dict]:
    """One-at-a-time departures outside the ranges the shipped generalist was trained on
    (speeds 10-30 m/s, all masses x0.8-1.5, all stiffnesses x0.7-1.3, class C, the nominal
    tire and inherent damping, the Bingham damper without lag). A policy homogeneous of degree
    one in the motion (the generalist) acts alike on every class and speed, so ``class F`` and
    ``40 m/s`` equal the nominal cell for it by construction; the others are new cars or
    dampers. Keys are labels, values the ``env_kwargs`` of :func:`evaluate`."""
    p = QuarterCarParams()
    return {
        "masses x0.6": {"params": p.scaled(mass=0.6)},
        "masses x1.8": {"params": p.scaled(mass=1.8)},
        "stiffnesses x0.5": {"params": p.scaled(stiffness=0.5)},
        "stiffnesses x1.6": {"params": p.scaled(stiffness=1.6)},
        "tire stiffness x0.7": {"params": replace(p, k1=0.7 * p.k1)},
        "c2 x0.6": {"params": replace(p, c2=0.6 * p.c2)},
        "40 m/s": {"speed": 40.0},
        "class F": {"road_class": "F"},
        "15 ms lag": SIM_TO_REAL["bingham_lag"],
        "Bouc-Wen": SIM_TO_REAL["bouc_wen"],
    }


def versus_skyhook(
    policy: Policy,
    scenarios: Mapping[str, dict],
    n_roads: int = 20,
    seed: int = seeds.EVAL_SEED,
    **env_kwargs,
) -> dict[str, list[float]]:
    """Per scenario (``env_kwargs`` added to each), ``policy`` against ``Skyhook()`` (its
    default gain) on the same roads: the RMS of each of :data:`CORE_METRICS` in % of
    sky-hook's (negative: better), then the cost (``-mean_return``) in % of sky-hook's."""
    out = {}
    for label, kwargs in scenarios.items():
        pair = {"policy": policy, "skyhook": Skyhook()}
        mine, sky = compare(pair, n_roads=n_roads, seed=seed, **kwargs, **env_kwargs)
        out[label] = [100.0 * (mine[k] / sky[k] - 1.0) for k in (*CORE_METRICS, "mean_return")]
    return out


def sim_to_real(
    policies: Mapping[str, Policy], n_roads: int = 20, seed: int = seeds.EVAL_SEED, **env_kwargs
) -> dict[str, list[dict]]:
    """:func:`compare` of ``policies`` (which must hold ``"passive"`` and ``"skyhook"``, the
    references of :func:`sim_to_real_table`) on each damper of :data:`SIM_TO_REAL`, the same
    roads for all."""
    missing = {"passive", "skyhook"} - set(policies)
    if missing:
        raise ValueError(f"policies must include {sorted(missing)} (the table's references)")
    clash = {"params", "damper"} & set(env_kwargs)
    if clash:
        raise ValueError(f"{sorted(clash)} are set per damper by sim_to_real; pass other settings")
    return {
        name: compare(policies, n_roads=n_roads, seed=seed, **kw, **env_kwargs)
        for name, kw in SIM_TO_REAL.items()
    }


def benchmark(
    policies: Mapping[str, Policy],
    name: str | None,
    out_dir: str | Path,
    n_roads: int = 20,
    with_robustness: bool = True,
    roads: str = "evaluation",
    extend: Callable[[list[dict]], tuple[list[dict], Mapping[str, str]]] | None = None,
) -> list[dict]:
    """Print and save (CSV and JSON in ``out_dir``) the benchmark table of ``policies`` on
    ``n_roads`` roads of the ``roads`` seed range (``"evaluation"``: the reported numbers;
    ``"validation"``: the check that ends a training run, its files prefixed
    ``validation_``), the bump table and, with ``with_robustness``, the robustness pivots of
    passive, sky-hook and ``name`` (of every policy when ``name`` is None). With a policy
    ``name``, its :func:`verdict` is printed and saved as ``verdict.txt``. ``extend`` maps
    the benchmark rows to (rows, table columns) before they are shown (the clairvoyant
    bound's row and gap column). Returns the rows."""
    seed = seeds.check(roads, seeds.RANGES[roads][0], n_roads, name="n_roads")
    prefix = "" if roads == "evaluation" else f"{roads}_"
    out_dir = Path(out_dir)
    rows = compare(policies, n_roads=n_roads, seed=seed)
    columns: Mapping[str, str] = BENCHMARK_METRICS
    if extend is not None:
        rows, columns = extend(rows)
    save_results(rows, out_dir, f"{prefix}benchmark")
    where = "held-out roads" if roads == "evaluation" else f"{roads} roads, seeds {seed}+"
    print(f"\n## Standard benchmark (ISO 8608 C, 20 m/s, {n_roads} {where})\n")
    print(format_table(rows, columns))
    if name is not None:
        text = verdict(rows, name)
        print("\n" + text)
        (out_dir / f"{prefix}verdict.txt").write_text(text + "\n")
    bumps = bump_table(policies)
    save_results(bumps, out_dir, f"{prefix}bump")
    print("\n## Bump (5 cm x 0.5 m, 1-cos)\n")
    print(format_table(bumps, BUMP_METRICS))
    if with_robustness:
        # a policy's robustness is read against the two references; baselines alone: all
        chosen = (
            policies if name is None else {k: policies[k] for k in ("passive", "skyhook", name)}
        )
        rob = robustness(chosen, n_roads=n_roads, seed=seed)
        save_results(rob, out_dir, f"{prefix}robustness")
        print(f"\n## Robustness (relative to passive on the same {n_roads} roads, %)\n")
        for metric in CORE_METRICS:
            print(f"\n### {metric}\n")
            print(format_pivot(rob, metric))
    return rows

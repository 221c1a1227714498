"""The standard benchmark: every controller on the same roads.

Scenario: ISO 8608 class C at 20 m/s, ``n_roads = 20`` road realisations of 10 s, control period
5 ms (the env's defaults). Car ``i`` of the batch is reset with seed ``EVAL_SEED + i``, so every
policy meets exactly the same roads (and the same settled initial state). The evaluation seeds
are ``EVAL_SEED, ..., EVAL_SEED + n_roads - 1``; training and selection keep to their own
ranges (:mod:`agents.seeds`).

Metrics (SI units) pool all samples of all roads: ``rms_x = sqrt(mean over roads and steps of
x^2)``, one sample per control period after each step (the reset instant is not counted). The
``*_std`` entries are the standard deviation over roads of the per-road value. A policy is
anything with SB3's ``predict(obs, state, episode_start, deterministic) -> (action, state)``
that takes a batch ``(N, 9)`` of raw observations and returns yield forces in N, ``(N, 1)``.

:func:`benchmark` prints and saves the tables of ``train.py evaluate``, ``train.py baselines``
and the validation benchmark that ends a training run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import mr_suspension_env
from mr_suspension_env import metrics, road
from mr_suspension_env.params import QuarterCarParams

from . import seeds
from .baselines import (
    ADD,
    SHADD,
    ClippedLQR,
    Groundhook,
    Hybrid,
    OnOffSkyhook,
    Passive,
    Skyhook,
)
from .tables import (
    BENCHMARK_METRICS,
    BUMP_METRICS,
    CORE_METRICS,
    SIM_TO_REAL_LABELS,
    format_pivot,
    format_table,
    save_results,
    sim_to_real_table,
)

__all__ = [
    "BENCHMARK_METRICS",
    "BUMP_METRICS",
    "CORE_METRICS",
    "EVAL_SEED",
    "all_baselines",
    "benchmark",
    "bump_score",
    "bump_table",
    "bump_test",
    "bump_trace",
    "compare",
    "evaluate",
    "format_pivot",
    "format_table",
    "pareto_dominates",
    "relative_to",
    "robustness",
    "out_of_distribution_scenarios",
    "robustness_scenarios",
    "run_episode",
    "save_results",
    "score",
    "sim_to_real_table",
    "SIM_TO_REAL_LABELS",
    "verdict",
    "versus_skyhook",
]

EVAL_SEED = seeds.EVAL_SEED
Policy = Any  # anything with SB3's predict()


def all_baselines(params: QuarterCarParams | None = None) -> dict[str, Policy]:
    """The eight baselines with their default gains, by benchmark name."""
    return {
        "passive": Passive(params=params),
        "skyhook": Skyhook(params=params),
        "onoff_skyhook": OnOffSkyhook(params=params),
        "groundhook": Groundhook(params=params),
        "hybrid": Hybrid(params=params),
        "add": ADD(params=params),
        "sh_add": SHADD(params=params),
        "clipped_lqr": ClippedLQR(params=params),
    }


def run_episode(
    policy: Policy,
    n_cars: int,
    seed: int | None,
    options: Mapping[str, Any] | None = None,
    **env_kwargs,
) -> dict[str, np.ndarray]:
    """One episode of ``n_cars`` cars in one batched env (car ``i`` seeded ``seed + i``).

    Returns arrays of shape ``(n_cars, n_steps)``: the info signals ``body_acc, wheel_acc,
    susp_defl, tire_load, yield_force, mr_force, road``, the ``reward``, and the scalar
    ``control_dt`` (s).

    A policy with an ``env_kwargs`` attribute (a shipped preview policy's road preview, see
    :func:`agents.load_pretrained`) runs with those settings under ``env_kwargs``; they do not
    change the road, so every policy still meets the same roads.
    """
    env_kwargs = {**(getattr(policy, "env_kwargs", None) or {}), **env_kwargs}
    envs = gym.make_vec(mr_suspension_env.ENV_ID, num_envs=n_cars, **env_kwargs)
    try:
        obs, _ = envs.reset(seed=seed, options=dict(options or {}))
        n_steps = envs.unwrapped.config.n_steps
        keys = (
            "body_acc",
            "wheel_acc",
            "susp_defl",
            "tire_load",
            "commanded_yield_force",
            "mr_force",
            "road",
        )
        trace = {k: np.empty((n_cars, n_steps)) for k in (*keys, "reward")}
        state, episode_start = None, np.ones(n_cars, dtype=bool)
        for t in range(n_steps):
            action, state = policy.predict(
                obs, state=state, episode_start=episode_start, deterministic=True
            )
            obs, reward, _, truncated, info = envs.step(np.asarray(action).reshape(n_cars, 1))
            episode_start[:] = False
            for k in keys:
                trace[k][:, t] = info[k]
            trace["reward"][:, t] = reward
        if not truncated.all():  # the env's own time limit must end the episode here
            raise RuntimeError("episode did not truncate after episode_seconds")
        trace["control_dt"] = envs.unwrapped.config.control_dt
    finally:
        envs.close()
    return trace


def _pooled_rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def evaluate(
    policy: Policy, n_roads: int = 20, seed: int = EVAL_SEED, **env_kwargs
) -> dict[str, float]:
    """Score ``policy`` on the standard benchmark (or the scenario ``env_kwargs`` set).

    Parameters
    ----------
    policy
        Batched SB3-style policy (see module docstring).
    n_roads : int
        Road realisations, one 10 s episode each (``episode_seconds`` in ``env_kwargs``).
    seed : int
        Road ``i`` uses seed ``seed + i``; keep the default for reported numbers.
    **env_kwargs
        Passed to ``gym.make_vec("MRQuarterCar-v0", ...)``: ``road_class``, ``speed``,
        ``params``, ``episode_seconds``, ``control_dt``, ...

    Returns
    -------
    dict
        ``rms_body_acc`` (m/s^2), ``rms_body_acc_wk`` (ISO 2631-1 Wk-weighted, m/s^2; each
        road's record weighted at ``fs = 1/control_dt``, then pooled), ``rms_tire_load`` (N,
        dynamic), ``tire_load_ratio`` (``rms_tire_load`` / static load), ``rms_susp_defl``
        (m), ``peak_susp_defl`` (m, the mean over roads of each road's largest ``|x2 - x1|``;
        the largest over all roads is often one road's settled start, the same for every
        policy), ``rms_wheel_acc`` (m/s^2), ``mean_return`` (mean over roads of the
        undiscounted episode return), ``mean_yield_force`` (N, mean command), each with
        ``*_std`` (standard deviation over roads of the per-road value), and ``n_roads``.
        The Wk weighting is circular over each 10 s record
        (:func:`mr_suspension_env.metrics.wk_weight`); its end effect is the same for every
        policy on the same roads.
    """
    if int(n_roads) != n_roads or n_roads < 1:
        raise ValueError(f"n_roads must be an integer >= 1, got {n_roads!r}")
    return score(run_episode(policy, int(n_roads), seed, **env_kwargs), env_kwargs.get("params"))


def score(tr: Mapping[str, Any], params: QuarterCarParams | None = None) -> dict[str, float]:
    """The :func:`evaluate` result of a :func:`run_episode` trace on benchmark roads, with
    ``params`` the car it ran (for the static tire load; default: the nominal car)."""
    params = params or QuarterCarParams()
    n_roads = tr["body_acc"].shape[0]
    wk = metrics.wk_weight(tr["body_acc"], fs=1.0 / tr["control_dt"])
    per_road = {
        "rms_body_acc": metrics.rms(tr["body_acc"]),
        "rms_body_acc_wk": metrics.rms(wk),
        "rms_tire_load": metrics.rms(tr["tire_load"]),
        "tire_load_ratio": metrics.tire_load_ratio(tr["tire_load"], params.static_tire_load),
        "rms_susp_defl": metrics.rms(tr["susp_defl"]),
        "peak_susp_defl": metrics.peak(tr["susp_defl"]),
        "rms_wheel_acc": metrics.rms(tr["wheel_acc"]),
        "mean_return": tr["reward"].sum(axis=1),
        "mean_yield_force": tr["commanded_yield_force"].mean(axis=1),
    }
    pooled = {
        "rms_body_acc": _pooled_rms(tr["body_acc"]),
        "rms_body_acc_wk": _pooled_rms(wk),
        "rms_tire_load": _pooled_rms(tr["tire_load"]),
        "tire_load_ratio": _pooled_rms(tr["tire_load"]) / params.static_tire_load,
        "rms_susp_defl": _pooled_rms(tr["susp_defl"]),
        "peak_susp_defl": float(np.mean(per_road["peak_susp_defl"])),
        "rms_wheel_acc": _pooled_rms(tr["wheel_acc"]),
        "mean_return": float(np.mean(per_road["mean_return"])),
        "mean_yield_force": float(np.mean(tr["commanded_yield_force"])),
    }
    result: dict[str, float] = {}
    for k, v in pooled.items():
        result[k] = v
        result[f"{k}_std"] = float(np.std(per_road[k]))
    result["n_roads"] = int(n_roads)
    return result


def relative_to(
    rows: list[dict], reference: Mapping[str, float], keys: Iterable[str]
) -> list[dict]:
    """Add ``{key}_vs_passive_pct = 100 (value / reference - 1)`` to each row (in place).

    Negative is better for every benchmark metric: for ``mean_return`` (negative, a cost) the
    ratio is that of the costs ``-return``.
    """
    for row in rows:
        for k in keys:
            ref = reference[k]
            row[f"{k}_vs_passive_pct"] = 100.0 * (row[k] / ref - 1.0) if ref != 0 else math.nan
    return rows


def _score_all(
    policies: Mapping[str, Policy],
    scorer: Callable[[Policy], dict],
    keys: Iterable[str],
    params: QuarterCarParams | None,
) -> list[dict]:
    """Score each policy, plus a Passive reference if ``policies`` has no ``"passive"``."""
    rows = [{"policy": name, **scorer(p)} for name, p in policies.items()]
    named = [r for r in rows if r["policy"] == "passive"]
    reference = named[0] if named else scorer(Passive(params=params))
    return relative_to(rows, reference, list(keys))


def compare(
    policies: Mapping[str, Policy], n_roads: int = 20, seed: int = EVAL_SEED, **env_kwargs
) -> list[dict]:
    """:func:`evaluate` every policy on the same roads; one row per policy, with
    ``*_vs_passive_pct`` columns relative to the policy named ``"passive"`` (or a
    :class:`~agents.baselines.Passive` run when there is none)."""
    return _score_all(
        policies,
        lambda p: evaluate(p, n_roads=n_roads, seed=seed, **env_kwargs),
        BENCHMARK_METRICS,
        env_kwargs.get("params"),
    )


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
    seed: int = EVAL_SEED,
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
    seed: int = EVAL_SEED,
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
    policies: Mapping[str, Policy], n_roads: int = 20, seed: int = EVAL_SEED, **env_kwargs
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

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

The bump, robustness and sim-to-real scenarios and the printed benchmark of ``train.py
evaluate`` are :mod:`agents.evaluation.scenarios`; the verdicts :mod:`agents.evaluation.verdict`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

import mr_suspension_env
from agents import seeds
from agents.controllers.baselines import (
    ADD,
    SHADD,
    ClippedLQR,
    Groundhook,
    Hybrid,
    OnOffSkyhook,
    Passive,
    Skyhook,
)
from agents.evaluation.tables import BENCHMARK_METRICS
from mr_suspension_env import metrics
from mr_suspension_env.params import QuarterCarParams

__all__ = [
    "Policy",
    "all_baselines",
    "compare",
    "evaluate",
    "relative_to",
    "run_episode",
    "score",
]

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
    policy: Policy, n_roads: int = 20, seed: int = seeds.EVAL_SEED, **env_kwargs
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
    policies: Mapping[str, Policy], n_roads: int = 20, seed: int = seeds.EVAL_SEED, **env_kwargs
) -> list[dict]:
    """:func:`evaluate` every policy on the same roads; one row per policy, with
    ``*_vs_passive_pct`` columns relative to the policy named ``"passive"`` (or a
    :class:`~agents.controllers.baselines.Passive` run when there is none)."""
    return _score_all(
        policies,
        lambda p: evaluate(p, n_roads=n_roads, seed=seed, **env_kwargs),
        BENCHMARK_METRICS,
        env_kwargs.get("params"),
    )

"""The sensor controllers measured: how well :mod:`agents.controllers.estimators` estimates the
state (:func:`estimation_errors`) and what partial observability costs each controller
(:func:`partial_observability`, the table of ``README.md``, ``docs/sensors.md`` and the
report; ``python -m benchmarks.partial_observability``)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from agents.controllers.baselines import Passive, Skyhook
from agents.controllers.estimators import N_OBS, Estimated, integrated_skyhook
from agents.evaluation.episodes import evaluate
from agents.seeds import EVAL_SEED
from mr_suspension_env.env import OBSERVATION_NAMES
from mr_suspension_env.sensors import Sensors

__all__ = [
    "estimation_errors",
    "partial_observability",
    "partial_observability_table",
    "sensor_controllers",
]


def estimation_errors(
    policy: Estimated, n_roads: int = 20, seed: int = EVAL_SEED, **env_kwargs
) -> dict[str, dict[str, float]]:
    """Run ``policy`` (an :class:`Estimated`) on ``n_roads`` roads of the sensor env and
    compare its estimator's estimate with ``info["true_observation"]`` every period.

    Returns, per observation entry the estimator gives (not NaN), ``rms_error`` (pooled over
    roads and periods), ``rms_true`` (the true signal's RMS) and ``relative``
    (``rms_error / rms_true``). ``seed`` is the first road (default the first evaluation
    road; pass validation seeds when choosing settings)."""
    import gymnasium as gym

    import mr_suspension_env

    kwargs = {**policy.env_kwargs, **env_kwargs}
    envs = gym.make_vec(mr_suspension_env.ENV_ID, num_envs=int(n_roads), **kwargs)
    try:
        obs, info = envs.reset(seed=seed)
        est = policy.estimator
        mem = est.initial(n_roads)
        err2 = np.zeros(N_OBS)
        true2 = np.zeros(N_OBS)
        count = 0
        state, start = None, np.ones(n_roads, dtype=bool)
        for _ in range(envs.unwrapped.config.n_steps):
            estimate, _ = est.step(mem, np.asarray(obs, dtype=np.float64), policy.freeze_samples)
            true = np.asarray(info["true_observation"], dtype=np.float64)
            err2 += np.sum((estimate - true) ** 2, axis=0)
            true2 += np.sum(true**2, axis=0)
            count += n_roads
            action, state = policy.predict(obs, state=state, episode_start=start)
            start[:] = False
            obs, _, _, _, info = envs.step(action)
    finally:
        envs.close()
    out = {}
    for i, name in enumerate(OBSERVATION_NAMES):
        if np.isnan(err2[i]):
            continue
        rms_e, rms_t = math.sqrt(err2[i] / count), math.sqrt(true2[i] / count)
        out[name] = {
            "rms_error": rms_e,
            "rms_true": rms_t,
            "relative": rms_e / rms_t if rms_t > 0 else math.nan,
        }
    return out


def sensor_controllers(
    pretrained: Callable[[str], Any], sensors: Sensors | None = None
) -> dict[str, Estimated]:
    """The sensor controllers of the partial-observability table: sky-hook behind the Kalman
    filter and on integrated acceleration, the shipped generalist behind the Kalman filter,
    and the shipped sensor policy (where shipped); on ``sensors`` (default the defaults: the
    sensor policy keeps its network and gets a filter for those sensors). ``pretrained``
    loads a shipped policy by name (:func:`agents.load_pretrained`; passed in, so that the
    evaluation layer does not import the training stack)."""
    load_pretrained = pretrained
    s = None if sensors is None else Sensors.coerce(sensors).as_dict()
    out = {
        "sky-hook, Kalman filter": Estimated(Skyhook(2000), sensors=s),
        "sky-hook, integrated acceleration": integrated_skyhook(sensors=s),
        "generalist, Kalman filter": Estimated(load_pretrained("generalist"), sensors=s),
    }
    try:
        shipped = load_pretrained("sensors")
    except (FileNotFoundError, ValueError):
        return out
    if s is not None:  # the same network, a filter for these sensors
        shipped = Estimated(shipped.controller, sensors=s)
    out["shipped sensor policy"] = shipped
    return out


def partial_observability(
    pretrained: Callable[[str], Any],
    n_roads: int = 20,
    seed: int = EVAL_SEED,
    bound_return: float | None = None,
    known: Mapping[str, dict] | None = None,
    **env_kwargs,
) -> list[dict]:
    """The price of partial observability: benchmark rows
    (:func:`agents.evaluation.episodes.evaluate`) of the passive car, full-state sky-hook and the
    shipped generalist, and of
    :func:`sensor_controllers` on the production sensors, on the same roads. Each row has
    ``gap_closed``, the share of the gap between full-state sky-hook and the clairvoyant
    bound's return ``bound_return`` (:func:`agents.evaluation.oracle.bound` on these roads) it
    closes in cost; NaN without the bound. ``known``: rows already scored on these roads, by
    label (``"passive"``, ``"sky-hook, full state"``), which are not run again.
    ``pretrained``: as for :func:`sensor_controllers`."""
    policies = {
        "passive": Passive(),
        "sky-hook, full state": Skyhook(2000),
        "generalist, full state": pretrained("generalist"),
        **sensor_controllers(pretrained),
    }
    known = known or {}
    rows = [
        {"policy": name, **(known.get(name) or evaluate(p, n_roads, seed, **env_kwargs))}
        for name, p in policies.items()
    ]
    sky = -rows[1]["mean_return"]
    for r in rows:
        gap = math.nan
        if bound_return is not None and sky != -bound_return:
            gap = (sky + r["mean_return"]) / (sky + bound_return)
        r["gap_closed"] = gap
    return rows


def partial_observability_table(rows: list[dict]) -> str:
    """:func:`partial_observability` rows as a Markdown table (the gap column only with the
    bound)."""
    gap = any(math.isfinite(r["gap_closed"]) for r in rows)
    head = (
        "| policy | observes | body acc RMS (m/s²) | dyn. tire load RMS (N) | susp. defl. RMS "
        "(mm) | mean return (-) |"
    )
    lines = [
        head + (" share of the sky-hook → bound gap closed (-) |" if gap else ""),
        "|---|---|---:|---:|---:|---:|" + ("---:|" if gap else ""),
    ]
    for r in rows:
        sees = "full state" if "full state" in r["policy"] else "sensors"
        sees = "nothing" if r["policy"] == "passive" else sees
        line = (
            f"| {r['policy']} | {sees} | {r['rms_body_acc']:.4g} | {r['rms_tire_load']:.4g} | "
            f"{1e3 * r['rms_susp_defl']:.4g} | {r['mean_return']:.5g} |"
        )
        lines.append(line + (f" {r['gap_closed']:.2f} |" if gap else ""))
    return "\n".join(lines)

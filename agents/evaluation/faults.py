"""Sensor faults against the estimators' detection: the nominal statistics the
:class:`agents.controllers.detection.FaultDetector` thresholds were chosen on
(:func:`nominal_statistics`, validation roads) and the fault table of ``docs/sensors.md``
(:func:`fault_table`: each fault kind on each sensor, whether and when it is caught, and how
far the command is off until then). ``python -m benchmarks.sensor_faults`` prints both."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.controllers.baselines import Skyhook
from agents.controllers.detection import FaultDetector
from agents.controllers.estimators import Estimated
from agents.seeds import EVAL_SEED, VALIDATION_SEED
from mr_suspension_env.sensors import SENSOR_NAMES, Sensors

__all__ = ["TABLE_FAULTS", "fault_table", "fault_table_markdown", "nominal_statistics"]

# (label, how the reading changes from the onset): sizes in the sensor's own terms
TABLE_FAULTS = (
    ("dropout", "NaN"),
    ("freeze", "the onset reading, repeated"),
    ("stuck", "the onset reading + the sensor's noise"),
    ("offset_step", "+6 offset bounds"),
    ("ramp", "+5 offset bounds/s"),
    ("slow drift", "+0.5 offset bounds/s"),
    ("scale +2 %", "x 1.02"),
)


_MARK = 123.25  # N


def _record(policy: Estimated, n_roads: int, seed: int, seconds: float, **env_kwargs):
    """The sensor observations (T, N, 4) and true observations of ``policy`` driving."""
    import gymnasium as gym

    import mr_suspension_env

    kwargs = {**policy.env_kwargs, "episode_seconds": seconds, **env_kwargs}
    envs = gym.make_vec(mr_suspension_env.ENV_ID, num_envs=int(n_roads), **kwargs)
    try:
        obs, _ = envs.reset(seed=seed)
        state, start, out = None, np.ones(n_roads, dtype=bool), []
        for _ in range(envs.unwrapped.config.n_steps):
            out.append(np.asarray(obs, dtype=np.float64))
            action, state = policy.predict(obs, state=state, episode_start=start)
            start[:] = False
            obs, *_ = envs.step(action)
    finally:
        envs.close()
    return np.array(out)


def nominal_statistics(
    detector: FaultDetector | None = None,
    n_roads: int = 20,
    seed: int = VALIDATION_SEED,
    seconds: float = 10.0,
    **env_kwargs,
) -> dict[str, Any]:
    """Kalman sky-hook with ``detector`` (default :class:`FaultDetector`'s defaults) on the
    nominal sensors, ``n_roads`` roads from ``seed`` (validation roads by default: the
    thresholds are chosen here): the largest CUSUM of each innovation channel, the mean and
    standard deviation of each normalised innovation, the smallest stuck-test ratio (mean
    square of ``window`` increments over the noise floor's) of each accelerometer, and the
    share of periods the detector rejects (false alarms, ``false_alarm_share``)."""
    det = FaultDetector() if detector is None else detector
    policy = Estimated(Skyhook(2000), detector=det)
    sensed = _record(policy, n_roads, seed, seconds, **env_kwargs)
    est = policy.estimator
    mem = policy.initial(n_roads)
    m = est.memory_size
    nus, g_max, ratio_min, rejected = [], np.zeros(4), np.full(2, np.inf), 0
    for obs in sensed:
        det_mem = mem[:, m:]
        stuck = det.stuck(det_mem, obs[:, :3])
        inc = det_mem[:, : 2 * det.window].reshape(n_roads, det.window, 2)
        ratio = inc.mean(axis=1) / det.floor
        seen = det_mem[:, 2 * det.window + 2] > det.window
        ratio_min = np.minimum(ratio_min, np.where(seen[:, None], ratio, np.inf).min(axis=0))
        nu = np.zeros((n_roads, 2))
        _, valid = est.step(mem[:, :m], obs, policy.freeze_samples, stuck, nu)
        alarm = det.alarm(det_mem, nu)
        g_max = np.maximum(g_max, det_mem[:, -6:-2].max(axis=0))
        nus.append(nu)
        rejected += int(np.sum(~(valid.all(axis=1) & ~alarm)))
    nus = np.array(nus)[20:]  # past the gain schedule's first periods
    return {
        "cusum_max": [float(max(g_max[0], g_max[2])), float(max(g_max[1], g_max[3]))],
        "innovation_mean": nus.mean(axis=(0, 1)).tolist(),
        "innovation_std": nus.std(axis=(0, 1)).tolist(),
        "stuck_ratio_min": ratio_min.tolist(),
        "false_alarm_share": rejected / (len(sensed) * n_roads),
        "periods": len(sensed) * n_roads,
    }


def _inject(kind: str, x: np.ndarray, onset: int, t: np.ndarray, col: int, rng) -> np.ndarray:
    """Readings ``x`` (T, N) of sensor ``col`` with the fault ``kind`` from period ``onset``
    (the default sensors' bounds, noise, resolution and range)."""
    sensors = Sensors()
    bound = max(sensors.offset_bound()[col], 1e-4 * sensors.ranges()[col])
    q, rng_ = sensors.resolutions()[col], sensors.ranges()[col]
    std = sensors.noise_std()[col] or q
    after = np.broadcast_to(t >= onset, x.shape)
    dt = 0.005
    y = x.copy()
    if kind == "dropout":
        y[after] = np.nan
        return y
    if kind == "freeze":
        return np.where(after, x[onset], x)
    if kind == "stuck":
        y = np.where(after, x[onset] + std * rng.standard_normal(x.shape), x)
    elif kind == "offset_step":
        y = np.where(after, x + 6.0 * bound, x)
    elif kind in ("ramp", "slow drift"):
        rate = 5.0 if kind == "ramp" else 0.5
        y = np.where(after, x + rate * bound * dt * (t - onset + 1), x)
    elif kind == "scale +2 %":
        y = np.where(after, 1.02 * x, x)
    if q > 0.0:
        y = np.round(y / q) * q
    return np.clip(y, -rng_, rng_)


def fault_table(
    detector: FaultDetector | None | str = "default",
    n_roads: int = 8,
    seed: int = EVAL_SEED,
    seconds: float = 4.0,
    onset_seconds: float = 1.0,
) -> list[dict]:
    """Each fault of :data:`TABLE_FAULTS` on each sensor, from ``onset_seconds`` to the end,
    injected into the recorded sensor readings of the Kalman sky-hook on ``n_roads`` roads
    (open loop: the same readings with and without the fault). Per row: ``detected`` (the
    share of roads whose command falls back before the end), ``periods`` (median periods
    from the onset to the first fallback, over the roads where caught), ``rms_error_n`` and
    ``max_error_n`` (the RMS and the largest command difference from the fault-free run
    before the fallback, N, pooled over the roads: against the fault-free run's own
    commands, not the car's response to the faulty ones). ``detector``: ``"default"`` a
    :class:`FaultDetector`, or None (the repeat test alone)."""
    det = FaultDetector() if detector == "default" else detector
    # a fallback force sky-hook never commands on its own marks the periods of fallback
    policy = Estimated(Skyhook(2000), detector=det, fallback_force=_MARK)
    clean = _record(policy, n_roads, seed, seconds)  # (T, N, 4)
    T = len(clean)
    onset = round(onset_seconds / 0.005)
    t = np.arange(T)[:, None]
    rng = np.random.default_rng(0)
    cases, batches = [], [clean]
    for kind, _ in TABLE_FAULTS:
        for col, name in enumerate(SENSOR_NAMES):
            faulty = clean.copy()
            faulty[:, :, col] = _inject(kind, clean[:, :, col], onset, t, col, rng)
            cases.append((kind, name))
            batches.append(faulty)
    sensed = np.concatenate(batches, axis=1)  # (T, N (1 + cases), 4)
    state, forces = None, []
    for obs in sensed:
        action, state = policy.predict(obs, state=state)
        forces.append(np.asarray(action, np.float64)[:, 0])
    forces = np.array(forces).reshape(T, len(batches), n_roads)
    ref, fallback = forces[:, 0], policy.fallback_force
    rows = []
    for i, (kind, name) in enumerate(cases):
        f = forces[onset:, i + 1]
        caught = f == fallback
        # a fault-free fallback is no detection: count only where the clean run does not
        caught &= ref[onset:] != fallback
        first = np.where(caught.any(axis=0), caught.argmax(axis=0), len(f))
        diff = [f[: first[r], r] - ref[onset : onset + first[r], r] for r in range(n_roads)]
        pooled = np.concatenate(diff)
        hit = first < len(f)
        rows.append(
            {
                "fault": kind,
                "sensor": name,
                "detected": float(hit.mean()),
                "periods": float(np.median(first[hit])) if hit.any() else math.nan,
                "rms_error_n": float(np.sqrt(np.mean(pooled**2))) if pooled.size else 0.0,
                "max_error_n": float(np.max(np.abs(pooled), initial=0.0)),
            }
        )
    return rows


def fault_table_markdown(before: list[dict], after: list[dict]) -> str:
    """Both :func:`fault_table` results side by side: the repeat test alone, then with the
    :class:`FaultDetector` (the ``detector`` columns)."""

    def cell(r: Mapping[str, float]) -> str:
        periods = "–" if math.isnan(r["periods"]) else f"{r['periods']:.0f}"
        return (
            f"{100 * r['detected']:.0f} % | {periods} | {r['rms_error_n']:.0f} | "
            f"{r['max_error_n']:.0f}"
        )

    lines = [
        "| fault | sensor | caught | periods | RMS error (N) | max error (N) "
        "| caught, detector | periods, detector | RMS error, detector (N) "
        "| max error, detector (N) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for b, a in zip(before, after, strict=True):
        lines.append(f"| {b['fault']} | {b['sensor']} | {cell(b)} | {cell(a)} |")
    return "\n".join(lines)

"""Statistics over training seeds, reported the way deep-RL results now must be (Agarwal et
al. 2021, "Deep Reinforcement Learning at the Edge of the Statistical Precipice"): the
interquartile mean (IQM) of the final scores with a 95 % bootstrap confidence interval, and
learning curves as the mean over seeds with a 95 % bootstrap band.

For one task, rliable's IQM and its stratified bootstrap reduce to ``scipy.stats.trim_mean``
(25 % cut at each end) and ``scipy.stats.bootstrap`` over the runs (percentile intervals), which
is what this module calls: the same statistics without rliable's extra dependencies.
Plain numpy and scipy: no torch, no SB3.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import scipy.stats

__all__ = ["curve_band", "interval", "iqm"]


def iqm(values: Sequence[float]) -> float:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        raise ValueError("iqm of no values")
    return float(scipy.stats.trim_mean(values, 0.25))


_VECTORISED: dict[Callable, Callable] = {
    iqm: lambda x, axis: scipy.stats.trim_mean(x, 0.25, axis=axis),
    np.mean: lambda x, axis: np.mean(x, axis=axis),
}


def interval(
    values: Sequence[float],
    statistic: Callable[[np.ndarray], float] = iqm,
    confidence: float = 0.95,
    n_resamples: int = 10_000,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of ``statistic`` over ``values`` (the runs),
    resampled with ``scipy.stats.bootstrap``; ``(nan, nan)`` for fewer than two values or when
    every value is the same (no spread to resample)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    values = np.asarray(values, dtype=float)
    if values.size < 2 or np.all(values == values[0]):
        return math.nan, math.nan
    # the two statistics used here have a vectorised form over the resamples, the same
    # numbers 100x faster than one call per resample; any other is called per resample
    vectorised = _VECTORISED.get(statistic)
    res = scipy.stats.bootstrap(
        (values,),
        statistic if vectorised is None else vectorised,
        vectorized=vectorised is not None,
        confidence_level=confidence,
        n_resamples=n_resamples,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def curve_band(
    curves: Sequence[Sequence[Mapping[str, float]]],
    key: str,
    confidence: float = 0.95,
    n_resamples: int = 2_000,
) -> dict[str, np.ndarray]:
    """Mean over runs of column ``key`` of learning curves (rows of ``learning_curve.csv``) at
    the steps every curve has, with a bootstrap band of the mean at each step.

    Returns arrays ``timesteps``, ``mean``, ``low``, ``high``.
    """
    if not curves:
        raise ValueError("curve_band needs at least one learning curve")
    common = set.intersection(*({int(r["timesteps"]) for r in c} for c in curves))
    steps = np.array(sorted(common))
    table = np.array([[{int(r["timesteps"]): r[key] for r in c}[s] for s in steps] for c in curves])
    low, high = [], []
    for column in table.T:
        lo, hi = interval(column, np.mean, confidence, n_resamples)
        low.append(column.mean() if math.isnan(lo) else lo)
        high.append(column.mean() if math.isnan(hi) else hi)
    return {
        "timesteps": steps,
        "mean": table.mean(axis=0),
        "low": np.array(low),
        "high": np.array(high),
    }

"""Statistics over training seeds: the interquartile mean, its bootstrap interval, the
learning-curve band and the first step at which a run dominates sky-hook."""

import math

import numpy as np
import pytest

from agents.evaluation.statistics import curve_band, interval, iqm
from agents.evaluation.verdict import first_dominance
from agents.training.seed_runs import format_seed_table, summary


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm([1, 2, 3, 4, 5, 6, 7, 8]) == pytest.approx((3 + 4 + 5 + 6) / 4)
    # an outlier in the outer quarters moves the mean, not the IQM
    assert iqm([1, 2, 3, 4, 5, 6, 7, 1e6]) == pytest.approx(4.5)
    with pytest.raises(ValueError):
        iqm([])


def test_the_bootstrap_interval_of_the_mean_matches_the_normal_theory_one():
    # n = 400 draws of N(0, 1): the mean's 95 % interval is about +-1.96 / sqrt(n)
    x = np.random.default_rng(1).normal(size=400)
    lo, hi = interval(x, np.mean, n_resamples=4000)
    half = 1.96 / math.sqrt(x.size)
    assert lo < x.mean() < hi
    assert (hi - lo) / 2 == pytest.approx(half * x.std(ddof=1), rel=0.1)


def test_no_interval_without_spread():
    assert all(math.isnan(v) for v in interval([3.0]))
    assert all(math.isnan(v) for v in interval([2.0, 2.0, 2.0]))
    with pytest.raises(ValueError, match="confidence"):
        interval([1.0, 2.0], confidence=1.5)


def _row(step, body, tire, travel, seconds=None):
    return {
        "timesteps": step,
        "body_acc_vs_skyhook_pct": body,
        "tire_load_vs_skyhook_pct": tire,
        "susp_defl_vs_skyhook_pct": travel,
        "mean_return": -body - tire - travel,
        "train_seconds": step / 1000 if seconds is None else seconds,
    }


def test_first_dominance_needs_all_three_metrics_below_sky_hook():
    curve = [
        _row(0, 5, -1, -1),
        _row(1000, -1, -1, 0.1),
        _row(2000, -1, -1, -0.1),
        _row(3000, 1, -1, -1),
    ]
    assert first_dominance(curve) == (2000, 2.0)
    assert first_dominance(curve[:2]) is None


def test_the_curve_band_is_the_mean_over_runs_at_common_steps():
    a = [_row(0, 1, 0, 0), _row(10, 2, 0, 0), _row(20, 3, 0, 0)]
    b = [_row(0, 3, 0, 0), _row(10, 4, 0, 0)]  # stopped early: step 20 is left out
    band = curve_band([a, b], "body_acc_vs_skyhook_pct")
    assert band["timesteps"].tolist() == [0, 10]
    assert band["mean"].tolist() == [2.0, 3.0]
    assert np.all(band["low"] <= band["mean"]) and np.all(band["mean"] <= band["high"])
    assert np.all(band["high"] - band["low"] > 0)


def test_summary_counts_the_seeds_and_the_table_flags_a_failing_one():
    rows = []
    for s, travel in enumerate([-1.0, -0.5, 0.3]):
        rows.append(
            {
                "seed": s,
                "body_acc_vs_skyhook_pct": -1.0,
                "tire_load_vs_skyhook_pct": -1.0,
                "susp_defl_vs_skyhook_pct": travel,
                "mean_return": -5500.0 + s,
                "dominates_skyhook": travel < 0,
                "beats_every_baseline": True,
                "steps_to_dominance": 1_000_000 if travel < 0 else None,
                "seconds_to_dominance": 40.0 if travel < 0 else None,
                "train_seconds": 80.0,
            }
        )
    stats = summary(rows)
    assert (stats["runs"], stats["dominating"], stats["beating_every_baseline"]) == (3, 2, 3)
    assert stats["mean_return"]["iqm"] == pytest.approx(iqm([-5500.0, -5499.0, -5498.0]))
    table = format_seed_table(rows, stats)
    assert "| 2 |" in table and "**no**" in table and "never" in table
    assert "2/3" in table and "3/3" in table

"""Metrics against answers known independently of the code: ISO 2631-1 Table 3, closed-form
responses of sines, Parseval's theorem, hand arithmetic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mr_suspension_env.metrics import (
    peak,
    psd,
    rms,
    tire_load_ratio,
    wk_response,
    wk_rms,
    wk_weight,
)

# ISO 2631-1:1997 Table 3, weighting Wk, one-third-octave bands 0.1-80 Hz (band numbers -10 to
# 19): nominal mid-band frequency (Hz) and weighting factor. The standard prints the factor
# times 1000 (31.2 ... 1054 ... 132), i.e. to 3 significant figures, 4 at and above 1000.
WK_TABLE_3 = [
    (0.1, 0.0312),
    (0.125, 0.0486),
    (0.16, 0.0790),
    (0.2, 0.121),
    (0.25, 0.182),
    (0.315, 0.263),
    (0.4, 0.352),
    (0.5, 0.418),
    (0.63, 0.459),
    (0.8, 0.477),
    (1.0, 0.482),
    (1.25, 0.484),
    (1.6, 0.494),
    (2.0, 0.531),
    (2.5, 0.631),
    (3.15, 0.804),
    (4.0, 0.967),
    (5.0, 1.039),
    (6.3, 1.054),
    (8.0, 1.036),
    (10.0, 0.988),
    (12.5, 0.902),
    (16.0, 0.768),
    (20.0, 0.636),
    (25.0, 0.513),
    (31.5, 0.405),
    (40.0, 0.314),
    (50.0, 0.246),
    (63.0, 0.186),
    (80.0, 0.132),
]


def _last_digit(value: float) -> float:
    """One unit in the last digit the table prints for ``value`` (printed as value * 1000)."""
    return 1e-4 if value < 0.1 else 1e-3


@pytest.mark.parametrize(("f", "factor"), WK_TABLE_3)
def test_wk_magnitude_matches_iso2631_table3(f, factor):
    # The table's factors follow the Annex A formula at the *nominal* band frequencies: at the
    # exact mid-band frequencies 10**(n/10) the steep 0.125-0.16 Hz flank would differ from the
    # printed values by up to 14 units of the last digit (1.8 %), at the nominal ones by at most
    # 0.7. Rounding alone accounts for half a unit; allowing one unit covers the rest of the
    # table's own arithmetic while staying far inside 1 % (0.83 % at worst, at 0.2 Hz).
    assert abs(abs(wk_response(f)) - factor) <= _last_digit(factor)


def test_wk_response_is_zero_at_dc_and_hermitian():
    assert wk_response(0.0) == 0
    f = np.array([0.3, 2.0, 7.0, 150.0])
    np.testing.assert_array_equal(wk_response(-f), np.conj(wk_response(f)))
    assert wk_response(f).shape == f.shape and np.iscomplexobj(wk_response(f))


@pytest.mark.parametrize("fs", [200.0, 1000.0])
@pytest.mark.parametrize("f", [0.5, 1.0, 4.0, 6.3, 16.0, 63.0])
def test_wk_weight_of_sine_is_scaled_and_shifted_sine(fs, f):
    # 10 s holds a whole number of periods of every f, so the tone sits on one FFT bin and the
    # circular weighting is exact: the output is A |H| sin(wt + arg H).
    duration, amplitude = 10.0, 1.7
    t = np.arange(round(duration * fs)) / fs
    x = amplitude * np.sin(2 * np.pi * f * t)
    h = wk_response(f)
    expected = amplitude * abs(h) * np.sin(2 * np.pi * f * t + np.angle(h))
    np.testing.assert_allclose(wk_weight(x, fs), expected, rtol=0, atol=1e-12 * amplitude)
    assert wk_rms(x, fs) == pytest.approx(abs(h) * amplitude / math.sqrt(2), rel=1e-12)


def test_wk_rms_of_sine_against_table_value():
    # Direct check of the whole chain against the standard: 6.3 Hz tabulated as 1.054.
    fs, amplitude = 500.0, 2.0
    t = np.arange(5000) / fs
    x = amplitude * np.sin(2 * np.pi * 6.3 * t)
    assert abs(wk_rms(x, fs) / (amplitude / math.sqrt(2)) - 1.054) <= 1e-3


def test_wk_weight_removes_mean_and_keeps_shape_along_any_axis():
    fs = 100.0
    rng = np.random.default_rng(3)
    x = rng.normal(size=(3, 1000)) + 5.0
    y = wk_weight(x, fs)
    assert y.shape == x.shape
    np.testing.assert_allclose(y.mean(axis=-1), 0.0, atol=1e-12)
    # A batch laid out along axis 0 gives the same records, transposed.
    np.testing.assert_allclose(wk_weight(x.T, fs, axis=0), y.T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(wk_rms(x.T, fs, axis=0), np.sqrt(np.mean(y**2, axis=-1)))


def test_psd_of_white_noise_integrates_to_variance():
    fs, sigma = 1000.0, 2.0
    x = np.random.default_rng(7).normal(0.0, sigma, size=2**16)
    f, pxx = psd(x, fs)
    df = f[1] - f[0]
    assert df == pytest.approx(fs / 4096)  # the documented default segment
    assert f[0] == 0 and f[-1] == pytest.approx(fs / 2)
    # Parseval: the one-sided density integrates to the variance; 31 averaged segments keep the
    # estimate within a few percent.
    assert np.sum(pxx) * df == pytest.approx(np.var(x), rel=0.03)
    # Flat at the white-noise level 2 sigma^2 / fs (one-sided).
    assert np.median(pxx) == pytest.approx(2 * sigma**2 / fs, rel=0.05)


def test_psd_of_sine_peaks_at_its_frequency_and_holds_its_power():
    fs, f0, amplitude = 200.0, 12.5, 3.0
    t = np.arange(20_000) / fs
    x = amplitude * np.sin(2 * np.pi * f0 * t)
    f, pxx = psd(x, fs, nperseg=1024)
    assert abs(f[np.argmax(pxx)] - f0) <= (f[1] - f[0]) / 2
    assert np.sum(pxx) * (f[1] - f[0]) == pytest.approx(amplitude**2 / 2, rel=0.01)


def test_psd_default_segment_shrinks_to_short_record():
    f, pxx = psd(np.random.default_rng(0).normal(size=1000), 100.0)
    assert f[1] - f[0] == pytest.approx(100.0 / 1000)
    assert pxx.shape == f.shape == (501,)


def test_psd_along_axis_zero():
    x = np.random.default_rng(1).normal(size=(2048, 2))
    f, pxx = psd(x, 50.0, nperseg=256, axis=0)
    assert f.shape == (129,) and pxx.shape == (129, 2)
    np.testing.assert_allclose(pxx[:, 1], psd(x[:, 1], 50.0, nperseg=256)[1])


def test_rms_and_peak_of_simple_arrays():
    assert rms([1.0, -1.0, 1.0, -1.0]) == 1.0
    assert rms([3.0, 4.0]) == pytest.approx(math.sqrt(12.5))
    assert rms([-2.5]) == 2.5
    assert peak([-5.0, 3.0, 4.9]) == 5.0
    np.testing.assert_array_equal(rms([[3.0, 3.0], [0.0, 0.0]], axis=0), [math.sqrt(4.5)] * 2)
    np.testing.assert_array_equal(peak([[1.0, -7.0], [2.0, 0.5]]), [7.0, 2.0])
    # A sine over whole periods has rms A / sqrt(2) and peak A (sampled at its crests).
    t = np.arange(400) / 400
    x = 2.0 * np.sin(2 * np.pi * 5 * t)
    assert rms(x) == pytest.approx(2.0 / math.sqrt(2), rel=1e-13)
    assert peak(x) == pytest.approx(2.0, rel=1e-13)


def test_tire_load_ratio():
    assert tire_load_ratio([300.0, -300.0, 300.0, -300.0], 1500.0) == pytest.approx(0.2)
    np.testing.assert_allclose(tire_load_ratio([[100.0, -100.0], [0.0, 0.0]], 1000.0), [0.1, 0.0])


@pytest.mark.parametrize("static_load", [0.0, -1000.0, math.nan, math.inf])
def test_tire_load_ratio_rejects_bad_static_load(static_load):
    with pytest.raises(ValueError, match="static_load"):
        tire_load_ratio([1.0, -1.0], static_load)


@pytest.mark.parametrize("fs", [0.0, -100.0, math.nan, math.inf, "fast"])
def test_bad_sample_rate_is_rejected(fs):
    x = np.zeros(64)
    for call in (wk_weight, wk_rms, psd):
        with pytest.raises(ValueError, match="fs"):
            call(x, fs)


@pytest.mark.parametrize("nperseg", [0, 65, 10.5])
def test_psd_rejects_bad_nperseg(nperseg):
    with pytest.raises(ValueError, match="nperseg"):
        psd(np.zeros(64), 10.0, nperseg=nperseg)


def test_empty_or_scalar_records_are_rejected():
    for call in (rms, peak, lambda x: wk_weight(x, 100.0), lambda x: psd(x, 100.0)):
        with pytest.raises(ValueError):
            call(np.zeros(0))
        with pytest.raises(ValueError):
            call(1.0)

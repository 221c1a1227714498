"""Ride-comfort and road-holding metrics: RMS, peak, ISO 2631-1 Wk weighting, Welch PSD.

The Wk weighting is applied in the frequency domain with the analog transfer function of the
standard, so the weighted value does not depend on the sample rate (no bilinear warping and no
discrete filter design to validate separately).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal

__all__ = [
    "peak",
    "psd",
    "rms",
    "tire_load_ratio",
    "AXIS_FACTORS",
    "vdv",
    "we_response",
    "we_rms",
    "wk_response",
    "wk_rms",
    "wk_weight",
]

# Weighting Wk (vertical whole-body vibration, seated) of ISO 2631-1:1997 Annex A, with the
# parameters as ISO 8041 restates them for its reference weightings. Frequencies in Hz.
_F1 = 0.4  # band-limiting high-pass corner
_F2 = 100.0  # band-limiting low-pass corner
_Q12 = 1.0 / math.sqrt(2.0)  # both band limits are 2nd-order Butterworth
_F3 = 12.5  # acceleration-velocity transition: zero
_F4 = 12.5  # acceleration-velocity transition: pole pair
_Q4 = 0.63
_F5 = 2.37  # upward step: zero pair
_Q5 = 0.91
_F6 = 3.35  # upward step: pole pair
_Q6 = 0.91
_K = 1.0  # overall gain constant K of ISO 8041; unity for Wk
# Weighting We (rotational vibration on a seat: roll and pitch) of ISO 2631-1:1997 Annex A:
# the same band limits, an acceleration-velocity transition at 1 Hz, no upward step.
_F3_WE = 1.0
_F4_WE = 1.0
_Q4_WE = 0.63
# ISO 2631-1:1997 8.2.3 (comfort, seated): multiplying factors of the rotational axes on the
# seat surface, m/rad, so that k a_w of a rotation (rad/s^2) adds to the vertical's (m/s^2,
# factor 1) in the vibration total value sqrt(sum (k a_w)^2).
AXIS_FACTORS = {"heave": 1.0, "roll": 0.63, "pitch": 0.40}

# Default Welch segment: 4096 samples is 4.1 s at 1 kHz (0.24 Hz bins) and 20 s at 200 Hz, which
# resolves the body (~1 Hz) and wheel-hop (~10 Hz) modes while still averaging several
# segments over the minute-long records a ride-comfort evaluation uses.
_DEFAULT_NPERSEG = 4096


def _check_fs(fs: float) -> float:
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        raise ValueError(f"fs must be a finite number > 0 Hz, got {fs!r}") from None
    if not (math.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be a finite number > 0 Hz, got {fs!r}")
    return fs


def _as_record(x: np.ndarray, axis: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 0:
        raise ValueError("expected an array with at least one dimension, got a scalar")
    if x.shape[axis] == 0:
        # numpy would return nan (with a warning) for rms and raise for max; a metric of an
        # empty record is a caller bug either way, so say so uniformly.
        raise ValueError(f"the record along axis {axis} is empty")
    return x


def rms(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Root-mean-square value along one axis.

    Parameters
    ----------
    x : array_like
        Real samples; at least one along ``axis``.
    axis : int, optional
        Axis holding the time samples. Default: the last.

    Returns
    -------
    numpy.ndarray or float
        ``sqrt(mean(x**2))`` along ``axis``; the mean is *not* removed.

    Raises
    ------
    ValueError
        If ``x`` is a scalar or empty along ``axis``.
    """
    x = _as_record(x, axis)
    return np.sqrt(np.mean(np.square(x), axis=axis))


def peak(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Largest absolute value along one axis.

    Parameters
    ----------
    x : array_like
        Real samples; at least one along ``axis``.
    axis : int, optional
        Axis holding the time samples. Default: the last.

    Returns
    -------
    numpy.ndarray or float
        ``max(abs(x))`` along ``axis``.

    Raises
    ------
    ValueError
        If ``x`` is a scalar or empty along ``axis``.
    """
    x = _as_record(x, axis)
    return np.max(np.abs(x), axis=axis)


def wk_response(f_hz: np.ndarray) -> np.ndarray:
    """Complex frequency response of the ISO 2631-1 Wk weighting.

    Wk weights vertical (z-axis) whole-body acceleration of a seated person (ISO 2631-1:1997,
    Annex A; ISO 8041). With ``p = j 2 pi f`` and ``w_i = 2 pi f_i`` it is the product

    - band-limiting high-pass ``Hh = 1 / (1 + sqrt(2) w1/p + (w1/p)**2)``,
    - band-limiting low-pass ``Hl = 1 / (1 + sqrt(2) p/w2 + (p/w2)**2)``,
    - acceleration-velocity transition
      ``Ht = (1 + p/w3) / (1 + p/(Q4 w4) + (p/w4)**2)``,
    - upward step ``Hs = (1 + p/(Q5 w5) + (p/w5)**2) / (1 + p/(Q6 w6) + (p/w6)**2)
      * (w5/w6)**2``,

    times the gain constant ``K = 1``, with f1 = 0.4 Hz, f2 = 100 Hz, f3 = f4 = 12.5 Hz,
    Q4 = 0.63, f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91.

    Parameters
    ----------
    f_hz : array_like
        Frequencies, Hz. Zero is allowed (the response is exactly 0 there); a negative
        frequency gives the complex conjugate of the positive one.

    Returns
    -------
    numpy.ndarray
        Complex response, same shape as ``f_hz``; ``abs()`` of it is the weighting factor
        tabulated in ISO 2631-1 Table 3 (e.g. about 0.482 at 1 Hz and 1.054 at 6.3 Hz).
    """
    p = 2j * np.pi * np.asarray(f_hz, dtype=float)
    w1, w2, w3, w4, w5, w6 = (2.0 * np.pi * f for f in (_F1, _F2, _F3, _F4, _F5, _F6))
    # The high-pass is multiplied through by p**2 so that f = 0 (the rfft DC bin) gives an
    # exact 0 instead of a division by zero; algebraically it is the standard's expression.
    hh = p**2 / (p**2 + p * w1 / _Q12 + w1**2)
    hl = 1.0 / (1.0 + p / (_Q12 * w2) + (p / w2) ** 2)
    ht = (1.0 + p / w3) / (1.0 + p / (_Q4 * w4) + (p / w4) ** 2)
    hs = (1.0 + p / (_Q5 * w5) + (p / w5) ** 2) / (1.0 + p / (_Q6 * w6) + (p / w6) ** 2)
    hs = hs * (w5 / w6) ** 2
    return _K * hh * hl * ht * hs


def we_response(f_hz: np.ndarray) -> np.ndarray:
    """Complex frequency response of the ISO 2631-1 We weighting (rotational vibration,
    seated: roll and pitch): :func:`wk_response`'s band limits ``Hh Hl`` times its
    acceleration-velocity transition with ``f3 = f4 = 1 Hz``, ``Q4 = 0.63``, no upward step,
    ``K = 1``. Above 1 Hz it falls as ``1/f`` (angular velocity weighting)."""
    p = 2j * np.pi * np.asarray(f_hz, dtype=float)
    w1, w2, w3, w4 = (2.0 * np.pi * f for f in (_F1, _F2, _F3_WE, _F4_WE))
    hh = p**2 / (p**2 + p * w1 / _Q12 + w1**2)
    hl = 1.0 / (1.0 + p / (_Q12 * w2) + (p / w2) ** 2)
    ht = (1.0 + p / w3) / (1.0 + p / (_Q4_WE * w4) + (p / w4) ** 2)
    return _K * hh * hl * ht


def we_rms(signal: np.ndarray, fs: float, axis: int = -1) -> np.ndarray:
    """Frequency-weighted RMS angular acceleration of ISO 2631-1 (We), as :func:`wk_rms`
    (rad/s^2; times :data:`AXIS_FACTORS` for the vibration total value)."""
    return rms(_weighted(signal, fs, axis, we_response), axis=axis)


def _weighted(signal, fs, axis, response_of):
    fs = _check_fs(fs)
    x = _as_record(signal, axis)
    n = x.shape[axis]
    spectrum = np.fft.rfft(x, axis=axis)
    response = response_of(np.fft.rfftfreq(n, d=1.0 / fs))
    # Put the frequency axis where the time axis was, so the response broadcasts over the
    # other dimensions of a batch of records.
    shape = [1] * x.ndim
    shape[axis] = response.size
    return np.fft.irfft(spectrum * response.reshape(shape), n=n, axis=axis)


def wk_weight(signal: np.ndarray, fs: float, axis: int = -1) -> np.ndarray:
    """Apply the ISO 2631-1 Wk weighting to an acceleration record.

    The record is transformed with a real FFT, each bin is multiplied by
    :func:`wk_response` at that bin's frequency, and the product is transformed back. Because
    the analog response is sampled exactly, the result is the same at any sample rate (no
    bilinear-transform frequency warping); content above the 100 Hz band limit is attenuated
    as the standard prescribes, up to the Nyquist frequency.

    The operation is circular: it treats the record as one period of a periodic signal, so the
    start and end of the record interact through the filter's memory (the 0.4 Hz high-pass
    rings for a few seconds). For the long stationary records used for an RMS value this end
    effect is negligible; for short or transient records (a single bump) pad or use a causal
    filter instead.

    Parameters
    ----------
    signal : array_like
        Real acceleration samples, m/s^2 (any unit; the weighting is dimensionless).
    fs : float
        Sample rate, Hz.
    axis : int, optional
        Axis holding the time samples. Default: the last.

    Returns
    -------
    numpy.ndarray
        Weighted signal, same shape and unit as ``signal``. Its mean is zero because Wk is zero
        at 0 Hz.

    Raises
    ------
    ValueError
        If ``fs`` is not a finite number > 0, or ``signal`` is a scalar or empty along
        ``axis``.
    """
    return _weighted(signal, fs, axis, wk_response)


def wk_rms(signal: np.ndarray, fs: float, axis: int = -1) -> np.ndarray:
    """Frequency-weighted RMS acceleration ``a_w`` of ISO 2631-1 (Wk, vertical, seated).

    Parameters
    ----------
    signal : array_like
        Real acceleration samples, m/s^2.
    fs : float
        Sample rate, Hz.
    axis : int, optional
        Axis holding the time samples. Default: the last.

    Returns
    -------
    numpy.ndarray or float
        RMS of :func:`wk_weight` of ``signal`` along ``axis``, same unit as ``signal``.

    Raises
    ------
    ValueError
        As :func:`wk_weight`.
    """
    return rms(wk_weight(signal, fs, axis=axis), axis=axis)


def vdv(signal: np.ndarray, fs: float, axis: int = -1) -> np.ndarray:
    """Fourth-power vibration dose value of ISO 2631-1 (6.3.2), Wk-weighted, m/s^1.75.

    ``VDV = (integral of a_w(t)^4 dt)^(1/4)`` over the record, with ``a_w`` the
    :func:`wk_weight` of ``signal`` and the integral the sum of samples over ``fs``. Unlike
    the RMS it grows with the record's length and weighs shocks heavily: the standard's
    measure where the crest factor exceeds 9, as over a bump or a pothole.
    """
    fs = _check_fs(fs)
    aw = wk_weight(signal, fs, axis=axis)
    return (np.sum(aw**4, axis=axis) / fs) ** 0.25


def psd(
    signal: np.ndarray, fs: float, nperseg: int | None = None, axis: int = -1
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density by Welch's method.

    Hann-windowed segments with 50 % overlap, the mean of each segment removed, periodograms
    averaged (``scipy.signal.welch`` with density scaling). The PSD integrates over frequency
    to the variance of the signal.

    Parameters
    ----------
    signal : array_like
        Real samples.
    fs : float
        Sample rate, Hz.
    nperseg : int, optional
        Samples per segment; the frequency resolution is ``fs / nperseg``. Default:
        ``min(n, 4096)`` for ``n`` samples along ``axis``, i.e. 4096-sample segments (several of
        them averaged for records of a minute or more) or one segment spanning a short record.
    axis : int, optional
        Axis holding the time samples. Default: the last.

    Returns
    -------
    f : numpy.ndarray
        Frequencies from 0 to ``fs / 2``, Hz.
    pxx : numpy.ndarray
        PSD along ``axis`` at ``f``, in (unit of ``signal``)^2 / Hz.

    Raises
    ------
    ValueError
        If ``fs`` is not a finite number > 0, ``signal`` is a scalar or empty along ``axis``,
        or ``nperseg`` is not an integer in ``[1, n]``.
    """
    fs = _check_fs(fs)
    x = _as_record(signal, axis)
    n = x.shape[axis]
    if nperseg is None:
        nperseg = min(n, _DEFAULT_NPERSEG)
    elif int(nperseg) != nperseg or not 1 <= nperseg <= n:
        # scipy would shrink an oversized segment with only a warning, silently changing the
        # resolution the caller asked for.
        raise ValueError(f"nperseg must be an integer in [1, {n}], got {nperseg!r}")
    return scipy.signal.welch(
        x,
        fs=fs,
        window="hann",
        nperseg=int(nperseg),
        detrend="constant",
        return_onesided=True,
        scaling="density",
        axis=axis,
    )


def tire_load_ratio(tire_load: np.ndarray, static_load: float, axis: int = -1) -> np.ndarray:
    """Road-holding index: RMS dynamic tire load relative to the static wheel load.

    Parameters
    ----------
    tire_load : array_like
        Dynamic tire load, N: the tire force minus its static value (e.g. tire stiffness times
        tire deflection about static equilibrium). The mean is not removed, because a
        persistent offset from the static load is part of what the index should expose.
    static_load : float
        Static wheel load, N (e.g. ``QuarterCarParams.static_tire_load``).
    axis : int, optional
        Axis holding the time samples. Default: the last.

    Returns
    -------
    numpy.ndarray or float
        ``rms(tire_load) / static_load``, dimensionless. The tire lifts off whenever the
        dynamic load falls below ``-static_load``, so the ratio must stay well below 1 for the
        wheel to keep contact.

    Raises
    ------
    ValueError
        If ``static_load`` is not a finite number > 0, or ``tire_load`` is a scalar or empty
        along ``axis``.
    """
    static_load = float(static_load)
    if not (math.isfinite(static_load) and static_load > 0):
        raise ValueError(f"static_load must be a finite number > 0 N, got {static_load!r}")
    return rms(tire_load, axis=axis) / static_load

"""Road inputs: ISO 8608 random roads (paper eq. 1), bumps, steps, sines, replayed profiles.

Every generator returns the elevation under the tire, in metres, sampled at the instants
``t = t0 + k dt``; the simulator treats it as linear between samples (first-order hold).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal

from .params import RoadParams
from .validation import choice, finite_array, integer, real

__all__ = [
    "bump",
    "iso8608_psd",
    "iso8608_road",
    "replay",
    "sine",
    "sine_sweep",
    "step",
]


# Largest record a generator builds: 8e8 bytes of float64. Longer requests are refused with
# this number instead of failing with a MemoryError (or swapping) half-way.
MAX_SAMPLES = 10**8
# Largest accepted elevation magnitude, m: above any road on Earth relative to sea level, and
# small enough that the car's responses and their squares stay finite.
MAX_ELEVATION = 1e4


def _check_samples(n: int, dt: float) -> tuple[int, float]:
    return (
        integer("n_samples", n, low=1, high=MAX_SAMPLES),
        real("dt", dt, low=0.0, low_open=True, unit="s"),
    )


def _check_speed(speed: float) -> float:
    return real("speed", speed, low=0.0, low_open=True, high=1e3, unit="m/s")


def _check_height(name: str, value: float) -> float:
    return real(name, value, low=-MAX_ELEVATION, high=MAX_ELEVATION, unit="m")


def iso8608_psd(n: np.ndarray, road_class: str = "C", n0: float = 0.1) -> np.ndarray:
    """ISO 8608 one-sided spatial displacement PSD ``Gd(n) = Gd(n0) (n/n0)^-2``, m^3."""
    G0 = RoadParams(road_class=road_class, n0=n0).G0
    return G0 * (np.asarray(n, dtype=float) / n0) ** -2


def iso8608_road(
    road: RoadParams,
    dt: float,
    n_samples: int,
    rng: np.random.Generator,
    initial: float | None = None,
) -> np.ndarray:
    """Random road of paper eq. 1, sampled exactly at ``dt`` (an Ornstein-Uhlenbeck process).

    ``z[k+1] = rho z[k] + s e[k]`` with ``rho = exp(-2 pi f0 dt)``,
    ``s^2 = var (1 - rho^2)`` and ``e`` standard normal: the exact transition of
    ``dz = -2 pi f0 z dt + sigma dW``, at any ``dt`` (no Euler step, no guessed variance).

    Parameters
    ----------
    road : RoadParams
        Class, speed and filter.
    dt : float
        Sample interval, s.
    n_samples : int
        Number of samples, including the initial one.
    rng : numpy.random.Generator
        The only source of randomness (``n_samples`` normals are drawn, one more when
        ``initial`` is None).
    initial : float, optional
        Elevation at the first sample, m; drawn from the stationary distribution if omitted.

    Returns
    -------
    ndarray, shape (n_samples,)
    """
    if not isinstance(road, RoadParams):
        raise TypeError(f"road must be a RoadParams, got {type(road).__name__}")
    n_samples, dt = _check_samples(n_samples, dt)
    if initial is not None:
        initial = _check_height("initial", initial)
    var = road.stationary_variance
    rho = math.exp(-road.decay_rate * dt)
    z0 = math.sqrt(var) * rng.standard_normal() if initial is None else float(initial)
    e = rng.standard_normal(n_samples - 1) * math.sqrt(var * (1.0 - rho * rho))
    z = np.empty(n_samples)
    z[0] = z0
    if n_samples > 1:
        z[1:], _ = scipy.signal.lfilter([1.0], [1.0, -rho], e, zi=[rho * z0])
    return z


def _times(n_samples: int, dt: float) -> np.ndarray:
    n_samples, dt = _check_samples(n_samples, dt)
    return dt * np.arange(n_samples)


def bump(
    dt: float,
    n_samples: int,
    speed: float,
    height: float = 0.05,
    length: float = 0.5,
    start: float = 1.0,
    shape: str = "cosine",
) -> np.ndarray:
    """A single bump of ``height`` m and ``length`` m, its leading edge ``start`` m ahead.

    ``shape="cosine"`` is ``h (1 - cos(2 pi s / L)) / 2`` (ISO 2631-style 1-cos bump, smooth);
    ``shape="half-sine"`` is ``h sin(pi s / L)`` (a kink at either edge).
    """
    speed = _check_speed(speed)
    height = _check_height("height", height)
    length = real("length", length, low=0.0, low_open=True, high=1e6, unit="m")
    start = real("start", start, unit="m")
    choice("shape", shape, ("cosine", "half-sine"))
    s = (_times(n_samples, dt) * speed - start) / length
    inside = (s >= 0) & (s <= 1)
    if shape == "cosine":
        profile = 0.5 * height * (1.0 - np.cos(2.0 * np.pi * s))
    else:
        profile = height * np.sin(np.pi * s)
    return np.where(inside, profile, 0.0)


def step(dt: float, n_samples: int, height: float = 0.02, at: float = 0.5) -> np.ndarray:
    """A step of ``height`` m at time ``at`` s (a kerb; linear over one sample)."""
    height, at = _check_height("height", height), real("at", at, unit="s")
    return np.where(_times(n_samples, dt) >= at, height, 0.0)


def sine(dt: float, n_samples: int, amplitude: float = 0.01, frequency: float = 1.5) -> np.ndarray:
    """``amplitude sin(2 pi frequency t)``, m (frequency in Hz, as the tire sees it)."""
    amplitude = _check_height("amplitude", amplitude)
    frequency = real("frequency", frequency, low=0.0, high=1e6, unit="Hz")
    return amplitude * np.sin(2.0 * np.pi * frequency * _times(n_samples, dt))


def sine_sweep(
    dt: float,
    n_samples: int,
    amplitude: float = 0.005,
    f_start: float = 0.5,
    f_end: float = 20.0,
) -> np.ndarray:
    """Logarithmic sine sweep from ``f_start`` to ``f_end`` Hz over the record
    (``scipy.signal.chirp``), m."""
    amplitude = _check_height("amplitude", amplitude)
    f_start = real("f_start", f_start, low=0.0, low_open=True, high=1e6, unit="Hz")
    f_end = real("f_end", f_end, low=0.0, low_open=True, high=1e6, unit="Hz")
    t = _times(n_samples, dt)
    return amplitude * scipy.signal.chirp(
        t, f0=f_start, t1=max(t[-1], dt), f1=f_end, method="logarithmic", phi=-90
    )


def replay(
    profile: np.ndarray,
    spacing: float,
    speed: float,
    dt: float,
    n_samples: int,
) -> np.ndarray:
    """A measured profile (elevations ``spacing`` m apart) driven at ``speed``, resampled at
    ``dt`` by linear interpolation.

    Raises ``ValueError`` if the profile is shorter than the distance the car covers, holds
    non-finite elevations or elevations beyond ``MAX_ELEVATION`` (1e4 m), and ``TypeError``
    if it is not a numeric array-like.
    """
    speed = _check_speed(speed)
    profile = finite_array("road_profile", profile, ndim=1, max_abs=MAX_ELEVATION, unit="m")
    if profile.size < 2:
        raise ValueError(
            f"road_profile must be a 1-D array of >= 2 elevations, got shape {profile.shape}"
        )
    spacing = real("road_spacing", spacing, low=0.0, low_open=True, high=1e6, unit="m")
    n_samples, dt = _check_samples(n_samples, dt)
    distance = _times(n_samples, dt) * speed
    covered = spacing * (profile.size - 1)
    if distance[-1] > covered * (1 + 1e-12):
        raise ValueError(
            f"road_profile covers {covered:.3f} m but the episode needs {distance[-1]:.3f} m "
            f"({n_samples} samples at {dt} s and {speed} m/s); pass a longer profile"
        )
    return np.interp(distance, spacing * np.arange(profile.size), profile)

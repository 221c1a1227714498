"""Road inputs: ISO 8608 PSD (the acceptance test is physical), replay, deterministic shapes."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from mr_suspension_env import RoadParams, road


@pytest.mark.parametrize("road_class, speed", [("C", 20.0), ("A", 10.0), ("E", 30.0)])
def test_spatial_psd_equals_iso8608(road_class, speed):
    """One-sided spatial PSD of a long record = Gd(n0) (n/n0)^-2 within +-10 % on
    0.05-2 cycles/m (Welch, averaged over 20 independent 20 km roads and within bands)."""
    r = RoadParams(road_class=road_class, speed=speed)
    dt = 0.04 / speed  # 4 cm between samples: Nyquist 12.5 cycles/m, aliasing < 1 % at 2
    n = int(20_000 / 0.04)
    rngs = [np.random.default_rng(1000 + i) for i in range(20)]
    spacing = speed * dt
    n_per_seg = int(400 / spacing)  # 0.0025 cycles/m resolution
    psds = []
    for g in rngs:
        z = road.iso8608_road(r, dt, n, g)
        freq, pz = scipy.signal.welch(z, fs=1 / spacing, nperseg=n_per_seg)
        psds.append(pz)
    pz = np.mean(psds, axis=0)
    edges = np.geomspace(0.05, 2.0, 13)  # ~third-octave bands
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        band = (freq >= lo) & (freq < hi)
        ratio = np.mean(pz[band]) / np.mean(road.iso8608_psd(freq[band], road_class))
        assert abs(ratio - 1) < 0.10, (lo, hi, ratio)


def test_ou_sampling_is_exact_at_any_step():
    """Variance and one-step correlation are the OU's exact values even for a coarse step."""
    r = RoadParams()
    for dt in (0.001, 0.5):
        z = np.stack([road.iso8608_road(r, dt, 4000, np.random.default_rng(i)) for i in range(200)])
        assert np.var(z) == pytest.approx(r.stationary_variance, rel=0.05)
        rho = np.mean(z[:, 1:] * z[:, :-1]) / np.mean(z[:, :-1] ** 2)
        assert rho == pytest.approx(np.exp(-2 * np.pi * 0.1 * dt), abs=0.01)


def test_determinism_per_seed():
    r = RoadParams()
    a = road.iso8608_road(r, 1e-3, 1000, np.random.default_rng(42))
    b = road.iso8608_road(r, 1e-3, 1000, np.random.default_rng(42))
    c = road.iso8608_road(r, 1e-3, 1000, np.random.default_rng(43))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    d = road.iso8608_road(r, 1e-3, 1000, np.random.default_rng(42), initial=0.01)
    assert d[0] == 0.01


def test_replay_interpolates_linearly_and_checks_length():
    profile = np.array([0.0, 0.1, 0.0, -0.1])
    y = road.replay(profile, spacing=1.0, speed=2.0, dt=0.25, n_samples=7)  # 0 .. 3 m
    np.testing.assert_allclose(y, [0.0, 0.05, 0.1, 0.05, 0.0, -0.05, -0.1])
    with pytest.raises(ValueError, match="road_profile"):
        road.replay(profile, spacing=1.0, speed=2.0, dt=0.25, n_samples=8)
    with pytest.raises(ValueError, match="road_spacing"):
        road.replay(profile, spacing=0.0, speed=2.0, dt=0.25, n_samples=2)
    with pytest.raises(ValueError, match="road_profile"):
        road.replay([0.0, np.nan], spacing=1.0, speed=1.0, dt=0.1, n_samples=2)


def test_bump_shapes():
    dt, speed = 1e-3, 10.0
    y = road.bump(dt, 1001, speed, height=0.05, length=0.5, start=1.0, shape="cosine")
    t = dt * np.arange(1001)
    assert y.max() == pytest.approx(0.05, rel=1e-6)
    assert t[np.argmax(y)] == pytest.approx((1.0 + 0.25) / speed, abs=dt)
    assert np.all(y[t * speed < 1.0] == 0) and np.all(y[t * speed > 1.5] == 0)
    hs = road.bump(dt, 1001, speed, height=0.05, length=0.5, start=1.0, shape="half-sine")
    assert hs.max() == pytest.approx(0.05, rel=1e-6)
    with pytest.raises(ValueError, match="shape"):
        road.bump(dt, 10, speed, shape="square")
    with pytest.raises(ValueError, match="speed"):
        road.bump(dt, 10, -1.0)


def test_step_sine_sweep():
    dt = 1e-3
    s = road.step(dt, 1000, height=0.02, at=0.5)
    assert s[499] == 0 and s[500] == 0.02
    y = road.sine(dt, 1000, amplitude=0.01, frequency=2.0)
    assert np.sqrt(np.mean(y**2)) == pytest.approx(0.01 / np.sqrt(2), rel=1e-3)
    sw = road.sine_sweep(dt, 10_000, amplitude=0.005, f_start=0.5, f_end=20.0)
    assert np.max(np.abs(sw)) <= 0.005 + 1e-12
    # instantaneous frequency near the end ~ 20 Hz: count zero crossings in the last 0.5 s
    tail = sw[-500:]
    crossings = np.count_nonzero(np.diff(np.sign(tail)) != 0)
    assert 17 <= crossings / 2 / 0.5 <= 21

"""Frequency responses (paper eqs. 11-15) against the paper's own Laplace-domain equations."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SEED

from mr_suspension_env import QuarterCarParams
from mr_suspension_env.analysis import frequency_response, skyhook_system


def _seed_laplace(s, c_sky):
    """Solve paper eqs. 11-13 (with eq. 11's (c3 + k3) read as (c3 S + k3)) for X/Y."""
    m1, m2, m3, k1, k2, k3, c2, c3 = [
        SEED[k] for k in ("m1", "m2", "m3", "k1", "k2", "k3", "c2", "c3")
    ]
    M = np.array(
        [
            [m1 * s**2 + (c2 + c3) * s + k1 + k2 + k3, -(c2 * s + k2), -(c3 * s + k3)],
            [-(c2 * s + k2), m2 * s**2 + (c2 + c_sky) * s + k2, 0],
            [-(c3 * s + k3), 0, m3 * s**2 + c3 * s + k3],
        ]
    )
    return np.linalg.solve(M, np.array([k1, 0, 0]))


@pytest.mark.parametrize("c_sky", [0.0, 2000.0, 4000.0])
def test_matches_seed_equations(c_sky):
    f = np.array([0.3, 1.4, 5.0, 12.0, 24.0, 40.0])
    H1, H2 = frequency_response(QuarterCarParams(), f, c_sky)
    for i, fi in enumerate(f):
        x = _seed_laplace(2j * np.pi * fi, c_sky)
        assert H1[i] == pytest.approx(x[0], rel=1e-9)
        assert H2[i] == pytest.approx(x[1], rel=1e-9)


def test_low_frequency_limit_and_poles():
    H1, H2 = frequency_response(QuarterCarParams(), [1e-4])
    assert abs(H2[0]) == pytest.approx(1.0, abs=1e-6)
    assert abs(H1[0]) == pytest.approx(1.0, abs=1e-6)
    A, _ = skyhook_system(QuarterCarParams(), 2000.0)
    poles = np.linalg.eigvals(A)
    assert np.all(poles.real < 0)
    # |H| peaks near each lightly damped pole's frequency (body bounce)
    body = min(poles, key=lambda z: abs(z))
    f = np.linspace(0.2, 5, 2000)
    _, H2p = frequency_response(QuarterCarParams(), f, 0.0)
    A0, _ = skyhook_system(QuarterCarParams(), 0.0)
    body0 = min(np.linalg.eigvals(A0), key=lambda z: abs(z))
    assert f[np.argmax(np.abs(H2p))] == pytest.approx(abs(body0.imag) / (2 * np.pi), rel=0.1)
    assert abs(body.real) > abs(body0.real)  # sky-hook damps the body mode


def test_skyhook_lowers_body_resonance_and_rejects_bad_gain():
    f = np.array([1.3])
    _, passive = frequency_response(QuarterCarParams(), f, 0.0)
    _, sky = frequency_response(QuarterCarParams(), f, 2000.0)
    assert abs(sky[0]) < abs(passive[0])
    with pytest.raises(ValueError, match="c_sky"):
        frequency_response(QuarterCarParams(), f, -1.0)

"""Frequency responses of the quarter car (paper eqs. 11-15).

The paper treats sky-hook as an ideal linear force ``-C_sky x2'`` on the body (eqs. 8-10). Here
that is the state-space model of :func:`mr_suspension_env.linalg.state_space` with ``C_sky``
added to the body's absolute damping, so the responses cannot disagree with the simulator.
(The paper's eq. 11 misprints ``(c3 + k3)`` for ``(c3 S + k3)``.)
"""

from __future__ import annotations

import numpy as np

from .linalg import state_space
from .params import QuarterCarParams

__all__ = ["frequency_response", "skyhook_system"]


def skyhook_system(params: QuarterCarParams, c_sky: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b_y)`` of the car with ideal sky-hook damping ``F_body = -c_sky x2'`` (paper eq. 9)
    and road input ``y``."""
    if not (np.isfinite(c_sky) and c_sky >= 0):
        raise ValueError(f"c_sky must be a finite number >= 0 N s/m, got {c_sky!r}")
    A, B, _, _ = state_space(params)
    A = A.copy()
    A[1, 1] -= c_sky / params.m2
    return A, B[:, 1].copy()


def frequency_response(
    params: QuarterCarParams, freqs_hz: np.ndarray, c_sky: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Complex ``H1 = X1/Y`` (tire, paper eq. 14) and ``H2 = X2/Y`` (body, paper eq. 15).

    Parameters
    ----------
    params : QuarterCarParams
    freqs_hz : array_like
        Frequencies, Hz.
    c_sky : float
        Ideal sky-hook coefficient, N s/m (0 = passive).

    Returns
    -------
    H1, H2 : ndarray of complex, shape like ``freqs_hz``
    """
    f = np.asarray(freqs_hz, dtype=float)
    A, b = skyhook_system(params, c_sky)
    s = 2j * np.pi * f.ravel()
    # (sI - A) X = b Y, solved for every frequency at once.
    M = s[:, None, None] * np.eye(6) - A
    X = np.linalg.solve(M, np.broadcast_to(b, (s.size, 6))[..., None])[..., 0]
    return X[:, 3].reshape(f.shape), X[:, 4].reshape(f.shape)

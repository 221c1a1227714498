"""The four-corner car's reward, in the quarter car's form (:mod:`mr_suspension_env.reward`).

Per control period ``r = -(w_c mean_j (a_j / a_ref_j)^2 + w_r mean_i (F_i / F_ref_i)^2 + w_t
mean_i (d_i / d_ref_i)^2)``: ``a`` the body's heave, pitch and roll accelerations (ride
comfort: paper eq. 18's body acceleration, with the body's two rotations beside it), ``F``
each wheel's dynamic tire load (road holding), ``d`` each corner's suspension deflection
(travel), sampled at the period's end; the references are the passive car's exact stationary
RMS values on the standard road (:data:`mr_suspension_env.reward.REFERENCE_ROAD`, the same
track coherence and wheelbase delay; :func:`mr_suspension_env.full_car.analysis.passive_rms`),
so that the passive car's expected reward there is ``-(w_c + w_r + w_t)``, as the quarter
car's.
"""

from __future__ import annotations

import functools

import numpy as np

from ..reward import COMPONENTS, REFERENCE_ROAD
from . import core
from .analysis import OUTPUTS, passive_rms

__all__ = ["COMPONENTS", "reference_rms", "reward_constants"]


@functools.lru_cache(maxsize=64)
def reference_rms(params, coherence: float, delay: bool) -> dict[str, float]:
    """The passive car's stationary RMS of each reward output on the standard road."""
    return passive_rms(params, REFERENCE_ROAD, coherence, delay)


@functools.lru_cache(maxsize=64)
def _scales(params, coherence: float, delay: bool) -> tuple[np.ndarray, ...]:
    ref = reference_rms(params, coherence, delay)
    r = np.array([ref[k] for k in OUTPUTS])
    # An output the standard road does not excite in this configuration (pitch and roll with
    # one road under all four wheels and no delay) has no reference: its term is left out.
    inv = np.zeros_like(r)
    excited = r > 1e-9 * r.max()
    inv[excited] = 1.0 / r[excited] ** 2
    return inv[:3], inv[3:7], inv[7:11]


def reward_constants(config) -> np.ndarray:
    """The compiled core's reward constants (:data:`mr_suspension_env.full_car.core.RW`)."""
    p = config.params
    sa, sf, sd = _scales(p, config.track_coherence, config.wheelbase_delay)
    rw = np.zeros(core.RW.size)
    rw[core.RW.scale : core.RW.scale + 11] = np.concatenate([sa, sf, sd])
    rw[core.RW.weight : core.RW.weight + 3] = [config.reward_weights[c] for c in COMPONENTS]
    rw[core.RW.count : core.RW.count + 3] = [np.count_nonzero(v) for v in (sa, sf, sd)]
    rw[core.RW.k1 : core.RW.k1 + 4] = [p.corner(i).k1 for i in range(4)]
    return rw

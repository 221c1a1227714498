"""The reward of ``MRQuarterCar-v0`` and its normalisation, defined once.

Per control period ``r = -(w_c a^2 / a_ref^2 + w_r F^2 / F_ref^2 + w_t d^2 / d_ref^2)`` with
``a`` the body acceleration (ride comfort, paper eq. 18), ``F`` the dynamic tire load ``k1 (x1
- y)`` (road holding) and ``d`` the suspension deflection (travel), each sampled at the
period's end, and ``a_ref, F_ref, d_ref`` the passive car's exact stationary RMS values on the
standard road (class C at 20 m/s, :data:`REFERENCE_ROAD`; a Lyapunov solve, :func:`
mr_suspension_env.model.passive_stationary_rms`), so that rewards stay comparable across roads
and speeds and the passive car's expected reward there is ``-(w_c + w_r + w_t)``.

Everything that scores or optimises this reward reads it from here: the compiled core's
constants (:class:`mr_suspension_env.simulator.Simulator`, :func:`reward_scales`), the
clairvoyant bound's differentiable car (:func:`reward_coefficients`), and LQR and MPC, whose
quadratic costs are :func:`performance_outputs`. The compiled core evaluates the same
expression on each car (``_core._observe``).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .layout import COMPONENTS, METRICS, RELATIVE
from .linalg import relative_state_space
from .model import passive_stationary_rms
from .params import QuarterCarParams, RoadParams

__all__ = [
    "COMPONENTS",
    "DEFAULT_REWARD_WEIGHTS",
    "METRICS",
    "REFERENCE_ROAD",
    "performance_outputs",
    "reference_rms",
    "reward_coefficients",
    "reward_scales",
]

DEFAULT_REWARD_WEIGHTS = dict.fromkeys(COMPONENTS, 1.0)
REFERENCE_ROAD = RoadParams()  # class C, 20 m/s: the road of the normalisation


def reference_rms(params: QuarterCarParams, road: RoadParams | None = None) -> dict[str, float]:
    """The passive car's exact stationary RMS values on ``road`` (default
    :data:`REFERENCE_ROAD`): the reward's references, and the observation noise's scale."""
    return passive_stationary_rms(params, REFERENCE_ROAD if road is None else road)


def reward_scales(params: QuarterCarParams, ref: Mapping[str, float] | None = None) -> np.ndarray:
    """``[1 / a_ref^2, 1 / F_ref^2, 1 / d_ref^2]`` in :data:`COMPONENTS` order: the unweighted
    components of ``info["reward_components"]`` are these times the squared outputs."""
    ref = reference_rms(params) if ref is None else ref
    return np.array([1 / ref[m] ** 2 for m in METRICS])


def reward_coefficients(
    params: QuarterCarParams, weights: Mapping[str, float]
) -> tuple[float, float, float]:
    """``(w_c / a_ref^2, w_r / F_ref^2, w_t / d_ref^2)``: ``-reward = sum_i c_i e_i^2`` with
    ``e`` the outputs of :data:`METRICS`."""
    ref = reference_rms(params)
    return tuple(weights[c] / ref[m] ** 2 for c, m in zip(COMPONENTS, METRICS, strict=True))


def performance_outputs(params: QuarterCarParams, road: RoadParams | None = None):
    """The reward's three terms as outputs of the translation-invariant state ``z``
    (:func:`mr_suspension_env.linalg.relative_state_space`): ``e = Ce z + De u`` holds body
    acceleration, dynamic tire load ``k1 (x1 - y)`` and suspension deflection, each divided by
    the passive car's stationary RMS on ``road`` (default :data:`REFERENCE_ROAD`, the reward's
    own; a controller designed for another road passes it), so that ``|e|^2`` with unit
    weights is the default reward. Returns ``(Ce, De, u_ref, ref)``: ``u_ref = c2 rms(x2' -
    x1')``, the passive damper's RMS force, and the RMS values."""
    _, _, _, C_acc, D_acc = relative_state_space(params)
    ref = reference_rms(params, road)
    Ce = np.vstack(
        [
            C_acc / ref["body_acc"],
            np.eye(6)[RELATIVE.tire_defl] * params.k1 / ref["tire_load"],
            np.eye(6)[RELATIVE.susp_defl] / ref["susp_defl"],
        ]
    )
    De = np.array([D_acc / ref["body_acc"], 0.0, 0.0])
    return Ce, De, params.c2 * ref["susp_vel"], ref

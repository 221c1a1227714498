"""The named layouts of the quarter car's vectors: one place for every index.

The state of paper eq. 6 is wheel first, ``X = [x1', x2', x3', x1, x2, x3]`` (:data:`STATE`);
the observation is body first (:data:`OBS`, the order of ``MRQuarterCar-v0``'s observation);
the translation-invariant state of the controllers and estimators is ``z = [x1', x2', x3',
x2 - x1, x3 - x1, x1 - y]`` (:data:`RELATIVE`, :func:`mr_suspension_env.linalg.
relative_state_space`). Each of them is declared here once; every index elsewhere (the
compiled core, the envs, the baselines, MPC, the estimators, the exported graphs) is a name's
offset in one of them, and the re-indexings between them (:data:`RELATIVE_IN_OBS`,
:func:`observation_of_relative`) are derived from the names.

Imports nothing of the package: it is the ground floor that the compiled core builds on.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

__all__ = [
    "COMPONENTS",
    "METRICS",
    "OBS",
    "RELATIVE",
    "RELATIVE_IN_OBS",
    "STATE",
    "layout",
    "observation_of_relative",
]


def layout(*fields):
    """Offsets of named fields laid out one after another.

    ``fields`` are names (size 1) or ``(name, size)`` pairs. Returns a namedtuple of offsets
    with two extra attributes on its class: ``size`` (the total) and ``sizes``.
    """
    names, sizes = [], []
    for f in fields:
        name, size = (f, 1) if isinstance(f, str) else f
        names.append(name)
        sizes.append(int(size))
    cls = namedtuple("Layout", names)
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int).tolist()
    out = cls(*offsets)
    cls.size = int(sum(sizes))
    cls.sizes = dict(zip(names, sizes, strict=True))
    return out


# paper eq. 6: x1 the wheel (unsprung mass), x2 the body, x3 the in-wheel motor; m/s then m
STATE = layout("wheel_vel", "body_vel", "motor_vel", "wheel_pos", "body_pos", "motor_pos")

# the translation-invariant state: the velocities of STATE, then the three deflections
RELATIVE = layout("wheel_vel", "body_vel", "motor_vel", "susp_defl", "motor_defl", "tire_defl")

# MRQuarterCar-v0's observation (the first entries; a road preview follows)
OBS = layout(
    "body_vel",
    "wheel_vel",
    "motor_vel",
    "susp_defl",
    "susp_vel",
    "motor_defl",
    "tire_defl",
    "body_acc",
    "mr_force",
)

# the observation entries that are z's, in z's order: obs[..., RELATIVE_IN_OBS] is z
RELATIVE_IN_OBS = [getattr(OBS, name) for name in RELATIVE._fields]

# the reward's three terms (paper eq. 18's ride comfort and road holding, and travel) and the
# output each one squares, in the same order
COMPONENTS = ("comfort", "road_holding", "travel")
METRICS = ("body_acc", "tire_load", "susp_defl")


def observation_of_relative(z, body_acc, mr_force) -> dict:
    """The observation's entries from ``z`` (``(..., 6)``, numpy or torch), body acceleration
    and MR force: ``{OBS index: column}``, every entry of :data:`OBS` once (the suspension
    velocity is ``x2' - x1'``)."""
    cols = {getattr(OBS, name): z[..., i] for i, name in enumerate(RELATIVE._fields)}
    cols[OBS.susp_vel] = z[..., RELATIVE.body_vel] - z[..., RELATIVE.wheel_vel]
    cols[OBS.body_acc] = body_acc
    cols[OBS.mr_force] = mr_force
    assert len(cols) == OBS.size
    return cols

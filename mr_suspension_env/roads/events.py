"""Discrete road events as :class:`~mr_suspension_env.roads.profile.RoadProfile` s: a speed
hump, a pothole, a kerb up and down, a level crossing.

Each is built on a fine grid (:data:`EVENT_SPACING`) with level road before and after it, and
passed through the rigid-wheel envelope :func:`~mr_suspension_env.roads.profile.rolling_circle`
of radius :data:`TIRE_RADIUS`: the paper's tire is a point-contact spring, which would follow a
vertical edge or drop to the bottom of a gap no real wheel enters. The events span the lane (the
same at every lateral position); a one-sided event for a two-track car is two tracks of a
:class:`RoadProfile`, one of them level.

Dimensions and their sources are in each function and in ``docs/roads.md``.
"""

from __future__ import annotations

import numpy as np

from ..validation import real
from .profile import RoadProfile

__all__ = [
    "EVENT_SPACING",
    "TIRE_RADIUS",
    "kerb",
    "level_crossing",
    "pothole",
    "speed_bump",
]

EVENT_SPACING = 0.005  # m: 5 mm resolves the 70 mm flangeway and the rail head (72 mm)
# m: the loaded radius of a passenger-car tire of the in-wheel-motor class (205/55 R16 is
# 0.316 m unloaded); the envelope uses it as a rigid wheel's radius
TIRE_RADIUS = 0.3
_LEVEL = 1.0  # m of level road either side of an event, more than the wheel's radius


def _build(shape, length: float, name: str, radius: float) -> RoadProfile:
    """``shape(s)`` (heights over ``0 <= s <= length``, 0 outside) with level road around it,
    enveloped by a wheel of ``radius``."""
    radius = real("radius", radius, low=0.0, low_open=True, high=2.0, unit="m")
    n = int(round((length + 2 * _LEVEL) / EVENT_SPACING)) + 1
    s = EVENT_SPACING * np.arange(n) - _LEVEL
    raw = np.where((s >= 0) & (s <= length), shape(np.clip(s, 0.0, length)), 0.0)
    return RoadProfile(raw, EVENT_SPACING, name=name).enveloped(radius)


def speed_bump(
    height: float = 0.075, length: float = 3.7, radius: float = TIRE_RADIUS
) -> RoadProfile:
    """A round-top road hump: a circular arc ``length`` m long and ``height`` m high.

    3.7 m is the length of the round-top hump of the UK Transport and Road Research
    Laboratory's trials (the "Watts profile", 3.7 m by 100 mm, a circular arc) and of the
    12-foot speed hump of the Institute of Transportation Engineers' guidelines; the Highways
    (Road Humps) Regulations 1999 (England and Wales) allow heights of 25 to 100 mm, and 75 mm
    is the usual height of a round-top hump built under them.
    """
    h = real("height", height, low=0.0, low_open=True, high=0.2, unit="m")
    L = real("length", length, low=0.1, high=20.0, unit="m")
    rho = (L * L / 4.0 + h * h) / (2.0 * h)  # the arc's radius from its chord and rise
    return _build(
        lambda s: np.sqrt(rho * rho - (s - L / 2.0) ** 2) - (rho - h), L, "speed_bump", radius
    )


def pothole(depth: float = 0.05, length: float = 0.6, radius: float = TIRE_RADIUS) -> RoadProfile:
    """A pothole with vertical walls, ``length`` m along the road and ``depth`` m deep.

    50 mm is the boundary between the moderate and high severity of the Federal Highway
    Administration's Distress Identification Manual for the Long-Term Pavement Performance
    program (FHWA-RD-03-031, 2003: low < 25 mm, moderate 25-50 mm, high > 50 mm deep); the
    0.6 m length is a chosen, typical size (the manual counts holes from 150 mm across). A
    wheel of 0.3 m radius reaches the bottom of a hole this long.
    """
    d = real("depth", depth, low=0.0, low_open=True, high=0.2, unit="m")
    L = real("length", length, low=EVENT_SPACING, high=10.0, unit="m")
    return _build(lambda s: np.full_like(s, -d), L, "pothole", radius)


def kerb(height: float = 0.1, platform: float = 3.0, radius: float = TIRE_RADIUS) -> RoadProfile:
    """A kerb step up of ``height`` m, ``platform`` m on top, and the step down again.

    100 mm is a common upstand of a full-height kerb (kerb faces are typically 100-150 mm); the
    edges are vertical, the wheel rolls over them on the envelope's arc.
    """
    h = real("height", height, low=0.0, low_open=True, high=0.2, unit="m")
    L = real("platform", platform, low=EVENT_SPACING, high=100.0, unit="m")
    return _build(lambda s: np.full_like(s, h), L, "kerb", radius)


# Standard gauge between the rails' inner faces, the head width of the 60E1 (UIC 60) rail, and
# a flangeway of 70 mm (crossing designs use about 65-75 mm), m.
GAUGE, RAIL_HEAD, FLANGEWAY = 1.435, 0.072, 0.070


def level_crossing(
    rail_height: float = 0.01,
    flangeway_depth: float = 0.05,
    radius: float = TIRE_RADIUS,
) -> RoadProfile:
    """A level crossing of one standard-gauge track crossed square on.

    Along the road: the first rail's head (72 mm, standing ``rail_height`` above the road, as
    where the road surface has settled around the rails), its flangeway gap on the gauge side
    (70 mm wide, ``flangeway_depth`` deep), the panel between the rails, the second rail's
    flangeway and head; 1435 mm between the heads' inner faces. A rigid wheel of 0.3 m radius
    drops 2 mm into a 70 mm gap: the envelope, not the gap's depth, sets what the tire feels.
    """
    rh = real("rail_height", rail_height, low=0.0, high=0.1, unit="m")
    fd = real("flangeway_depth", flangeway_depth, low=0.0, high=0.2, unit="m")
    total = 2 * RAIL_HEAD + GAUGE
    edges = [
        (0.0, RAIL_HEAD, rh),
        (RAIL_HEAD, RAIL_HEAD + FLANGEWAY, -fd),
        (RAIL_HEAD + GAUGE - FLANGEWAY, RAIL_HEAD + GAUGE, -fd),
        (RAIL_HEAD + GAUGE, total, rh),
    ]

    def shape(s):
        z = np.zeros_like(s)
        for a, b, height in edges:
            z[(s >= a) & (s < b)] = height
        return z

    return _build(shape, total, "level_crossing", radius)

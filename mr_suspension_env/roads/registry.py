"""Registered roads by name: the shipped Belgian block (a passage and a looped record) and the
discrete events, each with a level lead-in and a run-out sized by the speed driven.

``named_road(name, speed)`` builds one (cached); the env takes the name as ``road=`` or the
reset option ``"road"``, and builds it for the episode's speed.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from ..validation import choice, real
from . import events
from .profile import RoadProfile
from .sources import read_crg

__all__ = [
    "BELGIAN_BLOCK",
    "BELGIAN_BLOCK_SHA256",
    "BELGIAN_BLOCK_TRACKS",
    "LEAD_IN_SECONDS",
    "ROAD_NAMES",
    "RUN_OUT_SECONDS",
    "belgian_block",
    "check_road",
    "named_road",
    "resolve",
]

BELGIAN_BLOCK = Path(__file__).resolve().parents[1] / "data" / "roads" / "belgian_block.crg"
BELGIAN_BLOCK_SHA256 = "cc6c1d8732c743142db06e9cfa87a32674efef4e10c9a6aee5abb94c50729e6a"
# The wheel tracks of a car of 1.5 m track width centred on the reference line, m (OpenCRG:
# positive to the left). The quarter car drives the left one.
BELGIAN_BLOCK_TRACKS = (0.75, -0.75)
# Level road before a passage, s at the speed driven: the car starts at rest on level ground
# and meets the surface along a raised-cosine ramp over it; 2 s is about three periods of the
# passive car's slowest (body) mode, 0.69 s, so the ramp is quasi-static and the car settled
# where the surface begins.
LEAD_IN_SECONDS = 2.0
# Level road after it, s: eleven time constants (0.27 s) of the body mode's decay, so the body
# has settled (to 1e-5 of its motion) when the passage ends.
RUN_OUT_SECONDS = 3.0


@functools.lru_cache(maxsize=1)
def belgian_block() -> RoadProfile:
    """The shipped Belgian block surface, every long section (341 tracks, v = -1.7 .. 1.7 m,
    10 m at 0.01 m), detrended (:func:`~mr_suspension_env.roads.sources.read_crg`); the
    quarter car's track is v = +0.75 m. Its sha256 is checked first: a copy that is not the
    shipped file (other copies in circulation are damaged) is refused."""
    digest = hashlib.sha256(BELGIAN_BLOCK.read_bytes()).hexdigest()
    if digest != BELGIAN_BLOCK_SHA256:
        raise ValueError(
            f"{BELGIAN_BLOCK} has sha256 {digest}, not the shipped file's {BELGIAN_BLOCK_SHA256}"
        )
    return read_crg(BELGIAN_BLOCK, name="belgian_block", default_offset=BELGIAN_BLOCK_TRACKS[0])


def _passage(surface: RoadProfile, speed: float, **changes) -> RoadProfile:
    return surface.padded(LEAD_IN_SECONDS * speed, RUN_OUT_SECONDS * speed, **changes)


def _wheel_tracks() -> RoadProfile:
    # the two wheel tracks only: a passage of all 341 long sections would hold 30 MB at 20 m/s
    return belgian_block().tracks(BELGIAN_BLOCK_TRACKS)


def _belgian_block_loop(speed: float) -> RoadProfile:
    # the lead-in once, then the surface repeated with its crossfade for as long as the episode
    loop = _wheel_tracks().replace(ending="loop", name="belgian_block_loop")
    return loop.padded(LEAD_IN_SECONDS * speed, 0.0)


_BUILDERS = {
    "belgian_block": lambda speed: _passage(_wheel_tracks(), speed),
    "belgian_block_loop": _belgian_block_loop,
    "speed_bump": lambda speed: _passage(events.speed_bump(), speed),
    "pothole": lambda speed: _passage(events.pothole(), speed),
    "kerb": lambda speed: _passage(events.kerb(), speed),
    "level_crossing": lambda speed: _passage(events.level_crossing(), speed),
}
ROAD_NAMES = tuple(_BUILDERS)


@functools.lru_cache(maxsize=64)
def _named(name: str, speed: float) -> RoadProfile:
    return _BUILDERS[name](speed)


def named_road(name: str, speed: float) -> RoadProfile:
    """The registered road ``name`` (one of :data:`ROAD_NAMES`) for driving at ``speed`` m/s.

    ``belgian_block``: 2 s of level lead-in at ``speed``, the 10 m surface, 3 s of run-out;
    truncates where it ends. ``belgian_block_loop``: the lead-in, then the surface looped
    with a 0.5 m raised-cosine crossfade (:func:`~mr_suspension_env.roads.profile.loop`), as
    long as the episode. The events (``speed_bump, pothole, kerb, level_crossing``,
    :mod:`~mr_suspension_env.roads.events`) have the same lead-in and run-out.
    """
    name = choice("road", name, ROAD_NAMES)
    speed = real("speed", speed, low=0.0, low_open=True, high=1e3, unit="m/s")
    return _named(name, speed)


def check_road(name: str, road):
    """``road`` if it is None, a :class:`RoadProfile` or a registered name; else the error
    naming the parameter ``name`` and what it accepts."""
    if isinstance(road, str):
        return choice(name, road, ROAD_NAMES)
    if road is not None and not isinstance(road, RoadProfile):
        raise TypeError(
            f"{name} must be None, a RoadProfile or one of {list(ROAD_NAMES)}, got "
            f"{type(road).__name__}"
        )
    return road


def resolve(road, speed: float) -> RoadProfile:
    """``road`` as a :class:`RoadProfile`: itself, or the registered road of that name built
    for ``speed``."""
    if isinstance(road, RoadProfile):
        return road
    if isinstance(road, str):
        return named_road(road, speed)
    raise TypeError(
        f"road must be a RoadProfile or one of {list(ROAD_NAMES)}, got {type(road).__name__}"
    )

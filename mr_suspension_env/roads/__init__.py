"""Measured and built roads for the quarter car: OpenCRG, CSV and array sources, the shipped
Belgian block, discrete events, looping and truncation (``docs/roads.md``).

The ISO 8608 random road (:mod:`mr_suspension_env.road`) stays the env's default; a
:class:`RoadProfile` or a registered name goes to the env as ``road=`` or as the reset option
``"road"``. A profile returns one track per requested lateral position
(:meth:`RoadProfile.profile`), so a two-track car reads its left and right wheels from the
same object.
"""

from .events import kerb, level_crossing, pothole, speed_bump
from .profile import DEFAULT_BLEND, MAX_DEVIATION, MAX_STEP, RoadProfile, loop, rolling_circle
from .registry import ROAD_NAMES, belgian_block, check_road, named_road, resolve
from .sources import from_array, read_crg, read_csv

__all__ = [
    "DEFAULT_BLEND",
    "MAX_DEVIATION",
    "MAX_STEP",
    "ROAD_NAMES",
    "RoadProfile",
    "belgian_block",
    "check_road",
    "from_array",
    "kerb",
    "level_crossing",
    "loop",
    "named_road",
    "pothole",
    "read_crg",
    "read_csv",
    "resolve",
    "rolling_circle",
    "speed_bump",
]

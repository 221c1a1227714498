"""mr_suspension_env: the 3-DOF quarter car of an in-wheel-motor EV with an MR semi-active
damper (seed paper in ``shared/seed``) as a physics core and a Gymnasium benchmark."""

from __future__ import annotations

from .params import GRAVITY, ISO8608_G0, QuarterCarParams, RoadParams

__all__ = ["GRAVITY", "ISO8608_G0", "QuarterCarParams", "RoadParams"]
__version__ = "0.1.0"

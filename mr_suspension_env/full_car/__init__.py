"""The four-corner EV: ``MRFullCar-v0``, the quarter car of the paper "Simulation of
magneto-rheological semi-active suspension system of EV driven by in-wheel motor" at each
corner of one rigid body (heave, pitch, roll), on a two-track road with the wheelbase delay."""

from .config import FullCarConfig
from .params import CORNERS, FullCarParams

__all__ = ["CORNERS", "FullCarConfig", "FullCarParams"]

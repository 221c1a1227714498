"""mr_suspension_env: the 3-DOF quarter car of an in-wheel-motor EV with an MR semi-active
damper (the paper "Simulation of magneto-rheological semi-active suspension system of EV
driven by in-wheel motor") as a physics core and a Gymnasium benchmark.

Importing the package registers ``MRQuarterCar-v0`` (``gym.make`` and ``gym.make_vec``) and
``MRQuarterCarSensors-v0``, the same env observed through production sensors
(``observation="sensors"``), and ``MRFullCar-v0``, the four-corner car
(:mod:`mr_suspension_env.full_car`).
"""

from __future__ import annotations

import gymnasium as gym

from .config import EnvConfig
from .dampers import BoucWen
from .params import GRAVITY, ISO8608_G0, QuarterCarParams, RoadParams
from .sensors import Sensors

__all__ = [
    "ENV_ID",
    "FULL_CAR_ENV_ID",
    "SENSORS_ENV_ID",
    "GRAVITY",
    "ISO8608_G0",
    "BoucWen",
    "EnvConfig",
    "QuarterCarParams",
    "RoadParams",
    "Sensors",
]
__version__ = "0.1.0"

ENV_ID = "MRQuarterCar-v0"
SENSORS_ENV_ID = "MRQuarterCarSensors-v0"
FULL_CAR_ENV_ID = "MRFullCar-v0"

if ENV_ID not in gym.registry:
    # No max_episode_steps: the env truncates itself at episode_seconds, a constructor argument
    # (the road of each episode is generated for exactly that length).
    gym.register(
        id=ENV_ID,
        entry_point="mr_suspension_env.env:MRQuarterCarEnv",
        vector_entry_point="mr_suspension_env.env:MRQuarterCarVectorEnv",
    )
if SENSORS_ENV_ID not in gym.registry:
    gym.register(
        id=SENSORS_ENV_ID,
        entry_point="mr_suspension_env.env:MRQuarterCarEnv",
        vector_entry_point="mr_suspension_env.env:MRQuarterCarVectorEnv",
        kwargs={"observation": "sensors"},
    )
if FULL_CAR_ENV_ID not in gym.registry:
    gym.register(
        id=FULL_CAR_ENV_ID,
        entry_point="mr_suspension_env.full_car.env:MRFullCarEnv",
        vector_entry_point="mr_suspension_env.full_car.env:MRFullCarVectorEnv",
    )

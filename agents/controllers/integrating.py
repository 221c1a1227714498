"""The integrating estimator (:class:`IntegratingEstimator`): what production units often do
instead of a Kalman filter, sky-hook on the band-limited integral of the body acceleration with
the relative velocity from the differentiated, low-passed ride height (re-exported by
:mod:`agents.controllers.estimators`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.signal

from agents.controllers.detection import repeat_validity
from mr_suspension_env.layout import OBS
from mr_suspension_env.sensors import Sensors
from mr_suspension_env.validation import real

__all__ = ["IntegratingEstimator"]

N_OBS = OBS.size


class IntegratingEstimator:
    """Body velocity as the band-limited integral of the body accelerometer,
    ``s / (s + w_h)^2`` (an integrator behind a second-order high-pass at ``highpass`` Hz,
    which removes the offset and the drift), and the relative velocity ``x2' - x1'`` as the
    derivative of the ride height through a first-order low-pass at ``lowpass`` Hz,
    ``s w_l / (s + w_l)``; both sampled by the bilinear transform at ``control_dt``. The
    other entries of the estimate are NaN: only sky-hook-like laws can use it.

    Parameters
    ----------
    highpass : float
        Hz, in (0, 50]. Default 0.3: chosen on validation roads (``docs/sensors.md``).
    lowpass : float
        Hz, in (0, 500]. Default 20.
    sensors, control_dt
        As :class:`agents.controllers.estimators.KalmanEstimator` (only the ranges and the
        delay are used: the delay is not compensated).
    """

    def __init__(
        self,
        highpass: float = 0.3,
        lowpass: float = 20.0,
        sensors: Sensors | Mapping[str, Any] | None = None,
        control_dt: float = 0.005,
    ) -> None:
        self.highpass = real("highpass", highpass, low=0.0, high=50.0, low_open=True)
        self.lowpass = real("lowpass", lowpass, low=0.0, high=500.0, low_open=True)
        self.sensors = Sensors.coerce(sensors)
        self.control_dt = real("control_dt", control_dt, low=0.0, high=1.0, low_open=True)
        self.delay = self.sensors.delay_periods(self.control_dt)
        self.ranges = self.sensors.ranges()
        wh, wl = 2 * math.pi * self.highpass, 2 * math.pi * self.lowpass
        self._vel = self._discrete(([1.0, 0.0], [1.0, 2 * wh, wh * wh]))
        self._rel = self._discrete(([wl, 0.0], [1.0, wl]))

    def _discrete(self, tf):
        A, B, C, D, _ = scipy.signal.cont2discrete(
            scipy.signal.tf2ss(*tf), self.control_dt, method="bilinear"
        )
        return A, B[:, 0], C[0], float(D[0, 0])

    @property
    def memory_size(self) -> int:
        return 2 + 1 + 1 + 3 + 3  # filter states, started, frozen counts, last readings

    def initial(self, n: int) -> np.ndarray:
        mem = np.zeros((int(n), self.memory_size))
        mem[:, -3:] = np.nan
        return mem

    def validity(self, readings, frozen, last, freeze: int):
        """:func:`agents.controllers.detection.repeat_validity` with these sensors' ranges."""
        return repeat_validity(readings, frozen, last, self.ranges, freeze)

    @staticmethod
    def _filter(
        system,
        x: np.ndarray,
        u: np.ndarray,
        start: np.ndarray,
        hold: np.ndarray,
        steady_start: bool,
    ):
        """One sample of a discrete filter for a batch; a car's first sample starts it at
        rest, or in the steady state of its first input held forever (``steady_start``);
        held where ``hold``."""
        A, B, C, D = system
        steady = np.linalg.solve(np.eye(len(A)) - A, B) if steady_start else 0.0 * B
        x[:] = np.where(start[:, None], u[:, None] * steady, x)
        y = x @ C + D * u
        x[:] = np.where(hold[:, None], x, x @ A.T + u[:, None] * B)
        return y

    def step(self, mem, sensed, freeze_samples: int = 20, invalid=None, innovations=None):
        """As :meth:`agents.controllers.estimators.KalmanEstimator.step` (no model:
        ``innovations`` stays 0)."""
        readings = sensed[:, :3]
        started, frozen, last = mem[:, 3], mem[:, 4:7], mem[:, 7:10]
        valid, new_frozen = self.validity(readings, frozen, last, freeze_samples)
        if invalid is not None:
            valid &= ~invalid
        frozen[:] = new_frozen
        last[:] = readings
        out = np.full((len(sensed), N_OBS), np.nan)
        # an invalid reading holds its filter: its output is the last valid estimate's. The
        # integrator starts at rest (a steady start would take the car's acceleration at the
        # reset for an offset and integrate its change into a drift); the ride height's
        # derivative in the steady state of the first deflection (no start-up kick).
        for col, entry, xs, system, steady in (
            (0, OBS.body_vel, slice(0, 2), self._vel, False),
            (2, OBS.susp_vel, slice(2, 3), self._rel, True),
        ):
            ok = valid[:, col]
            u = np.where(ok, readings[:, col], 0.0)
            start = (started == 0) & ok
            out[:, entry] = self._filter(system, mem[:, xs], u, start, ~ok, steady)
        started[:] = np.where(valid[:, [0, 2]].all(axis=1) | (started > 0), 1.0, 0.0)
        return out, valid

    def __repr__(self) -> str:
        return f"IntegratingEstimator(highpass={self.highpass:g}, lowpass={self.lowpass:g})"

"""Sensor-fault detection for the estimators of :mod:`agents.controllers.estimators`.

Two layers:

- :func:`repeat_validity`, what every estimator does on its own: a reading is invalid when it
  is NaN, outside its sensor's range, or frozen (an accelerometer's reading three times the
  same off its rails; ``freeze`` identical ride heights in a row, as the ride height's
  quantized steps do repeat).
- :class:`FaultDetector`, an option of :class:`agents.controllers.estimators.Estimated`
  (``Estimated(controller, detector=FaultDetector())``), for the faults a bit-exact repeat
  test cannot see:

  * **stuck** (a reading at a value plus noise): the mean square of an accelerometer's last
    ``window`` increments against its noise floor alone, ``2 (sigma^2 + q^2 / 12)`` (white
    noise of std ``sigma`` and the quantization ``q``, differenced). A live accelerometer's
    signal moves far more than its noise in a period; a stuck one's increments are noise. The
    channel is invalid while the test fires (the filter predicts through it).
  * **offset steps, ramps, frozen or stuck ride heights**: a two-sided CUSUM on each of the
    Kalman filter's two innovations (ride height; the car's momentum balance), each divided
    by the filter's own innovation standard deviation and by a running RMS of itself
    (``z = nu / r``, ``r^2`` an exponential mean of ``nu^2`` over ``memory`` seconds, from
    ``scale^2``): ``g+ = max(0, g+ + z - drift)``, ``g- = max(0, g- - z - drift)``, alarm
    while either exceeds ``threshold``. The running RMS is there because the ride height's
    innovations are not the filter's claim: 3.5 times it on the class C road the filter
    models, 1.3 times on class A, 33 times on class E (its road model's roughness is the
    standard road's), where a fixed normalisation would alarm all the time. A persistent
    shift ``delta`` (in running RMS) is found after about ``threshold / (delta - drift)``
    periods; the running RMS then grows with the fault, so a fault that lasts many
    ``memory`` periods is eventually taken as the new normal. While the alarm lasts the
    command is the fallback; the filter keeps running.

What neither catches: a scale-factor error of a few per cent, and a drift slower than the
Kalman filter's own offset walk (``KalmanEstimator.offset_walk``), which the filter follows
as an offset: both bias the estimate by about their own size (the fault table of
``docs/sensors.md``, :func:`agents.evaluation.faults.fault_table`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from mr_suspension_env.sensors import Sensors, reading_valid
from mr_suspension_env.validation import integer, real

__all__ = ["FaultDetector", "repeat_validity"]


def repeat_validity(
    readings: np.ndarray, frozen: np.ndarray, last: np.ndarray, ranges: np.ndarray, freeze: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per channel: finite, in range and not frozen; and the updated counts of repeats.

    A noisy accelerometer's reading does not repeat exactly, so three identical readings in a
    row off its rails mark it frozen (a float32 reading may repeat once by chance); the ride
    height's quantized steps do repeat: ``freeze`` identical readings."""
    valid = reading_valid(readings, ranges)
    repeat = (readings == last) & (np.abs(readings) < ranges)
    frozen = np.where(repeat, frozen + 1.0, 0.0)
    return valid & (frozen < np.array([2.0, 2.0, freeze - 1.0])), frozen


class FaultDetector:
    """Stuck accelerometers by their increments, and offset steps, ramps and frozen ride
    heights by CUSUM tests on the Kalman filter's normalised innovations (module docstring).

    Thresholds were chosen on validation roads (seeds 2000-2019) with the nominal sensors:
    ``docs/sensors.md`` gives the measured statistics and false-alarm rates.

    Parameters
    ----------
    sensors : Sensors or mapping
        The nominal sensors (their noise floors; default the defaults).
    window : int
        Increments in the stuck test, in [2, 200]. Default 8 (40 ms).
    stuck_ratio : float
        The stuck test fires when the mean square of the last ``window`` increments is below
        this multiple of the noise floor's, in (0, 1e6]. Default 3.
    drift : tuple of float
        The CUSUMs' allowance per period (ride height, momentum balance), running RMS, each
        in [0, 100]. Default (2, 1): the ride height's innovations are correlated from period
        to period (lag-one correlation 0.4), the momentum balance's white.
    threshold : tuple of float
        The CUSUMs' alarm levels (ride height, momentum balance), running RMS, each in
        (0, 1e6]. Default (30, 8.5): 1.5 times the largest values in 200 s of validation
        driving on nominal sensors (19.7 and 5.5).
    memory : float
        Time constant of the innovations' running RMS, s, in (0, 1e4]. Default 2.
    scale : tuple of float
        Its start, the innovations' RMS over the filter's claim on nominal sensors and road
        (validation roads: 3.5 for the ride height, 1.0 for the momentum balance), each in
        (0, 1e6].
    control_dt : float
        The control period, s (default 0.005).
    """

    def __init__(
        self,
        sensors: Sensors | Mapping[str, Any] | None = None,
        window: int = 8,
        stuck_ratio: float = 3.0,
        drift: tuple[float, float] = (2.0, 1.0),
        threshold: tuple[float, float] = (30.0, 8.5),
        memory: float = 2.0,
        scale: tuple[float, float] = (3.5, 1.0),
        control_dt: float = 0.005,
    ) -> None:
        self.sensors = Sensors.coerce(sensors)
        self.window = integer("window", window, low=2, high=200)
        self.stuck_ratio = real("stuck_ratio", stuck_ratio, low=0.0, high=1e6, low_open=True)
        self.drift = np.array(_pair("drift", drift, 0.0, 100.0, False))
        self.threshold = np.array(_pair("threshold", threshold, 0.0, 1e6, True))
        self.memory = real("memory", memory, low=0.0, high=1e4, low_open=True)
        self.control_dt = real("control_dt", control_dt, low=0.0, high=1.0, low_open=True)
        self.scale = _pair("scale", scale, 0.0, 1e6, True)
        self.beta = min(1.0, self.control_dt / self.memory)
        var = self.sensors.noise_std()[:2] ** 2 + self.sensors.resolutions()[:2] ** 2 / 12.0
        self.floor = 2.0 * var  # the mean square of a noise-only increment
        self.ranges = self.sensors.ranges()

    # memory: squared increments (window x 2), last readings (2), periods seen, CUSUM (2 x 2),
    # running mean squares of the innovations (2)
    @property
    def memory_size(self) -> int:
        return 2 * self.window + 2 + 1 + 4 + 2

    def initial(self, n: int) -> np.ndarray:
        mem = np.zeros((int(n), self.memory_size))
        mem[:, 2 * self.window : 2 * self.window + 2] = np.nan
        mem[:, -2:] = np.square(self.scale)
        return mem

    def _split(self, mem: np.ndarray):
        w = 2 * self.window
        inc = mem[:, :w].reshape(-1, self.window, 2)
        return inc, mem[:, w : w + 2], mem[:, w + 2], mem[:, w + 3 : w + 7], mem[:, w + 7 :]

    def stuck(self, mem: np.ndarray, readings: np.ndarray) -> np.ndarray:
        """Update the increments (memory in place) with ``readings`` (N, 3); which channels
        (N, 3) read stuck (the ride height never: its test is the innovations')."""
        inc, last, seen, _, _ = self._split(mem)
        acc = readings[:, :2]
        d2 = (acc - last) ** 2
        live = np.isfinite(d2) & (np.abs(np.nan_to_num(acc)) < self.ranges[:2])
        slot = (seen.astype(np.int64) % self.window)[:, None]
        rows = np.arange(len(acc))[:, None]
        # a channel whose reading is missing or clipped restarts its count
        inc[rows, slot, [0, 1]] = np.where(live, d2, np.inf)
        last[:] = acc
        seen += 1
        full = seen >= self.window + 1  # a full window of increments since the reset
        mean_sq = inc.mean(axis=1)
        out = np.zeros(readings.shape, dtype=bool)
        out[:, :2] = full[:, None] & (mean_sq < self.stuck_ratio * self.floor)
        mem[:, : 2 * self.window] = inc.reshape(len(acc), -1)
        return out

    def alarm(self, mem: np.ndarray, innovations: np.ndarray) -> np.ndarray:
        """Update the CUSUMs (memory in place) with the normalised innovations (N, 2); the
        cars (N,) in alarm."""
        _, _, _, g, ms = self._split(mem)
        nu = np.nan_to_num(innovations)
        z = nu / np.sqrt(ms)
        g[:, :2] = np.maximum(0.0, g[:, :2] + z - self.drift)
        g[:, 2:] = np.maximum(0.0, g[:, 2:] - z - self.drift)
        # an unused channel's innovation is 0: it leaves the running RMS alone
        ms[:] = np.where(nu != 0.0, ms + self.beta * (nu * nu - ms), ms)
        return (g > np.tile(self.threshold, 2)).any(axis=1)

    def __repr__(self) -> str:
        return (
            f"FaultDetector(window={self.window}, stuck_ratio={self.stuck_ratio:g}, "
            f"drift={tuple(self.drift.tolist())}, threshold={tuple(self.threshold.tolist())})"
        )


def _pair(name: str, value, low: float, high: float, low_open: bool) -> tuple[float, float]:
    """Two reals (ride height, momentum balance), each validated."""
    if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != 2:
        raise ValueError(
            f"{name} must be two numbers (ride height, momentum balance), got {value!r}"
        )
    return tuple(
        real(f"{name}[{i}]", v, low=low, high=high, low_open=low_open) for i, v in enumerate(value)
    )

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
    Kalman filter's two normalised innovations (ride height; the car's momentum balance),
    ``g+ = max(0, g+ + nu - drift)``, ``g- = max(0, g- - nu - drift)``, alarm while either
    exceeds ``threshold``. On the nominal sensors ``nu`` is white and unit-variance (the
    filter's own covariance, tested), so the thresholds set the false-alarm rate; a
    persistent shift ``delta`` (in innovation standard deviations) is found after about
    ``threshold / (delta - drift)`` periods. While the alarm lasts the command is the
    fallback; the filter keeps running, and the alarm ends when its innovations are white
    again.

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
        Increments in the stuck test, in [2, 200]. Default 4 (20 ms).
    stuck_ratio : float
        The stuck test fires when the mean square of the last ``window`` increments is below
        this multiple of the noise floor's, in (0, 1e6]. Default 4.
    drift : float
        The CUSUM's allowance per period, innovation standard deviations, in [0, 100].
        Default 1.
    threshold : float
        The CUSUM's alarm level, innovation standard deviations, in (0, 1e6]. Default 15.
    """

    def __init__(
        self,
        sensors: Sensors | Mapping[str, Any] | None = None,
        window: int = 4,
        stuck_ratio: float = 4.0,
        drift: float = 1.0,
        threshold: float = 15.0,
    ) -> None:
        self.sensors = Sensors.coerce(sensors)
        self.window = integer("window", window, low=2, high=200)
        self.stuck_ratio = real("stuck_ratio", stuck_ratio, low=0.0, high=1e6, low_open=True)
        self.drift = real("drift", drift, low=0.0, high=100.0)
        self.threshold = real("threshold", threshold, low=0.0, high=1e6, low_open=True)
        var = self.sensors.noise_std()[:2] ** 2 + self.sensors.resolutions()[:2] ** 2 / 12.0
        self.floor = 2.0 * var  # the mean square of a noise-only increment
        self.ranges = self.sensors.ranges()

    # memory: squared increments (window x 2), last readings (2), periods seen, CUSUM (2 x 2)
    @property
    def memory_size(self) -> int:
        return 2 * self.window + 2 + 1 + 4

    def initial(self, n: int) -> np.ndarray:
        mem = np.zeros((int(n), self.memory_size))
        mem[:, 2 * self.window : 2 * self.window + 2] = np.nan
        return mem

    def _split(self, mem: np.ndarray):
        w = 2 * self.window
        return (
            mem[:, :w].reshape(-1, self.window, 2),
            mem[:, w : w + 2],
            mem[:, w + 2],
            mem[:, w + 3 :],
        )

    def stuck(self, mem: np.ndarray, readings: np.ndarray) -> np.ndarray:
        """Update the increments (memory in place) with ``readings`` (N, 3); which channels
        (N, 3) read stuck (the ride height never: its test is the innovations')."""
        inc, last, seen, _ = self._split(mem)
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
        _, _, _, g = self._split(mem)
        nu = np.nan_to_num(innovations)
        g[:, :2] = np.maximum(0.0, g[:, :2] + nu - self.drift)
        g[:, 2:] = np.maximum(0.0, g[:, 2:] - nu - self.drift)
        return (g > self.threshold).any(axis=1)

    def __repr__(self) -> str:
        return (
            f"FaultDetector(window={self.window}, stuck_ratio={self.stuck_ratio:g}, "
            f"drift={self.drift:g}, threshold={self.threshold:g})"
        )

"""Fault detection (agents.controllers.detection): each test against its own definition, and
the fault table of docs/sensors.md recomputed. Removing a detector (``return valid, frozen``
in the repeat test, or a FaultDetector that never fires) changes the table and fails here."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from agents.controllers.baselines import Skyhook
from agents.controllers.detection import FaultDetector, repeat_validity
from agents.controllers.estimators import Estimated
from agents.evaluation.faults import fault_table, nominal_statistics
from agents.seeds import EVAL_SEED
from mr_suspension_env import Sensors

DOCS = Path(__file__).resolve().parents[1] / "docs" / "sensors.md"


def test_repeat_test_marks_an_accelerometer_at_its_third_and_a_ride_height_at_its_twentieth():
    ranges = Sensors().ranges()
    frozen, last = np.zeros((1, 3)), np.full((1, 3), np.nan)
    reading = np.array([[0.5, -3.0, 0.002]])
    flags = []
    for _ in range(25):
        valid, frozen = repeat_validity(reading, frozen, last, ranges, 20)
        last = reading.copy()
        flags.append(valid[0])
    flags = np.array(flags)
    assert flags[:2, :2].all() and not flags[2:, :2].any()  # the 3rd identical reading
    assert flags[:19, 2].all() and not flags[19:, 2].any()  # the 20th


def test_stuck_test_fires_on_noise_alone_after_a_window_and_not_on_a_moving_signal():
    det = FaultDetector(window=8, stuck_ratio=3.0)
    sigma = Sensors().noise_std()[:2]
    rng = np.random.default_rng(0)
    n, steps = 200, 40
    noise = rng.standard_normal((steps, n, 3)) * np.append(sigma, 0.0)
    moving = noise + np.sin(np.arange(steps) * 0.8)[:, None, None]  # 0.8 rad per period
    for signal, expect in ((noise, True), (moving, False)):
        mem = det.initial(n)
        fired = np.array([det.stuck(mem, s)[:, :2] for s in signal])
        assert not fired[: det.window].any()  # a full window of increments first
        # noise alone: the mean square of 8 increments of white noise is 2 sigma^2 times
        # chi^2-like with mean 1: below 3 times it almost always
        share = fired[det.window + 1 :].mean()
        assert share > 0.99 if expect else share == 0.0, share
        assert not fired[:, :, 2:].any() if fired.ndim == 3 else True


def test_cusum_alarms_after_threshold_over_shift_less_drift_periods():
    # a shift of 3 running RMS on the momentum channel (drift 1, threshold 8.5): the CUSUM
    # grows by 2 per period and passes 8.5 at the 5th; the ride height's (drift 2,
    # threshold 30) needs 30 / (3 - 2) = 30 periods, so it alone alarms at the 31st
    det = FaultDetector(scale=(1.0, 1.0), memory=1e4)
    for channel, first in ((1, 5), (0, 31)):
        mem = det.initial(1)
        nu = np.zeros((1, 2))
        nu[0, channel] = 3.0
        alarms = [bool(det.alarm(mem, nu)[0]) for _ in range(40)]
        assert alarms.index(True) + 1 == first, (channel, alarms.index(True) + 1)
        assert all(alarms[first - 1 :])
        mem = det.initial(1)
        assert not any(det.alarm(mem, -0.9 * nu / 3.0)[0] for _ in range(200))  # below drift


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(window=1), r"window must be an integer >= 2 and <= 200"),
        (dict(stuck_ratio=0.0), r"stuck_ratio must be > 0"),
        (dict(drift=(1.0,)), r"drift must be two numbers"),
        (dict(threshold=(5.0, -1.0)), r"threshold\[1\] must be > 0"),
        (dict(memory=0.0), r"memory must be > 0 and <= 10000"),
    ],
)
def test_bad_detector_settings_name_the_argument_and_range(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FaultDetector(**kwargs)


def test_estimated_refuses_a_detector_that_is_not_one():
    with pytest.raises(TypeError, match="detector must be a FaultDetector or None"):
        Estimated(Skyhook(), detector="cusum")


def _doc_numbers(heading: str) -> str:
    text = DOCS.read_text()
    return text[text.index(heading) :]


def test_the_detector_raises_no_false_alarm_on_nominal_sensors_and_roads():
    # thresholds chosen on validation roads; the evaluation roads are the check
    stats = nominal_statistics(seed=EVAL_SEED)
    assert stats["false_alarm_share"] == 0.0
    # the docs' statistics of the validation roads, recomputed (within 2 %)
    probe = FaultDetector(threshold=(1e6, 1e6), stuck_ratio=1e-9)
    v = nominal_statistics(probe)
    row = re.search(r"\| nominal \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|",
                    _doc_numbers("### Choosing the thresholds"))  # fmt: skip
    doc = [float(x) for x in row.groups()]
    got = [*v["cusum_max"], *v["stuck_ratio_min"]]
    np.testing.assert_allclose(got, doc, rtol=0.02)
    # the defaults are 1.5 times the largest CUSUMs, rounded up to a half (and the stuck
    # ratio, 3, below the smallest ratio)
    threshold = FaultDetector().threshold
    assert np.all(threshold >= 1.5 * np.array(doc[:2])) and np.all(
        threshold <= 1.6 * np.array(doc[:2])
    )
    assert FaultDetector().stuck_ratio < min(doc[2:])


def _table_rows(text: str) -> dict[tuple[str, str], list[str]]:
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 10 and cells[1] in ("body_acc", "wheel_acc", "susp_defl"):
            rows[(cells[0], cells[1])] = cells[2:]
        elif rows and not line.startswith("|"):
            break
    return rows


def test_the_fault_table_is_what_fault_table_computes():
    # tolerances: the caught share exactly, the median periods within 1, the RMS command
    # error within 10 % (1 N near 0) and the largest within 25 %: a command difference
    # at one of sky-hook's switching instants moves with rounding
    doc = _table_rows(_doc_numbers("### Fault table"))
    assert len(doc) == 21
    for detector, offset in ((None, 0), ("default", 4)):
        for r in fault_table(detector):
            caught, periods, rms, peak = doc[(r["fault"], r["sensor"])][offset : offset + 4]
            assert float(caught.rstrip(" %")) == pytest.approx(100 * r["detected"]), r
            if periods == "–":
                assert math.isnan(r["periods"]), r
            else:
                assert abs(float(periods) - r["periods"]) <= 1.0, r
            assert abs(float(rms) - r["rms_error_n"]) <= max(1.0, 0.1 * float(rms)), r
            assert abs(float(peak) - r["max_error_n"]) <= max(1.0, 0.25 * float(peak)), r


def test_removing_the_detector_leaves_offset_steps_and_stuck_readings_undetected():
    # the reason for the detector, from the same table: without it an offset step of 0.3 g
    # on the body accelerometer and a stuck wheel accelerometer are never caught
    before = {(r["fault"], r["sensor"]): r for r in fault_table(None)}
    after = {(r["fault"], r["sensor"]): r for r in fault_table()}
    for key in (("offset_step", "body_acc"), ("stuck", "wheel_acc"), ("stuck", "body_acc")):
        assert before[key]["detected"] == 0.0 and after[key]["detected"] == 1.0
        assert after[key]["periods"] <= 11
    assert after[("freeze", "susp_defl")]["periods"] < before[("freeze", "susp_defl")]["periods"]

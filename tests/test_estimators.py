"""State estimators for the sensor observation (agents.controllers.estimators), checked against the
true state the env reports (``info["true_observation"]``) and against the filters' own theory."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import scipy.signal

import mr_suspension_env
from agents.controllers.baselines import Skyhook
from agents.controllers.estimators import Estimated, IntegratingEstimator, KalmanEstimator
from agents.evaluation.partial_observability import estimation_errors
from agents.seeds import EVAL_SEED
from mr_suspension_env import QuarterCarParams, Sensors
from mr_suspension_env.env import OBSERVATION_INDEX as OBS
from mr_suspension_env.sensors import reading_valid

FMAX = QuarterCarParams().max_yield_force


def _errors(law: str, n_cars: int = 32, seconds: float = 6.0):
    """Kalman estimate minus the true observation, (T, N, 9), no delay, under ``law``."""
    sensors = {"delay": 0.0}
    kf = KalmanEstimator(sensors=sensors)
    env = gym.make_vec(
        mr_suspension_env.SENSORS_ENV_ID, num_envs=n_cars, sensors=sensors, episode_seconds=seconds
    )
    obs, info = env.reset(seed=2000)
    mem, errs = kf.initial(n_cars), []
    rng = np.random.default_rng(0)
    for _ in range(round(seconds / 0.005) - 1):
        est, _ = kf.step(mem, np.asarray(obs, np.float64))
        errs.append(est - info["true_observation"])
        # up to 1000 N: the body accelerometer (1.6 g) does not saturate
        force = np.zeros(n_cars) if law == "passive" else rng.uniform(0.0, 1000.0, n_cars)
        obs, _, _, _, info = env.step(force[:, None].astype(np.float32))
    env.close()
    return kf, np.array(errs)


@pytest.mark.parametrize("law", ["passive", "random commands"])
def test_kalman_errors_have_the_filters_own_covariance(law):
    # The filter models the car's kinematics, the road's stochastic model and the sensors
    # exactly (the accelerometers as inputs, so the damper need not be modelled): its
    # posterior variance, step by step from the reset, must be the variance of its error over
    # many cars, whatever the damper does. A wrong transition, noise or measurement model
    # breaks the match (the momentum balance measured at the period's end instead of its
    # mean gave tire-deflection errors 2.2 times the claimed ones).
    kf, errs = _errors(law)
    claimed = np.sqrt(kf.posterior_variance)
    for entry, state in (("wheel_vel", 0), ("body_vel", 1), ("tire_defl", 5)):
        for lo, hi in ((5, 100), (100, 400), (400, 1000)):
            emp = np.sqrt(np.mean(errs[lo:hi, :, getattr(OBS, entry)] ** 2))
            want = np.sqrt(np.mean(claimed[lo:hi, state] ** 2))
            assert 0.8 < emp / want < 1.25, (entry, lo, hi, emp, want)


def test_kalman_estimates_the_relative_velocity_within_2_percent_without_delay():
    # docs/sensors.md, under its table of estimation errors: without the delay the Kalman
    # filter's relative velocity is within 2 % and its body velocity within 38 %. Measured as
    # that table is: RMS error in % of the true RMS of the same run, the Kalman sky-hook in the
    # loop, the 20 evaluation roads of 10 s, every period from the reset (measured 1.82 % and
    # 37.6 %; on validation roads 2000-2019 2.10 %, so the figure is the table's roads')
    sensors = Sensors(delay=0.0).as_dict()
    policy = Estimated(Skyhook(2000), sensors=sensors)
    errors = estimation_errors(policy, n_roads=20, seed=EVAL_SEED, sensors=sensors)
    assert errors["susp_vel"]["relative"] < 0.02, errors["susp_vel"]
    assert errors["body_vel"]["relative"] < 0.38, errors["body_vel"]


def test_the_delay_is_predicted_through():
    # readings one period old: predicting with the model and the commands sent must beat
    # taking the estimate of the readings' instant for now
    sensors = Sensors()  # 5 ms delay
    policy = Estimated(Skyhook(2000), sensors=sensors)
    with_prediction = estimation_errors(policy, n_roads=4, seed=2000)
    kf = policy.estimator
    # the same filter told there is no delay: the estimate of the readings' instant
    stale = Estimated(Skyhook(2000), KalmanEstimator(sensors=Sensors(delay=0.0)))
    stale = estimation_errors(stale, n_roads=4, seed=2000, sensors=sensors.as_dict())
    assert kf.delay == 1
    for entry in ("susp_vel", "wheel_vel"):  # the body's velocity hardly moves in 5 ms
        assert with_prediction[entry]["rms_error"] < 0.8 * stale[entry]["rms_error"], entry


def _sine_response(estimator, f_hz: float, column: int, amplitude: float, n: int = 4000):
    dt = estimator.control_dt
    t = np.arange(n) * dt
    sensed = np.zeros((n, 4))
    sensed[:, column] = amplitude * np.sin(2 * np.pi * f_hz * t)
    sensed[:, 1] = 0.01 * np.cos(t)  # a live wheel accelerometer (not frozen)
    mem = estimator.initial(1)
    out = np.array([estimator.step(mem, sensed[k : k + 1])[0][0] for k in range(n)])
    return t, out


@pytest.mark.parametrize("f_hz", [0.5, 1.5, 10.0])
def test_integrating_estimator_has_the_filters_frequency_response(f_hz):
    # s / (s + w_h)^2 on the body acceleration and s w_l / (s + w_l) on the ride height:
    # the steady sine response is |H(jw)| sin(wt + arg H(jw)) (bilinear warping at these
    # frequencies is below 0.5 %)
    est = IntegratingEstimator(sensors={"delay": 0.0})
    w = 2 * np.pi * f_hz
    wh, wl = 2 * np.pi * est.highpass, 2 * np.pi * est.lowpass
    for column, entry, (num, den), amp in (
        (0, OBS.body_vel, ([1.0, 0.0], [1.0, 2 * wh, wh * wh]), 1.0),
        (2, OBS.susp_vel, ([wl, 0.0], [1.0, wl]), 0.01),
    ):
        t, out = _sine_response(est, f_hz, column, amp)
        _, h = scipy.signal.freqs(num, den, worN=[w])
        want = amp * np.abs(h[0]) * np.sin(w * t + np.angle(h[0]))
        settled = t > 12.0
        err = np.max(np.abs(out[settled, entry] - want[settled]))
        assert err < 0.01 * amp * np.abs(h[0]), (entry, err)


def _faulty_episode(policy, sensors, n_cars=8, seconds=10.0, seed=2000):
    env = gym.make_vec(
        mr_suspension_env.SENSORS_ENV_ID,
        num_envs=n_cars,
        sensors=sensors,
        episode_seconds=seconds,
    )
    obs, _ = env.reset(seed=seed)
    state, start = None, np.ones(n_cars, bool)
    readings, actions = [], []
    for _ in range(round(seconds / 0.005)):
        action, state = policy.predict(obs, state=state, episode_start=start)
        start[:] = False
        readings.append(np.asarray(obs, np.float64))
        actions.append(np.asarray(action, np.float64)[:, 0])
        obs, *_ = env.step(action)
    env.close()
    return np.array(readings), np.array(actions)


@pytest.mark.parametrize(
    "make",
    [
        lambda s: Estimated(Skyhook(2000), sensors=s, fallback_force=150.0),
        lambda s: Estimated(Skyhook(2000), IntegratingEstimator(sensors=s), fallback_force=150.0),
    ],
    ids=["kalman sky-hook", "integrated sky-hook"],
)
def test_faults_give_the_fallback_force_then_recovery(make):
    sensors = Sensors(fault_rate=1.0, fault_duration=0.2)
    policy = make(sensors)
    readings, actions = _faulty_episode(policy, sensors)
    assert np.all(np.isfinite(actions))
    assert np.all((actions >= 0.0) & (actions <= np.float32(FMAX)))
    invalid = ~reading_valid(readings[:, :, :3], sensors.ranges()).all(axis=-1)
    assert invalid.mean() > 0.05  # the faults happened
    np.testing.assert_array_equal(actions[invalid], 150.0)
    # after a fault the controller runs again: most valid periods command something else
    assert np.mean(actions[~invalid] != 150.0) > 0.5


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: KalmanEstimator(control_dt=0.0), r"control_dt must be > 0 and <= 1\b"),
        (lambda: KalmanEstimator(offset_walk=-1.0), r"offset_walk must be > 0 and <= 10\b"),
        (lambda: IntegratingEstimator(highpass=0.0), r"highpass must be > 0 and <= 50\b"),
        (
            lambda: IntegratingEstimator(lowpass=math.nan),
            r"lowpass must be a finite real number > 0 and <= 500\b",
        ),
        (lambda: Estimated(Skyhook(), fallback_force=1e5), r"fallback_force must be >= 0 and <= "),
        (lambda: Estimated(Skyhook(), freeze_samples=1), r"freeze_samples must be an integer"),
        (lambda: KalmanEstimator(sensors={"delay": 0.003}), r"sensors.delay .* whole number"),
    ],
)
def test_bad_settings_name_the_argument_and_range(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_estimated_refuses_a_full_state_observation():
    with pytest.raises(ValueError, match=r"observation must be the sensor observation"):
        Estimated(Skyhook()).predict(np.zeros((2, 9), np.float32))


def test_estimated_carries_the_sensor_env_settings():
    s = Sensors().scaled(noise=2.0, delay=2.0)
    policy = Estimated(Skyhook(), sensors=s)
    assert policy.env_kwargs["observation"] == "sensors"
    assert Sensors(**policy.env_kwargs["sensors"]) == s
    assert policy.estimator.delay == 2

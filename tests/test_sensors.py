"""The production-sensor observation (``observation="sensors"``, ``MRQuarterCarSensors-v0``):
each corruption checked on its own against the true signals it corrupts."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mr_suspension_env
from mr_suspension_env import GRAVITY, Sensors
from mr_suspension_env.env import MRQuarterCarEnv, MRQuarterCarVectorEnv

IDEAL = dict(
    body_acc_noise_ug=0.0,
    wheel_acc_noise_ug=0.0,
    body_acc_offset_mg=0.0,
    wheel_acc_offset_mg=0.0,
    defl_offset_mm=0.0,
    defl_resolution_mm=0.0,
    body_acc_range_g=1e4,
    wheel_acc_range_g=1e4,
)
TRUE_KEYS = ("body_acc", "wheel_acc", "susp_defl")
_FULL = {name: i for i, name in enumerate(mr_suspension_env.env.OBSERVATION_NAMES)}


def _sensed(info, prev=None):
    """What the sensors measure after a step from ``prev``'s state (a reset's: the instant)."""
    true = np.array([info[k] for k in TRUE_KEYS], np.float64)
    if prev is not None:
        for col, entry in ((0, "body_vel"), (1, "wheel_vel")):
            now, before = info["true_observation"], prev["true_observation"]
            true[col] = (now[_FULL[entry]] - before[_FULL[entry]]) / 0.005
    return true


def _run(n_steps, seed=0, action=600.0, **kwargs):
    """(readings (T+1, 4), true signals (T+1, 3), true observations (T+1, 9)) of one car;
    the true accelerations are the means over each period (the reset's: its instant)."""
    env = MRQuarterCarEnv(episode_seconds=n_steps * 0.005, observation="sensors", **kwargs)
    obs, info = env.reset(seed=seed)
    readings, true, full = [obs], [_sensed(info)], [info["true_observation"]]
    for _ in range(n_steps):
        prev = info
        obs, _, _, _, info = env.step([action])
        readings.append(obs)
        true.append(_sensed(info, prev))
        full.append(info["true_observation"])
    true, full = np.array(true), np.array(full, np.float64)
    return np.array(readings, np.float64), true, full


def test_registered_id_gives_the_sensor_observation():
    env = gym.make(mr_suspension_env.SENSORS_ENV_ID)
    obs, info = env.reset(seed=0)
    assert env.unwrapped.observation_names == ("body_acc", "wheel_acc", "susp_defl", "last_command")
    assert obs.shape == (4,) and env.observation_space.shape == (4,)
    assert info["true_observation"].shape == (9,)
    check_env(env.unwrapped, skip_render_check=True)
    vec = gym.make_vec(mr_suspension_env.SENSORS_ENV_ID, num_envs=3)
    obs, info = vec.reset(seed=0)
    assert obs.shape == (3, 4) and info["true_observation"].shape == (3, 9)


@pytest.mark.parametrize("periods", [0, 1, 3])
def test_ideal_sensors_read_the_true_signals_delay_periods_late(periods):
    readings, true, _ = _run(60, sensors=dict(IDEAL, delay=0.005 * periods))
    # the first `periods` readings repeat the start (the delay line starts full of it)
    expected = np.concatenate([np.repeat(true[:1], periods, axis=0), true[: len(true) - periods]])
    np.testing.assert_allclose(readings[:, :3], expected, rtol=1e-6, atol=1e-9)


def test_last_command_is_the_previous_clipped_action():
    env = MRQuarterCarEnv(observation="sensors")
    obs, _ = env.reset(seed=1)
    assert obs[3] == 0.0
    for action in (250.0, -10.0, 1e9, 800.0):
        obs, *_ = env.step([action])
        assert obs[3] == np.float32(np.clip(action, 0.0, env.max_yield_force))


def test_sensors_do_not_change_the_physics():
    """The true observation of the sensor env is the full-state env's observation, sample by
    sample, for the same seed and actions."""
    _, _, full = _run(300, seed=4)
    env = MRQuarterCarEnv(episode_seconds=1.5)
    obs, _ = env.reset(seed=4)
    ref = [obs]
    for _ in range(300):
        ref.append(env.step([600.0])[0])
    np.testing.assert_array_equal(full, np.array(ref))


def test_accelerometer_noise_has_the_datasheet_density_and_is_white():
    density_ug, bandwidth = 400.0, 50.0
    s = dict(
        IDEAL,
        body_acc_noise_ug=density_ug,
        wheel_acc_noise_ug=2 * density_ug,
        bandwidth=bandwidth,
        delay=0.0,
    )
    readings, true, _ = _run(4000, sensors=s)
    err = readings[:, :2] - true[:, :2]
    expected = density_ug * 1e-6 * GRAVITY * math.sqrt(math.pi / 2 * bandwidth)
    # 4001 samples: the sample std is within 3 % of the truth with ~1e-4 failure odds
    np.testing.assert_allclose(err.std(axis=0), [expected, 2 * expected], rtol=0.03)
    assert abs(err.mean(axis=0)[0]) < 4 * expected / math.sqrt(len(err))
    lag1 = np.corrcoef(err[1:, 0], err[:-1, 0])[0, 1]
    assert abs(lag1) < 4 / math.sqrt(len(err))


def test_offsets_are_constant_within_an_episode_bounded_and_redrawn():
    s = dict(
        IDEAL, body_acc_offset_mg=50.0, wheel_acc_offset_mg=100.0, defl_offset_mm=1.0, delay=0.0
    )
    env = MRQuarterCarEnv(episode_seconds=0.5, observation="sensors", sensors=s)
    bound = np.array([0.05 * GRAVITY, 0.1 * GRAVITY, 1e-3])
    offsets = []
    for episode in range(30):
        obs, info = env.reset(seed=7 if episode == 0 else None)
        diffs = [obs[:3] - _sensed(info)]
        for _ in range(20):
            prev = info
            obs, *_, info = env.step([300.0])
            diffs.append(obs[:3] - _sensed(info, prev))
        diffs = np.array(diffs)
        # float32 readings: wheel accelerations of ~100 m/s^2 round at ~1e-5
        np.testing.assert_allclose(diffs, np.broadcast_to(diffs[0], diffs.shape), atol=4e-5)
        offsets.append(diffs[0])
    offsets = np.array(offsets)
    assert np.all(np.abs(offsets) <= bound * (1 + 1e-6))
    # uniform in [-b, b]: 30 draws spread over most of it, and differ between episodes
    assert np.all(offsets.max(axis=0) > 0.5 * bound) and np.all(offsets.min(axis=0) < -0.5 * bound)
    # the same seed draws the same offsets
    o, prev = env.reset(seed=7)
    o, _, _, _, info = env.step([300.0])
    np.testing.assert_allclose(o[:3] - _sensed(info, prev), offsets[0], atol=4e-5)


def test_ride_height_is_quantized_and_readings_saturate_at_the_range():
    s = dict(IDEAL, defl_resolution_mm=0.5, body_acc_range_g=0.2, delay=0.0)
    readings, true, _ = _run(400, sensors=s)
    step = 0.5e-3
    grid = readings[:, 2] / step
    np.testing.assert_allclose(grid, np.round(grid), atol=1e-3)  # float32 readings
    assert np.max(np.abs(readings[:, 2] - true[:, 2])) <= step / 2 + 1e-6
    rail = 0.2 * GRAVITY
    clipped = np.abs(true[:, 0]) > rail
    assert clipped.any()
    np.testing.assert_allclose(readings[clipped, 0], np.sign(true[clipped, 0]) * rail, rtol=1e-6)
    np.testing.assert_allclose(readings[~clipped, 0], true[~clipped, 0], rtol=1e-5, atol=1e-6)


def test_scalar_and_vector_cars_read_the_same():
    vec = MRQuarterCarVectorEnv(num_envs=3, episode_seconds=0.25, observation="sensors")
    scalar = MRQuarterCarEnv(episode_seconds=0.25, observation="sensors")
    ov, _ = vec.reset(seed=20)
    os_, _ = scalar.reset(seed=22)
    np.testing.assert_array_equal(ov[2], os_)
    for t in range(120):  # through two automatic resets (next-step mode)
        ov, _, _, trunc, iv = vec.step(np.full((3, 1), 900.0))
        if t in (50, 101):
            os_, is_ = scalar.reset()
        else:
            os_, _, _, _, is_ = scalar.step([900.0])
        np.testing.assert_array_equal(ov[2], os_)
        np.testing.assert_array_equal(iv["true_observation"][2], is_["true_observation"])


def test_same_step_autoreset_keeps_the_final_sensor_observation():
    vec = MRQuarterCarVectorEnv(
        num_envs=2, episode_seconds=0.05, observation="sensors", autoreset_mode="SameStep"
    )
    vec.reset(seed=0)
    for _ in range(9):
        obs, *_ = vec.step(np.full((2, 1), 100.0))
    last, _, _, trunc, info = vec.step(np.full((2, 1), 100.0))
    assert trunc.all() and info["_final_obs"].all()
    assert info["final_obs"].shape == (2, 4) and last.shape == (2, 4)
    assert np.all(last[:, 3] == 0.0) and np.all(info["final_obs"][:, 3] == 100.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(sensors=dict(delay=0.0025)), "sensors.delay"),
        (dict(sensors=dict(body_acc_noise_ug=-1.0)), "sensors.body_acc_noise_ug"),
        (dict(sensors=dict(defl_range_mm=0.0)), "sensors.defl_range_mm"),
        (dict(sensors=dict(fault_kinds=("jammed",))), "sensors.fault_kinds"),
        (dict(sensors=dict(noise=1.0)), "unknown sensors field"),
        (dict(preview_distance=4.0), "preview_distance"),
        (dict(observation_noise=0.1), "observation_noise"),
    ],
)
def test_bad_sensor_settings_name_the_argument(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        MRQuarterCarEnv(observation="sensors", **kwargs)


def test_sensors_only_with_the_sensor_observation():
    with pytest.raises(ValueError, match="observation"):
        MRQuarterCarEnv(sensors=Sensors())
    with pytest.raises(ValueError, match="observation"):
        MRQuarterCarEnv(observation="lidar")


def test_scaled_doubles_noise_and_delay():
    s = Sensors().scaled(noise=2.0, delay=2.0)
    assert s.body_acc_noise_ug == 300.0 and s.wheel_acc_noise_ug == 1000.0 and s.delay == 0.01
    assert Sensors.coerce(s.as_dict()) == s


def test_faults_are_seeded_of_each_kind_and_last_as_long_as_asked():
    duration = 0.1
    s = dict(fault_rate=2.0, fault_duration=duration, delay=0.0)
    readings, _, _ = _run(6000, seed=3, sensors=s)
    again, _, _ = _run(6000, seed=3, sensors=s)
    np.testing.assert_array_equal(np.isnan(readings), np.isnan(again))
    np.testing.assert_array_equal(readings[~np.isnan(readings)], again[~np.isnan(again)])
    ranges = Sensors().ranges()
    x = readings[:, :3]
    nan = np.isnan(x)
    out = np.abs(np.nan_to_num(x)) > ranges
    frozen = np.zeros_like(nan)
    frozen[1:] = (x[1:] == x[:-1]) & ~nan[1:] & ~out[1:]
    frozen[:, 2] = False  # the quantized ride height may repeat on its own
    assert nan.any() and out.any() and frozen[:, :2].any()
    np.testing.assert_allclose(
        np.abs(x[out]), 1.5 * np.broadcast_to(ranges, x.shape)[out], rtol=1e-6
    )
    assert not np.isnan(readings[:, 3]).any()  # the unit's own command never fails
    # how long they last, as a share of the time: the next test


def test_the_time_in_fault_is_the_fault_process_share():
    # The expected share, from the fault process itself: per period a healthy sensor starts a
    # fault with probability q = 1 - exp(-rate dt), and a fault lasts L = ceil(E duration / dt)
    # periods (E exponential of mean 1), so P(L >= k) = r^(k-1) with r = exp(-dt / duration):
    # geometric, mean 1 / (1 - r), half a period above duration / dt. A sensor is then a
    # two-state Markov chain, faulty -> faulty with probability r + (1 - r) q (a new fault may
    # start in the period after one ends), healthy -> faulty with q. Its stationary share is
    # q / (q + (1 - r)(1 - q)) = 0.1709 here (rate duration / (1 + rate duration) = 0.1667 is
    # its continuous-time limit), approached as lam^t, lam = r (1 - q), from the reset, whose
    # own reading is faulty with probability q.
    rate, duration, dt, n_cars, steps = 2.0, 0.1, 0.005, 256, 2000
    q, r = 1.0 - math.exp(-rate * dt), math.exp(-dt / duration)
    share = q / (q + (1.0 - r) * (1.0 - q))
    lam = r * (1.0 - q)
    n = steps + 1  # the reset's reading and one per step
    expected = share + (q - share) * (1.0 - lam**n) / ((1.0 - lam) * n)
    s = dict(fault_rate=rate, fault_duration=duration, delay=0.0)
    env = gym.make_vec(mr_suspension_env.SENSORS_ENV_ID, num_envs=n_cars, sensors=s,
                       episode_seconds=steps * dt)  # fmt: skip
    obs, _ = env.reset(seed=0)
    readings = [obs]
    for _ in range(steps):
        readings.append(env.step(np.zeros((n_cars, 1), np.float32))[0])
    env.close()
    # the accelerometers (their noisy readings do not repeat on their own, so a frozen one is
    # seen from its first period): dropped out, at 1.5 x the range, or the last reading again
    x = np.array(readings, np.float64)[:, :, :2]  # (period, car, sensor)
    ranges = Sensors().ranges()[:2]
    faulty = np.isnan(x) | (np.abs(np.nan_to_num(x)) > 1.25 * ranges)
    faulty[1:] |= x[1:] == x[:-1]
    # The periods of one sensor are correlated (a fault lasts 20 periods): the variance of its
    # share over n periods is share (1 - share) (1 + lam) / (1 - lam) / n, 33 times the
    # binomial one, so the standard error of the mean over the 512 independent sensors is
    # 0.0022 (the binomial standard error of their 1 024 512 samples, 0.00037, would
    # understate it 5.8 times). 4 standard errors: 0.0086, against a share that moves +0.014
    # with 10 % more faults and -0.013 with faults 10 % shorter (measured: 0.1706 against the
    # expected 0.1695, +0.5 standard errors)
    se = math.sqrt(share * (1.0 - share) * (1.0 + lam) / (1.0 - lam) / (n * faulty[0].size))
    assert abs(faulty.mean() - expected) < 4.0 * se, (faulty.mean(), expected, se)

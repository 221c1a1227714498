"""The optional sensor imperfections of :class:`mr_suspension_env.sensors.Sensors`, each checked
against its own definition on signals we choose (driving :class:`SensorBank` directly), and the
reception flags against Gymnasium's own checkers."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mr_suspension_env
from agents.controllers.baselines import Skyhook
from agents.controllers.estimators import Estimated
from mr_suspension_env import GRAVITY, Sensors
from mr_suspension_env.env import MRQuarterCarEnv
from mr_suspension_env.sensors import SensorBank

DT = 0.005
IDEAL = dict(
    body_acc_noise_ug=0.0,
    wheel_acc_noise_ug=0.0,
    body_acc_offset_mg=0.0,
    wheel_acc_offset_mg=0.0,
    defl_offset_mm=0.0,
    defl_resolution_mm=0.0,
    body_acc_range_g=1e4,
    wheel_acc_range_g=1e4,
    delay=0.0,
)


def _bank(n=1, seed=0, **kwargs):
    bank = SensorBank(Sensors(**{**IDEAL, **kwargs}), n, DT)
    bank.seed(range(n), [np.random.default_rng(seed + i) for i in range(n)])
    return bank


def _drive(bank, signal):
    """Readings (T, n, 3) of ``bank`` for true signals ``signal`` (T, n, 3), one episode."""
    cars = np.arange(bank.n)
    out = [bank.reset(cars, signal[0])]
    out += [bank.advance(cars, s) for s in signal[1:]]
    return np.array(out)


def _sine(f_hz, steps, amplitude=1.0, n=1):
    t = np.arange(steps) * DT
    x = np.zeros((steps, n, 3))
    x[:, :, 0] = x[:, :, 1] = amplitude * np.sin(2 * math.pi * f_hz * t)[:, None]
    x[:, :, 2] = 0.01 * np.sin(2 * math.pi * f_hz * t)[:, None]
    return t, x


def _fit(t, y, f_hz):
    """Amplitude and phase of ``y`` at ``f_hz`` (least squares on sin and cos)."""
    w = 2 * math.pi * f_hz
    basis = np.stack([np.sin(w * t), np.cos(w * t)], axis=1)
    (a, b), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return math.hypot(a, b), math.atan2(b, a)


@pytest.mark.parametrize("f_hz", [2.0, 10.0, 25.0])
def test_first_order_lowpass_has_the_phase_lag_atan_2_pi_f_tau(f_hz):
    bandwidth = 20.0
    tau = 1.0 / (2 * math.pi * bandwidth)
    t, x = _sine(f_hz, 2000)
    y = _drive(_bank(bandwidth=bandwidth, lowpass_order=1), x)[:, 0, 0]
    settled = t > 0.5
    amp, phase = _fit(t[settled], y[settled], f_hz)
    wt = 2 * math.pi * f_hz * tau
    # exact for a signal linear between samples: a sine's linear interpolant has its gain at
    # f scaled by sinc^2(f dt) (0.9987, 0.967, 0.950 at 2, 10, 25 Hz), and no phase shift
    sinc2 = np.sinc(f_hz * DT) ** 2
    np.testing.assert_allclose(amp, sinc2 / math.hypot(1.0, wt), rtol=0.005)
    assert abs(phase + math.atan(wt)) < math.radians(0.3), (math.degrees(phase), wt)
    # the ride height is not filtered
    np.testing.assert_array_equal(_drive(_bank(bandwidth=bandwidth, lowpass_order=1), x)[:, 0, 2],
                                  x[:, 0, 2])  # fmt: skip


def test_second_order_lowpass_is_the_butterworth():
    bandwidth, f_hz = 30.0, 20.0
    t, x = _sine(f_hz, 2000)
    y = _drive(_bank(bandwidth=bandwidth, lowpass_order=2), x)[:, 0, 1]
    amp, phase = _fit(t[t > 0.5], y[t > 0.5], f_hz)
    r = f_hz / bandwidth
    h = 1.0 / complex(1.0 - r * r, math.sqrt(2.0) * r)
    np.testing.assert_allclose(amp, abs(h) * np.sinc(f_hz * DT) ** 2, rtol=0.005)
    assert abs(phase - np.angle(h)) < math.radians(0.3)


def test_without_the_option_the_signal_has_no_lag():
    t, x = _sine(10.0, 400)
    np.testing.assert_array_equal(_drive(_bank(), x), x)


def test_accelerometer_quantization_error_is_uniform_within_half_a_step():
    q_mg = 20.0
    q = q_mg * 1e-3 * GRAVITY
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.normal(0.0, 0.3, (4000, 1, 3)), axis=0)  # a wandering signal
    y = _drive(_bank(acc_resolution_mg=q_mg), x)
    err = (y - x)[:, 0, :2].ravel()
    np.testing.assert_allclose(y[:, 0, :2] / q, np.round(y[:, 0, :2] / q), atol=1e-9)
    assert np.max(np.abs(err)) <= q / 2 * (1 + 1e-9)
    # uniform on [-q/2, q/2]: std q / sqrt(12) (8000 samples: within 3 %), flat histogram
    np.testing.assert_allclose(err.std(), q / math.sqrt(12.0), rtol=0.03)
    counts, _ = np.histogram(err, bins=4, range=(-q / 2, q / 2))
    np.testing.assert_allclose(counts / len(err), 0.25, atol=0.03)
    assert Sensors(acc_resolution_mg=q_mg).measurement_variance()[0] == pytest.approx(
        Sensors().noise_std()[0] ** 2 + q**2 / 12.0
    )


def test_scale_factor_scales_a_known_sine_by_a_per_episode_draw():
    bound = 0.02
    t, x = _sine(3.0, 200, amplitude=2.0, n=64)
    bank = _bank(n=64, scale_error=bound)
    gains = []
    for _ in range(2):  # two episodes of the same cars
        y = _drive(bank, x)
        ratio = y[1:, :, :] / x[1:, :, :]  # x(0) is 0
        ok = np.abs(x[1:]) > 1e-3
        g = np.array([[np.median(ratio[ok[:, c, s], c, s]) for s in range(3)] for c in range(64)])
        spread = np.abs(y - x * g[None]).max()
        assert spread < 1e-12  # one gain per sensor and episode
        gains.append(g)
    g = np.array(gains)
    assert np.all(np.abs(g - 1.0) <= bound * (1 + 1e-12))
    # uniform in [1 - b, 1 + b] (384 draws): mean 1, std b / sqrt(3), and redrawn per episode
    assert abs(g.mean() - 1.0) < 4 * bound / math.sqrt(3 * g.size)
    np.testing.assert_allclose(g.std(), bound / math.sqrt(3.0), rtol=0.12)
    assert np.all(g[0] != g[1])


def test_offset_drift_is_a_straight_line_of_a_bounded_rate():
    drift = 0.5  # offset bounds per second
    s = dict(body_acc_offset_mg=50.0, wheel_acc_offset_mg=100.0, defl_offset_mm=1.0)
    bank = _bank(n=32, offset_drift=drift, **s)
    x = np.zeros((400, 32, 3))
    y = _drive(bank, x)
    t = np.arange(400) * DT
    bound = Sensors(**s).offset_bound()
    rate = (y[-1] - y[0]) / t[-1]
    np.testing.assert_allclose(y, y[0] + rate * t[:, None, None], atol=1e-12)
    assert np.all(np.abs(rate) <= drift * bound * (1 + 1e-9))
    assert np.all(rate.max(axis=0) > 0.5 * drift * bound)
    assert np.all(rate.min(axis=0) < -0.5 * drift * bound)


def _faulty(kind, steps=4000, n=8, **kwargs):
    """Readings with faults of ``kind`` and the same cars' healthy readings (the same draws:
    faults only replace readings)."""
    s = dict(fault_rate=4.0, fault_duration=0.1, fault_kinds=(kind,), **kwargs)
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.normal(0.0, 0.1, (steps, n, 3)), axis=0)
    x[:, :, 2] *= 1e-3  # the ride height within its range
    return _drive(_bank(n=n, **s), x), _drive(_bank(n=n, **kwargs), x)


def test_stuck_reads_a_fixed_value_plus_the_sensors_own_noise():
    noise = dict(body_acc_noise_ug=400.0, wheel_acc_noise_ug=800.0, defl_resolution_mm=0.1)
    y, healthy = _faulty("stuck", **noise)
    faulty = y != healthy
    assert faulty.mean() > 0.1
    std = Sensors(**{**IDEAL, **noise}).noise_std()
    for c in range(2):  # accelerometers: each stuck stretch is a constant plus white noise
        stretches = []
        for car in range(y.shape[1]):
            f = faulty[:, car, c]
            edges = np.flatnonzero(np.diff(f.astype(int)) == 1) + 1
            for e in edges:
                end = e + np.argmin(f[e:]) if not f[e:].all() else len(f)
                if end - e >= 10:
                    stretches.append(y[e:end, car, c] - y[e:end, car, c].mean())
        dev = np.concatenate(stretches)
        np.testing.assert_allclose(dev.std(), std[c], rtol=0.1)
        assert np.mean(np.diff(np.concatenate(stretches)) == 0.0) < 0.01  # no exact repeats


@pytest.mark.parametrize("kind", ["offset_step", "ramp"])
def test_offset_step_and_ramp_add_their_documented_size(kind):
    s = dict(body_acc_offset_mg=50.0, wheel_acc_offset_mg=100.0, defl_offset_mm=1.0)
    y, healthy = _faulty(kind, fault_step=6.0, fault_ramp=5.0, **s)
    diff = y - healthy
    faulty = diff != 0.0
    assert faulty.mean() > 0.1
    bound = Sensors(**s).offset_bound()
    for c in range(3):
        d = diff[:, :, c]
        if kind == "offset_step":
            np.testing.assert_allclose(np.abs(d[faulty[:, :, c]]), 6.0 * bound[c], rtol=1e-9)
        else:
            # the k-th faulty period of a fault adds k x rate x dt (sign drawn)
            step = 5.0 * bound[c] * DT
            k = np.abs(d[faulty[:, :, c]]) / step
            np.testing.assert_allclose(k, np.round(k), atol=1e-6)
            assert k.min() == pytest.approx(1.0) and k.max() > 10


def test_instantaneous_samples_read_the_acceleration_of_the_instant():
    env = MRQuarterCarEnv(observation="sensors", sensors=dict(IDEAL, sampling="instant"))
    mean = MRQuarterCarEnv(observation="sensors", sensors=IDEAL)
    env.reset(seed=3)
    mean.reset(seed=3)
    for _ in range(50):
        obs, *_, info = env.step([700.0])
        m, *_, minfo = mean.step([700.0])
        np.testing.assert_allclose(obs[:2], [info["body_acc"], info["wheel_acc"]], rtol=1e-6)
    # and they are not the period means (the MR force switches within periods)
    assert np.max(np.abs(obs[:2] - m[:2])) > 1e-3


DROPOUTS = dict(fault_rate=20.0, fault_duration=0.05, fault_kinds=("dropout",))


def test_reception_flags_keep_every_observation_in_the_declared_space():
    env = gym.make(mr_suspension_env.SENSORS_ENV_ID, sensors=dict(DROPOUTS, flag_invalid=True))
    assert env.unwrapped.observation_names[4:] == (
        "body_acc_received",
        "wheel_acc_received",
        "susp_defl_received",
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        obs, _ = env.reset(seed=0)
        seen = [obs]
        for _ in range(300):
            seen.append(env.step(np.array([300.0], np.float32))[0])
        check_env(env.unwrapped, skip_render_check=True)
    seen = np.array(seen)
    assert (seen[:, 4:] == 0.0).any() and not np.isnan(seen).any()
    np.testing.assert_array_equal(seen[:, :3][seen[:, 4:] == 0.0], 0.0)
    assert all(env.observation_space.contains(o) for o in seen)
    messages = [str(w.message) for w in caught]
    assert not [m for m in messages if "not within the observation space" in m], messages


def test_without_flags_a_dropout_is_outside_the_declared_space():
    # what the flags are for: the default keeps the NaN (the shipped sensor policy's input)
    env = MRQuarterCarEnv(observation="sensors", sensors=DROPOUTS)
    obs, _ = env.reset(seed=0)
    seen = [env.step([300.0])[0] for _ in range(100)]
    assert any(np.isnan(o).any() and not env.observation_space.contains(o) for o in seen)


def test_estimated_reads_flagged_observations_like_nan_ones():
    plain = MRQuarterCarEnv(observation="sensors", sensors=DROPOUTS)
    flagged = MRQuarterCarEnv(observation="sensors", sensors=dict(DROPOUTS, flag_invalid=True))
    policy = Estimated(Skyhook(2000), fallback_force=50.0)
    o1, _ = plain.reset(seed=5)
    o2, _ = flagged.reset(seed=5)
    s1 = s2 = None
    fallbacks = 0
    for _ in range(200):
        a1, s1 = policy.predict(o1, s1)
        a2, s2 = policy.predict(o2, s2)
        np.testing.assert_array_equal(a1, a2)
        fallbacks += int(a1[0] == 50.0)
        o1 = plain.step(a1)[0]
        o2 = flagged.step(a2)[0]
    assert fallbacks > 10


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(lowpass_order=3), r"sensors.lowpass_order must be an integer >= 0 and <= 2"),
        (dict(sampling="median"), r"sensors.sampling must be one of \['mean', 'instant'\]"),
        (dict(scale_error=0.6), r"sensors.scale_error must be >= 0 and <= 0.5"),
        (dict(offset_drift=-1.0), r"sensors.offset_drift must be >= 0 and <= 100"),
        (dict(acc_resolution_mg=-1.0), r"sensors.acc_resolution_mg must be >= 0"),
        (dict(fault_step=math.inf), r"sensors.fault_step must be a finite real number"),
        (dict(flag_invalid=1), r"sensors.flag_invalid must be one of \[False, True\]"),
    ],
)
def test_bad_imperfection_settings_name_the_argument_and_range(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        Sensors(**kwargs)

"""agents.controllers.compensation: LagCompensated's lag model is the env's lag, and it inverts it;
StatePredictor's prediction is the car's motion (the env's, and a fine ODE solution's)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import scipy.integrate

import mr_suspension_env
from agents import load_pretrained
from agents.controllers.baselines import Passive, Skyhook
from agents.controllers.compensation import LagCompensated, StatePredictor
from mr_suspension_env import QuarterCarParams, model

TAU = 0.015


def _drive(policy, n_cars=4, steps=300, **kw):
    """Yield forces the env reports (applied, at each period's end) and the states returned."""
    envs = gym.make_vec(mr_suspension_env.ENV_ID, num_envs=n_cars, episode_seconds=2.0, **kw)
    obs, _ = envs.reset(seed=3)
    state, start = None, np.ones(n_cars, bool)
    applied, states, commands = [], [], []
    for _ in range(steps):
        action, state = policy.predict(obs, state=state, episode_start=start)
        obs, _, _, _, info = envs.step(action)
        start[:] = False
        applied.append(info["yield_force"].copy())
        commands.append(info["commanded_yield_force"].copy())
        states.append(state)
    envs.close()
    return np.array(applied), states, np.array(commands)


def test_its_model_of_the_yield_force_is_the_envs_lagged_yield_force():
    """The env integrates the lag over its 1 ms substeps, the model over the whole period at
    once: the same exponential, so the end-of-period forces agree to rounding."""
    comp = LagCompensated(Skyhook(), TAU)
    applied, states, commands = _drive(comp, params=QuarterCarParams(mr_time_constant=TAU))
    model = np.array([s[1] for s in states])
    assert np.ptp(applied) > 500.0  # the force moves: the check is not about a constant
    np.testing.assert_allclose(model, applied, rtol=1e-9, atol=1e-6)
    # a wrong time constant is seen
    wrong = LagCompensated(Skyhook(), 2 * TAU)
    applied2, states2, _ = _drive(wrong, params=QuarterCarParams(mr_time_constant=TAU))
    assert np.max(np.abs(np.array([s[1] for s in states2]) - applied2)) > 50.0


def test_the_command_makes_the_mean_force_over_the_period_the_wanted_one():
    """Unclipped, the command u solves mean(Fy) = F* for the lag law integrated in closed
    form: check it with the mean of a fine sampling of Fy(t) = u + (Fy0 - u) exp(-t / tau)."""
    comp = LagCompensated(Skyhook(), TAU)
    obs = np.zeros((3, 9), np.float32)
    obs[:, 0] = [0.05, 0.10, 0.15]  # body velocity: sky-hook wants 100, 200, 300 N
    wanted = Skyhook().predict(obs)[0][:, 0].astype(np.float64)
    fy0 = np.array([50.0, 180.0, 250.0])
    start = np.zeros(3, bool)
    u, _ = comp.predict(obs, state=(None, fy0), episode_start=start)
    t = (np.arange(100_000) + 0.5) / 100_000 * comp.control_dt
    mean = np.mean(u[:, :1] + (fy0[:, None] - u[:, :1]) * np.exp(-t / TAU), axis=1)
    np.testing.assert_allclose(mean, wanted, rtol=1e-5)


def test_a_vanishing_lag_passes_the_command_through_and_resets_restart_at_zero():
    inner = Skyhook()
    comp = LagCompensated(inner, 1e-9)
    rng = np.random.default_rng(1)
    obs = (rng.normal(size=(5, 9)) * 0.2).astype(np.float32)
    u, state = comp.predict(obs)
    np.testing.assert_allclose(u, inner.predict(obs)[0], rtol=1e-6)
    assert u.dtype == np.float32 and u.shape == (5, 1)
    single, _ = comp.predict(obs[0])
    assert single.shape == (1,)
    slow = LagCompensated(inner, TAU)
    _, state = slow.predict(obs, state=(None, np.full(5, 3000.0)), episode_start=np.ones(5, bool))
    assert np.all(state[1] >= 0) and np.all(state[1] < 3000.0)  # restarted from zero
    assert np.all(state[1] <= slow.max_yield_force)


@pytest.mark.parametrize("bad", [0.0, -0.01, math.nan, math.inf, "15 ms", True])
def test_bad_settings_are_refused_by_name(bad):
    with pytest.raises(ValueError, match="time_constant"):
        LagCompensated(Skyhook(), bad)
    with pytest.raises(ValueError, match="control_dt"):
        LagCompensated(Skyhook(), TAU, control_dt=bad)
    with pytest.raises(ValueError, match="max_yield_force"):
        LagCompensated(Skyhook(), TAU, max_yield_force=bad)


# -- StatePredictor ---------------------------------------------------------------------------
@pytest.mark.parametrize("periods", [1, 3])
def test_the_prediction_is_the_passive_cars_next_observation_on_a_level_road(periods):
    """With no MR force and a level road the prediction is exact: the observation predicted
    ``periods`` control periods ahead is the one the env gives then (float32 rounding), for
    every one of the nine entries. The car is set moving by a 2 cm step of the road at
    50 ms; the road is level from 51 ms on."""
    dt = 0.005
    envs = gym.make_vec(mr_suspension_env.ENV_ID, num_envs=1, episode_seconds=1.0)
    profile = np.where(np.arange(1010) < 50, 0.0, 0.02)  # samples 1 ms apart at 20 m/s
    obs, _ = envs.reset(seed=7, options={"road_profile": profile, "road_spacing": 0.02})
    pred = StatePredictor(Passive(), periods * dt)
    seen, predicted = [], []
    for _ in range(80):
        predicted.append(pred.predicted(obs))
        obs, _, _, _, _ = envs.step(np.zeros((1, 1), np.float32))
        seen.append(obs)
    envs.close()
    first = 11  # the first observation after the step (t = 55 ms)
    seen = np.array(seen[first + periods - 1 :])
    predicted = np.array(predicted[first : first + len(seen)])
    scale = np.max(np.abs(seen), axis=(0, 1))
    assert np.all(scale[:8] > 1e-3 * np.array([1, 1, 1, 1e-2, 1, 1e-2, 1e-2, 10]))
    np.testing.assert_array_equal(predicted[..., 8], 0.0)
    np.testing.assert_allclose(predicted[..., :8] / scale[:8], seen[..., :8] / scale[:8], atol=2e-6)
    # and the prediction is not the present: the check can fail
    assert np.max(np.abs(seen[1:, :, :8] - seen[:-1, :, :8]) / scale[:8]) > 1e-2


def test_the_held_force_enters_as_a_fine_ode_solution_says():
    """A nonzero MR force held over the horizon: the predicted state against
    ``solve_ivp`` of paper eq. 6 with that force (an independent integration)."""
    h, force = 0.012, 2500.0
    A, B, _, _ = model.state_space(QuarterCarParams())
    x0 = np.array([0.3, -0.2, 0.1, 0.004, 0.011, 0.002])  # [x1', x2', x3', x1, x2, x3], y = 0
    ref = scipy.integrate.solve_ivp(
        lambda t, x: A @ x + B[:, 0] * force, (0, h), x0, method="DOP853", rtol=1e-12, atol=1e-14
    ).y[:, -1]
    obs = np.zeros(9)
    k = mr_suspension_env._core.OBS
    obs[k.wheel_vel], obs[k.body_vel], obs[k.motor_vel] = x0[0], x0[1], x0[2]
    obs[k.tire_defl], obs[k.susp_defl], obs[k.motor_defl] = x0[3], x0[4] - x0[3], x0[5] - x0[3]
    obs[k.mr_force] = force
    out = StatePredictor(Passive(), h).predicted(obs).astype(np.float64)
    want = {
        "wheel_vel": ref[0],
        "body_vel": ref[1],
        "motor_vel": ref[2],
        "tire_defl": ref[3],
        "susp_defl": ref[4] - ref[3],
        "motor_defl": ref[5] - ref[3],
        "susp_vel": ref[1] - ref[0],
        "body_acc": (A @ ref + B[:, 0] * force)[1],
        "mr_force": force,
    }
    for name, value in want.items():
        assert out[getattr(k, name)] == pytest.approx(value, rel=1e-5, abs=1e-9), name


def test_horizon_zero_passes_everything_through_and_the_state_is_the_policys():
    pol = load_pretrained()
    rng = np.random.default_rng(2)
    obs = (rng.normal(size=(4, 9)) * [0.2, 0.5, 0.5, 0.01, 0.3, 0.01, 0.002, 2, 500]).astype(
        np.float32
    )
    start = np.ones(4, bool)
    same = StatePredictor(pol, 0.0)
    assert same.predicted(obs) is obs
    a0, s0 = pol.predict(obs, episode_start=start)
    a1, s1 = same.predict(obs, episode_start=start)
    np.testing.assert_array_equal(a0, a1)
    np.testing.assert_array_equal(s0, s1)
    # a horizon: the policy answers the predicted observation, with its own memory
    ahead = StatePredictor(pol, 0.006)
    a2, s2 = ahead.predict(obs, episode_start=start)
    a3, s3 = pol.predict(ahead.predicted(obs), episode_start=start)
    np.testing.assert_array_equal(a2, a3)
    np.testing.assert_array_equal(s2, s3)
    assert not np.array_equal(a2, a0)
    a4, _ = ahead.predict(obs, state=s2, episode_start=~start)  # the memory goes on
    assert a4.shape == (4, 1)
    single, _ = ahead.predict(obs[0], episode_start=np.ones(1, bool))
    assert single.shape == (1,)


def test_preview_entries_pass_unchanged():
    rng = np.random.default_rng(3)
    obs = rng.normal(size=(2, 9 + 5)).astype(np.float32) * 0.01
    out = StatePredictor(Passive(), 0.01).predicted(obs)
    np.testing.assert_array_equal(out[:, 9:], obs[:, 9:])
    assert not np.array_equal(out[:, :9], obs[:, :9])
    with pytest.raises(ValueError, match="at least 9"):
        StatePredictor(Passive(), 0.01).predicted(obs[:, :5])


@pytest.mark.parametrize("bad", [-0.001, 0.2, math.nan, math.inf, "5 ms", True, None])
def test_bad_horizons_are_refused_by_name(bad):
    with pytest.raises(ValueError, match="horizon"):
        StatePredictor(Passive(), bad)


def test_params_must_be_quarter_car_params():
    with pytest.raises(TypeError, match="params"):
        StatePredictor(Passive(), 0.005, params={"m1": 40.0})

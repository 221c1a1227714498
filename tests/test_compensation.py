"""agents.compensation.LagCompensated: its lag model is the env's lag, and it inverts it."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import mr_suspension_env
from agents.baselines import Skyhook
from agents.compensation import LagCompensated
from mr_suspension_env import QuarterCarParams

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

"""The Bingham MR element (paper eq. 2) under the implicit time stepping of model.advance."""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest

from mr_suspension_env import QuarterCarParams, RoadParams, model, road


def _random_states(rng, n):
    return rng.normal(size=(n, 6)) * np.array([0.5, 0.5, 0.5, 0.01, 0.01, 0.01])


@pytest.mark.parametrize("dt", [5e-3, 1e-3])
def test_force_bound_dissipation_and_energy_under_random_commands(dt):
    """|F| <= Fy, F (x2'-x1') >= 0 at the end of every substep, and with a flat road the
    mechanical energy never rises: the MR element can only take energy out."""
    p = QuarterCarParams()
    disc = model.discretize(p, dt)
    rng = np.random.default_rng(7)
    n = 500
    state = _random_states(rng, n)
    yield_state = np.zeros(n)
    flat = np.zeros((n, 2))
    for _ in range(300):
        cmd = rng.uniform(0.0, 3000.0, n) * (rng.random(n) < 0.8)
        e0 = model.energy(p, state)
        out = model.advance(disc, state, yield_state, cmd, flat)
        force = out[:, model.OUTPUT.mr_force]
        rel_vel = state[:, 1] - state[:, 0]
        assert np.all(np.abs(force) <= cmd + 1e-9)
        assert np.all(force * rel_vel >= -1e-12)
        assert np.all(model.energy(p, state) <= e0 * (1 + 1e-12))


def _one_dof_coulomb_params():
    # Wheel pinned to the flat road (huge m1 and k1), motor decoupled (k3 = c3 = 0), no viscous
    # part (c2 = 0): the body is a mass on a spring with pure Coulomb friction Fy. The envs
    # refuse such a car (undamped: no stationary state on a random road), so the integrator
    # gets the fields directly.
    seed = QuarterCarParams()
    values = {f.name: getattr(seed, f.name) for f in dataclasses.fields(seed)}
    values.update(m1=1e7, k1=1e13, k3=0.0, c3=0.0, c2=0.0)
    return types.SimpleNamespace(**values, max_yield_force=seed.max_yield_force)


def test_coulomb_oscillator_loses_4fy_over_k_per_cycle():
    """Textbook answer: each half cycle the amplitude falls by 2 Fy / k2, and the mass sticks
    for good at the first turning point inside |x| <= Fy / k2."""
    p = _one_dof_coulomb_params()
    fy, x0, dt = 60.0, 0.05, 1e-4
    disc = model.discretize(p, dt)
    state = np.array([[0.0, 0.0, 0.0, 0.0, x0, 0.0]])
    ys, cmd, flat = np.zeros(1), np.array([fy]), np.zeros((1, 2))
    xs, vs, defl = [x0], [0.0], [x0]
    for _ in range(int(6.0 / dt)):
        out = model.advance(disc, state, ys, cmd, flat)
        xs.append(state[0, 4])
        vs.append(state[0, 1])
        defl.append(out[0, model.OUTPUT.susp_defl])
    xs, vs, defl = np.array(xs), np.array(vs), np.array(defl)
    turning = np.flatnonzero((vs[:-1] * vs[1:] < 0) | ((vs[1:] == 0) & (vs[:-1] != 0)))
    extremes = np.abs(xs[turning + 1])
    drop = 2 * fy / p.k2
    expected = x0 - drop * np.arange(1, len(extremes) + 1)
    n_cycles = int((x0 - fy / p.k2) // drop)  # turning points before the dead band
    assert len(extremes) >= n_cycles
    np.testing.assert_allclose(extremes[:n_cycles], expected[:n_cycles], atol=2e-5)
    # stuck for the last second, inside the dead band (the pinned wheel still rings at
    # ~1e-8 m, far below the 4 mm dead band)
    tail = int(1.0 / dt)
    assert np.ptp(defl[-tail:]) < 1e-7
    assert abs(xs[-1]) <= fy / p.k2 + 1e-6


def _locked_deflection(dt):
    p = QuarterCarParams()
    disc = model.discretize(p, dt)
    n = int(2.0 / dt)
    t = dt * np.arange(n + 1)
    y = (0.01 * np.sin(2 * np.pi * 2.0 * t))[None]
    state = np.zeros((1, 6))
    ys, cmd = np.zeros(1), np.array([p.max_yield_force])
    start = np.zeros(1, dtype=np.int64)
    defl = []
    for k in range(n):
        out = model.advance(disc, state, ys, cmd, y, start + k, 1)
        defl.append(out[0, model.OUTPUT.susp_defl])
        assert abs(out[0, model.OUTPUT.mr_force]) < p.max_yield_force
    return np.max(np.abs(defl))


def test_full_yield_force_locks_the_suspension():
    """With Fy far above any force the car can develop on a 1 cm, 2 Hz road, x2 - x1 stays
    frozen: stuck, body and wheel move as one (the stick mode's exact propagator), so the
    deflection does not creep at all, at any substep."""
    for dt in (5e-3, 1e-3):
        assert _locked_deflection(dt) < 1e-12


def test_zero_yield_force_is_the_passive_car():
    p = QuarterCarParams()
    disc = model.discretize(p, 1e-3)
    rng = np.random.default_rng(3)
    a = _random_states(rng, 50)
    b = a.copy()
    r = rng.normal(size=(50, 6)) * 0.01
    out = model.advance(disc, a, np.zeros(50), np.zeros(50), r)
    # passive reference: powers of the exact transition, no MR element at all
    for s in range(5):
        b = b @ disc.Phi.T + np.outer(r[:, s], disc.g_road0) + np.outer(r[:, s + 1], disc.g_road1)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
    assert np.all(out[:, model.OUTPUT.mr_force] == 0)


def test_mr_lag_is_first_order():
    tau, dt = 0.01, 1e-3
    p = QuarterCarParams(mr_time_constant=tau)
    disc = model.discretize(p, dt)
    state, ys = np.zeros((1, 6)), np.zeros(1)
    cmd = np.array([1000.0])
    flat = np.zeros((1, 2))
    applied = []
    for _ in range(50):
        out = model.advance(disc, state, ys, cmd, flat)
        applied.append(out[0, model.OUTPUT.yield_force])
    t = dt * np.arange(1, 51)
    np.testing.assert_allclose(applied, 1000.0 * (1 - np.exp(-t / tau)), rtol=1e-12)


def _skyhook(state, fmax, c_sky=2000.0):
    v2, vrel = state[:, 1], state[:, 1] - state[:, 0]
    return np.where(v2 * vrel >= 0, np.minimum(c_sky * np.abs(v2), fmax), 0.0)


@pytest.mark.parametrize("law", ["skyhook", "random"])
def test_substep_convergence(law):
    """Halving the physics substep (same road path) changes the RMS of body acceleration,
    dynamic tire load and suspension deflection by < 1 %."""
    p, r = QuarterCarParams(), RoadParams()
    control_dt, seconds, n = 0.005, 40.0, 8
    steps = int(seconds / control_dt)
    fine_dt = 0.0005
    rngs = [np.random.default_rng(100 + i) for i in range(n)]
    fine = np.stack([road.iso8608_road(r, fine_dt, steps * 10 + 1, g) for g in rngs])
    x0 = model.settled_states(
        p, r.decay_rate, r.diffusion, fine[:, 0], np.stack([g.standard_normal(6) for g in rngs])
    )
    cmd_rng = np.random.default_rng(5)
    commands = cmd_rng.uniform(0, 1500, size=(steps, n))

    def rms(physics_dt):
        n_sub = round(control_dt / physics_dt)
        stride = round(physics_dt / fine_dt)
        y = np.ascontiguousarray(fine[:, ::stride])
        disc = model.discretize(p, physics_dt)
        state, ys = x0.copy(), np.zeros(n)
        start = np.zeros(n, dtype=np.int64)
        outs = np.empty((steps, n, model.OUTPUT.size))
        for k in range(steps):
            cmd = _skyhook(state, p.max_yield_force) if law == "skyhook" else commands[k]
            outs[k] = model.advance(disc, state, ys, cmd, y, start + k * n_sub, n_sub)
        o = outs.reshape(-1, model.OUTPUT.size)
        cols = [model.OUTPUT.body_acc, model.OUTPUT.tire_defl, model.OUTPUT.susp_defl]
        return np.sqrt(np.mean(o[:, cols] ** 2, axis=0))

    coarse, finer = rms(1e-3), rms(5e-4)
    assert np.all(np.abs(coarse / finer - 1) < 0.01), coarse / finer - 1

"""The fast paths of the compiled core against plain references.

- The passive period map (one exact step when a car has no yield force) and the vectorised
  substeps equal the substep scheme written out in numpy, to ~1e-12 relative, over one
  control period from the same state: random, zero and saturating commands, with and without
  an MR lag, on random and replayed roads.
- The simulator's compiled road generator and settled start are numpy's, bit for bit.
- A car's numbers do not depend on its lane, block or neighbours: cars of a large batch
  (several blocks, mixed passive / active groups, partial resets) are the scalar env's.
"""

from __future__ import annotations

import numpy as np
import pytest

from mr_suspension_env import QuarterCarParams, RoadParams, model, road
from mr_suspension_env.env import INFO_KEYS, MRQuarterCarEnv, MRQuarterCarVectorEnv
from mr_suspension_env.simulator import EpisodeConfig, Simulator

FY_MAX = QuarterCarParams().max_yield_force
SCALE = np.array([0.3, 0.3, 0.3, 0.01, 0.01, 0.01])  # typical velocities (m/s), positions (m)


def _substep_reference(disc, n_sub, x, fy, cmd, y):
    """The implicit Bingham substep scheme of model.py's docstring, in numpy, for one car
    over one control period (road samples ``y``, length n_sub + 1). Returns the state, the
    yield force and the outputs."""
    x = np.array(x, dtype=float)
    force = 0.0
    for s in range(n_sub):
        fy = disc.lag * fy + (1.0 - disc.lag) * cmd
        xf = disc.Phi @ x + disc.g_road0 * y[s] + disc.g_road1 * y[s + 1]
        f_vel = (xf[1] - xf[0]) * disc.inv_w
        f_disp = (xf[4] - xf[3] - x[4] + x[3]) * disc.inv_u
        if f_vel * f_disp <= 0.0:
            force = 0.0
        else:
            force = f_vel if abs(f_vel) < abs(f_disp) else f_disp
            force = min(max(force, -fy), fy)
        x = xf + disc.g_force * force
    out = disc.C @ x + disc.D @ np.array([force, y[n_sub]])
    return x, fy, np.concatenate([out, [force, fy, y[n_sub]]])


def _roads(kind, n, m, rng, dt):
    if kind == "random":
        return np.stack([road.iso8608_road(RoadParams(), dt, m, rng) for _ in range(n)])
    profile = road.bump(dt, m, 20.0, height=0.05, length=0.5, start=0.1)  # a replayed shape
    return np.tile(profile, (n, 1)) + rng.normal(0.0, 1e-4, (n, m))


@pytest.mark.parametrize("tau", [0.0, 0.01])
@pytest.mark.parametrize("road_kind", ["random", "profile"])
def test_one_period_equals_the_substep_scheme(tau, road_kind):
    """From the same states, one control period of model.advance (which takes the passive
    map for the cars without yield force and vectorised substeps for the others) equals the
    numpy substep scheme, car by car, to 1e-12 of each quantity's scale."""
    p = QuarterCarParams(mr_time_constant=tau)
    n_sub, physics_dt = 5, 1e-3
    disc = model.discretize(p, physics_dt)
    rng = np.random.default_rng(11)
    n = 300  # three blocks of the core, the last one partial
    x0 = rng.normal(size=(n, 6)) * SCALE
    y = _roads(road_kind, n, 40 * n_sub + 1, rng, physics_dt)
    # zero (passive map), tiny, ordinary, locking and saturating commands, mixed
    cmd = rng.choice([0.0, 1e-9, 50.0, 300.0, 3000.0, FY_MAX, 1e9], n)
    cmd = np.where(rng.random(n) < 0.3, rng.uniform(0.0, FY_MAX, n), cmd)
    cmd[: n // 3] = 0.0  # a whole block of passive cars too
    # with a lag, a car is passive only once its yield force has decayed to zero
    ys0 = np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0.0, 2000.0, n)) if tau else np.zeros(n)
    start = rng.integers(0, 39, n) * n_sub
    state, ys = x0.copy(), ys0.copy()
    out = model.advance(disc, state, ys, cmd, y, start, n_sub)
    # scales: states, and outputs (m/s^2, m/s^2, m, m, N, N, m)
    out_scale = np.array([10.0, 100.0, 0.01, 0.01, 1000.0, 1000.0, 0.01])
    for i in range(n):
        xr, fyr, outr = _substep_reference(
            disc, n_sub, x0[i], ys0[i], cmd[i], y[i, start[i] : start[i] + n_sub + 1]
        )
        assert np.all(np.abs(state[i] - xr) <= 1e-12 * (np.abs(xr) + SCALE)), i
        assert abs(ys[i] - fyr) <= 1e-12 * (abs(fyr) + 1.0), i
        assert np.all(np.abs(out[i] - outr) <= 1e-12 * (np.abs(outr) + out_scale)), i


def test_zero_command_trajectory_stays_on_the_substep_one():
    """Over a whole episode of mixed zero and non-zero commands the two paths stay within
    1e-11 of each other (relative to the signals' RMS): rounding does not grow."""
    p = QuarterCarParams()
    disc = model.discretize(p, 1e-3)
    rng = np.random.default_rng(5)
    n, steps = 4, 2000
    y = _roads("random", n, steps * 5 + 1, rng, 1e-3)
    x0 = model.settled_states(
        p, RoadParams().decay_rate, RoadParams().diffusion, y[:, 0], rng.standard_normal((n, 6))
    )
    commands = rng.uniform(0.0, 500.0, (steps, n)) * (rng.random((steps, n)) < 0.5)
    fast, ref = x0.copy(), x0.copy()
    ys_fast, ys_ref = np.zeros(n), np.zeros(n)
    start = np.zeros(n, dtype=np.int64)
    body_fast, body_ref = [], []
    for k in range(steps):
        out = model.advance(disc, fast, ys_fast, commands[k], y, start + 5 * k, 5)
        body_fast.append(out[:, model.OUT_BODY_ACC].copy())
        # the substep path for every car: a yield force of 1e-300 N acts as none at all
        out = model.advance(disc, ref, ys_ref, np.maximum(commands[k], 1e-300), y, start + 5 * k, 5)
        body_ref.append(out[:, model.OUT_BODY_ACC].copy())
    body_fast, body_ref = np.array(body_fast), np.array(body_ref)
    rms = np.sqrt(np.mean(body_ref**2))
    assert np.max(np.abs(body_fast - body_ref)) < 1e-11 * rms
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-11 * np.abs(ref).max())


@pytest.mark.parametrize("road_class", ["A", "C", "H"])
@pytest.mark.parametrize("physics_dt", [0.001, 0.0005])
def test_simulator_road_and_start_are_numpys_bit_for_bit(road_class, physics_dt):
    """The compiled generator draws the same normals in the same order and evaluates the
    same arithmetic as road.iso8608_road followed by model.settled_states."""
    rp = RoadParams(road_class=road_class, speed=13.0)
    cfg = EpisodeConfig(physics_dt=physics_dt, episode_seconds=1.0)
    p = QuarterCarParams()
    n = 11  # more than one group of interleaved road recursions
    sim = Simulator(n, p, rp, cfg)
    cars = np.arange(n)
    sim.reset_cars(cars, [np.random.default_rng(100 + i) for i in cars])
    for i in cars:
        g = np.random.default_rng(100 + i)
        y = road.iso8608_road(rp, physics_dt, cfg.n_road_samples, g)
        x = model.settled_states(p, rp.decay_rate, rp.diffusion, y[:1], g.standard_normal((1, 6)))
        assert np.array_equal(sim.road[:, i], y)
        assert np.array_equal(sim.state[i], x[0])


def test_cars_of_a_large_batch_are_the_scalar_env():
    """Lanes, blocks and groups do not change a car's numbers: 300 cars (three blocks), zero
    commands for some (the passive map) and not others, a partial reset that leaves the cars
    at different instants and makes the groups non-contiguous; sampled cars are the scalar
    env, bit for bit."""
    n, seed, kw = 300, 50, dict(episode_seconds=0.5)
    venv = MRQuarterCarVectorEnv(num_envs=n, **kw)
    venv.reset(seed=seed)
    picked = [0, 1, 63, 64, 127, 128, 129, 200, 255, 256, 299]
    scalars = {i: MRQuarterCarEnv(**kw) for i in picked}
    for i, env in scalars.items():
        env.reset(seed=seed + i)
    rng = np.random.default_rng(1)
    mask = rng.random(n) < 0.3
    for k in range(60):
        a = rng.uniform(0.0, 4000.0, (n, 1)) * (rng.random((n, 1)) < 0.6)
        if k % 7 == 0:
            a[: n // 2] = 0.0  # whole blocks on the passive map
        obs, rew, _, _, info = venv.step(a)
        for i, env in scalars.items():
            o, r, _, _, sinfo = env.step(a[i])
            assert np.array_equal(obs[i], o) and rew[i] == r, (k, i)
            for key in INFO_KEYS:
                assert info[key][i] == sinfo[key], (k, i, key)
        if k == 20:
            obs, _ = venv.reset(options={"reset_mask": mask})
            for i, env in scalars.items():
                if mask[i]:
                    o, _ = env.reset()
                    assert np.array_equal(obs[i], o)


def test_inactive_cars_hold_still():
    """model.step_batch leaves the cars that are not active untouched (state, yield force,
    outputs, step count), even at the end of their road."""
    cfg = EpisodeConfig(episode_seconds=0.05)
    sim = Simulator(200, QuarterCarParams(), RoadParams(), cfg)
    cars = np.arange(200)
    sim.reset_cars(cars, [np.random.default_rng(i) for i in cars])
    active = np.random.default_rng(0).random(200) < 0.5
    for _ in range(cfg.n_steps):
        sim.step(np.full(200, 500.0), active=np.ones(200, dtype=bool))
    sim.step_index[active] = 0  # the others sit at the end of their road
    before = sim.buf.copy(), sim.step_index.copy()
    sim.step(np.full(200, 500.0), active=active)
    assert np.array_equal(sim.buf[:, ~active], before[0][:, ~active])
    assert np.array_equal(sim.step_index[~active], before[1][~active])
    assert not np.array_equal(sim.buf[:, active], before[0][:, active])
    assert np.all(sim.step_index[active] == 1)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_continue_identically_and_independently(how):
    """The per-car arrays are views of one buffer; a pickled or deep-copied env gets views of
    its own copy (as before the buffer existed): it continues exactly like the original
    without touching it."""
    import copy
    import pickle

    clone = copy.deepcopy if how == "deepcopy" else lambda e: pickle.loads(pickle.dumps(e))
    for env, a in (
        (MRQuarterCarEnv(episode_seconds=0.5), np.array([700.0])),
        (MRQuarterCarVectorEnv(num_envs=3, episode_seconds=0.5), np.full((3, 1), 700.0)),
    ):
        env.reset(seed=4)
        env.step(a)
        twin = clone(env)
        assert twin._flags is twin.sim.flags and twin.sim.state.base is not env.sim.state.base
        for k in range(5):
            o1, r1, *_ = env.step(a * k)
            o2, r2, *_ = twin.step(a * k)
            assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
        assert np.array_equal(twin.sim.state, twin.sim.buf[:6].T)

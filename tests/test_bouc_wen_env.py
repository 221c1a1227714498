"""The env with the modified Bouc-Wen damper (``damper="bouc_wen"``): configuration, scalar and
vector agreement, seeding, info, energy, convergence in the physics step, robustness, and its
off state against the Bingham car's passive damper."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import trapezoid  # np.trapezoid is numpy >= 2 only

import mr_suspension_env  # noqa: F401  (registers the env)
from benchmarks import bouc_wen_accuracy as accuracy
from mr_suspension_env import EnvConfig, QuarterCarParams, model, road
from mr_suspension_env._core import CAR
from mr_suspension_env.dampers import COUPLING_STEP, BoucWen
from mr_suspension_env.env import INFO_KEYS, MRQuarterCarEnv, MRQuarterCarVectorEnv

P = QuarterCarParams()
FY_MAX = P.max_yield_force
BW = dict(damper="bouc_wen")
SHORT = dict(BW, episode_seconds=0.5)
KEYS = ("body_acc", "tire_load", "susp_defl")


def _bw_force(bw: BoucWen, buf, i=0):
    """The damper force at the instant from the car's state, written out independently of the
    core: ``c1 (c0 x' + alpha z + k0 (x - y)) / (c0 + c1) + k1 (x - x0)``."""
    x, xd = buf[4, i] - buf[3, i], buf[1, i] - buf[0, i]
    y, z, u = buf[CAR.bw_y, i], buf[CAR.bw_z, i], buf[CAR.bw_u, i]
    c0, c1, al = bw.c0(u), bw.c1(u), bw.alpha(u)
    return c1 * (c0 * xd + al * z + bw.k0 * (x - y)) / (c0 + c1) + bw.k1 * (x - bw.x0)


# -- configuration ----------------------------------------------------------------------------
def test_car_scaling_matches_the_bingham_car():
    bw = BoucWen.for_car(P)
    assert bw.yield_force(bw.max_voltage) == pytest.approx(FY_MAX, rel=1e-10)
    assert bw.yield_force(0.0) == 0.0
    assert bw.post_yield_damping(0.0) == pytest.approx(P.c2, rel=1e-12)
    assert bw.k0 == bw.k1 == bw.x0 == 0.0
    base = BoucWen()
    # one factor on the controllable part; the paper's roll-off velocity alpha z_max / c1
    s = bw.alpha_b / base.alpha_b
    assert bw.c1a / base.c1a == pytest.approx(s) and bw.c1b / base.c1b == pytest.approx(s)
    assert bw.c0b / bw.c0a == pytest.approx(base.c0b / base.c0a)
    assert bw.substeps(0.001) == base.substeps(0.001)
    f = np.linspace(0.0, FY_MAX, 7)
    np.testing.assert_allclose(bw.yield_force(bw.voltage_for_yield_force(f)), f, atol=1e-6)


def test_config_defaults_and_refusals():
    assert EnvConfig().damper == "bingham" and EnvConfig().bouc_wen is None
    assert EnvConfig().bouc_wen_damper is None
    assert EnvConfig(damper="bouc_wen").bouc_wen_damper == BoucWen.for_car(P)
    custom = BoucWen().scaled(2.0)
    assert EnvConfig(damper="bouc_wen", bouc_wen=custom).bouc_wen_damper is custom
    # rebuilt with other params, a config gets the damper of those
    heavy = QuarterCarParams(yield_stress=2 * P.yield_stress)
    rebuilt = EnvConfig.from_kwargs(EnvConfig(damper="bouc_wen"), {"params": heavy})
    assert rebuilt.bouc_wen_damper.yield_force(2.25) == pytest.approx(heavy.max_yield_force)
    with pytest.raises(ValueError, match="damper"):
        EnvConfig(damper="spencer")
    with pytest.raises(ValueError, match="bouc_wen is used only"):
        EnvConfig(bouc_wen=BoucWen())
    with pytest.raises(TypeError, match="bouc_wen must be a BoucWen"):
        EnvConfig(damper="bouc_wen", bouc_wen={"c0a": 1.0})
    with pytest.raises(ValueError, match="mr_time_constant"):
        EnvConfig(damper="bouc_wen", params=QuarterCarParams(mr_time_constant=0.01))
    with pytest.raises(TypeError, match="unknown env argument"):
        gym.make("MRQuarterCar-v0", dampr="bouc_wen")


# -- env contract -----------------------------------------------------------------------------
def test_vector_car_i_is_the_scalar_env_with_seed_s_plus_i():
    n, seed = 3, 40
    rng = np.random.default_rng(0)
    actions = rng.uniform(-500.0, 1.2 * FY_MAX, (60, n))
    venv = gym.make_vec("MRQuarterCar-v0", num_envs=n, **SHORT)
    vobs, _ = venv.reset(seed=seed)
    vtrace = [vobs]
    vinfo = []
    for a in actions:
        o, r, _, _, info = venv.step(a[:, None])
        vtrace.append(o)
        vinfo.append(np.array([info[k] for k in INFO_KEYS]))
    for i in range(n):
        env = gym.make("MRQuarterCar-v0", **SHORT)
        o, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(o, vtrace[0][i])
        for t, a in enumerate(actions):
            o, r, _, _, info = env.step([a[i]])
            np.testing.assert_array_equal(o, vtrace[t + 1][i])
            np.testing.assert_array_equal([info[k] for k in INFO_KEYS], vinfo[t][:, i])


def test_seeding_reproduces_and_separates():
    def trace(seed):
        env = MRQuarterCarEnv(**SHORT)
        out = [env.reset(seed=seed)[0]]
        out += [env.step([3000.0])[0] for _ in range(40)]
        return np.array(out)

    np.testing.assert_array_equal(trace(7), trace(7))
    assert not np.allclose(trace(7), trace(8))


def test_info_is_the_damper_at_the_sample_instant():
    env = MRQuarterCarEnv(**SHORT)
    env.reset(seed=3)
    sim = env.sim
    bw = sim.config.bouc_wen_damper
    assert sim.buf[CAR.bw_y, 0] == sim.buf[4, 0] - sim.buf[3, 0]  # unstrained start
    assert sim.buf[CAR.bw_z, 0] == 0.0 and sim.buf[CAR.bw_u, 0] == 0.0
    for cmd in (-50.0, 2500.0, 2500.0, 1e9, 0.0, 8000.0):
        obs, _, _, _, info = env.step([cmd])
        assert set(info) == {*INFO_KEYS, "reward_components"}
        assert info["commanded_yield_force"] == min(max(cmd, 0.0), FY_MAX)
        assert info["yield_force"] == pytest.approx(bw.yield_force(sim.buf[CAR.bw_u, 0]))
        susp_vel = sim.buf[1, 0] - sim.buf[0, 0]
        force = _bw_force(bw, sim.buf)
        assert info["mr_force"] == pytest.approx(force - P.c2 * susp_vel, rel=1e-9, abs=1e-9)
        assert obs[8] == np.float32(info["mr_force"])
        # the body's equation with the whole damper force and no separate c2
        x1, x2 = sim.buf[3, 0], sim.buf[4, 0]
        acc = (-P.k2 * (x2 - x1) - force) / P.m2
        assert info["body_acc"] == pytest.approx(acc, rel=1e-9)
    # the filter u' = -eta (u - v) towards the voltage of the held command (8 kN)
    assert sim.buf[CAR.bw_u, 0] < bw.voltage_for_yield_force(8000.0)


# -- energy -----------------------------------------------------------------------------------
@pytest.mark.parametrize("command", [1000.0, 5000.0, FY_MAX])
def test_damper_dissipates_over_a_cycle(command):
    """On a 2 Hz sine road, after the transient, the controllable force (damper force beyond
    ``c2 x'``) does non-negative work over whole cycles, and so does the whole damper."""
    dt = 0.00025
    env = MRQuarterCarEnv(damper="bouc_wen", physics_dt=dt, control_dt=dt, episode_seconds=3.0)
    n = round(3.0 / dt) + 1
    profile = road.sine(dt, n, amplitude=0.02, frequency=2.0)
    env.reset(seed=0, options={"road_profile": profile, "road_spacing": 20.0 * dt})
    f, d, v = [], [], []
    for _ in range(n - 1):
        _, _, _, _, info = env.step([command])
        f.append(info["mr_force"])
        d.append(info["susp_defl"])
        v.append(info["susp_vel"])
    cycle = round(0.5 / dt)
    f, d, v = (np.array(a[-4 * cycle - 1 :]) for a in (f, d, v))
    work_mr = trapezoid(f, d)
    work_all = trapezoid(f + P.c2 * v, d)
    assert work_mr > 0.0
    assert work_all > work_mr


def test_zero_command_is_exactly_the_passive_dashpot():
    env = MRQuarterCarEnv(**SHORT)
    env.reset(seed=5)
    for _ in range(50):
        _, _, _, _, info = env.step([0.0])
        assert abs(info["mr_force"]) < 1e-9 * P.max_yield_force
        assert info["yield_force"] == 0.0


def test_mechanical_energy_on_a_flat_road_does_not_rise():
    """After a bump, on a flat road at a constant command, the mechanical energy plus the
    hysteretic element's store ``alpha z^2 / (2 A)`` only decreases (the damper is passive at
    a constant voltage, ``gamma >= beta``); with a switching command the mechanical energy may
    rise by at most the store's return."""
    speed, dt = 10.0, 0.001
    n = 3001
    profile = road.bump(dt, n, speed, height=0.05, length=0.5, start=0.5 * speed)
    for commands in (np.full(n, 4000.0), np.random.default_rng(1).uniform(0, FY_MAX, n)):
        env = MRQuarterCarEnv(damper="bouc_wen", speed=speed, episode_seconds=3.0)
        env.reset(seed=0, options={"road_profile": profile, "road_spacing": speed * dt})
        sim, bw = env.sim, env.sim.config.bouc_wen_damper
        e_mech, e_store = [], []
        for t in range(600):
            env.step([commands[t]])
            e_mech.append(float(model.energy(P, sim.state[0], 0.0)))
            alpha = bw.alpha(sim.buf[CAR.bw_u, 0])
            e_store.append(alpha * sim.buf[CAR.bw_z, 0] ** 2 / (2.0 * bw.A))
        e_mech, e_store = np.array(e_mech[250:]), np.array(e_store[250:])  # bump over at 1.1 s
        assert e_mech[0] > 1.0 and e_mech[-1] < e_mech[0]
        store_max = bw.alpha(bw.max_voltage) * bw.z_max**2 / (2.0 * bw.A)
        if np.ptp(commands) == 0.0:
            assert np.all(np.diff(e_mech + e_store) <= 1e-9 * e_mech[0])
        else:
            assert np.all(np.diff(e_mech) <= store_max)


# -- accuracy and robustness ------------------------------------------------------------------
def test_coupling_substeps_resolve_the_pre_yield_oscillation():
    """``2^l`` coupling substeps per physics step, the fewest with ``omega tau <= 0.5`` for the
    pre-yield damper (spring ``alpha A``) on the reduced mass of wheel and body."""
    bw = BoucWen.for_car(P)
    omega = np.sqrt(bw.alpha(bw.max_voltage) * bw.A * (1.0 / P.m1 + 1.0 / P.m2))
    assert 6.0e3 < omega < 6.5e3  # rad/s: about 1 kHz
    for dt in (2e-3, 1e-3, 5e-4, 2.5e-4, 1e-4):
        n = bw.coupling_substeps(dt)
        assert omega * dt / n <= COUPLING_STEP < 2.0 * omega * dt / n
    assert bw.coupling_substeps(1e-3) == 16
    assert bw.coupling_substeps(2e-5) == 1  # the reference step of the accuracy test
    assert bw.coupling_substeps(1e-3, voltage=0.0) == 1  # the off damper is a dashpot
    assert bw.coupling_substeps(1e-3, voltage=0.5) == 8
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        bw.coupling_substeps(0.0)
    with pytest.raises(ValueError, match="voltage must be finite and within"):
        bw.coupling_substeps(1e-3, voltage=3.0)


def test_default_step_matches_a_fine_reference_sample_by_sample():
    """The default settings (1 ms physics step) against the same env at a 0.02 ms step (whose
    own error, against 0.04 ms, is below 0.1 % in every signal: ``benchmarks.bouc_wen_accuracy``),
    every 5 ms sample, on two class C roads at 20 m/s (1 ms samples, linear in between: the
    same road at every step) with the same start and open-loop commands: a new uniformly random
    yield force every period (a yield transition in most periods) and a constant 3 kN. Limits:
    about twice the errors measured (norm ``||x - x_ref|| / ||x_ref||``, and the largest
    sample error over the RMS), in the order body acc, tire load, travel."""
    # measured on this test's records and functions: random 0.49 / 0.0014 / 0.097 %
    # (largest 2.8 / 0.005 / 0.24 %), 3 kN 1.2 / 0.009 / 0.12 % (4.2 / 0.03 / 0.34 %); the
    # code before the coupling substep (one per 1 ms) gave 29 / 0.08 / 8.4 % with random.
    limits = {
        "random": ([0.01, 3e-5, 0.002], [0.06, 1e-4, 0.005]),
        "3 kN": ([0.025, 2e-4, 0.0025], [0.08, 7e-4, 0.007]),
    }
    steps = 100  # 0.5 s
    for kind, (norm_max, peak_max) in limits.items():
        got, ref = [], []
        for seed in (0, 1):
            prof = accuracy.profile(steps * accuracy.CONTROL_DT, seed)
            cmd = accuracy.commands(kind, steps, seed)
            got.append(accuracy.run(1e-3, cmd, prof, seed))
            ref.append(accuracy.run(2e-5, cmd, prof, seed))
        norm, peak = accuracy.errors(np.concatenate(got), np.concatenate(ref))
        assert np.all(norm < norm_max), (kind, norm)
        assert np.all(peak < peak_max), (kind, peak)


def test_no_nan_under_extreme_commands():
    venv = MRQuarterCarVectorEnv(4, damper="bouc_wen", road_class="H", speed=60.0)
    venv.reset(seed=11)
    bw = venv.sim.config.bouc_wen_damper
    rng = np.random.default_rng(0)
    for _ in range(300):
        a = rng.choice([0.0, FY_MAX, 1e12, -1e12, 1e-300], size=(4, 1))
        obs, reward, _, _, info = venv.step(a)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        assert np.all(np.isfinite([info[k] for k in INFO_KEYS]))
    assert np.all(np.abs(venv.sim.buf[CAR.bw_z]) <= bw.z_max)


def test_zero_command_is_close_to_the_bingham_passive_car():
    """At zero command the damper is a dashpot ``c2`` (exactly, in the model); the only
    difference from the Bingham passive car is the coupling's force held over each substep.
    Same seeds, same roads (validation seeds): sample by sample, body acceleration, tire load
    and travel within 0.30 %, 0.20 % and 0.061 % of their RMS (docs/bouc_wen.md)."""
    n = 4
    runs = {}
    for damper in ("bingham", "bouc_wen"):
        venv = MRQuarterCarVectorEnv(n, damper=damper, episode_seconds=1.0)
        venv.reset(seed=2000)
        runs[damper] = np.array(
            [[venv.step(np.zeros((n, 1)))[4][k] for k in KEYS] for _ in range(200)]
        )
    a, b = runs["bouc_wen"], runs["bingham"]
    rms = np.sqrt(np.mean(b**2, axis=(0, 2)))
    # measured 0.295 %, 0.1999 % and 0.0607 %: each held to 1.2 times its published figure
    # (an off-state damping 0.1 % above c2 gives 0.46 %, 0.14 % and 0.18 %)
    published = np.array([0.30, 0.20, 0.061]) / 100.0
    worst = np.max(np.abs(a - b), axis=(0, 2)) / rms
    assert np.all(worst < 1.2 * published), dict(zip(KEYS, 100 * worst, strict=True))

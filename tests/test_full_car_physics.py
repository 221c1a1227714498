"""The four-corner car against answers derived without its core: the quarter car it must
reduce to (a symmetric car on one road; a car of dynamic index 1), the passive car's
frequency responses and stationary covariance (Lyapunov), energy, and a much finer solution
sample by sample."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg

import mr_suspension_env  # noqa: F401 - registers the envs
from mr_suspension_env import QuarterCarParams, RoadParams
from mr_suspension_env.full_car import FullCarConfig, FullCarParams, core
from mr_suspension_env.full_car.analysis import OUTPUTS, frequency_response, passive_rms
from mr_suspension_env.full_car.model import NQ, matrices, mode_system, state_space
from mr_suspension_env.full_car.simulator import FullCarSimulator
from mr_suspension_env.road import iso8608_road

O = core.OUT
H = 1e-3


def _commands(n, seed=1, high=3000.0):
    """A command that switches every period (float32, as the env's action space)."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(0, high, (n, 4)) * (rng.random((n, 4)) < 0.7)
    return c.astype(np.float32).astype(float)


def _run_full(cfg, profile, spacing, commands):
    sim = FullCarSimulator(cfg, 1)
    sim.seed([0], [0])
    sim.set_profile(np.arange(1), sim.front_samples(profile, spacing, 0))
    sim.reset(np.arange(1))
    outs = []
    for c in commands:
        sim.step(c[None])
        outs.append(sim.out[:, 0].copy())
    return np.array(outs)


def _run_quarter(params, profile, spacing, commands, seconds):
    env = gym.make("MRQuarterCar-v0", params=params, episode_seconds=seconds).unwrapped
    env.reset(seed=0, options={"road_profile": profile, "road_spacing": spacing})
    rows = []
    for c in commands:
        _, _, _, _, info = env.step(np.array([c], dtype=np.float32))
        rows.append([info["body_acc"], info["tire_defl"], info["susp_defl"], info["mr_force"]])
    return np.array(rows)


def _rel(a, b):
    return np.abs(a - b).max() / np.sqrt(np.mean(b**2))


def test_a_symmetric_car_on_one_road_is_four_quarter_cars():
    """a = b, four equal corners, one road under all four wheels without delay, equal
    commands: pitch and roll stay zero and every corner is MRQuarterCar-v0 with m2 = M / 4,
    sample by sample, with the same stick/slip events."""
    seconds = 2.0
    p = FullCarParams.symmetric()
    assert p.body_mass / 4 == QuarterCarParams().m2
    cfg = FullCarConfig(
        params=p, track_coherence=1.0, wheelbase_delay=False, episode_seconds=seconds
    )
    n = cfg.n_steps
    track = iso8608_road(RoadParams(), H, n * cfg.n_sub + 200, np.random.default_rng(3))
    spacing = 20.0 * H
    # without the delay both axles start on the profile's sample 0
    cmd = _commands(n)[:, :1].repeat(4, axis=1)
    full = _run_full(cfg, np.column_stack([track, track]), spacing, cmd)
    q = _run_quarter(QuarterCarParams(), track, spacing, cmd[:, 0], seconds)
    assert (
        np.abs(full[:, O.road : O.road + 4] - track[cfg.n_sub :: cfg.n_sub][:n, None]).max() < 1e-15
    )
    events = np.count_nonzero(np.diff(np.sign(q[:, 3])) != 0)
    assert events > 50  # the damper really switches
    for c in range(4):
        assert _rel(full[:, O.body_acc], q[:, 0]) < 1e-9
        assert _rel(full[:, O.tire_defl + c], q[:, 1]) < 1e-9
        assert _rel(full[:, O.susp_defl + c], q[:, 2]) < 1e-9
        assert _rel(full[:, O.mr_force + c], q[:, 3]) < 1e-9
    heave = np.sqrt(np.mean(full[:, O.body_acc] ** 2))
    assert np.abs(full[:, O.body_acc + 1 : O.body_acc + 3]).max() < 1e-9 * heave


def test_dynamic_index_one_uncouples_front_and_rear():
    """Iy = m a b, identical tracks: the front corners are quarter cars with sprung mass
    m b / (2 L), the rear ones m a / (2 L), each on its own road (the rear's a wheelbase
    later), to 1e-9."""
    seconds = 2.0
    a, b = 1.40, 1.16
    base = FullCarParams(a=a, b=b, track_rear=1.310)
    p = dataclasses.replace(base, pitch_inertia=base.body_mass * a * b)
    assert p.dynamic_index == pytest.approx(1.0, rel=1e-15)
    L = p.wheelbase
    speed = L / (128 * H)  # a delay of 128 physics steps: a road the quarter car can replay
    cfg = FullCarConfig(params=p, track_coherence=1.0, speed=speed, episode_seconds=seconds)
    n = cfg.n_steps
    spacing = speed * H
    track = iso8608_road(RoadParams(speed=speed), H, n * cfg.n_sub + 400, np.random.default_rng(4))
    cmd = _commands(n, seed=2)
    cmd[:, 1], cmd[:, 3] = cmd[:, 0], cmd[:, 2]  # left = right
    full = _run_full(cfg, np.column_stack([track, track]), spacing, cmd)
    for corner, mass, road in (
        (0, p.body_mass * b / (2 * L), track[128:]),
        (2, p.body_mass * a / (2 * L), track),
    ):
        qc = dataclasses.replace(QuarterCarParams(), m2=mass)
        q = _run_quarter(qc, road, spacing, cmd[:, corner], seconds)
        acc = full[:, O.corner_acc + corner]
        assert _rel(acc, q[:, 0]) < 1e-9
        for c in (corner, corner + 1):
            assert _rel(full[:, O.tire_defl + c], q[:, 1]) < 1e-9
            assert _rel(full[:, O.susp_defl + c], q[:, 2]) < 1e-9
            assert _rel(full[:, O.mr_force + c], q[:, 3]) < 1e-9


def test_symmetric_car_has_the_quarter_cars_eigenvalues():
    """The heave modes of a symmetric car are the quarter car's (m2 = M / 4)."""
    p = FullCarParams.symmetric()
    full = np.linalg.eigvals(state_space(p)[0])
    quarter = QuarterCarParams().passive_eigenvalues
    for lam in quarter:
        assert np.min(np.abs(full - lam)) < 1e-9 * abs(lam)


@pytest.mark.parametrize("coherence", [0.0, 0.6, 1.0])
def test_passive_rms_matches_the_lyapunov_solution_without_delay(coherence):
    """Frequency integration (the reward's references) against the Lyapunov equation of the
    car driven by three OU components (common, left, right), an independent method."""
    p = FullCarParams(anti_roll_front=20_000.0)
    road = RoadParams()
    got = passive_rms(p, road, coherence, delay=False)
    A, _, B_r = state_space(p)
    from mr_suspension_env.full_car.analysis import output_matrices

    C, D = output_matrices(p)
    a, b = np.sqrt(coherence), np.sqrt(1.0 - coherence)
    mix = np.array([[a, b, 0.0], [a, 0.0, b], [a, b, 0.0], [a, 0.0, b]])  # r = mix @ ou
    n = A.shape[0]
    Aa = np.zeros((n + 3, n + 3))
    Aa[:n, :n], Aa[:n, n:] = A, B_r @ mix
    Aa[n:, n:] = -road.decay_rate * np.eye(3)
    G = np.zeros((n + 3, 3))
    G[n:] = road.diffusion * np.eye(3)
    P = scipy.linalg.solve_continuous_lyapunov(Aa, -G @ G.T)
    Ca = np.hstack([C, D @ mix])
    want = np.sqrt(np.maximum(np.diag(Ca @ P @ Ca.T), 0.0))
    for k, name in enumerate(OUTPUTS):
        assert got[name] == pytest.approx(want[k], rel=1e-6, abs=1e-12 * want.max())


@pytest.mark.parametrize("freq", [1.3, 5.0, 12.0])
def test_passive_frequency_response_with_delay(freq):
    """A sine on the left track, driven passively: after the transient every sample of
    heave, pitch, roll and each tire load is the steady state of H(i w), the front wheel
    meeting the sine a wheelbase before the rear (phase k L)."""
    p = FullCarParams()
    speed, amp = 20.0, 0.005
    seconds = 6.0
    cfg = FullCarConfig(params=p, speed=speed, episode_seconds=seconds, track_coherence=0.0)
    k = 2 * np.pi * freq / speed
    spacing = 0.01
    s = spacing * np.arange(int((p.wheelbase + speed * seconds) / spacing) + 10)
    profile = np.column_stack([amp * np.sin(k * s), np.zeros_like(s)])
    out = _run_full(cfg, profile, spacing, np.zeros((cfg.n_steps, 4)))
    t = cfg.control_dt * np.arange(1, cfg.n_steps + 1)
    Hw = frequency_response(p, np.array([2 * np.pi * freq]))[0]
    phasor = amp * (Hw[:, 0] * np.exp(1j * k * p.wheelbase) + Hw[:, 2])
    steady = np.imag(phasor[:, None] * np.exp(2j * np.pi * freq * t))  # (outputs, time)
    late = t > 4.0  # body modes decay as exp(-t / 0.5 s): e^-8 by then
    k1 = np.array([p.corner(i).k1 for i in range(4)])
    sim_out = np.vstack(
        [out[:, O.body_acc : O.body_acc + 3].T, (k1 * out[:, O.tire_defl : O.tire_defl + 4]).T]
    )
    for j in range(7):
        scale = np.abs(phasor[j])
        assert np.abs(sim_out[j, late] - steady[j, late]).max() < 2e-3 * scale, OUTPUTS[j]


def test_the_damper_only_dissipates_and_energy_never_grows_on_a_flat_road():
    """F d' >= 0 at every sample (the MR force opposes the relative velocity, paper eq. 2);
    after a bump the car's energy (kinetic + spring, the road flat) never grows."""
    p = FullCarParams(anti_roll_rear=15_000.0)
    cfg = FullCarConfig(params=p, episode_seconds=3.0)
    spacing = 0.01
    s = spacing * np.arange(int((p.wheelbase + 20 * 3.0) / spacing) + 10)
    bump = np.where((s > 3.0) & (s < 3.5), 0.04 * np.sin(np.pi * (s - 3.0) / 0.5), 0.0)
    profile = np.column_stack([bump, 0.5 * bump])
    sim = FullCarSimulator(cfg, 1)
    sim.seed([0], [0])
    sim.set_profile(np.arange(1), sim.front_samples(profile, spacing, 0))
    sim.reset(np.arange(1))
    M, _, K, _, _ = matrices(p)
    cmd = _commands(cfg.n_steps, seed=5)
    energy, power = [], []
    for c in cmd:
        sim.step(c[None])
        x = sim.x[0]
        energy.append(0.5 * x[:NQ] @ M @ x[:NQ] + 0.5 * x[NQ:] @ K @ x[NQ:])
        power.append(
            sim.out[O.mr_force : O.mr_force + 4, 0] * sim.out[O.susp_vel : O.susp_vel + 4, 0]
        )
    assert np.min(power) >= 0.0
    energy = np.array(energy)
    after = int(round((p.wheelbase + 3.6) / 20 / cfg.control_dt))  # both axles past the bump
    assert energy[after] > 0
    assert np.all(np.diff(energy[after:]) <= 1e-12 * energy[after])


def test_stuck_corners_keep_zero_relative_velocity_and_holding_forces_within_yield():
    """In a stuck mode the constraint holds exactly and the holding force is within the
    corner's yield force; mode matrices: a stuck corner's input has no effect."""
    p = FullCarParams()
    for mode in (1, 6, 15):
        A, B_F, B_r, Lx, LF, Lr, P = mode_system(p, mode)
        _, _, _, _, U = matrices(p)
        for i in range(4):
            if mode >> i & 1:
                # d_i'' = 0 for any state and input in this mode
                assert np.abs(U[:, i] @ A[:NQ]).max() < 1e-9 * np.abs(A[:NQ]).max()
                assert np.abs(B_F[:NQ, i]).max() < 1e-12
                # projection removes the corner's relative velocity
                assert np.abs(U[:, i] @ P).max() < 1e-12
    cfg = FullCarConfig(episode_seconds=2.0)
    sim = FullCarSimulator(cfg, 1)
    sim.seed([0], [11])
    sim.reset(np.arange(1))
    stuck = 0
    for c in np.full((cfg.n_steps, 4), 4000.0):
        sim.step(c[None])
        v = sim.out[O.susp_vel : O.susp_vel + 4, 0]
        f = sim.out[O.mr_force : O.mr_force + 4, 0]
        at_rest = v == 0.0
        stuck += at_rest.sum()
        assert np.all(np.abs(f[at_rest]) <= 4000.0)
        assert np.all(np.abs(np.abs(f[~at_rest]) - 4000.0) < 1e-9)
    assert stuck > 100


def test_every_sample_within_two_percent_of_a_10_us_solution():
    """Default 1 ms substep against 10 us, the same piecewise-linear road (breakpoints
    under the front axle's samples; the rear wheels meet them mid-substep at 20 m/s), a
    command switching every period: largest per-sample error over the record's RMS, every
    output and corner."""
    seconds = 1.0
    coarse = FullCarConfig(episode_seconds=seconds)
    fine = FullCarConfig(episode_seconds=seconds, physics_dt=1e-5)
    delay = coarse.params.wheelbase / (20.0 * H)
    assert 0.4 < delay % 1.0 < 0.6  # the rear's breakpoints fall inside the substeps
    rng = np.random.default_rng(9)
    n_bp = int((seconds + 0.3) / H) + 200
    bp = np.column_stack(
        [iso8608_road(RoadParams(), H, n_bp, rng), iso8608_road(RoadParams(), H, n_bp, rng)]
    )
    # breakpoints 2 cm apart at s = 0.01 + 0.02 j (under the front axle's samples, 2.55 m =
    # 127.5 samples ahead of the rear axle), on a 1 cm profile
    profile = np.empty((2 * n_bp, 2))
    profile[1::2] = bp
    profile[2::2] = 0.5 * (bp[:-1] + bp[1:])
    profile[0] = 1.5 * bp[0] - 0.5 * bp[1]
    cmd = _commands(coarse.n_steps, seed=3, high=4000.0)
    a = _run_full(coarse, profile, 0.01, cmd)
    b = _run_full(fine, profile, 0.01, cmd)
    for name in ("body_acc", "corner_acc", "wheel_acc", "susp_defl", "tire_defl", "mr_force"):
        for j in range(O.sizes[name]):
            r = getattr(O, name) + j
            assert _rel(a[:, r], b[:, r]) < 0.02, (name, j)

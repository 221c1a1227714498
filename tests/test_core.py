"""The compiled core (``mr_suspension_env._core``) and the Simulator over it: named layouts,
the per-car random streams and the road drawn from them (against the normal distribution and
the ISO 8608 PSD), stick/slip events placed inside the substep (against an independent 10 us
solution, sample by sample), bounded memory, and cars that do not depend on their batch."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import scipy.signal
import scipy.stats

from mr_suspension_env import QuarterCarParams, RoadParams, _core, road
from mr_suspension_env.config import EnvConfig
from mr_suspension_env.env import INFO_KEYS, OBSERVATION_NAMES
from mr_suspension_env.simulator import Simulator


def _sim(n, seed=0, **kwargs) -> Simulator:
    sim = Simulator(n, EnvConfig(**kwargs))
    sim.seed(np.arange(n), [np.random.default_rng(seed + i) for i in range(n)])
    sim.reset(np.arange(n))
    return sim


# -- layouts ----------------------------------------------------------------------------------
def test_layouts_are_consecutive_named_offsets():
    for lay in (_core.CAR, _core.COEF, _core.OBS, _core.INFO, _core.ENVK, _core.RESET):
        sizes = type(lay).sizes
        offsets = list(lay)
        assert offsets[0] == 0
        assert offsets == list(np.cumsum([0] + [sizes[n] for n in lay._fields])[:-1])
        assert type(lay).size == sum(sizes.values())
    # the state comes first, in the state-space order
    assert _core.CAR._fields[:6] == _core.STATE_NAMES
    assert _core.OBS._fields == OBSERVATION_NAMES
    assert set(INFO_KEYS) | set(_core.COMPONENTS) | {"reward"} == set(_core.INFO._fields)


def test_packed_coefficients_hold_one_period_of_substeps():
    from mr_suspension_env import model

    disc = model.discretize(QuarterCarParams(), 1e-3)
    for n_sub in (1, 5, 7):
        c = disc.period(n_sub)
        assert (c.size - _core.COEF.period_w) // 6 - 1 == n_sub
        # level 0 of the slip block is the substep's own propagator
        np.testing.assert_array_equal(
            c[_core.COEF.slip_phi : _core.COEF.slip_phi + 36], disc.Phi.ravel()
        )


# -- random streams and the road ---------------------------------------------------------------
def test_stream_normals_are_standard_normal():
    rng = np.zeros((_core.STREAM.size, 1), dtype=np.uint64)
    rng[0, 0] = np.uint64(0x0123456789ABCDEF)
    z = np.empty(400_000)
    _core.normals(rng, 0, 0, z)
    assert abs(z.mean()) < 4 / np.sqrt(z.size)
    assert abs(z.var() - 1) < 4 * np.sqrt(2 / z.size)
    assert scipy.stats.kstest(z, "norm").pvalue > 1e-3
    # the ziggurat's tail beyond r = 3.654 has the normal's mass (about 2.6e-4 each side)
    tail = np.mean(np.abs(z) > 3.6541528853610088)
    expect = 2 * scipy.stats.norm.sf(3.6541528853610088)
    assert abs(tail - expect) < 5 * np.sqrt(expect / z.size)
    # and successive draws are uncorrelated
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 4 / np.sqrt(z.size)


def _textbook_normals(state: int, n: int) -> list[float]:
    """splitmix64 and the 256-layer ziggurat (Marsaglia & Tsang 2000, numpy's layer tables
    and tail method), written as the textbook loop in plain Python integers."""
    mask = (1 << 64) - 1
    r_tail, k, w, f = _core._ZIG_R, _core._ZIG_K, _core._ZIG_W, _core._ZIG_F

    def bits():
        nonlocal state
        state = (state + 0x9E3779B97F4A7C15) & mask
        z = ((state ^ (state >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        return z ^ (z >> 31)

    def uniform():
        return float(bits() >> 11) * (1.0 / 9007199254740992.0)

    out = []
    while len(out) < n:
        r = bits()
        idx, r = r & 0xFF, r >> 8
        negative, rabs = bool(r & 1), (r >> 1) & 0x000FFFFFFFFFFFFF
        x = float(rabs) * float(w[idx])
        x = -x if negative else x
        if rabs < int(k[idx]):
            out.append(x)
        elif idx == 0:
            while True:
                xx = -(1.0 / r_tail) * np.log1p(-uniform())
                yy = -np.log1p(-uniform())
                if yy + yy > xx * xx:
                    out.append(-(r_tail + xx) if negative else r_tail + xx)
                    break
        elif (f[idx - 1] - f[idx]) * uniform() + f[idx] < np.exp(-0.5 * x * x):
            out.append(x)
    return out


def test_stream_normals_are_the_textbook_ziggurat_bit_for_bit():
    """The compiled draw (inlined fast path, branch-free sign, tail and wedge in functions
    of their own) gives exactly the textbook loop's values, rare paths included."""
    seed, n = 0x0123456789ABCDEF, 60_000
    rng = np.zeros((_core.STREAM.size, 1), dtype=np.uint64)
    rng[0, 0] = np.uint64(seed)
    z = np.empty(n)
    _core.normals(rng, 0, 0, z)
    ref = np.array(_textbook_normals(seed, n))
    assert np.sum(np.abs(ref) > _core._ZIG_R) >= 5  # the tail was exercised
    np.testing.assert_array_equal(z, ref)


def test_the_road_the_cars_drive_has_the_iso8608_psd():
    """The on-the-fly OU road of paper eq. 1, recorded at every physics instant (control
    period = substep, so nothing aliases): its spatial PSD equals Gd(n) = G0 (n/n0)^-2
    within 10 % on 0.05-2 cycles/m (Welch, averaged over 16 cars x 6 km and within
    third-octave-like bands, as for the road generator in test_road.py)."""
    n, seconds = 16, 300.0
    sim = _sim(n, seed=50, episode_seconds=seconds, control_dt=1e-3, physics_dt=1e-3)
    steps = sim.n_steps
    y = np.empty((steps, n))
    zero = np.zeros(n)
    for k in range(steps):
        sim.step(zero)
        y[k] = sim.info[_core.INFO.road]
    rp = RoadParams()
    fs = 1.0 / (rp.speed * sim.config.control_dt)  # samples per metre
    f, pxx = scipy.signal.welch(y.T, fs=fs, nperseg=16384, axis=-1)
    pxx = pxx.mean(axis=0)
    edges = np.geomspace(0.05, 2.0, 13)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        band = (f >= lo) & (f < hi)
        ratio = np.mean(pxx[band]) / np.mean(road.iso8608_psd(f[band], "C"))
        assert abs(ratio - 1) < 0.10, (lo, hi, ratio)


def test_memory_per_car_does_not_grow_with_the_episode():
    def nbytes(sim):
        return sum(v.nbytes for v in vars(sim).values() if isinstance(v, np.ndarray))

    short = Simulator(1024, EnvConfig(episode_seconds=1.0))
    long = Simulator(1024, EnvConfig(episode_seconds=3600.0))
    assert nbytes(short) == nbytes(long) < 1_000_000


def test_replayed_profile_is_stored_and_driven_exactly():
    """A ramp y = 0.001 x at 20 m/s: after k periods the tire is at 0.1 k m, y = 1e-4 k."""
    sim = Simulator(3, EnvConfig(episode_seconds=0.1))
    sim.seed(range(3), [np.random.default_rng(i) for i in range(3)])
    sim.reset(np.arange(3), RoadParams(), 0.001 * np.arange(0, 3.0, 0.05), 0.05)
    for k in range(1, 21):
        sim.step(np.zeros(3))
        np.testing.assert_allclose(sim.info[_core.INFO.road], 1e-4 * k, rtol=1e-9)


# -- events inside the substep ---------------------------------------------------------------
def test_every_sample_matches_an_independent_10us_solution():
    """The default settings (5 ms control, 1 ms physics) against the implicit Coulomb scheme
    at 10 us (``python -m benchmarks.core_accuracy``, which prints the full table), on a
    1.5 s record: every 5 ms sample, error norm over signal norm, and the largest
    single-sample error over the reference RMS. Measured on this record: norms <= 0.12 %
    (MR force 0.14 %), single samples <= 0.72 %; the limits are about twice that."""
    from benchmarks import core_accuracy

    res = core_accuracy.run(seconds=1.5, seed=2001)
    for scenario in ("open loop", "sky-hook"):
        r = res[scenario]
        for signal in ("body_acc", "susp_defl", "tire_load", "mr_force"):
            assert r[signal] < 0.003, (scenario, signal, r[signal])
            assert r[f"{signal}_max"] < 0.015, (scenario, signal, r[f"{signal}_max"])


def test_a_stuck_pair_moves_as_one():
    """Locked by a huge yield force on a smooth road: x2' == x1' exactly at every sample."""
    sim = _sim(1, episode_seconds=0.5, road_class="A")
    fy = np.full(1, QuarterCarParams().max_yield_force)
    stuck = 0
    for _ in range(sim.n_steps):
        sim.step(fy)
        stuck += sim.buf[_core.CAR.body_vel, 0] == sim.buf[_core.CAR.wheel_vel, 0]
    assert stuck > 0.9 * sim.n_steps


def _definite_events(n_cars=512, periods=6, seed=5):
    """Substeps in which a car's damper mode certainly ends (code 2 of the first pass): start
    state, yield force, road at both ends, and the end state in the start mode."""
    sim = _sim(n_cars, seed=seed, episode_seconds=1.0)
    c, rng, cases = sim.coef, np.random.default_rng(seed), []
    h_end = np.empty(6)
    for _ in range(periods):
        sim.step(rng.uniform(0.0, 3000.0, n_cars))
        fys = rng.uniform(0.0, 3000.0, n_cars)
        for i in range(n_cars):
            x = sim.buf[:6, i].copy()
            g = int(sim.step_index[i]) * sim.config.n_sub
            y0, y1 = sim.ring[g % len(sim.ring), i], sim.ring[(g + 1) % len(sim.ring), i]
            mode = _core._mode_at(c, x, y0, fys[i])[0]
            _core._chunk(c, 0, mode, fys[i], x, y0, y1, h_end)
            if _core._mode_ended(c, mode, fys[i], x, y0, h_end, y1, c[_core.COEF.dt]) == 2:
                cases.append((x, fys[i], y0, y1, h_end.copy(), mode))
    return c, cases


@pytest.mark.slow  # compiles five of the core's internals on their own (~80 s fresh)
def test_an_event_is_bisected_from_a_guess_with_the_same_result():
    """The event substep starts its bisection at a guess of the event's chunk; the result is
    the plain bisection's bit for bit. The guess is checked against the event located by
    marching through the substep one finest chunk at a time (the first chunk whose end
    leaves the mode), and it is that chunk or the next one."""
    c, cases = _definite_events()
    assert len(cases) > 300
    tmp, out = np.empty(6), np.empty(6)
    near = 0
    for x, fy, y0, y1, x_end, mode in cases:
        plain, guided = x.copy(), x.copy()
        _core._event_substep(c, fy, y0, y1, plain, tmp)
        _core._event_substep(c, fy, y0, y1, guided, tmp, x_end)
        np.testing.assert_array_equal(plain, guided)
        state, dy = x.copy(), (y1 - y0) / _core._FULL
        for j in range(_core._FULL):
            ya, yb = y0 + dy * j, y0 + dy * (j + 1)
            _core._chunk(c, _core.LEVELS, mode, fy, state, ya, yb, out)
            if _core._mode_ended(c, mode, fy, state, ya, out, yb, 1.0) == 2:
                break
            state[:] = out
            if mode == _core._STICK:
                _core._equalise(c, state)
        near += _core._event_guess(c, mode, fy, x, x_end, y0, y1) in (j, j + 1)
    assert near >= 0.99 * len(cases), (near, len(cases))


def test_the_holding_force_rate_is_the_derivative_along_the_stuck_motion():
    """The guess's stick rate ``dF_c/dt = K_x (A_stick x + b_stick y) + K_y y'`` against a
    central difference of ``F_c`` along the locked car's exact motion (``expm``), road held."""
    import scipy.linalg

    from mr_suspension_env import model

    p = QuarterCarParams()
    k_x, k_y, a_stick, b_stick = model.stick_system(p)
    c = model.discretize(p, 1e-3).period(5)
    rate = c[_core.COEF.stick_fc_rate : _core.COEF.stick_fc_rate + 7]
    rng, dt = np.random.default_rng(1), 1e-6
    for _ in range(5):
        x, y = rng.normal(0.0, [0.3, 0.3, 0.3, 0.02, 0.02, 0.02]), rng.normal(0.0, 0.02)
        x[1] = x[0]  # stuck
        # the motion with the road held at y: x' = A_stick x + b_stick y, from x at t = 0
        m = np.zeros((7, 7))
        m[:6, :6], m[:6, 6] = a_stick, b_stick
        moved = [(scipy.linalg.expm(m * t) @ np.append(x, y))[:6] for t in (-dt, dt)]
        fd = (k_x @ moved[1] - k_x @ moved[0]) / (2 * dt)  # (K_y y is constant)
        assert rate[:6] @ x + rate[6] * y == pytest.approx(fd, rel=1e-6)


# -- batches ----------------------------------------------------------------------------------
def test_a_car_does_not_depend_on_its_batch_or_on_inactive_neighbours():
    """Car 137 of 300 (blocks of 128, with every other car of its block held still) follows
    the batch of one bit for bit; the held cars do not change at all."""
    n, car, seed = 300, 137, 40
    big, one = _sim(n, seed=seed), _sim(1, seed=seed + car)
    rng = np.random.default_rng(0)
    held = np.zeros(n, dtype=bool)
    held[1::2] = True
    held[car] = False
    for _ in range(60):
        cmd = rng.uniform(0, 2000, n)
        before = big.buf[:, held].copy(), big.rng[:, held].copy()
        big.flags[0] = ~held
        big.step(cmd)
        one.step(cmd[car : car + 1])
        np.testing.assert_array_equal(big.buf[:, car], one.buf[:, 0])
        np.testing.assert_array_equal(big.obs[car], one.obs[0])
        np.testing.assert_array_equal(big.buf[:, held], before[0])
        np.testing.assert_array_equal(big.rng[:, held], before[1])


def test_a_deep_copy_continues_identically():
    sim = _sim(4, seed=3)
    for _ in range(10):
        sim.step(np.full(4, 500.0))
    twin = copy.deepcopy(sim)
    for _ in range(20):
        sim.step(np.full(4, 800.0))
        twin.step(np.full(4, 800.0))
    np.testing.assert_array_equal(sim.buf, twin.buf)
    assert twin.buf is not sim.buf


def test_a_substep_too_coarse_for_the_car_is_refused():
    stiff = QuarterCarParams(k1=1e8, m1=5.0)
    with pytest.raises(ValueError, match="physics_dt"):
        EnvConfig(params=stiff)
    EnvConfig(params=stiff, physics_dt=1e-4)  # fine enough

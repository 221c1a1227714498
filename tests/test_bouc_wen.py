"""The modified Bouc-Wen MR damper (Spencer, Dyke, Sain & Carlson, "Phenomenological model for
magnetorheological dampers", 1997): against an independent fine-step solution of the paper's
equations in the paper's own units, and against the paper's qualitative results.

The reference (:func:`_reference`) integrates the paper's equations with the identified values in
N, cm, s, V, written out here independently of the package, by ``scipy.integrate.solve_ivp``
(Radau, rtol 1e-10) restarted at every sample (the piston velocity jumps there). Comparing its
forces (N) with the SI model's checks the unit conversion and the integration at once.

Measured errors at 1 ms samples with the default 2 substeps, as the largest error of any sample
over the reference's peak force: 2.5 Hz 1.5 cm sine 0.002 % at 0 V, 0.16 % at 2.25 V; a random
path (0.3 m/s RMS) with a random voltage 0.08 %; the force averaged over each interval (what an
env holds over a physics substep) 0.03 %, 0.06 % and 0.17 %. The scheme is second order
(halving the substep divides the error by 4).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp, trapezoid  # np.trapezoid is numpy >= 2 only

from mr_suspension_env.dampers import BoucWen, _history, bouc_wen_step

# The paper's identified parameters, N-cm-s-V, typed from the paper, not from the package.
PAPER = {
    "c0a": 21.0,
    "c0b": 3.50,
    "k0": 46.9,
    "c1a": 283.0,
    "c1b": 2.95,
    "k1": 5.00,
    "x0": 14.3,
    "alpha_a": 140.0,
    "alpha_b": 695.0,
    "gamma": 363.0,
    "beta": 363.0,
    "A": 301.0,
    "n": 2.0,
    "eta": 190.0,
}
DT = 1e-3  # s, the env's default physics substep
VOLTAGES = (0.0, 0.75, 1.5, 2.25)


def _reference(x_m, dt, voltage, table=PAPER):
    """Force (N) at each sample and mean force over each interval, from solve_ivp in cm."""
    P = table
    x = np.asarray(x_m) * 100.0  # cm
    v = np.broadcast_to(np.asarray(voltage, dtype=float), x.shape)

    def coef(u):
        return P["c0a"] + P["c0b"] * u, P["c1a"] + P["c1b"] * u, P["alpha_a"] + P["alpha_b"] * u

    def y_dot(y, z, u, x_now, xd):
        c0, c1, alpha = coef(u)
        return (alpha * z + c0 * xd + P["k0"] * (x_now - y)) / (c0 + c1)

    def force(y, z, u, x_now, xd):
        return coef(u)[1] * y_dot(y, z, u, x_now, xd) + P["k1"] * (x_now - P["x0"])

    def rhs(t, s, xa, xd, vk):
        y, z, u, _ = s
        yd = y_dot(y, z, u, xa + xd * t, xd)
        wd = xd - yd
        n = P["n"]
        zd = (
            -P["gamma"] * abs(wd) * z * abs(z) ** (n - 1)
            - P["beta"] * wd * abs(z) ** n
            + P["A"] * wd
        )
        return [yd, zd, -P["eta"] * (u - vk), force(y, z, u, xa + xd * t, xd)]

    state = np.array([x[0], 0.0, 0.0, 0.0])
    f_sample, f_mean = [P["k1"] * (x[0] - P["x0"])], []
    for k in range(x.size - 1):
        xd = (x[k + 1] - x[k]) / dt
        state[3] = 0.0
        sol = solve_ivp(
            rhs, (0.0, dt), state, method="Radau", rtol=1e-10, atol=1e-12, args=(x[k], xd, v[k])
        )
        state = sol.y[:, -1].copy()
        f_sample.append(force(state[0], state[1], state[2], x[k + 1], xd))
        f_mean.append(state[3] / dt)
    return np.array(f_sample), np.array(f_mean)


def _sine(seconds=0.6, dt=DT, amplitude=0.015, freq=2.5):
    t = np.arange(0.0, seconds + dt / 2, dt)
    return t, amplitude * np.sin(2 * np.pi * freq * t)


def _mean_forces(damper, x, dt, voltage, n_sub=None):
    """Interval-mean forces of :func:`bouc_wen_step`, plus the largest |z| on the way."""
    p, n_sub = damper.as_array(), n_sub or damper.substeps(dt)
    v = np.broadcast_to(np.asarray(voltage, dtype=float), x.shape)
    y, z, u, out, zmax = x[0], 0.0, 0.0, [], 0.0
    for k in range(x.size - 1):
        y, z, u, _, fm = bouc_wen_step(y, z, u, x[k], x[k + 1], dt, v[k], p, n_sub)
        out.append(fm)
        zmax = max(zmax, abs(z))
    return np.array(out), zmax


@pytest.fixture(scope="module")
def sine_reference():
    _, x = _sine()
    return x, {v: _reference(x, DT, v) for v in (0.0, 2.25)}


# -- parameters -------------------------------------------------------------------------------
def test_defaults_are_the_papers_values_in_si():
    d = BoucWen()
    per_cm = {"c0a", "c0b", "k0", "c1a", "c1b", "k1", "alpha_a", "alpha_b"}
    for name, value in PAPER.items():
        if name in per_cm:
            expected = value * 100.0  # N/cm -> N/m
        elif name == "x0":
            expected = value / 100.0  # cm -> m
        elif name in ("gamma", "beta"):
            expected = value * 1e4  # cm^-2 -> m^-2
        else:
            expected = value
        assert getattr(d, name) == pytest.approx(expected, rel=1e-12), name
    assert d.max_voltage == 2.25
    # z is a length: its bound (A / (beta + gamma))^(1/2) is 0.6439 cm in the paper's units.
    assert d.z_max == pytest.approx(math.sqrt(301.0 / 726.0) / 100.0, rel=1e-12)


@pytest.mark.parametrize(
    ("name", "value", "match"),
    [
        ("c0a", 0.0, "c0a must be > 0"),
        ("c1a", -1.0, "c1a must be > 0"),
        ("k0", -1.0, "k0 must be >= 0"),
        ("alpha_b", -5.0, "alpha_b must be >= 0"),
        ("gamma", 0.0, "gamma must be > 0"),
        ("beta", -4e6, "beta must be > -gamma"),
        ("A", 0.0, "A must be > 0"),
        ("n", 1.0, "n must be == 2"),
        ("eta", -190.0, "eta must be > 0"),
        ("max_voltage", 0.0, "max_voltage must be > 0"),
        ("x0", math.nan, "x0 must be finite"),
        ("k1", math.inf, "k1 must be finite"),
        ("A", True, "A must be a real number"),
        ("c0b", "3.5", "c0b must be a real number"),
    ],
)
def test_invalid_parameters_are_named(name, value, match):
    with pytest.raises(ValueError, match=match):
        BoucWen(**{name: value})


def test_a_yield_force_falling_with_voltage_is_rejected():
    with pytest.raises(ValueError, match="yield force increase with voltage"):
        BoucWen(alpha_b=0.0, c0b=5e3)


def test_numpy_scalars_of_any_width_are_accepted():
    d = BoucWen(c0a=np.float32(2100.0), A=np.int64(301), eta=np.float16(190.0), k0=np.uint16(4690))
    assert type(d.c0a) is float and d.c0a == 2100.0 and d.A == 301.0 and d.eta == 190.0


@pytest.mark.parametrize("scale", [0.0, -2.0, math.nan, math.inf, "2"])
def test_invalid_scale_is_named(scale):
    with pytest.raises(ValueError, match="force_scale"):
        BoucWen().scaled(scale)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, "dt must be finite and > 0"),
        ({"dt": math.nan}, "dt must be finite and > 0"),
        ({"voltage": 2.5}, r"voltage must be finite and within \[0, 2.25\] V"),
        ({"voltage": -0.1}, "voltage must be"),
        ({"voltage": math.nan}, "voltage must be"),
        ({"displacement": [0.0, math.nan]}, "displacement must be finite"),
        ({"displacement": np.zeros((2, 2))}, "displacement must be a non-empty 1-D array"),
        ({"displacement": []}, "displacement must be a non-empty 1-D array"),
        ({"voltage": [1.0, 2.0]}, r"voltage must be a scalar or one value per sample \(5\)"),
    ],
)
def test_invalid_history_inputs_are_named(kwargs, match):
    args = {"displacement": np.zeros(5), "dt": DT, "voltage": 1.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        BoucWen().force_history(**args)


# -- against the fine-step reference ----------------------------------------------------------
@pytest.mark.parametrize(("voltage", "bound"), [(0.0, 1e-4), (2.25, 2e-3)])
def test_force_matches_reference_sample_by_sample(sine_reference, voltage, bound):
    x, refs = sine_reference
    f_ref, _ = refs[voltage]
    f = BoucWen().force_history(x, DT, voltage)
    peak = np.abs(f_ref).max()
    # Every sample, not an RMS: measured 1.9e-5 (0 V) and 1.6e-3 (2.25 V) of the peak force.
    assert np.abs(f - f_ref).max() <= bound * peak


def test_integration_is_second_order_and_converges_to_the_reference(sine_reference):
    x, refs = sine_reference
    f_ref, _ = refs[2.25]
    p, v = BoucWen().as_array(), np.full(x.size, 2.25)
    err = {n: np.abs(_history(x, DT, v, p, n) - f_ref).max() for n in (2, 4, 8, 32)}
    assert 3.5 < err[2] / err[4] < 4.5 and 3.5 < err[4] / err[8] < 4.5
    assert err[32] < 1e-5 * np.abs(f_ref).max()


def test_mean_force_over_each_interval_matches_reference(sine_reference):
    x, refs = sine_reference
    _, mean_ref = refs[2.25]
    mean, _ = _mean_forces(BoucWen(), x, DT, 2.25)
    # The env holds this mean over a physics substep; measured 5.6e-4 of the peak.
    assert np.abs(mean - mean_ref).max() <= 2e-3 * np.abs(mean_ref).max()


def test_random_path_and_voltage_match_reference():
    rng = np.random.default_rng(2000)
    n = 301
    # A band-limited random path (cumulated random velocities, 0.3 m/s RMS) and a voltage that
    # jumps every 20 ms: the filter, the held voltage and reversals at all velocities.
    vel = np.convolve(rng.normal(0.0, 0.3, n), np.ones(10) / np.sqrt(10), mode="same")
    x = np.concatenate([[0.0], np.cumsum(vel[:-1]) * DT])
    volts = np.repeat(rng.uniform(0.0, 2.25, n // 20 + 1), 20)[:n]
    f_ref, _ = _reference(x, DT, volts)
    f = BoucWen().force_history(x, DT, volts)
    assert np.abs(f - f_ref).max() <= 2e-3 * np.abs(f_ref).max()


@pytest.mark.parametrize("beta_cm", [600.0, 100.0])  # unloading by tanh (beta > gamma) and tan
def test_other_loop_shapes_match_reference(beta_cm):
    _, x = _sine(seconds=0.4)
    table = {**PAPER, "beta": beta_cm}
    f_ref, _ = _reference(x, DT, 2.25, table)
    f = BoucWen(beta=beta_cm * 1e4).force_history(x, DT, 2.25)
    assert np.abs(f - f_ref).max() <= 2e-3 * np.abs(f_ref).max()


# -- the paper's qualitative results ----------------------------------------------------------
@pytest.fixture(scope="module")
def loops():
    """The paper's test: 2.5 Hz, 1.5 cm sine; the second cycle (0.4-0.8 s) of each voltage."""
    t, x = _sine(seconds=0.8)
    cycle = t >= 0.4 - 1e-9
    return x[cycle], {v: BoucWen().force_history(x, DT, v)[cycle] for v in VOLTAGES}


def test_peak_force_rises_with_voltage(loops):
    _, forces = loops
    peaks = [np.abs(forces[v]).max() for v in VOLTAGES]
    assert np.all(np.diff(peaks) > 100.0)  # N: distinct loops, as in the paper's figures


def test_loops_are_hysteretic_and_dissipate_more_with_voltage(loops):
    x, forces = loops
    d = BoucWen()
    areas = []
    for v in VOLTAGES:
        f = forces[v] - d.k1 * (x - d.x0)  # the accumulator stores energy, it does not dissipate
        up, down = np.argmax(x), np.argmin(x)
        # At both ends of the stroke the velocity is zero but the force is not (measured 75-152
        # N): the force-velocity curve is a loop around the origin (as in the paper), the
        # force keeping the sign of the stroke just finished.
        assert f[up] > 50.0 and f[down] < -50.0
        areas.append(trapezoid(f, x))  # one cycle: the work done on the damper, J
    assert np.all(np.array(areas) > 0) and np.all(np.diff(areas) > 0)


@pytest.mark.parametrize("voltage", VOLTAGES)
def test_quasi_static_curve_is_the_post_yield_intercept(voltage):
    # Without the slow springs k0, k1 a constant velocity above the roll-off settles on the
    # Bingham line F = Fy(u) + c0 c1/(c0 + c1) V, exactly; below it F = c1 V (the roll-off).
    d = BoucWen(k0=0.0, k1=0.0)
    t = np.arange(0.0, 0.2, DT)
    for speed in (0.1, 0.2, 0.4, -0.3):
        f = d.force_history(speed * t, DT, voltage)[-1]
        line = np.sign(speed) * d.yield_force(voltage) + d.post_yield_damping(voltage) * speed
        assert f == pytest.approx(line, rel=1e-9)
    slow = 0.2 * d.alpha(voltage) * d.z_max / d.c1(voltage)  # a fifth of the roll-off speed
    assert d.force_history(slow * t, DT, voltage)[-1] == pytest.approx(d.c1(voltage) * slow)


def test_force_lags_a_voltage_step_through_the_coil_filter():
    # Post-yield at 0.2 m/s, k0 = k1 = 0: the force is an algebraic function of the filtered
    # voltage u(t) = 2.25 (1 - exp(-eta t)), so it lags the command by the filter alone.
    d = BoucWen(k0=0.0, k1=0.0)
    t = np.arange(0.0, 0.2, DT)
    step = 100  # the command jumps to 2.25 V over the interval after sample 100 (0.1 s)
    volts = np.where(np.arange(t.size) >= step, 2.25, 0.0)
    f = d.force_history(0.2 * t, DT, volts)
    after = t[step:] - t[step]
    u = 2.25 * -np.expm1(-d.eta * after)
    expected = d.yield_force(u) + d.post_yield_damping(u) * 0.2
    np.testing.assert_allclose(f[step:], expected, rtol=1e-9)
    rise = (f[step:] - f[step]) / (f[-1] - f[step])
    t63, t90 = after[np.argmax(rise >= 0.632)], after[np.argmax(rise >= 0.9)]
    assert 0.004 <= t63 <= 0.007 and 0.010 <= t90 <= 0.016  # 1/eta = 5.3 ms


def test_force_lag_with_the_papers_springs():
    d = BoucWen()
    t = np.arange(0.0, 0.2, DT)
    volts = np.where(np.arange(t.size) >= 100, 2.25, 0.0)
    f = d.force_history(0.2 * t, DT, volts)
    base = d.force_history(0.2 * t, DT, 0.0)  # the same run without the step: the k0 drift
    rise = (f - base)[100:] / (f - base)[-1]
    t90 = DT * np.argmax(rise >= 0.9)
    assert 0.010 <= t90 <= 0.020


# -- energy, bounds and extreme inputs --------------------------------------------------------
@pytest.mark.parametrize("seed", range(2000, 2010))
def test_work_on_damper_over_a_closed_random_path_is_non_negative(seed):
    # With gamma >= beta and a constant voltage the model is passive: the hysteretic element
    # stores alpha z^2 / (2 A) and dissipates alpha |z|^2 |w'| (beta + gamma sgn(w' z)) / A >= 0,
    # the dashpots dissipate, the springs store. Work = sum of (mean force x displacement).
    rng = np.random.default_rng(seed)
    n = 400
    vel = np.convolve(rng.normal(0.0, 0.3, n), np.ones(8) / np.sqrt(8), mode="same")
    vel -= vel.mean()  # the path returns to its start
    x = np.concatenate([[0.0], np.cumsum(vel) * DT])
    mean, _ = _mean_forces(BoucWen(), x, DT, float(rng.uniform(0.0, 2.25)))
    assert np.sum(mean * np.diff(x)) >= 0.0


def test_extreme_inputs_stay_finite_and_bounded():
    d = BoucWen()
    rng = np.random.default_rng(2001)
    # 1 km jumps per 1 ms sample (1e6 m/s), and a 1 s sample spacing (1611 substeps).
    for x, dt in ((rng.normal(0.0, 1e3, 200), DT), (rng.normal(0.0, 0.05, 30), 1.0)):
        mean, zmax = _mean_forces(d, x, dt, 2.25)
        f = d.force_history(x, dt, 2.25)
        assert np.all(np.isfinite(f)) and np.all(np.isfinite(mean))
        assert zmax <= d.z_max


@settings(max_examples=300, deadline=None)
@given(
    zeta=st.floats(-1.0, 1.0),
    dy=st.floats(-1e3, 1e3),
    dx=st.floats(-1e3, 1e3),
    dt=st.floats(1e-6, 0.1),
    u=st.floats(0.0, 2.25),
    v=st.floats(0.0, 2.25),
    beta_cm=st.sampled_from([363.0, 600.0, 100.0]),
)
def test_one_step_from_any_state_is_finite_and_bounded(zeta, dy, dx, dt, u, v, beta_cm):
    d = BoucWen(beta=beta_cm * 1e4)
    y, z, u1, f_end, f_mean = bouc_wen_step(
        dy, zeta * d.z_max, u, 0.0, dx, dt, v, d.as_array(), d.substeps(dt)
    )
    assert all(math.isfinite(q) for q in (y, z, u1, f_end, f_mean))
    assert abs(z) <= d.z_max
    assert min(u, v) - 1e-12 <= u1 <= max(u, v) + 1e-12


# -- scaling and the yield-force map ----------------------------------------------------------
def test_scaling_scales_the_force_exactly():
    _, x = _sine(seconds=0.3)
    d = BoucWen()
    volts = np.linspace(0.0, 2.25, x.size)
    s = 12.93
    np.testing.assert_allclose(
        d.scaled(s).force_history(x, DT, volts), s * d.force_history(x, DT, volts), rtol=1e-9
    )
    car = 12_934.0  # N, about the Bingham car's max yield force
    assert d.scaled_to_yield_force(car).yield_force(2.25) == pytest.approx(car, rel=1e-12)


def test_yield_force_curve_and_its_inverse():
    d = BoucWen().scaled(7.0)
    u = np.linspace(0.0, 2.25, 91).reshape(7, 13)
    fy = d.yield_force(u)
    assert fy.shape == u.shape and np.all(np.diff(fy.ravel()) > 0)
    np.testing.assert_allclose(d.voltage_for_yield_force(fy), u, atol=1e-12)
    lo, hi = d.yield_force(0.0), d.yield_force(2.25)
    assert d.voltage_for_yield_force(0.0) == 0.0 and d.voltage_for_yield_force(lo * 0.5) == 0.0
    assert d.voltage_for_yield_force(2.0 * hi) == 2.25
    assert isinstance(d.voltage_for_yield_force(lo * 3.0), float)
    with pytest.raises(ValueError, match="yield_force must be finite"):
        d.voltage_for_yield_force([1.0, math.nan])


def test_report_figure_of_the_loops(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from agents.report import draw
    from agents.report.simulate import bouc_wen_loops

    loops = bouc_wen_loops()
    draw.bouc_wen(tmp_path, loops)
    assert (tmp_path / "bouc_wen_loops.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    _, x = _sine(seconds=1.2)
    third = _sine(seconds=1.2)[0] >= 0.8 - DT / 2
    for v, peak in loops.peaks.items():
        assert peak == pytest.approx(np.abs(BoucWen().force_history(x, DT, v)[third]).max())
    assert list(loops.peaks) == list(VOLTAGES) and np.all(np.diff(list(loops.peaks.values())) > 0)

"""The linear car and the MR element against answers derived by hand (conftest.py)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from conftest import first_order, mck

from mr_suspension_env import QuarterCarParams, model


def test_state_space_matches_mck_form(seed_values):
    p = QuarterCarParams()
    A, B, C, D = model.state_space(p)
    M, Cd, K = mck(**seed_values)
    np.testing.assert_allclose(A, first_order(M, Cd, K), rtol=1e-14, atol=1e-12)
    assert B.shape == (6, 2)  # the print's seventh row is a misprint
    # F acts +1 on the wheel and -1 on the body; the road enters through the tire spring.
    np.testing.assert_allclose(B[:3, 0], [1 / 17, -1 / 150, 0.0])
    np.testing.assert_allclose(B[:3, 1], [360e3 / 17, 0.0, 0.0])
    assert np.all(B[3:] == 0)


def test_outputs_are_true_accelerations_and_deflections():
    p = QuarterCarParams()
    A, B, C, D = model.state_space(p)
    rng = np.random.default_rng(1)
    x, u = rng.normal(size=6), rng.normal(size=2)
    xdot = A @ x + B @ u
    y = C @ x + D @ u
    np.testing.assert_allclose(y, [xdot[1], xdot[0], x[4] - x[3], x[3] - u[1]], rtol=1e-12)


def test_eigenvalues_match_the_textbook_companion_form(seed_values):
    """Eq. 6's A has the eigenvalues of M q'' + C q' + K q = 0 read off eqs. 3-5 (the
    companion form of conftest), and the undamped frequencies are where they belong."""
    M, C, K = mck(**seed_values)
    A, *_ = model.state_space(QuarterCarParams(**seed_values))
    lam = np.sort_complex(np.linalg.eigvals(A))
    ref = np.sort_complex(np.linalg.eigvals(first_order(M, C, K)))
    np.testing.assert_allclose(lam, ref, rtol=1e-9)
    # sanity of scale: body bounce near 1.5 Hz, wheel hop near 25 Hz
    f = np.sqrt(np.sort(scipy.linalg.eigh(K, M, eigvals_only=True))) / (2 * np.pi)
    assert 1.0 < f[0] < 2.0 and 20 < f[-1] < 30


def test_static_gain_road_step_moves_everything_with_the_road():
    # At equilibrium on a raised road every mass is raised by the same amount.
    A, B, *_ = model.state_space(QuarterCarParams())
    x = np.linalg.solve(A, -B[:, 1])
    np.testing.assert_allclose(x, [0, 0, 0, 1, 1, 1], atol=1e-12)


def _passive_rhs(seed_values, road, road_rate):
    M, C, K = mck(**seed_values)
    Minv = np.linalg.inv(M)

    def rhs(t, z):
        q, v = z[:3], z[3:]
        f = np.array([seed_values["k1"] * road(t), 0.0, 0.0])
        return np.concatenate([v, Minv @ (f - C @ v - K @ q)])

    return rhs


def test_discretisation_matches_ode_solver_on_a_sine_road(seed_values):
    """Exact ZOH/FOH stepping vs an adaptive ODE solver of the hand-written EOM (F = 0)."""
    p = QuarterCarParams()
    dt, n = 1e-3, 2000
    t = dt * np.arange(n + 1)
    amp, freq = 0.01, 3.0
    y = amp * np.sin(2 * np.pi * freq * t)
    disc = model.discretize(p, dt)
    state = np.zeros((1, 6))
    traj = [state[0].copy()]
    for k in range(n):
        model.advance(disc, state, np.zeros(1), np.zeros(1), y[None, k : k + 2].copy())
        traj.append(state[0].copy())
    traj = np.array(traj)
    road = lambda s: amp * np.sin(2 * np.pi * freq * s)  # noqa: E731
    sol = scipy.integrate.solve_ivp(
        _passive_rhs(seed_values, road, None),
        (0, t[-1]),
        np.zeros(6),
        t_eval=t,
        rtol=1e-10,
        atol=1e-13,
        method="DOP853",
    )
    positions = sol.y[:3].T
    # FOH of a smooth input has O(dt^2) error; the response amplitude is ~1 cm.
    np.testing.assert_allclose(traj[:, 3:], positions, atol=2e-6)


def test_output_columns(seed_values):
    p = QuarterCarParams()
    disc = model.discretize(p, 1e-3)
    rng = np.random.default_rng(0)
    state = rng.normal(size=(3, 6)) * 0.01
    road = rng.normal(size=(3, 6)) * 0.01
    cmd = np.array([0.0, 50.0, 1e4])
    out = model.advance(disc, state, np.zeros(3), cmd, road)
    A, B, C, D = model.state_space(p)
    for i in range(3):
        u = np.array([out[i, model.OUTPUT.mr_force], road[i, -1]])
        np.testing.assert_allclose(out[i, :4], C @ state[i] + D @ u, rtol=1e-12, atol=1e-12)
    assert out[0, model.OUTPUT.mr_force] == 0.0
    np.testing.assert_allclose(out[:, model.OUTPUT.road], road[:, -1])


def test_discretize_rejects_bad_step():
    with pytest.raises(ValueError, match="physics_dt"):
        model.discretize(QuarterCarParams(), 0.0)
    with pytest.raises(ValueError, match="physics_dt"):
        model.discretize(QuarterCarParams(), float("nan"))


def test_the_linear_algebra_imports_nothing_of_the_package():
    """params and model both build on mr_suspension_env.linalg: it must not import either
    (nor anything else of the package), or the import circle is back."""
    import ast
    from pathlib import Path

    import mr_suspension_env.linalg as linalg

    tree = ast.parse(Path(linalg.__file__).read_text())
    imported = [
        (node.level, node.module or "") if isinstance(node, ast.ImportFrom) else (0, a.name)
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for a in node.names
    ]
    assert all(level == 0 and not name.startswith("mr_suspension_env") for level, name in imported)

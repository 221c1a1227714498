"""The full car's clipped LQR: its translation-invariant model against the absolute one, the
road warp, the Riccati solution's optimality, and the quarter car's LQR recovered from a
symmetric car in heave."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from agents.controllers.baselines import ClippedLQR, float32_cap
from agents.controllers.full_car_lqr import (
    XI_IN_OBS,
    FullCarClippedLQR,
    relative_full_car,
    warp_vector,
)
from agents.evaluation.full_car import full_car_baselines
from mr_suspension_env.full_car import FullCarParams
from mr_suspension_env.full_car.analysis import output_matrices
from mr_suspension_env.full_car.env import OBS, MRFullCarVectorEnv
from mr_suspension_env.full_car.model import NQ, matrices, state_space
from mr_suspension_env.full_car.reward import reference_rms
from mr_suspension_env.params import QuarterCarParams, RoadParams
from mr_suspension_env.reward import performance_outputs


@pytest.fixture(scope="module")
def lqr():
    return FullCarClippedLQR()


def _xi_of(p, x, r):
    """``xi`` straight from its definition: velocities, body corner minus wheel, motor minus
    wheel, wheel minus road."""
    q, v = x[NQ:], x[:NQ]
    corner = np.array([q[0] - cx * q[1] + cy * q[2] for cx, cy in p.corner_positions])
    w, m = q[3:7], q[7:11]
    return np.concatenate([v, corner - w, m - w, w - r])


def test_warp_vector_is_the_corner_map_null_space_and_the_env_measures_minus_the_warp():
    p = FullCarParams(track_front=1.5, track_rear=1.2)
    n = warp_vector(p)
    E = np.array([[1.0, -x, y] for x, y in p.corner_positions])
    assert np.abs(n @ E).max() < 1e-12
    assert np.linalg.matrix_rank(np.vstack([E.T, n])) == 4
    # in the env: n^T (d + tire_defl) = body corners minus road = -n^T r at every step
    env = MRFullCarVectorEnv(3, params=p, episode_seconds=0.1)
    obs, info = env.reset(seed=5)
    for _ in range(5):
        obs, _, _, _, info = env.step(np.full((3, 4), 300.0))
        d = obs[:, OBS.susp_defl_FL : OBS.susp_defl_FL + 4].astype(float)
        t = obs[:, OBS.tire_defl_FL : OBS.tire_defl_FL + 4].astype(float)
        warp = info["road"] @ n
        assert np.abs(warp).max() > 1e-4  # the road is warped
        np.testing.assert_allclose((d + t) @ n, -warp, atol=1e-6)


def test_relative_model_matches_the_absolute_one_at_random_states():
    p = FullCarParams(anti_roll_front=20_000.0)
    A, B, G, C, D = relative_full_car(p)
    Aa, B_F, B_r = state_space(p)
    Co, Do = output_matrices(p)
    _, _, _, _, U = matrices(p)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, r = rng.normal(size=2 * NQ), rng.normal(size=4)
        u, rdot = 100 * rng.normal(size=4), rng.normal(size=4)
        xdot = Aa @ x + B_F @ u + B_r @ r
        # xi' from differentiating xi's definition (linear in x and r)
        want = _xi_of(p, xdot, rdot)
        np.testing.assert_allclose(A @ _xi_of(p, x, r) + B @ u + G @ rdot, want, atol=1e-8)
        y = Co[:11] @ x + Do[:11] @ r + np.concatenate([B_F[:3] @ u, np.zeros(8)])
        np.testing.assert_allclose(C @ _xi_of(p, x, r) + D @ u, y, rtol=1e-10, atol=1e-8)
    # the warp: s = n^T (d + tire_defl) has s' = -n^T r' (no state, no input) ...
    n = warp_vector(p)
    rows = slice(NQ, NQ + 4), slice(NQ + 8, NQ + 12)
    for M in (A, B):
        assert np.abs(n @ (M[rows[0]] + M[rows[1]])).max() < 1e-9 * np.abs(M).max()
    np.testing.assert_allclose(n @ (G[rows[0]] + G[rows[1]]), -n, atol=1e-12)
    # ... exactly one marginal mode, invisible to u
    eig = np.linalg.eigvals(A)
    assert np.sum(np.abs(eig) < 1e-9) == 1
    assert np.sort(eig.real)[-2] < -0.1
    assert U.shape == (NQ, 4)


def test_the_gain_stabilises_and_solves_the_riccati_equation(lqr):
    assert lqr.K.shape == (4, 23) and XI_IN_OBS.size == 23
    assert np.linalg.eigvals(lqr.closed_loop).real.max() < -0.1
    A, B, Q, R, N, P = lqr.A, lqr.B, lqr.Q, lqr.R, lqr.N, lqr.P
    res = A.T @ P + P @ A - (P @ B + N) @ np.linalg.solve(R, (P @ B + N).T) + Q
    assert np.abs(res).max() < 1e-8 * np.abs(Q).max()
    # block triangular (the warp depends on nothing): the gain on zeta is the 22-state one's
    P22 = scipy.linalg.solve_continuous_are(A[:22, :22], B[:22], Q[:22, :22], R, s=N[:22])
    K22 = np.linalg.solve(R, B[:22].T @ P22 + N[:22].T)
    np.testing.assert_allclose(lqr.K_design[:, :22], K22, rtol=1e-6, atol=1e-6 * np.abs(K22).max())


def _cost_matrix(lqr, K):
    """``x0^T X x0``: the cost of ``u = -K x`` from ``x0`` (Lyapunov)."""
    Acl = lqr.A - lqr.B @ K
    W = lqr.Q - lqr.N @ K - K.T @ lqr.N.T + K.T @ lqr.R @ K
    return scipy.linalg.solve_continuous_lyapunov(Acl.T, -W)


def test_the_lqr_costs_less_than_passive_and_than_any_perturbed_gain(lqr):
    X_lqr = _cost_matrix(lqr, lqr.K_design)
    np.testing.assert_allclose(X_lqr, lqr.P, rtol=1e-6, atol=1e-8 * np.abs(lqr.P).max())
    X_passive = _cost_matrix(lqr, np.zeros_like(lqr.K_design))  # the passive car is stable
    gap = np.linalg.eigvalsh(0.5 * (X_passive - lqr.P + (X_passive - lqr.P).T))
    assert gap.min() > -1e-9 * np.abs(lqr.P).max()
    assert np.trace(X_passive) > 1.1 * np.trace(lqr.P)  # the active law buys something
    rng = np.random.default_rng(1)
    for _ in range(3):
        K = lqr.K_design * (1.0 + 0.05 * rng.normal(size=lqr.K_design.shape))
        diff = _cost_matrix(lqr, K) - lqr.P
        assert np.linalg.eigvalsh(0.5 * (diff + diff.T)).min() > -1e-9 * np.abs(lqr.P).max()


def test_symmetric_car_in_heave_is_the_quarter_cars_lqr():
    """Four equal corners, a = b, equal tracks, the body four quarter bodies, no wheelbase
    delay (front and rear references equal): the front-rear and left-right reflections leave
    the problem unchanged, so on states with all corners alike the optimal law is the quarter
    car's LQR with the same weights per corner (the full car's cost restricted there: heave
    acceleration / a_ref^2 over the 2 excited accelerations, pitch unexcited without delay;
    four equal tire loads and deflections averaged; four equal forces)."""
    qc = QuarterCarParams()
    p = FullCarParams.symmetric(qc, body_mass=4 * qc.m2)
    q, r = (1.0, 2.0, 0.5), 0.7
    full = FullCarClippedLQR(*q, r_force=r, track_coherence=0.5, wheelbase_delay=False, params=p)
    ref = reference_rms(p, 0.5, False)
    assert ref["pitch_acc"] < 1e-9 * ref["heave_acc"]  # so 2 accelerations count
    _, _, u_q, ref_q = performance_outputs(qc, RoadParams("C", 20.0))
    quarter = ClippedLQR(
        q_body_acc=q[0] * ref_q["body_acc"] ** 2 / (2 * ref["heave_acc"] ** 2),
        q_tire_load=q[1] * ref_q["tire_load"] ** 2 / ref["tire_load_FL"] ** 2,
        q_susp_defl=q[2] * ref_q["susp_defl"] ** 2 / ref["susp_defl_FL"] ** 2,
        r_force=4 * r * u_q**2 / full.u_ref[0] ** 2,
        params=qc,
    )
    # the quarter car's z = [x1', x2', x3', x2 - x1, x3 - x1, x1 - y] at every corner
    emb = np.zeros((23, 6))
    emb[0, 1] = 1.0
    emb[3:7, 0] = emb[7:11, 2] = 1.0
    emb[11:15, 3] = emb[15:19, 4] = emb[19:23, 5] = 1.0
    got = full.K @ emb
    for i in range(4):
        np.testing.assert_allclose(got[i], quarter.K, rtol=1e-6, atol=1e-6 * abs(quarter.K).max())


def test_predict_shapes_caps_and_the_damper_sign(lqr):
    env = MRFullCarVectorEnv(4, episode_seconds=0.5)
    obs, _ = env.reset(seed=3)
    for _ in range(20):
        obs, *_ = env.step(lqr.predict(obs)[0])
    action, state = lqr.predict(obs)
    assert action.shape == (4, 4) and action.dtype == np.float32 and state is None
    single, _ = lqr.predict(obs[0])
    assert single.shape == (4,)
    np.testing.assert_array_equal(single, action[0])
    u = lqr.desired_force(obs.astype(float))
    v = obs[:, OBS.susp_vel_FL : OBS.susp_vel_FL + 4]
    on = u * v > 0
    assert on.any() and (~on).any()
    assert np.all(action[~on & (u * v < 0)] == 0.0)
    cap = np.array([float32_cap(f) for f in lqr.params.max_yield_force])
    np.testing.assert_allclose(
        action[on], np.minimum(np.abs(u[on]), np.broadcast_to(cap, u.shape)[on]), rtol=1e-6
    )
    big = obs[:1].astype(float).copy()
    big[0, OBS.susp_defl_FL : OBS.susp_defl_FL + 4] = [0.5, -0.5, 0.5, -0.5]
    big[0, OBS.susp_vel_FL : OBS.susp_vel_FL + 4] = [1.0, -1.0, 1.0, -1.0]
    a, _ = lqr.predict(big)
    assert np.all(a <= cap) and np.all(a >= 0)
    with pytest.raises(ValueError, match="observation"):
        lqr.predict(np.zeros(9))


def test_bad_weights_raise_naming_the_argument():
    with pytest.raises(ValueError, match="r_force"):
        FullCarClippedLQR(r_force=0.0)
    with pytest.raises(ValueError, match="q_tire_load"):
        FullCarClippedLQR(q_tire_load=-1.0)


def test_in_the_benchmark_table():
    c = full_car_baselines()["clipped LQR"]
    assert isinstance(c, FullCarClippedLQR)
    assert "r_force=0.3" in repr(c)

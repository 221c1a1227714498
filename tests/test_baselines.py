"""The baseline control laws: hand-computed actions, shapes and ranges, and the LQR design."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg
from conftest import first_order, mck

import mr_suspension_env
from agents.controllers.baselines import (
    ADD,
    SHADD,
    ClippedLQR,
    Groundhook,
    Hybrid,
    OnOffSkyhook,
    Passive,
    Skyhook,
)
from agents.evaluation.episodes import all_baselines
from mr_suspension_env import _core, model
from mr_suspension_env.env import OBSERVATION_NAMES
from mr_suspension_env.linalg import relative_state_space
from mr_suspension_env.params import QuarterCarParams, RoadParams

PARAMS = QuarterCarParams()
FY_MAX = PARAMS.max_yield_force


def obs(**named) -> np.ndarray:
    """An observation from named entries; ``susp_vel`` defaults to ``body_vel - wheel_vel``."""
    named.setdefault("susp_vel", named.get("body_vel", 0.0) - named.get("wheel_vel", 0.0))
    o = np.zeros(len(OBSERVATION_NAMES), dtype=np.float32)
    for k, v in named.items():
        o[OBSERVATION_NAMES.index(k)] = v
    return o


def fy(policy, **named) -> float:
    action, _ = policy.predict(obs(**named))
    return float(action[0])


def test_passive_is_zero():
    assert fy(Passive(), body_vel=0.3, wheel_vel=-1.0, body_acc=5.0) == 0.0


@pytest.mark.parametrize(
    ("body_vel", "wheel_vel", "expected"),
    [
        (0.1, -0.2, 200.0),  # x2' (x2' - x1') = 0.03 >= 0: Fy = 2000 * 0.1
        (0.1, 0.3, 0.0),  # x2' (x2' - x1') < 0
        (-0.1, 0.2, 200.0),  # both negative: the damper pushes the body up
        (0.1, 0.1, 200.0),  # x2' = x1': paper eq. 17 uses >=
        (10.0, 0.0, FY_MAX),  # saturation
    ],
)
def test_skyhook_seed_eq17(body_vel, wheel_vel, expected):
    assert fy(Skyhook(2000.0), body_vel=body_vel, wheel_vel=wheel_vel) == pytest.approx(
        expected, rel=1e-6
    )


def test_onoff_skyhook():
    p = OnOffSkyhook(f_on=250.0)
    assert fy(p, body_vel=0.1, wheel_vel=-0.2) == 250.0
    assert fy(p, body_vel=-0.1, wheel_vel=0.2) == 250.0
    assert fy(p, body_vel=0.1, wheel_vel=0.3) == 0.0
    assert fy(p, body_vel=0.1, wheel_vel=0.1) == 0.0  # strict: x2' (x2' - x1') > 0


def test_groundhook():
    p = Groundhook(c_gnd=1000.0)
    # -x1' (x2' - x1') = 0.2 * 0.3 >= 0: wheel force -1000 x1' = +200 N is realisable
    assert fy(p, body_vel=0.1, wheel_vel=-0.2) == pytest.approx(200.0)
    assert fy(p, body_vel=0.1, wheel_vel=0.2) == pytest.approx(200.0)
    assert fy(p, body_vel=0.3, wheel_vel=0.2) == 0.0


def test_hybrid_mixes_clipped_components():
    p = Hybrid(c_sky=2000.0, c_gnd=1000.0, alpha=0.25)
    # both realisable: 0.25 * 200 + 0.75 * 300
    assert fy(p, body_vel=0.1, wheel_vel=-0.3) == pytest.approx(275.0)
    # only sky-hook realisable (-x1' v < 0): 0.25 * 600
    assert fy(p, body_vel=0.3, wheel_vel=0.1) == pytest.approx(150.0)
    rng = np.random.default_rng(0)
    batch = rng.normal(size=(50, 9)).astype(np.float32)
    for alpha, pure in ((1.0, Skyhook(2000.0)), (0.0, Groundhook(1000.0))):
        mixed = Hybrid(2000.0, 1000.0, alpha).predict(batch)[0]
        np.testing.assert_allclose(mixed, pure.predict(batch)[0], rtol=1e-6)


def test_add_two_state():
    p = ADD(c_max=PARAMS.c2 + 2000.0)  # on: Fy = 2000 |x2' - x1'|
    assert fy(p, body_vel=0.1, wheel_vel=-0.2, body_acc=1.0) == pytest.approx(600.0)
    assert fy(p, body_vel=0.1, wheel_vel=-0.2, body_acc=-1.0) == 0.0
    assert fy(p, body_vel=-0.1, wheel_vel=0.2, body_acc=-1.0) == pytest.approx(600.0)
    with pytest.raises(ValueError, match="c_max"):
        ADD(c_max=PARAMS.c2 / 2)


def test_shadd_switches_between_sh_and_add():
    p = SHADD(c_max=PARAMS.c2 + 2000.0, alpha=10.0)
    # x2''^2 - alpha^2 x2'^2 = 0.25 - 1 <= 0: the sky-hook test decides (ADD's would be off)
    assert fy(p, body_vel=0.1, wheel_vel=-0.2, body_acc=-0.5) == pytest.approx(600.0)
    # 0.25 - 0.01 > 0: the ADD test decides
    assert fy(p, body_vel=0.01, wheel_vel=-0.29, body_acc=-0.5) == 0.0
    assert fy(p, body_vel=-0.01, wheel_vel=-0.31, body_acc=0.5) == pytest.approx(600.0)
    assert SHADD().alpha == pytest.approx(np.sqrt(2 * PARAMS.k2 / PARAMS.m2))


def test_gains_validated():
    with pytest.raises(ValueError, match="c_sky"):
        Skyhook(-1.0)
    with pytest.raises(ValueError, match="alpha"):
        Hybrid(alpha=1.5)
    with pytest.raises(ValueError, match="observation"):
        Skyhook().predict(np.zeros(8))


@pytest.mark.parametrize("name", list(all_baselines()))
def test_shapes_dtype_range_and_batch_consistency(name):
    policy = all_baselines()[name]
    rng = np.random.default_rng(1)
    # scaled well beyond road-induced values so the cap at Fy_max is exercised too
    batch = (rng.normal(size=(64, 9)) * np.array([1, 3, 2, 0.1, 3, 0.05, 0.05, 50, 1e3])).astype(
        np.float32
    )
    actions, state = policy.predict(batch, state=None, episode_start=np.ones(64, bool))
    assert state is None
    assert actions.shape == (64, 1) and actions.dtype == np.float32
    assert np.all(actions >= 0) and np.all(actions <= FY_MAX)
    for i in (0, 17, 63):
        single, _ = policy.predict(batch[i])
        assert single.shape == (1,) and single.dtype == np.float32
        assert single[0] == actions[i, 0]


def test_cap_is_float32_safe():
    action, _ = Skyhook(1e9).predict(obs(body_vel=1.0))
    assert 0.999 * FY_MAX < action[0] <= FY_MAX


# --- clipped LQR -------------------------------------------------------------------------


def test_relative_state_space_matches_equations_of_motion(seed_values):
    """z' = A z + B u + G y' against the hand-assembled paper eqs. 3-5 (conftest)."""
    A, B, G, C_acc, D_acc = relative_state_space(PARAMS)
    M, C, K = mck(**seed_values)
    A_q = first_order(M, C, K)
    rng = np.random.default_rng(2)
    for _ in range(5):
        qd, q = rng.normal(size=3), rng.normal(size=3)
        y, u, yd = rng.normal(), rng.normal(), rng.normal()
        force = np.linalg.solve(M, [seed_values["k1"] * y + u, -u, 0.0])
        xdot = A_q @ np.concatenate([qd, q]) + np.concatenate([force, np.zeros(3)])
        z = np.array([*qd, q[1] - q[0], q[2] - q[0], q[0] - y])
        zdot = np.array([*xdot[:3], xdot[4] - xdot[3], xdot[5] - xdot[3], xdot[3] - yd])
        np.testing.assert_allclose(A @ z + B * u + G * yd, zdot, rtol=1e-10, atol=1e-9)
        assert C_acc @ z + D_acc * u == pytest.approx(xdot[1], rel=1e-10)


def test_relative_state_space_keeps_the_car_modes():
    A_z = relative_state_space(PARAMS)[0]
    A = model.state_space(PARAMS)[0]
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(A_z)), np.sort_complex(np.linalg.eigvals(A)), rtol=1e-9
    )


def test_lqr_closed_loop_stable_and_better_than_passive_unclipped():
    lqr = ClippedLQR()
    assert np.linalg.eigvals(lqr.closed_loop).real.max() < 0
    # Stationary cost of the unclipped (active) loop on the paper-eq.-1 road, state [z; y],
    # must beat K = 0 (the passive car): the design minimises exactly this cost.
    rp = RoadParams()
    ref = model.passive_stationary_rms(PARAMS, rp)
    A, B, G, C_acc, D_acc = relative_state_space(PARAMS)

    def cost(K):
        Acl = np.zeros((7, 7))
        Acl[:6, :6] = A - np.outer(B, K)
        Acl[:6, 6] = -rp.decay_rate * G  # y' = -a y + sigma w enters through G
        Acl[6, 6] = -rp.decay_rate
        noise = np.append(G, 1.0) * rp.diffusion
        P = scipy.linalg.solve_continuous_lyapunov(Acl, -np.outer(noise, noise))[:6, :6]
        acc = C_acc - D_acc * K
        load = PARAMS.k1 * np.eye(6)[5]
        return (
            acc @ P @ acc / ref["body_acc"] ** 2
            + load @ P @ load / ref["tire_load"] ** 2
            + P[3, 3] / ref["susp_defl"] ** 2
            + lqr.weights["r_force"] * (K @ P @ K) / (PARAMS.c2 * ref["susp_vel"]) ** 2
        )

    passive = cost(np.zeros(6))
    assert passive == pytest.approx(3.0, rel=1e-6)  # one per normalised component
    assert cost(lqr.K) < 0.9 * passive


def test_lqr_gain_is_translation_invariant_and_reads_the_right_entries():
    """The law on the full state [X; y] ignores a common lift of car and road, and the
    observation entries it reads are the state the design assumed."""
    lqr = ClippedLQR()
    T = np.zeros((6, 7))
    T[:3, :3] = np.eye(3)
    T[3, [4, 3]], T[4, [5, 3]], T[5, [3, 6]] = (1, -1), (1, -1), (1, -1)
    K_full = lqr.K @ T
    assert K_full @ np.array([0, 0, 0, 1, 1, 1, 1.0]) == pytest.approx(0.0, abs=1e-6)
    env = gym.make(mr_suspension_env.ENV_ID, episode_seconds=0.1)
    o, _ = env.reset(seed=3)
    for _ in range(5):
        o, *_ = env.step([100.0])
    sim = env.unwrapped.sim
    w = np.append(sim.state[0], sim.buf[_core.CAR.road, 0])
    u_full = -K_full @ w
    assert lqr.desired_force(o[None])[0] == pytest.approx(u_full, rel=1e-4, abs=1e-3)
    v = sim.state[0, 1] - sim.state[0, 0]
    expected = min(abs(u_full), FY_MAX) if u_full * v >= 0 else 0.0
    assert lqr.predict(o)[0][0] == pytest.approx(expected, rel=1e-4, abs=1e-3)

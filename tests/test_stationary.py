"""Long simulations of the passive car against the exact stationary answer of the continuous
Lyapunov equation of car + road filter, both assembled by hand here."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from conftest import SEED, first_order, mck

from mr_suspension_env import QuarterCarParams, RoadParams, model, road


def _exact_output_rms():
    M, C, K = mck(**SEED)
    A = first_order(M, C, K)  # state [x1', x2', x3', x1, x2, x3]
    a = 2 * np.pi * 0.1  # paper eq. 1: 2 pi f0
    # unit *one-sided* white noise has two-sided intensity 1/2
    sigma2 = (2 * np.pi * 0.1) ** 2 * 256e-6 * 20.0 / 2
    Aa = np.zeros((7, 7))
    Aa[:6, :6] = A
    Aa[0, 6] = SEED["k1"] / SEED["m1"]
    Aa[6, 6] = -a
    Q = np.zeros((7, 7))
    Q[6, 6] = sigma2
    P = scipy.linalg.solve_continuous_lyapunov(Aa, -Q)
    body_acc = Aa[1]  # x2'' = row 2 of the state derivative (no road term)
    tire_load = SEED["k1"] * np.array([0, 0, 0, 1, 0, 0, -1])
    susp = np.array([0, 0, 0, -1, 1, 0, 0])
    return {
        k: np.sqrt(v @ P @ v)
        for k, v in dict(body_acc=body_acc, tire_load=tire_load, susp=susp).items()
    }


def test_passive_stationary_rms_matches_lyapunov():
    exact = _exact_output_rms()
    p, r = QuarterCarParams(), RoadParams()
    physics_dt, n_sub, n_cars, seconds = 1e-3, 5, 32, 300.0
    steps = int(seconds / (physics_dt * n_sub))
    rngs = [np.random.default_rng(7_000 + i) for i in range(n_cars)]
    y = np.stack([road.iso8608_road(r, physics_dt, steps * n_sub + 1, g) for g in rngs])
    state = model.settled_states(
        p, r.decay_rate, r.diffusion, y[:, 0], np.stack([g.standard_normal(6) for g in rngs])
    )
    disc = model.discretize(p, physics_dt)
    ys, cmd = np.zeros(n_cars), np.zeros(n_cars)
    start = np.zeros(n_cars, dtype=np.int64)
    outs = np.empty((steps, n_cars, model.OUTPUT.size))
    for k in range(steps):
        outs[k] = model.advance(disc, state, ys, cmd, y, start + k * n_sub, n_sub)
    o = outs.reshape(-1, model.OUTPUT.size)
    sim = dict(
        body_acc=np.sqrt(np.mean(o[:, model.OUTPUT.body_acc] ** 2)),
        tire_load=p.k1 * np.sqrt(np.mean(o[:, model.OUTPUT.tire_defl] ** 2)),
        susp=np.sqrt(np.mean(o[:, model.OUTPUT.susp_defl] ** 2)),
    )
    # 9600 car-seconds: sampling error of each RMS ~1 %; 3 % is 3 sigma.
    for key in exact:
        assert abs(sim[key] / exact[key] - 1) < 0.03, (key, sim[key], exact[key])


def test_settled_start_has_the_stationary_covariance():
    """Cars drawn by settled_states given a stationary road value have, jointly with it, the
    Lyapunov covariance (no start-up transient)."""
    p, r = QuarterCarParams(), RoadParams()
    rng = np.random.default_rng(0)
    n = 200_000
    y0 = np.sqrt(r.stationary_variance) * rng.standard_normal(n)
    x0 = model.settled_states(p, r.decay_rate, r.diffusion, y0, rng.standard_normal((n, 6)))
    susp = x0[:, 4] - x0[:, 3]
    tire = x0[:, 3] - y0
    exact = _exact_output_rms()
    assert np.sqrt(np.mean(susp**2)) == pytest.approx(exact["susp"], rel=0.01)
    assert SEED["k1"] * np.sqrt(np.mean(tire**2)) == pytest.approx(exact["tire_load"], rel=0.01)

"""Model-predictive control (agents.controllers.mpc): the condensed QP against the Riccati recursion
and the continuous LQR, the box-QP solver against OSQP and its KKT conditions, the prediction
model against the physics core, the semi-active constraint, batching, preview and arguments."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.controllers.baselines import ClippedLQR
from agents.controllers.mpc import MPC, box_qp
from agents.evaluation.episodes import evaluate
from agents.seeds import VALIDATION_SEED
from mr_suspension_env import model
from mr_suspension_env.env import OBSERVATION_NAMES
from mr_suspension_env.params import QuarterCarParams, RoadParams

PARAMS = QuarterCarParams()
FY_MAX = PARAMS.max_yield_force
Z_NAMES = ("wheel_vel", "body_vel", "motor_vel", "susp_defl", "motor_defl", "tire_defl")


def observations(n: int, scale: float = 1.0, preview_points: int = 0, seed: int = 0):
    """``n`` raw observations with the passive car's stationary RMS per entry times
    ``scale`` (consistent: ``susp_vel = body_vel - wheel_vel``), and a preview of random
    elevations of the road's own size."""
    rng = np.random.default_rng(seed)
    ref = model.passive_stationary_rms(PARAMS, RoadParams())
    o = np.zeros((n, len(OBSERVATION_NAMES) + preview_points))
    for name in Z_NAMES:
        o[:, OBSERVATION_NAMES.index(name)] = scale * ref[name] * rng.standard_normal(n)
    body, wheel = OBSERVATION_NAMES.index("body_vel"), OBSERVATION_NAMES.index("wheel_vel")
    o[:, OBSERVATION_NAMES.index("susp_vel")] = o[:, body] - o[:, wheel]
    if preview_points:
        steps = 0.01 * scale * rng.standard_normal((n, preview_points))
        o[:, len(OBSERVATION_NAMES) :] = np.cumsum(steps, axis=1)
    return o


def z_of(o):
    return o[:, [OBSERVATION_NAMES.index(k) for k in Z_NAMES]]


def test_riccati_terminal_makes_the_horizon_irrelevant_unconstrained():
    # With the infinite-horizon cost-to-go as terminal cost, the unconstrained optimum of any
    # horizon starts with the infinite-horizon LQR force (principle of optimality).
    o = observations(20)
    first = [
        MPC(
            horizon=n,
            formulation="clipped",
            r_force=0.5,
            road_expectation="zero",
            terminal="riccati",
        ).plan(o)
        for n in (1, 7, 30)
    ]
    u0 = [p["unconstrained"][:, 0] for p in first]
    assert np.abs(u0[0]).max() > 50.0  # a real force, not a trivial zero
    np.testing.assert_allclose(u0[1], u0[0], rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(u0[2], u0[0], rtol=1e-7, atol=1e-6)


@pytest.mark.parametrize("stage_cost", ["sampled", "mean"])
def test_condensed_qp_equals_the_riccati_recursion(stage_cost):
    # finite horizon, no terminal cost: the backward Riccati recursion of the same stage cost
    n = 12
    mpc = MPC(
        horizon=n,
        formulation="clipped",
        terminal="none",
        r_force=0.5,
        road_expectation="zero",
        stage_cost=stage_cost,
    )
    A, B, X = mpc.Ad, mpc.Bd[:, None], mpc.stage_matrix
    Q, S, R = X[:6, :6], X[:6, 6:7], X[6:7, 6:7]
    V = np.zeros((6, 6))
    for _ in range(n):
        K = np.linalg.solve(R + B.T @ V @ B, S.T + B.T @ V @ A)
        V = Q + A.T @ V @ A - (S + A.T @ V @ B) @ K
    o = observations(10, seed=1)
    expected = -z_of(o) @ K[0]
    np.testing.assert_allclose(mpc.plan(o)["unconstrained"][:, 0], expected, rtol=1e-8)
    # and the horizon matters here (else the check above would be vacuous)
    short = MPC(
        horizon=2,
        formulation="clipped",
        terminal="none",
        r_force=0.5,
        road_expectation="zero",
        stage_cost=stage_cost,
    ).plan(o)["unconstrained"][:, 0]
    assert np.abs(short - expected).max() > 1e-3 * np.abs(expected).max()


@pytest.mark.parametrize("stage_cost", ["sampled", "mean"])
@pytest.mark.parametrize("dt", [2e-4, 1e-4])
def test_converges_to_clipped_lqr_as_the_period_shrinks(dt, stage_cost):
    # The sampled cost of the env's reward tends to ClippedLQR's integral as h -> 0, at first
    # order: the error halves with the period, so ClippedLQR's force is the limit.
    o = observations(30, seed=2)
    lqr = ClippedLQR().desired_force(o)

    def error(h):
        mpc = MPC(
            horizon=1,
            formulation="clipped",
            r_force=1.0,
            road_expectation="zero",
            control_dt=h,
            terminal="riccati",
            stage_cost=stage_cost,
        )
        return np.linalg.norm(mpc.plan(o)["u"][:, 0] - lqr) / np.linalg.norm(lqr)

    e1, e2 = error(dt), error(dt / 2)
    # measured: relative error ~115 h/s sampled, ~40 h/s mean (49 % and 18 % at 5 ms)
    assert e1 < 150 * dt
    assert 0.4 < e2 / e1 < 0.6
    # and the yield force is ClippedLQR's clipping of that force
    mpc = MPC(
        horizon=1,
        formulation="clipped",
        r_force=1.0,
        road_expectation="zero",
        control_dt=dt / 2,
        terminal="riccati",
        stage_cost=stage_cost,
    )
    fy = mpc.predict(o)[0][:, 0]
    lqr_fy = ClippedLQR().predict(o)[0][:, 0]
    same = np.sign(mpc.plan(o)["u"][:, 0]) == np.sign(lqr)
    assert same.mean() > 0.9
    assert np.abs(fy - lqr_fy)[same].max() <= 150 * dt * np.abs(lqr).max()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"formulation": "sqp", "horizon": 15},
        {"formulation": "clipped", "horizon": 15},
        {"formulation": "sqp", "horizon": 40, "preview": True},
    ],
)
@pytest.mark.parametrize("scale", [1.0, 300.0])
def test_force_finite_in_range_and_realisable(kwargs, scale):
    mpc = MPC(**kwargs)
    p = mpc.preview_points if mpc.preview else 0
    o = observations(40, scale=scale, preview_points=p, seed=3)
    action, _ = mpc.predict(o)
    assert action.shape == (40, 1) and action.dtype == np.float32
    fy = action[:, 0].astype(np.float64)
    assert np.all(np.isfinite(fy)) and np.all((fy >= 0) & (fy <= FY_MAX))
    plan = mpc.plan(o)
    v0 = o[:, OBSERVATION_NAMES.index("susp_vel")]
    u0 = plan["u"][:, 0]
    # the damper's force Fy sgn(x2' - x1') is the first planned force where that is realisable
    realisable = u0 * v0 >= 0
    np.testing.assert_allclose(
        fy[realisable], np.minimum(np.abs(u0[realisable]), FY_MAX), rtol=1e-6
    )
    assert np.all(fy[~realisable] == 0)
    if kwargs["formulation"] == "sqp":
        assert realisable.all()  # the SQP plans within the realisable set
        assert np.all(plan["u"] * plan["sign"] >= -1e-9)
        assert np.all(np.abs(plan["u"]) <= FY_MAX * (1 + 1e-12))
    if scale > 100:
        assert np.any(fy >= 0.99 * FY_MAX)  # large motions saturate the damper


def test_single_observation_shape():
    action, state = MPC().predict(observations(1)[0].astype(np.float32), state="s")
    assert action.shape == (1,) and action.dtype == np.float32 and state == "s"


@pytest.mark.parametrize("preview", [False, True])
def test_batch_equals_per_car(preview):
    mpc = MPC(horizon=30, preview=preview)
    o = observations(12, scale=2.0, preview_points=16 if preview else 0, seed=4)
    batch = mpc.plan(o)["u"]
    single = np.vstack([MPC(horizon=30, preview=preview).plan(row[None])["u"] for row in o])
    np.testing.assert_allclose(batch, single, rtol=1e-9, atol=1e-7)


def test_zero_road_ahead_matches_causal():
    o = observations(15, seed=5)
    causal = MPC(horizon=40, road_expectation="zero").plan(o)["u"]
    flat = np.hstack([o, np.zeros((15, 16))])
    preview = MPC(horizon=40, preview=True, road_expectation="zero").plan(flat)["u"]
    np.testing.assert_allclose(preview, causal, rtol=1e-9, atol=1e-7)
    # a road ahead changes the plan (the preview is read)
    bumpy = np.hstack([o, observations(15, preview_points=16, seed=6)[:, 9:]])
    other = MPC(horizon=40, preview=True, road_expectation="zero").plan(bumpy)["u"]
    assert np.abs(other - causal).max() > 10.0


def test_conditional_road_expectation_is_a_decaying_elevation_estimate():
    # E[y | z] from the passive car's stationary covariance: the residual y - g'z must be
    # uncorrelated with z (the defining property of the conditional mean of Gaussians)
    mpc = MPC(horizon=5)
    road = RoadParams()
    P = model.stationary_covariance(PARAMS, road.decay_rate, road.diffusion)
    T = np.zeros((6, 7))
    T[:3, :3] = np.eye(3)
    T[3, [4, 3]], T[4, [5, 3]], T[5, [3, 6]] = (1.0, -1.0), (1.0, -1.0), (1.0, -1.0)
    g = mpc._elevation_estimate()
    residual_cov = T @ P[:, 6] - T @ P @ T.T @ g
    assert np.abs(residual_cov).max() < 1e-12 * np.abs(T @ P[:, 6]).max()
    # The causal road and a preview of that same expected road give the same plan, up to the
    # preview's linear interpolation of the exponential over 12.5 ms: a relative error of
    # (a dt)^2 / 8 / (a h) = 2.5e-3 of the road's part of the force.
    o = observations(20, seed=7)
    causal = MPC(horizon=40).plan(o)["u"]
    zero = MPC(horizon=40, road_expectation="zero").plan(o)["u"]
    road_part = np.abs(causal - zero).max()
    assert road_part > 1.0  # the expectation is not a no-op
    t = 4.0 / 20.0 * np.arange(1, 17) / 16  # preview instants, s (4 m, 16 points, 20 m/s)
    y_hat = z_of(o) @ g
    ahead = y_hat[:, None] * (np.exp(-road.decay_rate * t) - 1.0)
    preview = MPC(horizon=40, preview=True).plan(np.hstack([o, ahead]))["u"]
    assert np.abs(preview - causal).max() < 2.5e-3 * road_part


def test_box_qp_is_exact_against_kkt_and_osqp():
    import osqp
    import scipy.sparse

    rng = np.random.default_rng(8)
    n, rows = 25, 40
    L = rng.standard_normal((n, n))
    H = L @ L.T + 0.5 * np.eye(n)
    g = 5.0 * rng.standard_normal((rows, n))
    sign = rng.choice([-1.0, 1.0], size=(rows, n))
    lo, hi = np.where(sign > 0, 0.0, -2.0), np.where(sign > 0, 2.0, 0.0)
    v, ok = box_qp(H, g, lo, hi)
    assert ok.all()
    grad = v @ H + g
    assert np.all((v >= lo) & (v <= hi))
    free = (v > lo + 1e-12) & (v < hi - 1e-12)
    assert np.abs(grad[free]).max() < 1e-9  # stationary in the free directions
    assert np.all(grad[v <= lo + 1e-12] >= -1e-9) and np.all(grad[v >= hi - 1e-12] <= 1e-9)
    assert (~free).sum() > rows  # the bounds are active: not an unconstrained problem
    s = osqp.OSQP()
    s.setup(
        P=scipy.sparse.csc_matrix(np.triu(H)),
        q=g[0],
        A=scipy.sparse.identity(n, format="csc"),
        l=lo[0],
        u=hi[0],
        verbose=False,
        eps_abs=1e-10,
        eps_rel=1e-10,
        polishing=False,
        max_iter=100000,
    )
    for i in range(rows):
        s.update(q=g[i], l=lo[i], u=hi[i])
        np.testing.assert_allclose(v[i], s.solve(raise_error=True).x, atol=1e-6)
    one, ok1 = box_qp(H, g[:1], lo[:1], hi[:1])  # the single-row path
    assert ok1.all()
    np.testing.assert_allclose(one, v[:1], atol=1e-10)


def test_active_set_and_osqp_give_the_same_decisions():
    o = observations(10, scale=2.0, preview_points=16, seed=9)
    a = MPC(horizon=40, preview=True).plan(o)
    b = MPC(horizon=40, preview=True, solver="osqp").plan(o)
    np.testing.assert_allclose(a["u"], b["u"], atol=1e-3)


def test_prediction_model_is_the_physics_core():
    # one control period of the core (Bingham damper) against z1 = Ad z0 + Bd u + Gd w, the
    # relative velocity kept positive so that the MR force is +Fy all period
    mpc = MPC(horizon=1)
    cfg_sub = 5
    disc = model.discretize(PARAMS, 0.005 / cfg_sub)
    x = np.array([[0.1, 0.6, 0.2, 0.01, 0.015, 0.012]])  # x1', x2', x3', x1, x2, x3
    y0, w = 0.004, 0.3  # road elevation now, m; its velocity over the period, m/s
    road = (y0 + w * np.linspace(0.0, 0.005, cfg_sub + 1))[None]
    for fy in (0.0, 150.0):
        state = x.copy()
        model.advance(disc, state, np.array([fy]), np.array([fy]), road)

        def z(s, y):  # noqa: E306
            v1, v2, v3, x1, x2, x3 = s[0]
            return np.array([v1, v2, v3, x2 - x1, x3 - x1, x1 - y])

        predicted = mpc.Ad @ z(x, y0) + mpc.Bd * fy + mpc.Gd * w
        np.testing.assert_allclose(predicted, z(state, road[0, -1]), rtol=1e-9, atol=1e-12)


def test_env_kwargs_are_the_shipped_preview_policys():
    config = yaml.safe_load(
        (Path(__file__).parents[1] / "agents/pretrained/preview/config.yml").read_text()
    )
    shipped = {k: config["env_kwargs"][k] for k in ("preview_distance", "preview_points")}
    assert MPC(preview=True).env_kwargs == shipped
    assert MPC().env_kwargs == {}
    # a controller designed for another period runs the env at that period
    assert MPC(control_dt=0.01).env_kwargs == {"control_dt": 0.01}


def test_preview_observation_of_the_wrong_size_is_refused():
    with pytest.raises(ValueError, match="16 preview points"):
        MPC(preview=True).predict(observations(3))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"horizon": 0}, "horizon must be an integer >= 1 and <= 400"),
        ({"horizon": 401}, "horizon must be an integer >= 1 and <= 400"),
        ({"q_body_acc": -1.0}, "q_body_acc must be >= 0"),
        ({"q_tire_load": float("nan")}, "q_tire_load"),
        ({"r_force": -0.1}, "r_force must be >= 0"),
        ({"q_body_acc": 0.0, "r_force": 0.0}, "q_body_acc and r_force cannot both be 0"),
        ({"sqp_iterations": 0}, "sqp_iterations must be an integer >= 1 and <= 50"),
        ({"formulation": "qp"}, "formulation must be one of"),
        ({"solver": "cvx"}, "solver must be one of"),
        ({"sign_start": "random"}, "sign_start must be one of"),
        ({"terminal": "lqr"}, "terminal must be one of"),
        ({"preview_points": 0}, "preview_points must be an integer >= 1 and <= 64"),
        ({"preview_distance": 0.0}, "preview_distance must be > 0"),
        ({"control_dt": -0.005}, "control_dt must be > 0"),
        ({"speed": 0.0}, "speed must be > 0"),
    ],
)
def test_bad_arguments_name_the_parameter_and_range(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MPC(**kwargs)


def test_preview_beats_causal_on_validation_roads():
    # The road ahead is worth its published share to the same optimiser: docs/mpc.md's
    # validation table (20 validation roads of 10 s, the defaults) has causal -5634.0 and
    # preview -5100.7, 9.5 % less cost, measured again here (7 s). At least 9 % less: a
    # preview read one point (12.5 ms) late or early, or at half its height, keeps 7.5 %,
    # 8.3 % or 6.9 % (the former 2 roads of 2 s and 3 % let all three pass)
    kw = {"n_roads": 20, "seed": VALIDATION_SEED}
    causal = evaluate(MPC(), **kw)["mean_return"]
    preview = evaluate(MPC(preview=True), **kw)["mean_return"]
    assert preview > causal * (1.0 - 0.09), (causal, preview)  # returns are negative


def test_cli_baselines_adds_the_mpc_rows(tmp_path, monkeypatch):
    import json

    from agents.cli.main import main

    monkeypatch.chdir(tmp_path)
    argv = ["baselines", "--mpc", "--n-roads", "1", "--no-robustness", "--out", "out"]
    assert main(argv) == 0
    rows = {r["policy"]: r for r in json.loads((tmp_path / "out/benchmark.json").read_text())}
    assert {"mpc", "mpc_preview", "skyhook", "clipped_lqr"} <= set(rows)
    # the preview row ran with the preview in its observation: it must differ from causal
    assert rows["mpc_preview"]["mean_return"] != rows["mpc"]["mean_return"]


@pytest.mark.slow
def test_docs_evaluation_table_is_what_the_benchmark_gives():
    # docs/mpc.md's evaluation-road table, recomputed cell by cell at its printed precision
    # (the bound is read from results/oracle when cached, else optimised: minutes)
    import re

    from agents.controllers.baselines import Passive, Skyhook
    from agents.controllers.mpc import benchmark_policies
    from agents.evaluation.episodes import compare
    from agents.evaluation.oracle import bound, bound_rows

    text = (Path(__file__).parents[1] / "docs/mpc.md").read_text()
    section = text.split("## Results on the evaluation roads")[1].split("## Model mismatch")[0]
    printed = {}
    for line in section.splitlines():
        cells = [re.sub(r"[*`]", "", c).strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and cells[0] not in ("policy", "---"):
            printed[cells[0]] = [c.replace("−", "-") for c in cells[1:]]
    names = {
        "passive": "passive",
        "sky-hook": "skyhook",
        "clipped LQR": "clipped_lqr",
        "MPC (causal)": "mpc",
        "MPC, preview": "mpc_preview",
        "clairvoyant bound": "bound",
    }
    policies = {"passive": Passive(), "skyhook": Skyhook(), "clipped_lqr": ClippedLQR()}
    rows = bound_rows(compare({**policies, **benchmark_policies()}), bound(20))
    by = {r["policy"]: r for r in rows}
    sky = by["skyhook"]
    for label, name in names.items():
        r, cells = by[name], printed[label]
        if name != "skyhook":
            keys = ("rms_body_acc", "rms_tire_load", "rms_susp_defl")
            for cell, key in zip(cells[:3], keys, strict=True):
                assert cell == f"{100 * (r[key] / sky[key] - 1):+.1f}", (label, key)
            assert cells[4] == f"{r['gap_closed']:.3f}" or name == "bound", label
        assert cells[3].startswith(f"{r['mean_return']:.1f}"), label


def test_the_sqp_budget_gives_a_defined_answer_and_counts_the_cars_that_hit_it():
    """With a budget of one QP, exactly the cars whose signs a generous budget changes after
    the first QP (more than one solve there) are unsettled and counted; the others get the
    same forces as with the generous budget (the first QP was already the answer), and an
    unsettled car's decision is still a realisable yield force."""
    o = observations(200, scale=2.0)
    generous = MPC(sqp_iterations=50)
    full = generous.plan(o)
    assert generous.budget_hits == 0 and full["settled"].all()
    needed_more = full["qp_solves"] > 1
    assert needed_more.sum() >= 5  # the test sees some cars whose signs change
    tight = MPC(sqp_iterations=1)
    one = tight.plan(o)
    assert np.array_equal(~one["settled"], needed_more)
    assert tight.budget_hits == needed_more.sum()
    np.testing.assert_array_equal(one["u"][~needed_more], full["u"][~needed_more])
    force = tight.predict(o)[0]
    assert np.all((force >= 0) & (force <= FY_MAX))
    assert tight.budget_hits == 2 * needed_more.sum()  # predict plans again: counted again


def test_no_osqp_fallback_and_no_budget_hit_on_a_validation_episode():
    """The default controllers on a validation road: every box QP solved by the active-set
    method (no OSQP fallback) and every decision's signs settled within the budget."""
    for kw in ({}, {"preview": True}):
        mpc = MPC(**kw)
        evaluate(mpc, n_roads=1, seed=VALIDATION_SEED, episode_seconds=2.0)
        assert (mpc.fallbacks, mpc.budget_hits) == (0, 0), kw
        assert mpc.qp_solves > 0

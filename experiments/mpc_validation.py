"""Validation sweep behind :class:`agents.controllers.mpc.MPC`'s defaults: formulation, horizon,
force weight and terminal cost, on validation roads only (seeds ``VALIDATION_SEED`` +
``0 .. n_roads-1``), with the decision time of each setting.

    python -m experiments.mpc_validation [n_roads]   # default 20; 42 settings, ~3 min

Prints first how far the discrete unconstrained design is from ClippedLQR's continuous one
(:func:`lqr_limit`), then one Markdown row per setting: mean return, RMS body acceleration /
tire load / travel, the mean wall time of one batched ``predict`` (all cars at once; the env's
time not counted), the QP solves per car and decision, and how many box QPs went to OSQP
because the active-set method had not converged.
"""

from __future__ import annotations

import sys
import time

import gymnasium as gym
import numpy as np

import mr_suspension_env
from agents import seeds
from agents.controllers.baselines import ClippedLQR, Skyhook
from agents.controllers.mpc import MPC
from agents.evaluation.episodes import evaluate
from mr_suspension_env import model
from mr_suspension_env.params import QuarterCarParams, RoadParams

# Every setting spells out the choices that later became defaults, so rows do not move when a
# default does. "sampled"/"riccati" rows: the first sweep; "mean"/"passive": the second.
_A = {"stage_cost": "sampled", "terminal": "riccati"}
_B = {"stage_cost": "mean", "terminal": "riccati"}
_C = {"stage_cost": "mean", "terminal": "passive"}
SETTINGS = [
    ("causal", dict(formulation="clipped", horizon=10, r_force=0.3, **_A)),
    ("causal", dict(formulation="clipped", horizon=10, r_force=1.0, **_A)),
    ("causal", dict(formulation="clipped", horizon=10, r_force=3.0, **_A)),
    ("causal", dict(formulation="sqp", horizon=10, r_force=1.0, **_A)),
    ("causal", dict(formulation="sqp", horizon=20, r_force=1.0, **_A)),
    ("causal", dict(formulation="sqp", horizon=40, r_force=1.0, **_A)),
    (
        "causal",
        dict(formulation="sqp", horizon=40, r_force=1.0, stage_cost="sampled", terminal="passive"),
    ),
    ("causal", dict(formulation="sqp", horizon=20, r_force=1.0, road_expectation="zero", **_A)),
    ("causal", dict(formulation="clipped", horizon=20, r_force=0.3, **_B)),
    ("causal", dict(formulation="clipped", horizon=20, r_force=1.0, **_B)),
    ("causal", dict(formulation="sqp", horizon=10, r_force=1.0, **_B)),
    ("causal", dict(formulation="sqp", horizon=20, r_force=0.3, **_B)),
    ("causal", dict(formulation="sqp", horizon=20, r_force=0.6, **_B)),
    ("causal", dict(formulation="sqp", horizon=20, r_force=1.0, **_B)),
    ("causal", dict(formulation="sqp", horizon=20, r_force=1.5, **_B)),
    ("causal", dict(formulation="sqp", horizon=20, r_force=3.0, **_B)),
    ("causal", dict(formulation="sqp", horizon=40, r_force=1.0, **_B)),
    ("causal", dict(formulation="sqp", horizon=10, r_force=0.0, **_C)),
    ("causal", dict(formulation="sqp", horizon=10, r_force=1.0, **_C)),
    ("causal", dict(formulation="sqp", horizon=10, r_force=1.0, sign_start="passive", **_C)),
    ("causal", dict(formulation="sqp", horizon=20, r_force=1.0, **_C)),
    ("causal", dict(formulation="sqp", horizon=40, r_force=1.0, **_C)),
    ("causal", dict(formulation="sqp", horizon=20, r_force=1.0, road_expectation="zero", **_C)),
    ("preview", dict(formulation="clipped", horizon=40, r_force=1.0, **_A)),
    ("preview", dict(formulation="sqp", horizon=20, r_force=1.0, **_A)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=0.3, **_A)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=1.0, **_A)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=3.0, **_A)),
    (
        "preview",
        dict(formulation="sqp", horizon=40, r_force=1.0, stage_cost="sampled", terminal="passive"),
    ),
    ("preview", dict(formulation="sqp", horizon=60, r_force=1.0, **_A)),
    ("preview", dict(formulation="clipped", horizon=40, r_force=1.0, **_B)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=0.3, **_B)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=0.6, **_B)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=1.0, **_B)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=1.5, **_B)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=3.0, **_B)),
    ("preview", dict(formulation="sqp", horizon=60, r_force=1.0, **_B)),
    ("preview", dict(formulation="sqp", horizon=20, r_force=1.0, **_C)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=0.0, **_C)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=1.0, **_C)),
    ("preview", dict(formulation="sqp", horizon=40, r_force=1.0, sign_start="passive", **_C)),
    ("preview", dict(formulation="sqp", horizon=60, r_force=1.0, **_C)),
]


class _Timed:
    """``predict`` of a policy with its wall time summed."""

    def __init__(self, policy) -> None:
        self.policy, self.seconds, self.calls = policy, 0.0, 0
        self.env_kwargs = getattr(policy, "env_kwargs", {})

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        t = time.perf_counter()
        out = self.policy.predict(obs, state, episode_start, deterministic)
        self.seconds += time.perf_counter() - t
        self.calls += 1
        return out


def lqr_limit() -> None:
    """How far the discrete design at the control period is from ClippedLQR's continuous one:
    relative distance of the unconstrained forces (``MPC(formulation="clipped",
    terminal="riccati", r_force=1)``, no road term) on 200 states of a validation episode."""
    envs = gym.make_vec(mr_suspension_env.ENV_ID, num_envs=1)
    obs, _ = envs.reset(seed=seeds.VALIDATION_SEED)
    lqr, states = ClippedLQR(), []
    for _ in range(200):
        states.append(obs[0].astype(np.float64))
        obs, *_ = envs.step(lqr.predict(obs)[0])
    envs.close()
    states = np.array(states)
    ref = lqr.desired_force(states)
    print("| control period (ms) | sampled stage cost | period-mean stage cost |")
    print("|---:|---:|---:|")
    for h in (5e-3, 1e-3, 2e-4, 1e-4):
        cells = []
        for stage in ("sampled", "mean"):
            m = MPC(
                horizon=1, formulation="clipped", terminal="riccati", r_force=1.0,
                road_expectation="zero", stage_cost=stage, control_dt=h,
            )  # fmt: skip
            u = m.plan(states)["u"][:, 0]
            cells.append(f"{np.linalg.norm(u - ref) / np.linalg.norm(ref):.4f}")
        print(f"| {1e3 * h:g} | " + " | ".join(cells) + " |")
    print()


def elevation_estimate() -> None:
    """How much of the road elevation the observation tells (the causal road expectation's
    ``E[y | z] = g' z``), in the passive car's stationary distribution on the design road."""
    p, road = QuarterCarParams(), RoadParams()
    P = model.stationary_covariance(p, road.decay_rate, road.diffusion)
    g = MPC()._elevation_estimate()
    T = np.zeros((6, 7))  # z = T [X; y], the coordinates of relative_state_space
    T[:3, :3] = np.eye(3)
    T[3, [4, 3]], T[4, [5, 3]], T[5, [3, 6]] = (1.0, -1.0), (1.0, -1.0), (1.0, -1.0)
    explained = g @ T @ P @ T.T @ g
    print(
        f"RMS of y: {1e3 * np.sqrt(P[6, 6]):.1f} mm; of E[y | z]: {1e3 * np.sqrt(explained):.1f}"
        f" mm ({100 * explained / P[6, 6]:.1f} % of the variance); expected drift a E[y | z]:"
        f" {1e3 * road.decay_rate * np.sqrt(explained):.1f} mm/s RMS\n"
    )


def main(n_roads: int = 20) -> None:
    seed = seeds.check("validation", seeds.VALIDATION_SEED, n_roads, name="n_roads")
    print("Distance of the discrete unconstrained LQR force from ClippedLQR's\n")
    lqr_limit()
    elevation_estimate()
    print(f"validation roads: seeds {seed}..{seed + n_roads - 1}\n")
    print(
        "| controller | settings | return | body acc (m/s²) | tire load (N) | travel (mm) "
        "| ms per batched decision | QP solves per car-decision | OSQP fallbacks |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    rows = [("skyhook", {}, Skyhook()), ("clipped_lqr", {}, ClippedLQR())]
    rows += [(f"MPC {kind}", kw, MPC(preview=kind == "preview", **kw)) for kind, kw in SETTINGS]
    for name, kw, policy in rows:
        timed = _Timed(policy)
        r = evaluate(timed, n_roads=n_roads, seed=seed)
        solves = getattr(policy, "qp_solves", 0) / max(timed.calls * n_roads, 1)
        text = ", ".join(f"{k}={v}" for k, v in kw.items())
        print(
            f"| {name} | {text} | {r['mean_return']:.1f} | {r['rms_body_acc']:.4f} "
            f"| {r['rms_tire_load']:.1f} | {1e3 * r['rms_susp_defl']:.3f} "
            f"| {1e3 * timed.seconds / timed.calls:.2f} | {solves:.2f} "
            f"| {getattr(policy, 'fallbacks', 0)} |",
            flush=True,
        )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))

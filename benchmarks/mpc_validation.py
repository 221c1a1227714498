"""Validation sweep behind :class:`agents.mpc.MPC`'s defaults: formulation, horizon, force
weight and terminal cost, on validation roads only (seeds ``VALIDATION_SEED`` +
``0 .. n_roads-1``), with the decision time of each setting.

    python -m benchmarks.mpc_validation [n_roads]   # default 20; 38 settings, ~10 min

Prints one Markdown row per setting: mean return, RMS body acceleration / tire load / travel
and the mean wall time per decision of the batched run (all cars at once; CPU time of
``predict`` only, not the env's).
"""

from __future__ import annotations

import sys
import time

from agents import seeds
from agents.baselines import ClippedLQR, Skyhook
from agents.evaluate import evaluate
from agents.mpc import MPC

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
    ("causal", dict(formulation="sqp", horizon=10, r_force=1.0, **_C)),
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
    ("preview", dict(formulation="sqp", horizon=40, r_force=1.0, **_C)),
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


def main(n_roads: int = 20) -> None:
    seed = seeds.check("validation", seeds.VALIDATION_SEED, n_roads, name="n_roads")
    print(f"validation roads: seeds {seed}..{seed + n_roads - 1}\n")
    print(
        "| controller | settings | return | body acc (m/s²) | tire load (N) | travel (mm) "
        "| ms per batched decision | QP solves per car-decision |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|")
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
            f"| {1e3 * timed.seconds / timed.calls:.2f} | {solves:.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))

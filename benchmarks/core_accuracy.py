"""Sample-by-sample accuracy of the physics core at its default settings.

Run ``python -m benchmarks.core_accuracy`` (``make bench`` runs it too). The reference is an
independent solution of the same equations (paper eqs. 2-6) with the standard implicit
(Moreau) time stepping of Coulomb friction at a 10 us step, written here and sharing only the
state-space matrices with the package. Both see the same road: an ISO 8608 class C road at
20 m/s sampled at the default 1 ms physics step and linear in between (which is the env's road
model). Every 5 ms control instant is compared. Two errors per signal: the norm
``||x - x_ref|| / ||x_ref||`` over the whole record (so an error in *when* the damper sticks
counts, which an RMS comparison would hide), and the largest single-sample error
``max |x - x_ref| / rms(x_ref)``, which a longer record cannot dilute. Both depend on the
record length (``--seconds``), which the table states.

Scenarios: an open-loop yield-force sequence (0, 150, 400, 900, 1500 N, each held 50 ms, over
and over), closed-loop sky-hook (paper eq. 17; each solution feeds its own state back), and the
shipped specialist (SAC) in the loop. Prints a table and writes
``results/bench/core_accuracy.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numba
import numpy as np
import scipy.linalg

from mr_suspension_env import QuarterCarParams, RoadParams, model, road
from mr_suspension_env._core import OBS

OUT_DIR = Path("results/bench")
SIGNALS = ("body_acc", "susp_defl", "tire_load", "mr_force")
SEQUENCE = (0.0, 150.0, 400.0, 900.0, 1500.0)


def _reference_matrices(p: QuarterCarParams, dt: float):
    A, B, C, D = model.state_space(p)
    M = np.zeros((9, 9))
    M[:6, :6], M[:6, 6], M[:6, 7], M[7, 8] = A, B[:, 0], B[:, 1], 1.0
    E = scipy.linalg.expm(M * dt)
    g1 = E[:6, 8] / dt
    return E[:6, :6].copy(), E[:6, 6].copy(), E[:6, 7] - g1, g1.copy(), C.copy(), D.copy()


@numba.njit(cache=True)
def _moreau_period(phi, gf, g0, g1, x, fy, y0, y1, n):  # pragma: no cover - compiled
    """``n`` implicit Coulomb steps (road linear from ``y0`` to ``y1``); returns the force of
    the last one. F is chosen so that the end relative velocity lies in Sgn-consistency with
    it: ``v_end = v_free + w F``, ``F = clip(-v_free / w, -Fy, Fy)``."""
    w = gf[1] - gf[0]
    f = 0.0
    free = np.empty(6)
    for s in range(n):
        ya = y0 + (y1 - y0) * s / n
        yb = y0 + (y1 - y0) * (s + 1) / n
        for j in range(6):
            acc = g0[j] * ya + g1[j] * yb
            for q in range(6):
                acc += phi[j, q] * x[q]
            free[j] = acc
        f = min(max(-(free[1] - free[0]) / w, -fy), fy)
        for j in range(6):
            x[j] = free[j] + gf[j] * f
    return f


def _skyhook(body_vel: float, rel_vel: float, c_sky: float = 2000.0) -> float:
    return c_sky * abs(body_vel) if body_vel * rel_vel >= 0 else 0.0


def run(seconds: float = 10.0, seed: int = 2000, policies: dict | None = None) -> dict:
    """Errors of the core (defaults: 5 ms control, 1 ms physics) against the 10 us reference."""
    p, rp = QuarterCarParams(), RoadParams()
    control_dt, physics_dt, ref_dt = 0.005, 0.001, 1e-5
    n_sub, n_ref = round(control_dt / physics_dt), round(physics_dt / ref_dt)
    steps = round(seconds / control_dt)
    rng = np.random.default_rng(seed)
    y = road.iso8608_road(rp, physics_dt, steps * n_sub + 1, rng)
    gain, chol = model.settled_distribution(p, rp.decay_rate, rp.diffusion)
    x0 = model.settle(gain, chol, y[:1], rng.standard_normal((1, 6)))[0]
    disc = model.discretize(p, physics_dt)
    phi, gf, g0, g1, C, D = _reference_matrices(p, ref_dt)
    scenarios = {
        "open loop": lambda k, obs: SEQUENCE[(k * 5 // 50) % len(SEQUENCE)],
        "sky-hook": lambda k, obs: _skyhook(obs[OBS.body_vel], obs[OBS.susp_vel]),
    }

    def observation(x, y, f):  # the env's observation of state x, road y, MR force f
        o = np.empty(OBS.size, np.float32)
        o[OBS.body_vel], o[OBS.wheel_vel], o[OBS.motor_vel] = x[1], x[0], x[2]
        o[OBS.susp_defl], o[OBS.susp_vel], o[OBS.motor_defl] = x[4] - x[3], x[1] - x[0], x[5] - x[3]
        o[OBS.tire_defl], o[OBS.mr_force] = x[3] - y, f
        o[OBS.body_acc] = C[0] @ x + D[0, 0] * f + D[0, 1] * y
        return o

    scenarios.update(policies or {})
    results = {}
    for name, controller in scenarios.items():
        x, xr = np.array([x0]), x0.copy()
        ys = np.zeros(1)
        got = {s: np.empty(steps) for s in SIGNALS}
        ref = {s: np.empty(steps) for s in SIGNALS}
        fr, f = 0.0, 0.0
        t0 = time.perf_counter()
        for k in range(steps):
            # each solution's controller sees its own state
            obs, obs_r = observation(x[0], y[k * n_sub], f), observation(xr, y[k * n_sub], fr)
            cmd, cmd_r = controller(k, obs), controller(k, obs_r)
            seg = y[k * n_sub : (k + 1) * n_sub + 1]
            out = model.advance(disc, x, ys, np.array([cmd]), seg[None])[0]
            for s in range(n_sub):
                fr = _moreau_period(phi, gf, g0, g1, xr, cmd_r, seg[s], seg[s + 1], n_ref)
            yr = seg[-1]
            got["body_acc"][k] = out[model.OUTPUT.body_acc]
            got["susp_defl"][k] = out[model.OUTPUT.susp_defl]
            got["tire_load"][k] = p.k1 * out[model.OUTPUT.tire_defl]
            got["mr_force"][k] = f = out[model.OUTPUT.mr_force]
            ref["body_acc"][k] = C[0] @ xr + D[0, 0] * fr + D[0, 1] * yr
            ref["susp_defl"][k] = xr[4] - xr[3]
            ref["tire_load"][k] = p.k1 * (xr[3] - yr)
            ref["mr_force"][k] = fr
        results[name] = {
            s: float(np.linalg.norm(got[s] - ref[s]) / np.linalg.norm(ref[s])) for s in SIGNALS
        }
        for s in SIGNALS:
            rms = np.sqrt(np.mean(ref[s] ** 2))
            results[name][f"{s}_max"] = float(np.max(np.abs(got[s] - ref[s])) / rms)
        results[name]["seconds"] = time.perf_counter() - t0
    return results


def shipped_policy():
    try:
        import agents
    except ImportError:  # pragma: no cover - the training extras are optional
        return {}
    try:
        # the SAC specialist: its forces are the least smooth of the shipped policies
        policy = agents.load_pretrained("specialist")
    except (FileNotFoundError, ImportError):  # pragma: no cover
        return {}

    def act(k, obs):
        return float(np.clip(policy.predict(obs[None])[0][0, 0], 0.0, 12923.0))

    return {"shipped specialist": act}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--seconds", type=float, default=10.0, help="record length, s (default 10)")
    ap.add_argument("--seed", type=int, default=2000, help="road seed (default 2000)")
    args = ap.parse_args(argv)
    res = run(args.seconds, args.seed, shipped_policy())
    lines = [
        f"Record {args.seconds:g} s, road seed {args.seed}; each cell: error norm over the "
        "record / largest single-sample error over the reference RMS",
        "",
        "| scenario | body acc | susp. defl. | tire load | MR force |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, r in res.items():
        cells = " | ".join(f"{100 * r[s]:.3f} % / {100 * r[s + '_max']:.2f} %" for s in SIGNALS)
        lines.append(f"| {name} | {cells} |")
    print("\n".join(lines))
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    (OUT_DIR / "core_accuracy.json").write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

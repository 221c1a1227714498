"""Sample-by-sample accuracy of the Bouc-Wen car (``damper="bouc_wen"``) at a physics step.

Run ``python -m benchmarks.bouc_wen_accuracy`` (``--seconds``, ``--seeds``, ``--dt`` to
change the record, the roads and the steps tested). The reference is the same env at a much
finer physics step (``--ref-dt``, default 0.02 ms), whose own convergence is printed: the
reference against a run at twice its step. Every run sees the same road (an ISO 8608 class C
road at 20 m/s sampled at 1 ms and linear in between, the env's road model, replayed as a
profile so that every physics step sees the same piecewise-linear road), the same start
(drawn from the reset seed, independent of the physics step) and the same open-loop command
sequence, one value held per 5 ms control period:

* ``random``: uniform in ``[0, max_yield_force]``, a new value every period (a switching
  command: a yield transition of the damper in most periods);
* ``3 kN``: constant; ``0``: zero command (the passive car).

The error of a signal (body acceleration, dynamic tire load, suspension travel, each 5 ms
sample) is ``||x - x_ref|| / ||x_ref||`` over the record (the norm error of
``benchmarks.core_accuracy``), and the largest single-sample error ``max |x - x_ref|`` over the
reference's RMS. Several seeds are pooled (norms over all samples of all seeds).
"""

from __future__ import annotations

import argparse

import numpy as np

from mr_suspension_env import QuarterCarParams, RoadParams, road
from mr_suspension_env.env import MRQuarterCarEnv

KEYS = ("body_acc", "tire_load", "susp_defl")
LABELS = ("body acc", "tire load", "travel")
SPEED = 20.0
ROAD_DT = 1e-3  # the road's sample spacing in time, s (linear in between)
CONTROL_DT = 0.005


def commands(kind: str, steps: int, seed: int) -> np.ndarray:
    """The open-loop command sequence ``kind`` (one yield force per period, N)."""
    fy_max = QuarterCarParams().max_yield_force
    if kind == "random":
        return np.random.default_rng(10_000 + seed).uniform(0.0, fy_max, steps)
    if kind == "3 kN":
        return np.full(steps, 3000.0)
    if kind == "0":
        return np.zeros(steps)
    raise ValueError(f"command must be one of 'random', '3 kN', '0', got {kind!r}")


def profile(seconds: float, seed: int) -> np.ndarray:
    """A class C road at ``SPEED`` sampled every ``ROAD_DT`` (a little longer than needed)."""
    n = round(seconds / ROAD_DT) + 20
    return road.iso8608_road(RoadParams(road_class="C"), ROAD_DT, n, np.random.default_rng(seed))


def run(physics_dt: float, cmd: np.ndarray, prof: np.ndarray, seed: int = 0) -> np.ndarray:
    """Signals ``KEYS`` at each control instant, shape (steps, 3), for a physics step."""
    seconds = cmd.size * CONTROL_DT
    env = MRQuarterCarEnv(
        damper="bouc_wen", physics_dt=physics_dt, speed=SPEED, episode_seconds=seconds
    )
    env.reset(seed=seed, options={"road_profile": prof, "road_spacing": SPEED * ROAD_DT})
    out = np.empty((cmd.size, len(KEYS)))
    for k, c in enumerate(cmd):
        info = env.step([c])[4]
        out[k] = [info[key] for key in KEYS]
    return out


def errors(got: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(norm error, largest sample error over the RMS) per signal, pooled over axis 0."""
    err = got - ref
    rms = np.sqrt(np.mean(ref**2, axis=0))
    return np.linalg.norm(err, axis=0) / np.linalg.norm(ref, axis=0), np.max(
        np.abs(err), axis=0
    ) / rms


def measure(seconds, seeds, dts, ref_dt, kinds):
    steps = round(seconds / CONTROL_DT)
    rows = []
    for kind in kinds:
        runs: dict[float, list] = {}
        for seed in seeds:
            prof = profile(seconds, seed)
            cmd = commands(kind, steps, seed)
            for dt in (ref_dt, 2 * ref_dt, *dts):
                runs.setdefault(dt, []).append(run(dt, cmd, prof, seed))
        ref = np.concatenate(runs[ref_dt])
        for dt in (2 * ref_dt, *dts):
            norm, peak = errors(np.concatenate(runs[dt]), ref)
            rows.append((kind, dt, norm, peak))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--seconds", type=float, default=2.0, help="record length, s (default 2)")
    ap.add_argument("--seeds", type=int, default=2, help="roads (seeds 0..n-1, default 2)")
    ap.add_argument(
        "--dt", type=float, nargs="+", default=[1e-3, 5e-4, 2.5e-4], help="physics steps, s"
    )
    ap.add_argument("--ref-dt", type=float, default=2e-5, help="reference physics step, s")
    ap.add_argument(
        "--command", nargs="+", default=["random", "3 kN", "0"], help="command sequences"
    )
    args = ap.parse_args(argv)
    rows = measure(args.seconds, range(args.seeds), args.dt, args.ref_dt, args.command)
    print(
        f"{args.seconds:g} s x {args.seeds} roads (class C, 20 m/s), reference "
        f"{1e3 * args.ref_dt:g} ms; norm error (largest sample / RMS)"
    )
    print("| command | physics_dt | " + " | ".join(LABELS) + " |")
    print("|---|---:|" + "---:|" * len(LABELS))
    for kind, dt, norm, peak in rows:
        pairs = zip(norm, peak, strict=True)
        cells = " | ".join(f"{100 * n:.3g} % ({100 * m:.3g} %)" for n, m in pairs)
        print(f"| {kind} | {1e3 * dt:g} ms | {cells} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""A fingerprint of the env's trajectories, to check that a change to the core leaves them
the same bit for bit.

    python benchmarks/trajectory_hash.py                              # this checkout
    PYTHONPATH=<older checkout> python benchmarks/trajectory_hash.py  # the package there

Self-contained (Gymnasium and the env only), so it runs against an older checkout of the
package too.

Steps ``gym.make_vec`` batches of cars under several car, road and timing settings and three
command laws (uniform random, a sky-hook-like law of the observation, and a square wave
between 0 and Fy_max), with autoresets, and prints a SHA-256 of every observation, reward and
MR force per setting. Two checkouts that print the same lines step the same trajectories
(one thread, so that the split over threads is not what is compared).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib

import gymnasium as gym
import numpy as np

import mr_suspension_env
from mr_suspension_env import QuarterCarParams

CARS = 256


def _settings() -> dict[str, dict]:
    p = QuarterCarParams()
    return {
        "default": {},
        "class E, 30 m/s": {"road_class": "E", "speed": 30.0},
        "2 s episodes": {"episode_seconds": 2.0},
        "15 ms MR lag": {"params": dataclasses.replace(p, mr_time_constant=0.015)},
        "5 ms MR lag, class D": {
            "params": dataclasses.replace(p, mr_time_constant=0.005),
            "road_class": "D",
        },
        "masses x1.2": {"params": p.scaled(mass=1.2)},
        "stiffnesses x0.8": {"params": p.scaled(stiffness=0.8)},
        "physics_dt 0.5 ms": {"physics_dt": 5e-4},
        "control_dt 10 ms": {"control_dt": 0.01},
        "class A, 5 m/s": {"road_class": "A", "speed": 5.0},
    }


def _command(law: str, t: int, obs: np.ndarray, rng, fmax: float) -> np.ndarray:
    if law == "random":
        return rng.uniform(0.0, fmax, len(obs))
    if law == "sky-hook-like":  # body velocity times the sign of the relative velocity
        return np.clip(2000.0 * obs[:, 0] * np.sign(obs[:, 4]), 0.0, fmax)
    return np.full(len(obs), fmax if (t // 7) % 2 else 0.0)  # square wave, 35 ms halves


def fingerprint(kwargs: dict, periods: int) -> str:
    h = hashlib.sha256()
    for law in ("random", "sky-hook-like", "square wave"):
        env = gym.make_vec(
            mr_suspension_env.ENV_ID,
            num_envs=CARS,
            vectorization_mode="vector_entry_point",
            **kwargs,
        )
        obs, _ = env.reset(seed=123)
        rng = np.random.default_rng(5)
        fmax = float(env.single_action_space.high[0])
        for t in range(periods):
            command = _command(law, t, obs, rng, fmax).astype(np.float32)
            obs, reward, _, _, info = env.step(command)
            for a in (obs, reward, info["mr_force"]):
                h.update(np.ascontiguousarray(a).tobytes())
        env.close()
    return h.hexdigest()[:16]


def main(argv=None) -> dict[str, str]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--periods", type=int, default=1500, help="control periods (default 1500)")
    args = ap.parse_args(argv)
    if args.periods < 1:
        raise SystemExit(f"--periods must be >= 1, got {args.periods}")
    mr_suspension_env.set_num_threads(1)
    print(f"# {mr_suspension_env.__file__}")
    out = {}
    for name, kwargs in _settings().items():
        out[name] = fingerprint(kwargs, args.periods)
        print(f"{name}: {out[name]}", flush=True)
    return out


if __name__ == "__main__":
    main()

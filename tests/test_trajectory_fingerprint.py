"""Trajectory fingerprints: a change to the core must leave the env's trajectories the same
bit for bit.

Steps ``gym.make_vec`` batches of cars under several car, road and timing settings and three
command laws (uniform random, a sky-hook-like law of the observation, and a square wave
between 0 and Fy_max), with autoresets, and compares a SHA-256 of every observation, reward
and MR force per setting with the one the code before the restructuring (commit 5877e3f) stepped.

A fingerprint depends on the floating-point code the compiler and numpy's CPU dispatch emit,
so the hashes are pinned per build (x86_64, numpy 2.4.6, numba 0.68.1, llvmlite 0.50.0) and
per class of CPU: ``"avx2"`` (AVX2 without AVX-512; taken on AMD EPYC machines, LLVM host
CPUs znver1 and znver3, where the two give the same hashes) and ``"other"`` (every other CPU: taken
on an earlier development machine whose CPU was not recorded, and matched by CI's since; a
third kind of CPU may need its own table). On another build the tests skip, naming the
difference, instead of failing on a trajectory that may be right.
"""

from __future__ import annotations

import dataclasses
import hashlib
import platform

import gymnasium as gym
import llvmlite
import numba
import numpy as np
import pytest

import mr_suspension_env
from mr_suspension_env import QuarterCarParams

PINNED_BUILD = {
    "machine": "x86_64",
    "numpy": "2.4.6",
    "numba": "0.68.1",
    "llvmlite": "0.50.0",
}


def _build() -> dict[str, str]:
    return {
        "machine": platform.machine(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
    }


def cpu_class() -> str:
    """``"avx2"`` for an x86_64 CPU with AVX2 and FMA but no AVX-512, else ``"other"``."""
    features = np._core._multiarray_umath.__cpu_features__
    avx2 = features.get("AVX2") and features.get("FMA3") and not features.get("AVX512F")
    return "avx2" if avx2 else "other"


def _skip_other_build() -> None:
    build = _build()
    if build != PINNED_BUILD:
        pytest.skip(f"fingerprints are pinned for {PINNED_BUILD}, not {build}")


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
        # fast: 0.25 s episodes reset within a few hundred periods
        "0.25 s episodes, class E, 30 m/s": {
            "episode_seconds": 0.25,
            "road_class": "E",
            "speed": 30.0,
        },
    }


def _command(law: str, t: int, obs: np.ndarray, rng, fmax: float) -> np.ndarray:
    if law == "random":
        return rng.uniform(0.0, fmax, len(obs))
    if law == "sky-hook-like":  # body velocity times the sign of the relative velocity
        return np.clip(2000.0 * obs[:, 0] * np.sign(obs[:, 4]), 0.0, fmax)
    return np.full(len(obs), fmax if (t // 7) % 2 else 0.0)  # square wave, 35 ms halves


def fingerprint(kwargs: dict, periods: int, cars: int) -> str:
    h = hashlib.sha256()
    for law in ("random", "sky-hook-like", "square wave"):
        env = gym.make_vec(
            mr_suspension_env.ENV_ID,
            num_envs=cars,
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


# 64 cars, 120 periods: fingerprint() run on commit 5877e3f (before the restructuring)
FAST = {
    "other": {
        "default": "7db32c8ce6897647",
        "15 ms MR lag": "09d4e3dce68d7a6a",
        "0.25 s episodes, class E, 30 m/s": "2040a9bc292b2cc5",
    },
    "avx2": {
        "default": "1faa4e51aeb7e69d",
        "15 ms MR lag": "59ae0961bf988d4a",
        "0.25 s episodes, class E, 30 m/s": "1d739533339c0c90",
    },
}

# 256 cars, 600 periods, on commit 5877e3f: "other" by `python benchmarks/trajectory_hash.py
# --periods 600` (the script this test replaces; fingerprint() gives the same hashes), "avx2"
# by fingerprint()
FULL = {
    "other": {
        "default": "c3a521b858d45555",
        "class E, 30 m/s": "a05b6fbb23df353e",
        "2 s episodes": "7b6e1d88f772b00a",
        "15 ms MR lag": "dd0da74d0eac5400",
        "5 ms MR lag, class D": "679205d3017b7cc1",
        "masses x1.2": "4de1412783c3d8ed",
        "stiffnesses x0.8": "a9f821ac3e45c48b",
        "physics_dt 0.5 ms": "aa8f46bdd73eac88",
        "control_dt 10 ms": "6b8e50974c7bec0e",
        "class A, 5 m/s": "73e95e4a39c48d9e",
    },
    "avx2": {
        "15 ms MR lag": "c5bce18ab628e910",
        "2 s episodes": "442f292c81fc0c68",
        "5 ms MR lag, class D": "fd796cd4c19ac5df",
        "class A, 5 m/s": "2fd9eeff79ca990c",
        "class E, 30 m/s": "df8e78d690a85ac3",
        "control_dt 10 ms": "9252847e1186f39d",
        "default": "ce82658f1f6d0aa9",
        "masses x1.2": "883616e15af78f70",
        "physics_dt 0.5 ms": "a666b8b7097374d0",
        "stiffnesses x0.8": "76304cf0cc20a5c9",
    },
}


@pytest.mark.parametrize("name", sorted(FAST["other"]))
def test_fast_fingerprints(name):
    _skip_other_build()
    pinned = FAST[cpu_class()][name]
    assert fingerprint(_settings()[name], periods=120, cars=64) == pinned, cpu_class()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(FULL["other"]))
def test_full_fingerprints(name):
    _skip_other_build()
    pinned = FULL[cpu_class()][name]
    assert fingerprint(_settings()[name], periods=600, cars=256) == pinned, cpu_class()

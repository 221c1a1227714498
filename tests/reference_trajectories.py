"""The stored reference trajectories of ``MRQuarterCar-v0`` and the comparison with them.

``tests/test_reference_trajectories.py`` steps the settings below and compares them with
``tests/data/reference_trajectories.npz`` (see its docstring for the tolerance and for when
regenerating the file is legitimate). From the repository root::

    python -m tests.reference_trajectories           # compare, print the deviation table
    python -m tests.reference_trajectories --write   # regenerate the stored file

Every setting is stepped as a ``gym.make_vec`` batch of ``CARS`` cars reset with seed 123
(car ``i`` is the scalar env with seed ``123 + i``) for ``PERIODS`` control periods under each
of three command laws (uniform random, a sky-hook-like law of the observation, a square wave
between 0 and ``Fy_max``), autoresets included; the cars ``STORED_CARS`` are stored. The
protocol is that of the SHA-256 trajectory fingerprints this file replaced, so their
trajectories are these.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import mr_suspension_env
from mr_suspension_env import QuarterCarParams
from mr_suspension_env.env import OBSERVATION_NAMES

PATH = Path(__file__).parent / "data" / "reference_trajectories.npz"
CARS = 64
PERIODS = 120
STORED_CARS = (0, 31, 63)
SEED = 123
LAWS = ("random", "sky-hook-like", "square wave")
# float64 info rows stored besides the observation (float32) and the reward (float64)
INFO_ROWS = ("body_acc", "tire_load", "susp_defl", "yield_force", "mr_force")
QUANTITIES = ("obs", "reward", *INFO_ROWS)

# The comparison's tolerance relative to each stored quantity's RMS (the observation: each
# entry's), by damper: ``atol = TOL[damper] * rms``. Derived (from the spread measured over
# OpenBLAS's kernels, with margin) in tests/test_reference_trajectories.py's docstring.
TOL = {"bingham": 3e-11, "bouc_wen": 3e-7}
# A float32 observation entry moves by one unit in the last place when the float64 value it
# is rounded from crosses a rounding boundary, however small the float64 change: allowed on
# top of TOL * rms (two units of float32's epsilon relative to the stored value cover it).
OBS_RTOL = 2 * float(np.finfo(np.float32).eps)


def settings() -> dict[str, dict]:
    """The stored settings: name -> ``gym.make_vec`` keyword arguments."""
    p = QuarterCarParams()
    short = {"episode_seconds": 0.25, "road_class": "E", "speed": 30.0}  # 50 periods
    return {
        "default": {},
        "mr_lag_15ms": {"params": dataclasses.replace(p, mr_time_constant=0.015)},
        # two autoresets in 120 periods (Gymnasium's next-step mode)
        "short_episodes_class_E_30mps": short,
        "bouc_wen": {"damper": "bouc_wen"},
        "bouc_wen_short_episodes_class_E_30mps": {"damper": "bouc_wen", **short},
    }


def tolerance(name: str) -> float:
    """The tolerance (relative to RMS) of setting ``name``: its damper's."""
    return TOL[settings()[name].get("damper", "bingham")]


def _command(law: str, t: int, obs: np.ndarray, rng, fmax: float) -> np.ndarray:
    if law == "random":
        return rng.uniform(0.0, fmax, len(obs))
    if law == "sky-hook-like":  # body velocity times the sign of the relative velocity
        return np.clip(2000.0 * obs[:, 0] * np.sign(obs[:, 4]), 0.0, fmax)
    return np.full(len(obs), fmax if (t // 7) % 2 else 0.0)  # square wave, 35 ms halves


def run(kwargs: dict, cars: int = CARS, periods: int = PERIODS, stored=STORED_CARS):
    """One setting's record: quantity -> array of shape ``(laws, periods, stored cars)``
    (the observation: ``(..., 9)``), every car if ``stored`` is None."""
    keep = slice(None) if stored is None else list(stored)
    record = {q: [] for q in QUANTITIES}
    for law in LAWS:
        env = gym.make_vec(
            mr_suspension_env.ENV_ID,
            num_envs=cars,
            vectorization_mode="vector_entry_point",
            **kwargs,
        )
        obs, _ = env.reset(seed=SEED)
        rng = np.random.default_rng(5)
        fmax = float(env.single_action_space.high[0])
        rows = {q: [] for q in QUANTITIES}
        for t in range(periods):
            command = _command(law, t, obs, rng, fmax).astype(np.float32)
            obs, reward, _, _, info = env.step(command)
            rows["obs"].append(obs[keep])
            rows["reward"].append(reward[keep])
            for q in INFO_ROWS:
                rows[q].append(info[q][keep])
        env.close()
        for q in QUANTITIES:
            record[q].append(np.array(rows[q]))
    return {q: np.array(v) for q, v in record.items()}


def run_all(overrides: dict | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Every setting's record; ``overrides`` are added to every setting's arguments."""
    return {name: run({**kw, **(overrides or {})}) for name, kw in settings().items()}


def write(path: Path = PATH) -> None:
    records = run_all()
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path, **{f"{name}.{q}": a for name, rec in records.items() for q, a in rec.items()}
    )


def load(path: Path = PATH) -> dict[str, dict[str, np.ndarray]]:
    records: dict[str, dict[str, np.ndarray]] = {}
    with np.load(path) as data:
        for key in data.files:
            name, q = key.split(".")
            records.setdefault(name, {})[q] = data[key]
    return records


def rms(reference: np.ndarray) -> np.ndarray:
    """The scale of a stored quantity: its RMS over laws, periods and cars (the
    observation's per entry)."""
    return np.sqrt(np.mean(np.square(reference, dtype=np.float64), axis=(0, 1, 2)))


def deviation(reference: np.ndarray, actual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(largest |actual - reference|, the same over the quantity's RMS)``, the observation's
    per entry."""
    diff = np.abs(actual.astype(np.float64) - reference.astype(np.float64))
    worst = diff.max(axis=(0, 1, 2))
    return worst, worst / rms(reference)


def assert_close(reference: np.ndarray, actual: np.ndarray, quantity: str, tol: float):
    """``np.testing.assert_allclose`` at ``atol = tol * rms`` of the stored quantity, the
    observation entry by entry, each with its own RMS and ``rtol = OBS_RTOL`` (float32)."""
    if quantity != "obs":
        np.testing.assert_allclose(
            actual, reference, rtol=0.0, atol=tol * float(rms(reference)), err_msg=quantity
        )
        return
    for i, name in enumerate(OBSERVATION_NAMES):
        ref = reference[..., i].astype(np.float64)
        np.testing.assert_allclose(
            actual[..., i].astype(np.float64),
            ref,
            rtol=OBS_RTOL,
            atol=tol * float(rms(ref[..., None])[0]),
            err_msg=f"obs.{name}",
        )


def table(reference, actual) -> tuple[str, float]:
    """The deviation table, and the largest deviation over its setting's tolerance."""
    head = f"{'setting':38s} {'quantity':15s} {'max |dev|':>10s} {'/ rms':>10s} {'/ tol':>8s}"
    lines, worst_ratio = [head], 0.0
    for name in reference:
        tol = tolerance(name)
        for q in QUANTITIES:
            worst, scaled = deviation(reference[name][q], actual[name][q])
            names = [f"obs.{n}" for n in OBSERVATION_NAMES] if q == "obs" else [q]
            for n, w, r in zip(names, np.atleast_1d(worst), np.atleast_1d(scaled), strict=True):
                lines.append(f"{name:38s} {n:15s} {w:10.3e} {r:10.3e} {r / tol:8.2g}")
                if q != "obs":  # the observation's check adds OBS_RTOL
                    worst_ratio = max(worst_ratio, float(r / tol))
    return "\n".join(lines), worst_ratio


def compare(reference, actual) -> list[str]:
    """The failed checks of ``actual`` against ``reference`` (empty: all pass)."""
    failed = []
    for name in reference:
        for q in QUANTITIES:
            try:
                assert_close(reference[name][q], actual[name][q], q, tolerance(name))
            except AssertionError:
                failed.append(f"{name}.{q}")
    return failed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--write", action="store_true", help=f"regenerate {PATH.name}")
    args = parser.parse_args(argv)
    if args.write:
        write()
        print(f"wrote {PATH} ({PATH.stat().st_size / 1024:.0f} KiB)")
        return 0
    reference, actual = load(), run_all()
    text, worst = table(reference, actual)
    failed = compare(reference, actual)
    print(text)
    print(f"largest float64 deviation / tolerance: {worst:.3g}; failed: {failed or 'none'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

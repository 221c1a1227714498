"""Property-based fuzzing of the public API: bad input never crashes, hangs or poisons a run.

Every case goes through the public entry points only (``gym.make``, ``gym.make_vec``, ``reset``,
``step``, ``QuarterCarParams``) with one argument perturbed to a valid, extreme or invalid value
of many types, and is classified:

* ``accepted``: the call returned, and every observation, reward and info value is finite, the
  MR force dissipates (``F (x2' - x1') >= 0``) and stays within the applied yield force;
* ``refused``: ``ValueError``, ``TypeError`` or a ``gymnasium.error`` that names the argument.

Anything else is a failure, reported with the call that produced it: ``crash`` (another
exception), ``unclear error`` (an allowed exception that does not name the argument),
``valid rejected``, ``invalid accepted``, ``non-finite``, ``not dissipative``,
``force above yield`` and ``not reproducible`` (the same seed and actions gave another
trajectory, or a refused call changed the env's state).

Values are tagged ``valid`` (must be accepted), ``invalid`` (must be refused) or ``edge``
(either, e.g. an episode of 1e7 s: refused clearly, or run finitely). The default run is bounded
(hypothesis, ``derandomize=True``: the same cases every run); ``-m slow`` runs a seeded campaign
of at least ``MR_FUZZ_STEPS`` (default 10**6) step calls over the same case generators and prints
the count per outcome class. ``MR_FUZZ_SCALE`` multiplies the bounded run's example counts.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import signal
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import mr_suspension_env
from mr_suspension_env import QuarterCarParams
from mr_suspension_env.env import MRQuarterCarEnv

try:
    import resource
except ImportError:  # pragma: no cover - not on POSIX
    resource = None

ENV_ID = mr_suspension_env.ENV_ID
ALLOWED = (ValueError, TypeError, gym.error.Error)
GOOD = ("accepted", "refused")
# The default tier fuzzes a quarter of each budget; `make test-slow` runs the full budgets
# (MR_FUZZ_SCALE=1) and the long campaign.
SCALE = float(os.environ.get("MR_FUZZ_SCALE", "0.25"))
LONG_STEPS = int(float(os.environ.get("MR_FUZZ_STEPS", "1e6")))
# Short episodes keep a case cheap and make episode ends (truncation, autoreset) frequent.
BASE = dict(control_dt=0.005, physics_dt=0.001, episode_seconds=0.1)
# Address space one call under test may add to the process: every accepted case needs a few
# MB; an env that tries to build the buffers of an absurd episode or substep then fails at
# once with a MemoryError (reported as a crash) instead of filling the machine's memory.
MEMORY_HEADROOM = 3 * 2**30
CALL_SECONDS = 20


def _settings(n: int):
    # No shrinking: a failing case's message is already its repro, and shrinking replays
    # hundreds of cases; the first failure is reported as found (derandomized: always the same).
    return settings(
        max_examples=max(1, int(n * SCALE)),
        deadline=None,
        derandomize=True,
        database=None,
        phases=[Phase.explicit, Phase.generate],
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


class Failure(AssertionError):
    """A case outside ``accepted``/``refused``: ``outcome`` is its class."""

    def __init__(self, outcome: str, text: str) -> None:
        super().__init__(f"{outcome}: {text}")
        self.outcome = outcome


# -- sources of choices: hypothesis (bounded run) or a numpy generator (long run) ------------------


class HypothesisSource:
    def __init__(self, data) -> None:
        self.data = data

    def choice(self, seq: Sequence[Any]) -> Any:
        return self.data.draw(st.sampled_from(list(seq)))

    def uniform(self, lo: float, hi: float) -> float:
        return self.data.draw(st.floats(lo, hi))

    def integer(self, lo: int, hi: int) -> int:
        return self.data.draw(st.integers(lo, hi))


class RngSource:
    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def choice(self, seq: Sequence[Any]) -> Any:
        seq = list(seq)
        return seq[int(self.rng.integers(len(seq)))]

    def uniform(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def integer(self, lo: int, hi: int) -> int:
        return int(self.rng.integers(lo, hi + 1))


# -- values of many types --------------------------------------------------------------------------


def as_number(src, x: float) -> Any:
    """``x`` as one of the types a caller may pass for a real number."""
    kinds: list[Callable[[float], Any]] = [float, np.float64, np.float32, np.array]
    if float(x).is_integer() and abs(x) < 2**15:
        kinds += [int, np.int64, np.int16]
    return src.choice(kinds)(x)


NOT_NUMBERS = ("20", "abc", None, True, False, np.bool_(True), 1 + 1j, [1.0], (1.0,), {"x": 1})
NOT_FINITE = (math.nan, math.inf, -math.inf, np.float32("nan"))


def positive_real(src, name: str, valid: tuple[float, float], edge: Sequence[float]):
    """A value for a real parameter that must be > 0: (value, tag)."""
    kind = src.choice(["valid", "valid", "invalid", "edge"])
    if kind == "valid":
        return as_number(src, src.uniform(*valid)), "valid"
    if kind == "edge":
        return as_number(src, src.choice(edge)), "edge"
    return src.choice([*NOT_NUMBERS, *NOT_FINITE, 0.0, -1.0, -1e300, np.float32(-2.0)]), "invalid"


def timing_value(src, name: str):
    """control_dt, physics_dt or episode_seconds (the others stay at BASE)."""
    valid = {
        "control_dt": [0.005, 0.01, 0.002, 0.001],
        "physics_dt": [0.001, 0.0005, 0.005, 0.00025],
        "episode_seconds": [0.1, 0.05, 0.5, 1.0, 0.005],
    }[name]
    invalid = {
        "control_dt": [0.0055, 0.0003],  # not a multiple of the 1 ms substep
        "physics_dt": [0.003, 0.01, 0.0007],  # does not divide 5 ms, or exceeds it
        "episode_seconds": [0.1025, 0.001],  # not a whole number of 5 ms periods
    }[name]
    edge = {
        "control_dt": [1e3, 1e-12],
        "physics_dt": [1e-12, 5e-7],
        "episode_seconds": [1e7, 1e12, 1e300, 3600.0],
    }[name]
    kind = src.choice(["valid", "valid", "invalid", "edge"])
    if kind == "valid":
        # float32 widths included: np.float32(0.005) is a valid control period
        return src.choice([float, np.float64, np.float32, np.array])(src.choice(valid)), "valid"
    if kind == "edge":
        return as_number(src, src.choice(edge)), "edge"
    pool = [*NOT_NUMBERS, *NOT_FINITE, 0.0, -0.005, *invalid]
    return src.choice(pool), "invalid"


def reward_weights_value(src):
    kind = src.choice(["valid", "valid", "invalid", "edge"])
    keys = ["comfort", "road_holding", "travel"]
    if kind == "valid":
        n = src.integer(0, 3)
        value = {k: as_number(src, src.uniform(0.0, 100.0)) for k in keys[:n]}
        return value or src.choice([value, None]), "valid"
    if kind == "edge":
        return {src.choice(keys): as_number(src, src.choice([1e6, 1e100, 1e308]))}, "edge"
    key = src.choice(keys)
    bad = [{key: v} for v in (None, "1", -1.0, math.nan, math.inf, 1j, [1.0], True)]
    bad += [{"speed": 1.0}, {1: 1.0}, 5, "comfort", [1.0, 2.0], (("comfort", 1.0),)]
    return src.choice(bad), "invalid"


def observation_noise_value(src):
    kind = src.choice(["valid", "valid", "invalid", "edge"])
    if kind == "valid":
        return as_number(src, src.choice([0.0, src.uniform(0.0, 1.0)])), "valid"
    if kind == "edge":
        return as_number(src, src.choice([1e3, 1e39, 1e300])), "edge"
    return src.choice([*NOT_NUMBERS, *NOT_FINITE, -0.1]), "invalid"


def road_class_value(src):
    kind = src.choice(["valid", "valid", "invalid"])
    if kind == "valid":
        letter = src.choice("ABCDEFGH")
        return src.choice([str, str.lower, np.str_])(letter), "valid"
    return src.choice(["Z", "", "CC", 3, None, ["C"], b"C", True, 1.5]), "invalid"


def params_value(src):
    kind = src.choice(["valid", "invalid"])
    if kind == "valid":
        f = src.uniform(0.8, 1.2)
        return src.choice([None, QuarterCarParams(), QuarterCarParams().scaled(f, f)]), "valid"
    return src.choice([{"m1": 17.0}, "default", 3, QuarterCarParams]), "invalid"


def render_mode_value(src, vector: bool):
    if vector:
        return src.choice([None, None, "rgb_array", "human", 3, "x"]), "valid"  # tag refined
    return src.choice([None, "rgb_array", 3, "x", ["rgb_array"], True]), "valid"


def num_envs_value(src):
    kind = src.choice(["valid", "valid", "invalid", "edge"])
    if kind == "valid":
        return src.choice([int, np.int64, np.int32])(src.integer(1, 8)), "valid"
    if kind == "edge":
        return src.choice([2.0, np.float32(3.0)]), "edge"
    return src.choice([0, -1, 2.5, "4", None, True, [2], 1j]), "invalid"


def constructor_case(src, vector: bool) -> tuple[dict, str, str]:
    """Keyword arguments with one perturbed: (kwargs, perturbed name, tag)."""
    names = ["speed", "road_class", "control_dt", "physics_dt", "episode_seconds"]
    names += ["reward_weights", "observation_noise", "params", "render_mode"]
    if vector:
        names += ["num_envs", "num_envs"]
    name = src.choice(names)
    if name == "speed":
        value, tag = positive_real(src, name, (1.0, 60.0), [1e3, 1e5, 1e300, 1e-300])
    elif name == "road_class":
        value, tag = road_class_value(src)
    elif name in BASE:
        value, tag = timing_value(src, name)
    elif name == "reward_weights":
        value, tag = reward_weights_value(src)
    elif name == "observation_noise":
        value, tag = observation_noise_value(src)
    elif name == "params":
        value, tag = params_value(src)
    elif name == "render_mode":
        value, tag = render_mode_value(src, vector)
        ok = (None,) if vector else (None, "rgb_array")
        tag = (
            "valid"
            if any(value is v or (type(value) is str and value == v) for v in ok)
            else ("invalid")
        )
    else:
        value, tag = num_envs_value(src)
    kwargs = dict(BASE)
    kwargs[name] = value
    return kwargs, name, tag


# -- checks on what an accepted call returned ------------------------------------------------------


def _float_leaves(tree) -> list[tuple[str, np.ndarray]]:
    out = []
    for key, value in tree.items():
        if isinstance(value, dict):
            out += [(f"{key}.{k}", v) for k, v in _float_leaves(value)]
        else:
            a = np.asarray(value)
            if a.dtype.kind in "fc":
                out.append((key, a))
    return out


def applied_yield_force(info: dict) -> np.ndarray:
    """The yield force the damper produced: ``applied_yield_force`` before the info keys were
    renamed, ``yield_force`` after (when the command is ``commanded_yield_force``)."""
    key = "yield_force" if "commanded_yield_force" in info else "applied_yield_force"
    return np.asarray(info[key], dtype=float)


def check_returned(what: str, obs, info, reward=None, fy_max: float | None = None) -> None:
    """Finite outputs; with ``fy_max`` (a step) the MR element's invariants."""
    if not np.isfinite(np.asarray(obs, dtype=float)).all():
        raise Failure("non-finite", f"{what}: observation {obs}")
    if reward is not None and not np.isfinite(np.asarray(reward, dtype=float)).all():
        raise Failure("non-finite", f"{what}: reward {reward}")
    for key, a in _float_leaves(info):
        if not np.isfinite(a).all():
            raise Failure("non-finite", f"{what}: info[{key!r}] = {a}")
    if fy_max is None:
        return
    force = np.asarray(info["mr_force"], dtype=float)
    v = np.asarray(info["susp_vel"], dtype=float)
    power = force * v
    # rounding of the end velocity (a difference of two velocities) is all that may go negative
    tol = 1e-9 * np.abs(force) * (1.0 + np.abs(v)) + 1e-9
    if (power < -tol).any():
        i = int(np.argmin(power + tol))
        raise Failure(
            "not dissipative",
            f"{what}: F (x2' - x1') = {power.flat[i]:.6g} W < 0 (F = {force.flat[i]:.6g} N, "
            f"susp_vel = {v.flat[i]:.6g} m/s)",
        )
    fy = applied_yield_force(info)
    if (np.abs(force) > fy * (1 + 1e-12) + 1e-9).any() or (fy > fy_max * (1 + 1e-6)).any():
        raise Failure("force above yield", f"{what}: |F| = {force}, Fy = {fy}, Fy_max = {fy_max}")


@contextlib.contextmanager
def _time_limit(what: str):
    """A call that runs longer than CALL_SECONDS is a hang (SIGALRM, main thread only)."""
    if not hasattr(signal, "SIGALRM"):  # pragma: no cover - not on POSIX
        yield
        return

    def _alarm(signum, frame):
        raise Failure("hang", f"{what}: still running after {CALL_SECONDS} s")

    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CALL_SECONDS)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@contextlib.contextmanager
def _memory_cap():
    """Limit the address space to what the process holds plus MEMORY_HEADROOM, for the
    duration of one call (not longer: pytest's reporting needs memory too)."""
    if resource is None:  # pragma: no cover - not on POSIX
        yield
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open("/proc/self/statm") as f:
        used = int(f.read().split()[0]) * resource.getpagesize()
    cap = used + MEMORY_HEADROOM
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def attempt(what: str, names: Sequence[str], tag: str, fn: Callable[[], Any]):
    """Run ``fn``; returns ``(outcome, result)`` with outcome ``accepted`` or ``refused``, or
    raises :class:`Failure`."""
    try:
        with warnings.catch_warnings(), _memory_cap(), _time_limit(what):
            # numpy overflow warnings are how silent inf starts; the checks catch the inf itself
            warnings.simplefilter("ignore", RuntimeWarning)
            result = fn()
    except ALLOWED as exc:
        text = str(exc)
        if not any(n in text for n in names):
            raise Failure(
                "unclear error", f"{what} -> {type(exc).__name__}: {text[:300]} (no {names[0]!r})"
            ) from exc
        if tag == "valid":
            raise Failure(
                "valid rejected", f"{what} -> {type(exc).__name__}: {text[:300]}"
            ) from exc
        return "refused", exc
    except Failure:
        raise
    except Exception as exc:
        raise Failure("crash", f"{what} -> {type(exc).__name__}: {str(exc)[:300]}") from exc
    if tag == "invalid":
        raise Failure("invalid accepted", what)
    return "accepted", result


# -- actions ---------------------------------------------------------------------------------------


def action_case(src, n: int, fy_max: float) -> tuple[Any, str]:
    """An action for an env of ``n`` cars (``n = 0``: the scalar env): (action, tag)."""
    size = max(n, 1)
    kind = src.choice(["valid"] * 4 + ["extreme", "invalid", "invalid"])
    if kind in ("valid", "extreme"):
        if kind == "valid":
            values = [src.choice([0.0, fy_max, src.uniform(0.0, fy_max)]) for _ in range(size)]
        else:  # clipped to the damper's range
            values = [src.choice([-1e300, -5.0, 1.5 * fy_max, 1e38, 1e300]) for _ in range(size)]
        dtype = src.choice([np.float64, np.float32, ">f8", "<f4", np.float16, np.int64, np.int16])
        if np.dtype(dtype).kind == "i" or np.dtype(dtype).itemsize == 2:
            values = [min(max(v, 0.0), 3e4) for v in values]  # representable in int16/float16
        else:  # extreme but finite in the chosen width (1e300 as float32 would be inf)
            top = float(np.finfo(dtype).max)
            values = [min(max(v, -top), top) for v in values]
        a = np.array(values, dtype=dtype)
        shape = src.choice(["flat", "flat", "list", "tuple"] + (["0-d", "2-d"] if n == 0 else []))
        if shape == "list":
            return [float(x) for x in a], "valid"
        if shape == "tuple":
            return tuple(a.tolist()), "valid"
        if shape == "0-d":
            return src.choice([a[0], a.reshape(()), float(a[0])]), "valid"
        if shape == "2-d":
            return a.reshape(1, 1), "valid"
        return a, "valid"
    bad = [
        np.full(size, np.nan),
        np.full(size, np.inf),
        np.full(size, 1.0 + 1.0j),
        np.zeros(size + 1),
        np.zeros(0),
        np.zeros((size, 2)),
        np.array(["300"] * size),
        np.array([300.0] * size, dtype=object),
        np.ones(size, dtype=bool),
        "abc",
        "300",
        None,
        {"f": 1.0},
        [None] * size,
        True,
        [[1.0], [1.0, 2.0]],
    ]
    return src.choice(bad), "invalid"


def _copy(x):
    return {k: _copy(v) for k, v in x.items()} if isinstance(x, dict) else np.array(x, copy=True)


# -- whole cases -----------------------------------------------------------------------------------


def _make(kwargs: dict, vector: bool):
    if vector:
        kwargs = dict(kwargs)
        return gym.make_vec(ENV_ID, num_envs=kwargs.pop("num_envs", 3), **kwargs)
    mode = kwargs.get("render_mode")
    if mode is not None and not isinstance(mode, str):
        # Gymnasium's make calls str methods on render_mode before the env sees it (an
        # AttributeError of Gymnasium's own): the env's constructor is what is under test
        return MRQuarterCarEnv(**kwargs)
    return gym.make(ENV_ID, **kwargs)


def _fy_max(env) -> float:
    space = env.single_action_space if hasattr(env, "single_action_space") else env.action_space
    return float(space.high.flat[0])


def _n(env) -> int:
    return getattr(env, "num_envs", 0) if hasattr(env, "single_action_space") else 0


def run_steps(src, env, twin, label: str, n_steps: int, counts: collections.Counter) -> None:
    """``n_steps`` random actions on ``env``; ``twin`` (same construction and seed) gets only
    the accepted ones, and the two must agree bit for bit."""
    n, fy_max = _n(env), _fy_max(env)
    for k in range(n_steps):
        action, tag = action_case(src, n, fy_max)
        what = f"{label}; step {k}: step({action!r})"
        names = ("action",) if tag == "invalid" else ("action", "reset")
        outcome, result = attempt(what, names, tag, lambda a=action: env.step(a))
        counts["steps"] += 1
        counts["car-steps"] += max(n, 1)
        if outcome == "refused":
            counts["refused"] += 1
            if isinstance(result, gym.error.ResetNeeded):
                env.reset()
                twin.reset()
            continue
        counts["accepted"] += 1
        obs, reward, terminated, truncated, info = result
        check_returned(what, obs, info, reward, fy_max)
        twin_result = twin.step(action)
        parts = ("obs", "reward", "terminated", "truncated", "info")
        for a, b, part in zip(result, twin_result, parts, strict=True):
            if part == "info":
                same = all(
                    np.array_equal(x, y, equal_nan=True)
                    for (_, x), (_, y) in zip(_float_leaves(a), _float_leaves(b), strict=True)
                )
            else:
                same = np.array_equal(a, b)
            if not same:
                raise Failure("not reproducible", f"{what}: {part} differs from the twin env")
        if n == 0 and truncated:
            # the episode is over: stepping again must ask for a reset, clearly
            attempt(f"{what}; step after the end", ("reset",), "invalid", lambda: env.step(0.0))
            seed = src.integer(0, 2**31 - 1)
            env.reset(seed=seed)
            twin.reset(seed=seed)


def constructor_and_steps(src, vector: bool, counts: collections.Counter) -> str:
    kwargs, name, tag = constructor_case(src, vector)
    label = f"{'make_vec' if vector else 'make'}({ENV_ID!r}, **{kwargs!r})"
    names = (name,)
    if name in ("control_dt", "physics_dt", "episode_seconds"):
        names = ("control_dt", "physics_dt", "episode_seconds")  # a ratio names both sides
    outcome, env = attempt(label, names, tag, lambda: _make(kwargs, vector))
    counts[outcome] += 1
    if outcome == "refused":
        return outcome
    try:
        seed = src.integer(0, 2**31 - 1)
        what = f"{label}.reset(seed={seed})"
        _, (obs, info) = attempt(what, names, "valid", lambda: env.reset(seed=seed))
        check_returned(what, obs, info)
        _, twin = attempt(f"{label} (a second copy)", names, "valid", lambda: _make(kwargs, vector))
        attempt(f"{what} (a second copy)", names, "valid", lambda: twin.reset(seed=seed))
        run_steps(src, env, twin, label, src.integer(1, 12), counts)
    finally:
        env.close()
    return outcome


def reset_options_case(src, vector: bool, n: int) -> tuple[dict, tuple[str, ...], str]:
    """Reset options with one perturbed key: (options, names the error must mention, tag)."""
    keys = ["road_class", "speed", "road_profile", "road_spacing", "unknown"]
    keys += ["reset_mask", "reset_mask"] if vector else []
    key = src.choice(keys)
    if key == "road_class":
        value, tag = road_class_value(src)
        return {"road_class": value}, ("road_class",), tag
    if key == "speed":
        value, tag = positive_real(src, "speed", (1.0, 60.0), [1e3, 1e5, 1e300])
        return {"speed": value}, ("speed",), tag
    if key == "unknown":
        return {src.choice(["roadclass", "seed", "", "mask"]): 1}, ("option",), "invalid"
    if key == "reset_mask":
        kind = src.choice(["valid", "valid", "invalid"])
        if kind == "valid":
            mask = [bool(src.integer(0, 1)) for _ in range(n)]
            return {"reset_mask": src.choice([np.array(mask), mask])}, ("reset_mask",), "valid"
        bad = [
            np.ones(n - 1, dtype=bool),
            np.ones(n + 1, dtype=bool),
            np.ones((n, 1), dtype=bool),
            np.array(["yes"] * n),
            "all",
            np.full(n, np.nan),
            3,
        ]
        return {"reset_mask": src.choice(bad)}, ("reset_mask",), "invalid"
    # a replayed profile: the car covers speed * episode = 20 m/s * 0.1 s = 2 m
    spacing_ok = src.choice([0.05, 0.1, 0.01])
    length = int(2.0 / spacing_ok) + 2 + src.integer(0, 50)
    x = np.arange(length) * spacing_ok
    profile = 0.02 * np.sin(2 * np.pi * x / src.uniform(0.5, 5.0))
    if key == "road_profile":
        kind = src.choice(["valid", "valid", "invalid", "edge"])
        if kind == "valid":
            conv = src.choice(
                [
                    lambda p: p,
                    lambda p: p.astype(np.float32),
                    lambda p: p.astype(">f8"),
                    lambda p: p.tolist(),
                    lambda p: np.round(p * 100).astype(np.int16),  # integer metres
                ]
            )
            value, tag = conv(profile), "valid"
        elif kind == "edge":
            value, tag = profile + src.choice([1e3, 5e3, 1e200]), "edge"
        else:
            bad = profile.copy()
            bad[src.integer(0, length - 1)] = src.choice([np.nan, np.inf, -np.inf])
            value = src.choice(
                [bad, profile[:3], profile.reshape(1, -1), profile.astype(complex), "flat", None]
            )
            tag = "invalid"
        return {"road_profile": value, "road_spacing": spacing_ok}, ("road_profile",), tag
    kind = src.choice(["valid", "invalid", "invalid"])
    if kind == "valid":
        return (
            {"road_profile": profile, "road_spacing": as_number(src, spacing_ok)},
            ("road_spacing",),
            "valid",
        )
    value = src.choice([*NOT_NUMBERS, *NOT_FINITE, 0.0, -0.05, 1e-9])
    # 1e-9 m spacing makes the profile too short: the message is about road_profile
    return (
        {"road_profile": profile, "road_spacing": value},
        ("road_spacing", "road_profile"),
        ("invalid"),
    )


def reset_and_steps(src, vector: bool, counts: collections.Counter) -> str:
    n = src.integer(1, 5) if vector else 0
    kwargs = dict(BASE, num_envs=n) if vector else dict(BASE)
    env, twin = _make(kwargs, vector), _make(kwargs, vector)
    try:
        seed = src.integer(0, 2**31 - 1)
        env.reset(seed=seed)
        twin.reset(seed=seed)
        options, names, tag = reset_options_case(src, vector, n)
        label = f"{'make_vec' if vector else 'make'}(**{kwargs!r}).reset(options={options!r})"
        outcome, result = attempt(label, names, tag, lambda: env.reset(options=options))
        counts[outcome] += 1
        if outcome == "refused":
            return outcome
        obs, info = result
        check_returned(label, obs, info)
        twin.reset(options=options)
        run_steps(src, env, twin, label, src.integer(1, 25), counts)
    finally:
        env.close()
        twin.close()
    return outcome


def params_case(src) -> tuple[dict, str]:
    """QuarterCarParams keyword arguments over wide ranges, one to three fields perturbed."""
    fields = [
        ("m1", 17.0),
        ("m2", 150.0),
        ("m3", 28.0),
        ("k1", 3.6e5),
        ("k2", 14740.0),
        ("k3", 41e3),
        ("c2", 1190.0),
        ("c3", 600.0),
        ("yield_stress", 60e3),
        ("gap", 2e-3),
        ("mr_time_constant", 0.0),
    ]
    kwargs = {}
    for _ in range(src.integer(1, 3)):
        name, default = src.choice(fields)
        kind = src.choice(["scale", "scale", "scale", "zero", "wild", "bad"])
        if kind == "scale":
            value = (default or 0.01) * 10 ** src.uniform(-3.0, 3.0)
        elif kind == "zero":
            value = 0.0
        elif kind == "wild":
            value = src.choice([1e-300, 1e300, -1.0, 1e12, 1e-12])
        else:
            kwargs[name] = src.choice([*NOT_NUMBERS, *NOT_FINITE])
            continue
        kwargs[name] = as_number(src, value)
    return kwargs, src.choice(list(kwargs))


def params_and_steps(src, counts: collections.Counter) -> str:
    kwargs, _ = params_case(src)
    label = f"QuarterCarParams(**{kwargs!r})"
    # the message names a field or the failed condition
    names = (*kwargs, "stable", "stationary", "max_yield_force")
    outcome, params = attempt(label, names, "edge", lambda: QuarterCarParams(**kwargs))
    counts[f"params {outcome}"] += 1
    if outcome == "refused":
        return outcome
    make_kwargs = dict(BASE, params=params)
    label = f"make(params={label}, **{BASE!r})"
    outcome, env = attempt(label, ("physics_dt", "params"), "edge", lambda: _make(make_kwargs, 0))
    counts[f"env {outcome}"] += 1
    if outcome == "refused":
        return outcome
    twin = _make(make_kwargs, False)
    try:
        seed = src.integer(0, 2**31 - 1)
        obs, info = env.reset(seed=seed)
        check_returned(f"{label}.reset", obs, info)
        twin.reset(seed=seed)
        run_steps(src, env, twin, label, src.integer(5, 40), counts)
    finally:
        env.close()
        twin.close()
    return outcome


# -- the bounded run -------------------------------------------------------------------------------


@pytest.mark.parametrize("vector", [False, True], ids=["scalar", "vector"])
@_settings(150)
@given(data=st.data())
def test_constructor_arguments(vector, data):
    constructor_and_steps(HypothesisSource(data), vector, collections.Counter())


@pytest.mark.parametrize("vector", [False, True], ids=["scalar", "vector"])
@_settings(120)
@given(data=st.data())
def test_reset_options(vector, data):
    reset_and_steps(HypothesisSource(data), vector, collections.Counter())


@_settings(150)
@given(data=st.data())
def test_quarter_car_params(data):
    params_and_steps(HypothesisSource(data), collections.Counter())


@pytest.mark.parametrize("vector", [False, True], ids=["scalar", "vector"])
def test_step_before_reset_raises_reset_needed(vector):
    env = _make(dict(BASE, num_envs=2) if vector else BASE, vector)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros((2,) if vector else (1,)))
    if not vector:  # without Gymnasium's order-enforcing wrapper too
        with pytest.raises(gym.error.ResetNeeded):
            env.unwrapped.step(np.zeros(1))


def test_same_seed_same_trajectory_across_autoresets():
    rng = np.random.default_rng(2000)
    actions = rng.uniform(0, 2000.0, size=(60, 4))
    runs = []
    for _ in range(2):
        env = gym.make_vec(ENV_ID, num_envs=4, **dict(BASE, observation_noise=0.1))
        out = [env.reset(seed=2001)[0]]
        for a in actions:  # 60 steps of 5 ms: three episodes of 0.1 s, autoreset between
            obs, reward, _, truncated, info = env.step(a)
            out += [obs, reward, truncated, info["mr_force"]]
        runs.append(out)
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


# -- the long run ----------------------------------------------------------------------------------


@pytest.mark.slow
def test_long_campaign(capsys):
    """At least ``MR_FUZZ_STEPS`` step calls over every case generator; counts per class."""
    rng = np.random.default_rng(int(os.environ.get("MR_FUZZ_SEED", "2000")))
    src = RngSource(rng)
    counts: collections.Counter = collections.Counter()
    failures: dict[str, list[str]] = collections.defaultdict(list)
    cases = [
        lambda: constructor_and_steps(src, False, counts),
        lambda: constructor_and_steps(src, True, counts),
        lambda: reset_and_steps(src, False, counts),
        lambda: reset_and_steps(src, True, counts),
        lambda: params_and_steps(src, counts),
    ]
    next_report = 100_000
    while counts["steps"] < LONG_STEPS:
        try:
            src.choice(cases)()
            counts["cases ok"] += 1
        except Failure as f:
            counts[f.outcome] += 1
            if len(failures[f.outcome]) < 3:
                failures[f.outcome].append(str(f)[:400])
        if counts["steps"] >= next_report:  # progress, for runs of an hour
            with capsys.disabled():
                print(f"fuzz campaign: {counts['steps']} steps, {dict(counts)}", flush=True)
            next_report += 100_000
    with capsys.disabled():
        print("\nfuzz campaign counts:")
        for key, value in sorted(counts.items()):
            print(f"  {key:24s} {value:>10d}")
        for outcome, texts in failures.items():
            print(f"{outcome}:")
            for t in texts:
                print(f"    {t}")
    bad = {k: v for k, v in counts.items() if k in failures}
    assert not bad, f"fuzz failures: {bad}"

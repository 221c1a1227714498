"""Action maps as Gymnasium wrappers: a policy output ``a`` in [-1, 1] becomes a commanded
yield force in N, for the scalar env (:class:`gymnasium.ActionWrapper`) and for any vector env
of it (:class:`gymnasium.vector.VectorActionWrapper`).

Why a map at all: the env's action is the raw yield force, ``Box(0, Fy_max)`` with
``Fy_max`` ~ 12.9 kN, while on a class C road the forces that matter are a few hundred newtons.
A policy whose initial exploration spans the whole range spends its time locking the
suspension, so generic RL code (CleanRL, rl-baselines3-zoo, SB3) learns nothing on the raw
action. Wrapping the env gives every client the same ``Box(-1, 1, (1,))`` action the
project's own training uses::

    env = DampingMapAction(gym.make("MRQuarterCar-v0"), cap=4000.0)
    envs = DampingMapVectorAction(gym.make_vec("MRQuarterCar-v0", num_envs=16), cap=4000.0)

In rl-baselines3-zoo hyperparameters::

    env_wrapper:
      - mr_suspension_env.wrappers.ForceMapAction: {cap: 3000.0, exponent: 2.0}

:class:`ScaleFreeObservation` (and its vector twin) divides the observation by its own size,
so that a policy reading it and acting through the damping map is positively homogeneous of
degree one: see :func:`scale_free`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import (
    AutoresetMode,
    VectorActionWrapper,
    VectorEnv,
    VectorObservationWrapper,
)
from gymnasium.vector.utils import batch_space

from .env import OBSERVATION_NAMES
from .layout import OBS
from .model import passive_stationary_rms
from .params import QuarterCarParams, RoadParams

__all__ = [
    "ClippedForceMapAction",
    "ClippedForceMapVectorAction",
    "DampingMapAction",
    "DampingMapVectorAction",
    "ForceMapAction",
    "ForceMapVectorAction",
    "ScaleFreeObservation",
    "SkyhookMapAction",
    "SkyhookMapVectorAction",
    "ScaleFreeVectorObservation",
    "YieldForceAction",
    "YieldForceMap",
    "YieldForceVectorAction",
    "command_scales",
    "observation_scales",
    "scale_free",
]

_MODES = ("force", "damping", "skyhook", "clipped")


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class YieldForceMap:
    """Map a policy output ``a`` in [-1, 1] to a commanded yield force in N.

    ``mode="force"``: ``Fy = cap ((a + 1) / 2)^p`` with ``cap`` in N.
    ``mode="damping"``: the policy picks a damping coefficient
    ``c = cap ((a + 1) / 2)^p`` (``cap`` in N s/m) and ``Fy = c |x2' - x1'|`` with the
    relative velocity observed at the start of the control period: the classic
    variable-damping view of a semi-active damper, in which exploration noise scales with the
    motion instead of kicking the body with random forces.
    ``mode="skyhook"``: the policy scales the sky-hook law (paper eq. 17),
    ``Fy = cap 2^(p a) |x2'|`` where ``x2' (x2' - x1') >= 0`` and 0 elsewhere (``cap`` is the
    sky-hook gain in N s/m, ``p`` the range in octaves): ``a = 0`` is sky-hook itself.
    ``mode="clipped"``: the policy asks for a force ``u = cap sgn(a) |a|^p`` on the wheel
    (``-u`` on the body) and the damper gives what it can: ``Fy = |u|`` where
    ``u (x2' - x1') >= 0``, else 0 (the clipped-optimal rule of sky-hook, paper eq. 17, and of
    :class:`agents.controllers.baselines.ClippedLQR`; with ``p = 1`` a policy linear in the state is
    a clipped linear law). ``a = 0`` is the passive car.

    ``a`` outside [-1, 1] is clipped (SAC squashes, PPO's Gaussian does not). Forces beyond
    ``Fy_max`` are clipped by the env.

    Parameters
    ----------
    cap : float
        Force (N) or damping coefficient (N s/m) at ``a = 1``, or the sky-hook gain (N s/m)
        at ``a = 0``; finite, > 0.
    exponent : float
        ``p`` above; finite, > 0 (``p > 1`` gives finer resolution near zero force).
    mode : {"force", "damping", "skyhook", "clipped"}
        What the policy output sets.
    """

    cap: float = 4000.0
    exponent: float = 1.0
    mode: str = "damping"

    def __post_init__(self) -> None:
        object.__setattr__(self, "cap", _positive("cap", self.cap))
        object.__setattr__(self, "exponent", _positive("exponent", self.exponent))
        if self.mode not in _MODES:
            raise ValueError(f"mode must be one of {_MODES}, got {self.mode!r}")

    @property
    def needs_observation(self) -> bool:
        """Whether :meth:`to_force` reads the observation (the damping and sky-hook maps)."""
        return self.mode != "force"

    def to_force(self, action: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        """Yield forces (N,) for policy outputs (N,) or (N, 1) and raw observations (N, 9)
        (``obs`` may be ``None`` for the force map)."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        if self.mode == "skyhook":
            o = np.asarray(obs, dtype=np.float64).reshape(a.size, -1)
            v2, dv = o[:, OBS.body_vel], o[:, OBS.susp_vel]
            gain = self.cap * np.exp2(self.exponent * a)
            return np.where(v2 * dv >= 0.0, gain * np.abs(v2), 0.0)
        if self.mode == "clipped":
            dv = np.asarray(obs, dtype=np.float64).reshape(a.size, -1)[:, OBS.susp_vel]
            u = self.cap * np.sign(a) * np.abs(a) ** self.exponent
            return np.where(u * dv >= 0.0, np.abs(u), 0.0)
        level = self.cap * ((a + 1.0) / 2.0) ** self.exponent
        if self.mode == "force":
            return level
        v = np.asarray(obs, dtype=np.float64).reshape(a.size, -1)[:, OBS.susp_vel]
        return level * np.abs(v)

    def to_action(self, force: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        """The policy output that :meth:`to_force` maps to ``force`` (clipped to what the map
        can reach), e.g. to imitate a hand-written controller."""
        f = np.asarray(force, dtype=np.float64).reshape(-1)
        if self.mode == "skyhook":
            v2 = np.abs(np.asarray(obs, dtype=np.float64).reshape(f.size, -1)[:, OBS.body_vel])
            ratio = np.divide(f, self.cap * v2, out=np.ones_like(f), where=(v2 > 0) & (f > 0))
            return np.clip(np.log2(np.maximum(ratio, 1e-300)) / self.exponent, -1.0, 1.0)
        if self.mode == "clipped":  # the sign the damper gives the force
            dv = np.asarray(obs, dtype=np.float64).reshape(f.size, -1)[:, OBS.susp_vel]
            level = np.clip(f / self.cap, 0.0, 1.0) ** (1.0 / self.exponent)
            return np.where(dv >= 0.0, level, -level)
        if self.mode == "damping":
            v = np.abs(np.asarray(obs, dtype=np.float64).reshape(f.size, -1)[:, OBS.susp_vel])
            f = np.divide(f, v, out=np.zeros_like(f), where=v > 0)
        level = np.clip(f / self.cap, 0.0, 1.0)
        return 2.0 * level ** (1.0 / self.exponent) - 1.0

    def as_dict(self) -> dict[str, Any]:
        return {"cap": self.cap, "exponent": self.exponent, "mode": self.mode}


_POLICY_SPACE = spaces.Box(-1.0, 1.0, (1,), np.float32)


class YieldForceAction(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """Scalar env wrapper: action ``a`` in ``Box(-1, 1, (1,))`` -> yield force (N) by a
    :class:`YieldForceMap`; the damping map reads the relative velocity from the latest
    observation the wrapped env returned (the one the policy is answering).

    Parameters
    ----------
    env : gymnasium.Env
        ``MRQuarterCar-v0`` (or a wrapper of it that keeps its raw observations).
    cap, exponent, mode :
        See :class:`YieldForceMap`.
    """

    def __init__(
        self, env: gym.Env, cap: float = 4000.0, exponent: float = 1.0, mode: str = "damping"
    ) -> None:
        # recorded so that gym.make can rebuild the wrapped env from its spec (subclasses
        # record their own, narrower arguments first)
        gym.utils.RecordConstructorArgs.__init__(self, cap=cap, exponent=exponent, mode=mode)
        gym.ActionWrapper.__init__(self, env)
        self.force_map = YieldForceMap(cap, exponent, mode)
        self.action_space = _POLICY_SPACE
        self._last_obs: np.ndarray | None = None
        self.last_force = 0.0  # the force of the last step(), N

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs = np.asarray(obs)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        self._last_obs = np.asarray(obs)
        return obs, reward, terminated, truncated, info

    def action(self, action) -> np.ndarray:
        if self.force_map.needs_observation and self._last_obs is None:
            raise gym.error.ResetNeeded("call reset() before step(): the damping map needs obs")
        # float64: rounding the force to the float32 action space would change the dynamics
        force = self.force_map.to_force(action, self._last_obs).reshape(1)
        self.last_force = float(force[0])
        return force


class ForceMapAction(YieldForceAction):
    """:class:`YieldForceAction` with the force map, ``Fy = cap ((a + 1) / 2)^exponent`` N."""

    def __init__(self, env: gym.Env, cap: float = 3000.0, exponent: float = 2.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cap=cap, exponent=exponent)
        super().__init__(env, cap, exponent, "force")


class DampingMapAction(YieldForceAction):
    """:class:`YieldForceAction` with the damping map,
    ``Fy = cap ((a + 1) / 2)^exponent |x2' - x1'|`` N (``cap`` in N s/m)."""

    def __init__(self, env: gym.Env, cap: float = 4000.0, exponent: float = 1.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cap=cap, exponent=exponent)
        super().__init__(env, cap, exponent, "damping")


class ClippedForceMapAction(YieldForceAction):
    """:class:`YieldForceAction` with the clipped desired-force map: ``u = cap sgn(a) |a|^p``
    N on the wheel, ``Fy = |u|`` where ``u (x2' - x1') >= 0``, else 0."""

    def __init__(self, env: gym.Env, cap: float = 2000.0, exponent: float = 1.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cap=cap, exponent=exponent)
        super().__init__(env, cap, exponent, "clipped")


class SkyhookMapAction(YieldForceAction):
    """:class:`YieldForceAction` with the sky-hook map, ``Fy = cap 2^(exponent a) |x2'|``
    where sky-hook would act (``cap``: the sky-hook gain in N s/m; ``a = 0`` is sky-hook)."""

    def __init__(self, env: gym.Env, cap: float = 2000.0, exponent: float = 2.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cap=cap, exponent=exponent)
        super().__init__(env, cap, exponent, "skyhook")


class YieldForceVectorAction(VectorActionWrapper, gym.utils.RecordConstructorArgs):
    """The same map for a vector env (``gym.make_vec("MRQuarterCar-v0", ...)``, a
    ``SyncVectorEnv``/``AsyncVectorEnv`` of scalar envs): actions ``(num_envs, 1)`` in
    [-1, 1] -> yield forces ``(num_envs, 1)`` in N. Works with either autoreset mode: the
    relative velocity is read from the observations the last ``reset``/``step`` returned,
    which are what the policy answers (including the first observation of a new episode).
    """

    def __init__(
        self, env: VectorEnv, cap: float = 4000.0, exponent: float = 1.0, mode: str = "damping"
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cap=cap, exponent=exponent, mode=mode)
        VectorActionWrapper.__init__(self, env)
        self.force_map = YieldForceMap(cap, exponent, mode)
        self.single_action_space = _POLICY_SPACE
        self.action_space = batch_space(_POLICY_SPACE, self.num_envs)
        self._last_obs: np.ndarray | None = None
        self.last_force = np.zeros(self.num_envs)  # the forces of the last step(), N

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs = np.asarray(obs)
        return obs, info

    def step(self, actions):
        obs, reward, terminated, truncated, info = super().step(actions)
        self._last_obs = np.asarray(obs)
        return obs, reward, terminated, truncated, info

    def actions(self, actions) -> np.ndarray:
        if self.force_map.needs_observation and self._last_obs is None:
            raise gym.error.ResetNeeded("call reset() before step(): the damping map needs obs")
        self.last_force = self.force_map.to_force(actions, self._last_obs)
        return self.last_force.reshape(self.num_envs, 1)


class ForceMapVectorAction(YieldForceVectorAction):
    """:class:`YieldForceVectorAction` with the force map (see :class:`ForceMapAction`)."""

    def __init__(self, env: VectorEnv, cap: float = 3000.0, exponent: float = 2.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cap=cap, exponent=exponent)
        super().__init__(env, cap, exponent, "force")


class DampingMapVectorAction(YieldForceVectorAction):
    """:class:`YieldForceVectorAction` with the damping map (see :class:`DampingMapAction`)."""

    def __init__(self, env: VectorEnv, cap: float = 4000.0, exponent: float = 1.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cap=cap, exponent=exponent)
        super().__init__(env, cap, exponent, "damping")


class ClippedForceMapVectorAction(YieldForceVectorAction):
    """:class:`YieldForceVectorAction` with the clipped desired-force map (see
    :class:`ClippedForceMapAction`)."""

    def __init__(self, env: VectorEnv, cap: float = 2000.0, exponent: float = 1.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cap=cap, exponent=exponent)
        super().__init__(env, cap, exponent, "clipped")


class SkyhookMapVectorAction(YieldForceVectorAction):
    """:class:`YieldForceVectorAction` with the sky-hook map (see :class:`SkyhookMapAction`)."""

    def __init__(self, env: VectorEnv, cap: float = 2000.0, exponent: float = 2.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cap=cap, exponent=exponent)
        super().__init__(env, cap, exponent, "skyhook")


# --- scale-free observations ----------------------------------------------------------------


def observation_scales(n_obs: int = len(OBSERVATION_NAMES)) -> np.ndarray:
    """Fixed per-entry scales of :func:`scale_free`: the nominal passive car's exact stationary
    RMS of each observation on the standard road (class C, 20 m/s; Lyapunov), with
    ``c2 * RMS(x2' - x1')`` for the MR force and the suspension deflection's RMS for road
    preview entries (``n_obs > 9``). They are constants, not fitted to any env: what makes
    the map homogeneous is that they do not depend on the road."""
    return _observation_scales(int(n_obs)).copy()


@functools.lru_cache(maxsize=8)
def _observation_scales(n_obs: int) -> np.ndarray:
    car = QuarterCarParams()
    rms = passive_stationary_rms(car, RoadParams())
    rms["mr_force"] = car.c2 * rms["susp_vel"]
    base = [rms[name] for name in OBSERVATION_NAMES]
    return np.array(base + [rms["susp_defl"]] * (n_obs - len(base)), dtype=np.float64)


def scale_free(obs: np.ndarray, scales: np.ndarray, dtype=np.float32) -> np.ndarray:
    """``z = (obs / scales) / rms(obs[:9] / scales[:9])`` per row: the direction of the
    observation, its size divided out (rows that are exactly zero stay zero).

    Why: the car is linear plus a Coulomb-type damper, so scaling the road by ``alpha`` and
    every yield force by ``alpha`` scales the whole response by ``alpha``. A policy ``pi`` that
    reads ``z`` and sets a damping coefficient ``c = c(pi(z))`` with ``Fy = c |x2' - x1'|``
    (the damping map) then gives exactly ``alpha`` times the forces on an ``alpha``-times
    rougher road: it behaves identically on every ISO 8608 class (up to the damper's
    ``max_yield_force``), just as sky-hook and LQR do. Its percentages against sky-hook are
    the same on classes A-E. The size of the motion is not lost to the damping map, which
    multiplies by the measured relative velocity.
    """
    o = np.asarray(obs, dtype=np.float64)
    z = o / scales
    n_base = min(len(OBSERVATION_NAMES), o.shape[-1])
    size = np.sqrt(np.mean(z[..., :n_base] ** 2, axis=-1, keepdims=True))
    return np.divide(z, size, out=np.zeros_like(z), where=size > 0).astype(dtype)


def _scale_free_space(n: int) -> spaces.Box:
    # the first nine entries are bounded by 3 (their rms is 1); preview entries are not
    return spaces.Box(-np.inf, np.inf, (n,), np.float32)


def command_scales(n_obs: int, command: bool) -> np.ndarray:
    """:func:`observation_scales` of ``n_obs`` entries, with the previous command's scale
    appended when ``command``."""
    scales = observation_scales(n_obs)
    # the previous command is a force: the MR force's scale
    return np.append(scales, scales[OBSERVATION_NAMES.index("mr_force")]) if command else scales


def _action_map(env):
    """The package's action-map wrapper inside ``env`` (it knows the commanded forces)."""
    inner = env
    while not isinstance(inner, (YieldForceAction, YieldForceVectorAction)):
        if not hasattr(inner, "env"):
            raise TypeError(
                "ScaleFreeObservation(command=True) must wrap one of the package's action maps "
                "(e.g. DampingMapAction): it appends the force that map commanded"
            )
        inner = inner.env
    return inner


class ScaleFreeObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Scalar env wrapper: observations -> :func:`scale_free` observations (float32).

    Put it outside the action map (``DampingMapAction(env)`` first, then this), so that the
    map reads the raw relative velocity::

        env = ScaleFreeObservation(DampingMapAction(gym.make("MRQuarterCar-v0")))

    With ``command=True`` the yield force (N) the action map commanded one period earlier
    (0 after a reset) is appended before the transform, divided by the same size: the policy
    then knows what it asked of a damper that may lag.
    """

    def __init__(self, env: gym.Env, command: bool = False) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, command=command)
        gym.ObservationWrapper.__init__(self, env)
        self.command = bool(command)
        self._map = _action_map(env) if self.command else None
        n = env.observation_space.shape[-1]
        self.observation_space = _scale_free_space(n + self.command)
        self.scales = command_scales(n, self.command)

    def reset(self, *, seed=None, options=None):
        if self._map is not None:
            self._map.last_force = 0.0
        return super().reset(seed=seed, options=options)

    def observation(self, observation):
        if self.command:
            observation = np.append(np.asarray(observation, np.float64), self._map.last_force)
        return scale_free(observation, self.scales)


class ScaleFreeVectorObservation(VectorObservationWrapper, gym.utils.RecordConstructorArgs):
    """:class:`ScaleFreeObservation` for a vector env (rows of the batch independently).
    With ``command=True`` the first observation of every episode pairs with a zero command,
    in either autoreset mode."""

    def __init__(self, env: VectorEnv, command: bool = False) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, command=command)
        VectorObservationWrapper.__init__(self, env)
        self.command = bool(command)
        self._map = _action_map(env) if self.command else None
        n = env.single_observation_space.shape[-1]
        self.single_observation_space = _scale_free_space(n + self.command)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.scales = command_scales(n, self.command)
        self._done = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        if self._map is not None:
            self._map.last_force = np.zeros(self.num_envs)
        self._done = np.zeros(self.num_envs, dtype=bool)
        return super().reset(seed=seed, options=options)

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = np.asarray(terminated) | np.asarray(truncated)
        if self.command:
            # the observation that opens an episode: this step's with same-step autoreset,
            # the step after the end with next-step autoreset (whose action was ignored)
            same = self.env.metadata.get("autoreset_mode") == AutoresetMode.SAME_STEP
            fresh = done if same else self._done
            self._map.last_force = np.where(fresh, 0.0, self._map.last_force)
        self._done = done
        return self.observations(obs), reward, terminated, truncated, info

    def observations(self, observations):
        if self.command:
            observations = np.column_stack(
                [np.asarray(observations, np.float64), self._map.last_force]
            )
        return scale_free(observations, self.scales)

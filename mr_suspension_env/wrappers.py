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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorActionWrapper, VectorEnv
from gymnasium.vector.utils import batch_space

from .env import OBSERVATION_NAMES

__all__ = [
    "DampingMapAction",
    "DampingMapVectorAction",
    "ForceMapAction",
    "ForceMapVectorAction",
    "YieldForceAction",
    "YieldForceMap",
    "YieldForceVectorAction",
]

SUSP_VEL_INDEX = OBSERVATION_NAMES.index("susp_vel")
_MODES = ("force", "damping")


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

    ``a`` outside [-1, 1] is clipped (SAC squashes, PPO's Gaussian does not). Forces beyond
    ``Fy_max`` are clipped by the env.

    Parameters
    ----------
    cap : float
        Force (N) or damping coefficient (N s/m) at ``a = 1``; finite, > 0.
    exponent : float
        ``p`` above; finite, > 0 (``p > 1`` gives finer resolution near zero force).
    mode : {"force", "damping"}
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
        """Whether :meth:`to_force` reads the observation (the damping map does)."""
        return self.mode == "damping"

    def to_force(self, action: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        """Yield forces (N,) for policy outputs (N,) or (N, 1) and raw observations (N, 9)
        (``obs`` may be ``None`` for the force map)."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        level = self.cap * ((a + 1.0) / 2.0) ** self.exponent
        if self.mode == "force":
            return level
        v = np.asarray(obs, dtype=np.float64).reshape(a.size, -1)[:, SUSP_VEL_INDEX]
        return level * np.abs(v)

    def to_action(self, force: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        """The policy output that :meth:`to_force` maps to ``force`` (clipped to what the map
        can reach), e.g. to imitate a hand-written controller."""
        f = np.asarray(force, dtype=np.float64).reshape(-1)
        if self.mode == "damping":
            v = np.abs(np.asarray(obs, dtype=np.float64).reshape(f.size, -1)[:, SUSP_VEL_INDEX])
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
        return self.force_map.to_force(action, self._last_obs).reshape(1)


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
        return self.force_map.to_force(actions, self._last_obs).reshape(self.num_envs, 1)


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

"""Stable-Baselines3 glue: an SB3 ``VecEnv`` over the native vector env (with the package's
action map, :mod:`mr_suspension_env.wrappers`), and a raw-observation policy wrapper for trained
models.

SB3 cannot take a Gymnasium ``VectorEnv`` (it wants its own ``VecEnv`` with per-env info dicts,
``terminal_observation`` and ``TimeLimit.truncated``), so :class:`MRQuarterCarSB3VecEnv` adapts
:class:`mr_suspension_env.env.MRQuarterCarVectorEnv` (same-step autoreset) to that contract
while every car is still stepped in one batched call.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from mr_suspension_env import QuarterCarParams
from mr_suspension_env.env import OBSERVATION_NAMES, MRQuarterCarVectorEnv
from mr_suspension_env.wrappers import (
    YieldForceMap,
    YieldForceVectorAction,
    command_scales,
    observation_scales,
    scale_free,
)


class Observation(enum.StrEnum):
    """What the policy's network reads (a run config's ``observation``): the raw observation,
    its scale-free form, the scale-free form of the observation with the yield force the
    policy commanded one period earlier, the observation divided by its own running RMS, or
    that with the previous command (divided alike). A ``str``, so configs keep the name."""

    RAW = "raw"
    SCALE_FREE = "scale_free"
    SCALE_FREE_COMMAND = "scale_free_command"
    RUNNING_RMS = "running_rms"
    RUNNING_RMS_COMMAND = "running_rms_command"

    @classmethod
    def parse(cls, value: str) -> Observation:
        """``value`` as an :class:`Observation`; ``ValueError`` naming the accepted ones."""
        try:
            return cls(value)
        except ValueError:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {value!r}") from None

    @property
    def scale_free(self) -> bool:
        """Divided by the size of the observation itself."""
        return self in (Observation.SCALE_FREE, Observation.SCALE_FREE_COMMAND)

    @property
    def running_rms(self) -> bool:
        """Divided by the running RMS of the episode's observations (a stateful policy)."""
        return self in (Observation.RUNNING_RMS, Observation.RUNNING_RMS_COMMAND)

    @property
    def reads_command(self) -> bool:
        """The network input ends with the yield force commanded one period earlier."""
        return self in (Observation.SCALE_FREE_COMMAND, Observation.RUNNING_RMS_COMMAND)

    @property
    def memory_width(self) -> int:
        """Width of a running-RMS policy's memory: [mean square, count] (+ the previous
        command, N); 0 for the others."""
        return (2 + self.reads_command) if self.running_rms else 0

    def input_scales(self, n: int) -> np.ndarray:
        """Scales of the network input's ``n`` entries (the previous command last, if any)."""
        if self.reads_command:
            return command_scales(n - 1, True)
        return observation_scales(n)


OBSERVATIONS = tuple(o.value for o in Observation)
# "running_rms": exponential window of the mean square, in control periods (2 s at 5 ms),
# after a running mean over the first RMS_WINDOW periods of an episode
RMS_WINDOW = 400
# the estimators a sensor observation can be trained behind (agents.estimators)
ESTIMATORS = (None, "kalman")


def rms_update(obs: np.ndarray, memory: np.ndarray | None) -> np.ndarray:
    """``"running_rms"``'s memory ``(N, 2)``: ``[mean square, count]`` of the observations
    seen in this episode (``obs[:, :9]`` in units of :func:`observation_scales`), updated
    with ``obs`` (N, n); ``memory`` ``None`` or count 0 starts an episode. Homogeneous: the
    mean square of ``alpha obs`` is ``alpha^2`` times that of ``obs``."""
    z = np.asarray(obs, np.float64)[:, :9] / observation_scales()
    r = np.mean(z * z, axis=1)
    if memory is None:
        memory = np.zeros((len(z), 2))
    ms, count = memory[:, 0], memory[:, 1]
    weight = np.maximum(1.0 / (count + 1.0), 1.0 / RMS_WINDOW)
    return np.column_stack([ms + weight * (r - ms), count + 1.0])


def memory_step(obs: np.ndarray, memory: np.ndarray) -> np.ndarray:
    """A running-RMS memory (N, 2 or 3) after ``obs``: :func:`rms_update` of its first two
    columns; the previous command, if any, is carried unchanged."""
    return np.column_stack([rms_update(obs, memory[:, :2]), memory[:, 2:]])


def network_input(
    obs: np.ndarray, observation: str, command: np.ndarray | None = None
) -> np.ndarray:
    """What the network reads, from raw observations (N, n) and, for
    ``"scale_free_command"``, the yield forces (N,) commanded one period earlier (N; 0 at an
    episode's first step). For ``"running_rms"``, ``command`` is the updated
    :func:`rms_update` memory (N, 2); for ``"running_rms_command"``, that memory with the
    previous yield force as a third column (N, 3): the force is divided by the MR force's
    scale and the same running RMS, so the input stays homogeneous of degree zero."""
    observation = Observation.parse(observation)
    if observation == Observation.RAW:
        return obs
    if observation.running_rms:
        z = np.asarray(obs, np.float64)
        memory = np.reshape(command, (len(z), -1))
        if observation.reads_command:
            z = np.column_stack([z, memory[:, 2]])
        z = z / observation.input_scales(z.shape[-1])
        size = np.sqrt(memory[:, :1])
        return np.divide(z, size, out=np.zeros_like(z), where=size > 0).astype(np.float32)
    if observation.reads_command:
        obs = np.concatenate([obs, np.reshape(command, (-1, 1))], axis=1)
    return scale_free(obs, observation.input_scales(obs.shape[-1]))


__all__ = [
    "OBSERVATIONS",
    "LearnedPolicy",
    "MRQuarterCarSB3VecEnv",
    "Observation",
    "Randomization",
    "YieldForceMap",
    "make_sb3_vec_env",
]


@dataclass(frozen=True)
class Randomization:
    """Domain randomisation for training: each group of cars draws, per episode, a road class,
    a speed (uniform), mass and stiffness scale factors (uniform, all three masses and all
    three stiffnesses together, as in the robustness table), and either, with probability
    ``bouc_wen``, the Bouc-Wen damper, or the Bingham one with a response lag
    ``mr_time_constant`` drawn uniformly from ``lag`` (s)."""

    road_classes: tuple[str, ...] = ("B", "C", "D")
    speed: tuple[float, float] = (10.0, 30.0)
    mass: tuple[float, float] = (0.8, 1.2)
    stiffness: tuple[float, float] = (0.8, 1.2)
    lag: tuple[float, float] = (0.0, 0.0)
    bouc_wen: float = 0.0
    group_size: int = 2

    def __post_init__(self) -> None:
        for name in ("speed", "mass", "stiffness", "lag"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo <= hi):
                raise ValueError(f"randomize.{name} must be a range [lo, hi], 0 <= lo <= hi")
            object.__setattr__(self, name, (lo, hi))
        object.__setattr__(self, "road_classes", tuple(self.road_classes))
        if not (0.0 <= float(self.bouc_wen) <= 1.0):
            raise ValueError(f"randomize.bouc_wen must be in [0, 1], got {self.bouc_wen!r}")

    @classmethod
    def from_config(cls, value: bool | Mapping[str, Any] | None) -> Randomization | None:
        """``None`` for ``False``/``None``/``{}``, the defaults for ``True``, else the fields
        given (a mapping, e.g. from a hyperparameter file)."""
        if not value:
            return None
        return cls() if value is True else cls(**dict(value))

    def sample(
        self, rng: np.random.Generator
    ) -> tuple[QuarterCarParams, dict[str, Any], dict[str, Any]]:
        """``(params, reset options, env kwargs)`` of one episode."""
        params = QuarterCarParams().scaled(
            mass=float(rng.uniform(*self.mass)), stiffness=float(rng.uniform(*self.stiffness))
        )
        options = {
            "road_class": str(rng.choice(self.road_classes)),
            "speed": float(rng.uniform(*self.speed)),
        }
        lag = float(rng.uniform(*self.lag))
        if rng.uniform() < self.bouc_wen:  # its voltage filter is its lag
            return params, options, {"damper": "bouc_wen"}
        return dataclasses.replace(params, mr_time_constant=lag), options, {}


class MRQuarterCarSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over ``num_envs`` cars of the native vector env.

    Actions are policy outputs in [-1, 1], mapped to newtons by ``force_map``. Episodes end by
    truncation only, so ``dones`` marks truncations and each ending car's info holds
    ``terminal_observation`` and ``TimeLimit.truncated = True`` (what SB3 needs to bootstrap
    the value of a truncated episode correctly). With ``randomize``, the cars are split into
    groups of ``randomize.group_size`` (one batched env each) whose car parameters and road
    are redrawn at every episode. With ``observation="scale_free"`` the observations are
    :func:`mr_suspension_env.wrappers.scale_free` (the action map still reads the raw ones);
    ``"scale_free_command"`` appends the yield force commanded one period earlier before
    that (see :func:`network_input`). With ``env_kwargs["observation"] = "sensors"`` and
    ``estimator="kalman"`` the cars are observed through production sensors and the network
    and the force map read the Kalman filter's estimate of the state
    (:class:`agents.estimators.EstimatedObservation`): what the policy reads behind
    :class:`agents.estimators.Estimated`.
    """

    def __init__(
        self,
        num_envs: int,
        env_kwargs: Mapping[str, Any] | None = None,
        force_map: YieldForceMap | None = None,
        seed: int | None = None,
        randomize: Randomization | None = None,
        observation: str = "raw",
        estimator: str | None = None,
    ) -> None:
        self.observation = Observation.parse(observation)
        self.env_kwargs = dict(env_kwargs or {})
        sensed = self.env_kwargs.get("observation") == "sensors"
        if estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
        if sensed != (estimator is not None):
            raise ValueError(
                "env_kwargs observation='sensors' and estimator='kalman' go together: the "
                "network and the force map read the estimated state"
            )
        self.estimator = estimator
        self.randomize = randomize
        sizes = [num_envs]
        if randomize is not None:
            g = max(1, min(int(randomize.group_size), num_envs))
            sizes = [g] * (num_envs // g) + ([num_envs % g] if num_envs % g else [])
        self.force_map = force_map or YieldForceMap()
        self.groups = [self._make_group(n) for n in sizes]
        # the package's action map, one per batched group; it tracks the observations the
        # policy answers (the damping map reads the relative velocity from them)
        self._mapped = [self._wrap(g) for g in self.groups]
        self.slices = np.cumsum([0] + sizes)
        action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._kf = None
        if estimator is not None:
            from .estimators import KalmanEstimator

            cfg = self.groups[0].config
            self._kf = KalmanEstimator(sensors=cfg.sensors, control_dt=cfg.control_dt)
            self._kf_mem = self._kf.initial(num_envs)
        self._n_sensed = self.groups[0].single_observation_space.shape[-1]
        self._n_raw = len(OBSERVATION_NAMES) if estimator is not None else self._n_sensed
        n_obs = self._n_raw + self.observation.reads_command
        obs_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float32)
        super().__init__(num_envs, obs_space, action_space)
        self._first_seed = seed
        self._domain_rng = np.random.default_rng(seed)
        self._actions: np.ndarray | None = None
        self._command = np.zeros(num_envs)  # the force commanded one period earlier, N
        self._memory = np.zeros((num_envs, 2))  # running_rms: [mean square, count]

    def _out(self, obs, command=None, memory=None) -> np.ndarray:
        """The network input for ``obs``: the env's current previous commands and running
        RMS memory unless given (a terminal observation's own)."""
        command = self._command if command is None else np.reshape(command, -1)
        memory = self._memory if memory is None else memory
        if self.observation.running_rms:
            command = (
                np.column_stack([memory, command]) if self.observation.reads_command else memory
            )
        return network_input(obs, self.observation, command).astype(np.float32, copy=False)

    def _make_group(self, n: int, params: QuarterCarParams | None = None, extra=None):
        kw = dict(self.env_kwargs)
        if params is not None:
            kw["params"] = params
        kw.update(extra or {})
        return MRQuarterCarVectorEnv(num_envs=n, autoreset_mode=AutoresetMode.SAME_STEP, **kw)

    def _wrap(self, group: MRQuarterCarVectorEnv) -> YieldForceVectorAction:
        fm = self.force_map
        return YieldForceVectorAction(group, fm.cap, fm.exponent, fm.mode)

    def _estimate(self, sensed: np.ndarray, mem: np.ndarray | None = None) -> np.ndarray:
        """The Kalman estimate ``(n, 9)`` of sensor observations ``(n, 4)``, one filter call
        for every car (its cost is the call's, not the cars'); ``mem`` default all cars'."""
        mem = self._kf_mem if mem is None else mem
        est, _ = self._kf.step(mem, np.asarray(sensed, np.float64))
        return np.nan_to_num(est).astype(np.float32)

    def _observe(self, sensed: np.ndarray) -> np.ndarray:
        """What the network and the force maps read: the raw observations, or their
        estimate behind the sensors (each group's force map then reads its cars' rows)."""
        if self._kf is None:
            return sensed
        est = self._estimate(sensed)
        for k, mapped in enumerate(self._mapped):
            mapped._last_obs = est[self.slices[k] : self.slices[k + 1]]
        return est

    @property
    def venv(self) -> MRQuarterCarVectorEnv:
        """The (first) native vector env."""
        return self.groups[0]

    def _redraw(self, k: int) -> None:
        """New car and road for group ``k``; its generators carry over."""
        params, options, extra = self.randomize.sample(self._domain_rng)
        old = self.groups[k]
        new = self._make_group(old.num_envs, params, extra)
        new.sim.take_streams(old.sim)
        if new.sensors is not None:
            new.sensors.take_streams(old.sensors)
        self.groups[k] = new
        self._mapped[k] = self._wrap(new)
        return self._mapped[k].reset(options=options)[0]

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        if seed is None and self._first_seed is not None:
            seed, self._first_seed = self._first_seed, None
        if seed is not None:
            self._domain_rng = np.random.default_rng(seed)
        options = self._options[0] if self._options else None
        obs = np.empty((self.num_envs, self._n_sensed), np.float32)
        self._command[:] = 0.0
        for k, mapped in enumerate(self._mapped):
            sl = slice(self.slices[k], self.slices[k + 1])
            group_seed = None if seed is None else seed + int(self.slices[k])
            obs[sl] = mapped.reset(seed=group_seed, options=options)[0]
            if self.randomize is not None:
                obs[sl] = self._redraw(k)
        self._reset_seeds()
        self._reset_options()
        if self._kf is not None:
            self._kf_mem = self._kf.initial(self.num_envs)
        obs = self._observe(obs)
        if self.observation.running_rms:
            self._memory = rms_update(obs, None)
        return self._out(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs)

    def step_wait(self):
        obs = np.empty((self.num_envs, self._n_sensed), np.float32)
        rewards = np.empty(self.num_envs, np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        ending, finals, final_force, truncations = [], [], [], []
        for k, mapped in enumerate(self._mapped):
            lo, hi = self.slices[k], self.slices[k + 1]
            o, r, terminated, truncated, info = mapped.step(self._actions[lo:hi, None])
            obs[lo:hi], rewards[lo:hi] = o, r
            self._command[lo:hi] = mapped.last_force
            done = terminated | truncated
            dones[lo:hi] = done
            for i in np.flatnonzero(done):
                ending.append(lo + i)
                finals.append(info["final_obs"][i])
                final_force.append(mapped.last_force[i])
                truncations.append(bool(truncated[i] and not terminated[i]))
            self._command[lo + np.flatnonzero(done)] = 0.0  # a new episode starts
            if self.randomize is not None and done.all():
                obs[lo:hi] = self._redraw(k)
        ending = np.array(ending, dtype=np.int64)
        if len(ending):
            finals = np.stack(finals)
            if self._kf is not None:  # the ending episodes' last estimate, then new filters
                finals = self._estimate(finals, self._kf_mem[ending].copy())
                self._kf_mem[ending] = self._kf.initial(len(ending))
        obs = self._observe(obs)
        for j, car in enumerate(ending):
            final = finals[j][None]
            memory = None
            if self.observation.running_rms:  # the episode's memory, continued
                memory = rms_update(final, self._memory[car : car + 1])
            out = self._out(final, final_force[j : j + 1], memory)
            infos[car]["terminal_observation"] = out[0]
            infos[car]["TimeLimit.truncated"] = truncations[j]
        self._memory[ending] = 0.0
        if self.observation.running_rms:
            self._memory = rms_update(obs, self._memory)
        return self._out(obs), rewards, dones, infos

    def close(self) -> None:
        for group in self.groups:
            group.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self._group_of(i), attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for group in self.groups:
            setattr(group, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        return [
            getattr(self._group_of(i), method_name)(*args, **kwargs) for i in self._indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _group_of(self, i: int) -> MRQuarterCarVectorEnv:
        return self.groups[int(np.searchsorted(self.slices, i, side="right")) - 1]

    def _indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)


def make_sb3_vec_env(
    num_envs: int,
    seed: int,
    env_kwargs: Mapping[str, Any] | None = None,
    force_map: YieldForceMap | None = None,
    normalize: bool = True,
    gamma: float = 0.99,
    randomize: Randomization | None = None,
    observation: str = "raw",
    estimator: str | None = None,
) -> VecEnv:
    """``VecNormalize(VecMonitor(MRQuarterCarSB3VecEnv))``: the training stack."""
    venv: VecEnv = VecMonitor(
        MRQuarterCarSB3VecEnv(
            num_envs, env_kwargs, force_map, seed, randomize, observation, estimator
        )
    )
    if normalize:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=gamma)
    return venv


class LearnedPolicy:
    """A trained SB3 model behind the baselines' ``predict`` protocol.

    Takes raw env observations (shape (9,) or (N, 9)) and returns yield forces in newtons
    (shape (1,) or (N, 1), float32): the observation normalisation and the force map of
    training are applied inside, so it plugs into :func:`agents.evaluate.evaluate` like any
    hand-written controller. ``observation`` is what the network was trained on (``"raw"``
    or ``"scale_free"``, see :class:`MRQuarterCarSB3VecEnv`); the force map always reads the
    raw observation.
    """

    def __init__(
        self,
        model,
        obs_mean: np.ndarray | None,
        obs_var: np.ndarray | None,
        force_map: YieldForceMap,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        observation: str = "raw",
    ) -> None:
        self.observation = Observation.parse(observation)
        # env settings the policy must be run with (set by agents.runs.load_policy)
        self.env_kwargs: dict[str, Any] = {}
        self.model = model
        self.obs_mean = None if obs_mean is None else np.asarray(obs_mean, dtype=np.float64)
        self.obs_var = None if obs_var is None else np.asarray(obs_var, dtype=np.float64)
        self.force_map = force_map
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)

    @classmethod
    def from_vec_normalize(
        cls,
        model,
        venv: VecNormalize | None,
        force_map: YieldForceMap,
        observation: str = "raw",
    ):
        if venv is None:
            return cls(model, None, None, force_map, observation=observation)
        return cls(
            model,
            venv.obs_rms.mean,
            venv.obs_rms.var,
            force_map,
            venv.clip_obs,
            venv.epsilon,
            observation,
        )

    def normalize(self, obs: np.ndarray, command: np.ndarray | None = None) -> np.ndarray:
        """Raw observations (and, for ``"scale_free_command"``, the previous commands) ->
        what the network reads (:func:`network_input`, then VecNormalize)."""
        obs = network_input(np.asarray(obs), self.observation, command)
        if self.obs_mean is None:
            return np.asarray(obs, dtype=np.float32)
        z = (np.asarray(obs, dtype=np.float64) - self.obs_mean) / np.sqrt(
            self.obs_var + self.epsilon
        )
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3's protocol. With ``"scale_free_command"`` the policy is stateful: ``state``
        is the yield force (N) it commanded at the previous call, per car, reset to zero where
        ``episode_start`` is true (pass back the ``state`` it returns, as SB3 does)."""
        obs = np.asarray(observation)
        single = obs.ndim == 1
        raw = obs.reshape(-1, obs.shape[-1])
        command = None
        fresh = None if episode_start is None else np.reshape(episode_start, (len(raw), 1))
        if self.observation.running_rms:
            width = self.observation.memory_width
            memory = np.zeros((len(raw), width))
            if state is not None:
                memory = np.reshape(state, (-1, width))
            if fresh is not None:
                memory = np.where(fresh, 0.0, memory)
            command = state = memory_step(raw, memory)
        elif self.observation.reads_command:
            command = np.zeros(len(raw)) if state is None else np.reshape(state, len(raw))
            if fresh is not None:
                command = np.where(fresh[:, 0], 0.0, command)
        action, _ = self.model.predict(self.normalize(raw, command), deterministic=deterministic)
        force64 = self.force_map.to_force(action, raw)
        if self.observation.reads_command:  # running RMS: [mean square, count, this command]
            state = (
                np.column_stack([state[:, :2], force64])
                if self.observation.running_rms
                else force64
            )
        force = force64.astype(np.float32)[:, None]
        return (force[0] if single else force), state

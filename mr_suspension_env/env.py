"""Gymnasium environments: ``MRQuarterCar-v0`` (scalar) and its native vector version.

Both are thin shells over :class:`mr_suspension_env.simulator.Simulator`; the scalar env is the
batch of one, so scalar and vector cannot disagree.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import model
from .params import QuarterCarParams, RoadParams
from .simulator import EpisodeConfig, Simulator

__all__ = [
    "DEFAULT_REWARD_WEIGHTS",
    "OBSERVATION_NAMES",
    "MRQuarterCarEnv",
    "MRQuarterCarVectorEnv",
]

OBSERVATION_NAMES = (
    "body_vel",
    "wheel_vel",
    "motor_vel",
    "susp_defl",
    "susp_vel",
    "motor_defl",
    "tire_defl",
    "body_acc",
    "mr_force",
)
DEFAULT_REWARD_WEIGHTS = {"comfort": 1.0, "road_holding": 1.0, "travel": 1.0}
INFO_KEYS = (
    "body_acc",
    "wheel_acc",
    "susp_defl",
    "susp_vel",
    "tire_defl",
    "tire_load",
    "yield_force",
    "applied_yield_force",
    "mr_force",
    "road",
)
_NOISE_SCALE_KEYS = OBSERVATION_NAMES[:-1]  # no noise on the damper's own force


class _Shared:
    """Construction, observation, reward and info, shared by the scalar and vector env."""

    def _setup(
        self,
        num_cars: int,
        params: QuarterCarParams | None,
        road_class: str,
        speed: float,
        control_dt: float,
        physics_dt: float,
        episode_seconds: float,
        reward_weights: Mapping[str, float] | None,
        observation_noise: float,
    ) -> None:
        self.params = QuarterCarParams() if params is None else params
        if not isinstance(self.params, QuarterCarParams):
            raise TypeError(f"params must be a QuarterCarParams, got {type(params).__name__}")
        self.road_params = RoadParams(road_class=road_class, speed=speed)
        self.config = EpisodeConfig(control_dt, physics_dt, episode_seconds)
        weights = dict(DEFAULT_REWARD_WEIGHTS)
        for key, w in dict(reward_weights or {}).items():
            if key not in weights:
                raise ValueError(
                    f"reward_weights keys must be among {sorted(weights)}, got {key!r}"
                )
            if not (np.isfinite(w) and w >= 0):
                raise ValueError(f"reward_weights[{key!r}] must be finite and >= 0, got {w!r}")
            weights[key] = float(w)
        self.reward_weights = weights
        if not (np.isfinite(observation_noise) and observation_noise >= 0):
            raise ValueError(
                f"observation_noise must be finite and >= 0, got {observation_noise!r}"
            )
        self.observation_noise = float(observation_noise)
        # Fixed scales: the passive car on the standard road (class C, 20 m/s), so rewards
        # stay comparable across roads and speeds.
        self.reference_rms = model.passive_stationary_rms(self.params, RoadParams())
        ref = self.reference_rms
        self._reward_scale = np.array(
            [1 / ref["body_acc"] ** 2, 1 / ref["tire_load"] ** 2, 1 / ref["susp_defl"] ** 2]
        )
        self._noise_std = observation_noise * np.array(
            [ref[k] for k in _NOISE_SCALE_KEYS] + [0.0], dtype=np.float32
        )
        self.sim = Simulator(num_cars, self.params, self.road_params, self.config)
        self.max_yield_force = self.params.max_yield_force
        self._single_obs_space = spaces.Box(-np.inf, np.inf, (len(OBSERVATION_NAMES),), np.float32)
        self._single_act_space = spaces.Box(0.0, self.max_yield_force, (1,), np.float32)

    def _episode_road(self, options: dict | None):
        opts = dict(options or {})
        opts.pop("reset_mask", None)
        unknown = set(opts) - {"road_class", "speed", "road_profile", "road_spacing"}
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)}; allowed: road_class, speed, "
                "road_profile, road_spacing, reset_mask (vector env)"
            )
        rp = RoadParams(
            road_class=opts.get("road_class", self.road_params.road_class),
            speed=opts.get("speed", self.road_params.speed),
        )
        return rp, opts.get("road_profile"), opts.get("road_spacing")

    def _check_action(self, action, n: int) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.size != n:
            raise ValueError(f"action must hold {n} yield force(s) in N, got shape {a.shape}")
        a = a.reshape(n)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action (yield force, N) must be finite, got {a}")
        # The damper's physical range: a yield force is >= 0 and at most the full-field value.
        return np.clip(a, 0.0, self.max_yield_force)

    def _observe(self, rngs, cars: np.ndarray | None = None) -> np.ndarray:
        """Observations of ``cars`` (all by default); noise is drawn from each car's own
        generator (``rngs`` indexed by car)."""
        x = self.sim.state if cars is None else self.sim.state[cars]
        out = self.sim.out if cars is None else self.sim.out[cars]
        obs = np.empty((x.shape[0], len(OBSERVATION_NAMES)), dtype=np.float32)
        obs[:, 0] = x[:, 1]
        obs[:, 1] = x[:, 0]
        obs[:, 2] = x[:, 2]
        obs[:, 3] = out[:, model.OUT_SUSP_DEFL]
        obs[:, 4] = x[:, 1] - x[:, 0]
        obs[:, 5] = x[:, 5] - x[:, 3]
        obs[:, 6] = out[:, model.OUT_TIRE_DEFL]
        obs[:, 7] = out[:, model.OUT_BODY_ACC]
        obs[:, 8] = out[:, model.OUT_MR_FORCE]
        if self.observation_noise > 0:
            index = range(x.shape[0]) if cars is None else cars
            for row, car in enumerate(index):
                obs[row] += self._noise_std * rngs[car].standard_normal(len(OBSERVATION_NAMES))
        return obs

    def _reward(self, commanded: np.ndarray) -> tuple[np.ndarray, dict, dict]:
        out = self.sim.out.copy()  # info arrays must not alias the simulator's buffers
        tire_load = self.params.k1 * out[:, model.OUT_TIRE_DEFL]
        comp = {
            "comfort": out[:, model.OUT_BODY_ACC] ** 2 * self._reward_scale[0],
            "road_holding": tire_load**2 * self._reward_scale[1],
            "travel": out[:, model.OUT_SUSP_DEFL] ** 2 * self._reward_scale[2],
        }
        w = self.reward_weights
        reward = -(
            w["comfort"] * comp["comfort"]
            + w["road_holding"] * comp["road_holding"]
            + w["travel"] * comp["travel"]
        )
        x = self.sim.state
        info = {
            "body_acc": out[:, model.OUT_BODY_ACC],
            "wheel_acc": out[:, model.OUT_WHEEL_ACC],
            "susp_defl": out[:, model.OUT_SUSP_DEFL],
            "susp_vel": x[:, 1] - x[:, 0],
            "tire_defl": out[:, model.OUT_TIRE_DEFL],
            "tire_load": tire_load,
            "yield_force": commanded.copy(),
            "applied_yield_force": out[:, model.OUT_YIELD],
            "mr_force": out[:, model.OUT_MR_FORCE],
            "road": out[:, model.OUT_ROAD],
        }
        return reward, comp, info


class MRQuarterCarEnv(_Shared, gym.Env):
    """Quarter car of an in-wheel-motor EV with a magneto-rheological semi-active damper.

    ## Description
    The 3-DOF model of the seed paper (``shared/seed``): wheel ``m1`` on the tire spring
    ``k1``; body ``m2`` on the suspension spring ``k2`` and the MR damper (viscous ``c2`` plus
    the controllable Bingham force, seed eq. 2); in-wheel motor ``m3`` hung on the wheel by
    ``k3, c3`` (seed eqs. 3-5). The car drives over an ISO 8608 random road (seed eq. 1) or a
    replayed profile. The agent sets the damper's field, i.e. its yield force; the damper,
    not the agent, picks the force's sign, opposing the relative velocity, so the MR element
    only dissipates energy.

    ## Action Space
    ``Box(0, Fy_max, (1,), float32)``: commanded yield force ``Fy`` in N, held for one control
    period. ``Fy_max = (3 L Ap / h + pi L D) tau_y`` (seed eq. 2) ~ 12.9 kN. Finite values
    outside the range are clipped to it (the damper cannot do more, nor less than zero);
    non-finite values raise ``ValueError``. With ``params.mr_time_constant > 0`` the produced
    yield force follows the command with that first-order lag.

    ## Observation Space
    ``Box(-inf, inf, (9,), float32)``, translation invariant (no absolute positions):

    | index | name         | meaning                                        | unit  |
    |-------|--------------|------------------------------------------------|-------|
    | 0     | body_vel     | body vertical velocity ``x2'``                 | m/s   |
    | 1     | wheel_vel    | wheel vertical velocity ``x1'``                | m/s   |
    | 2     | motor_vel    | motor vertical velocity ``x3'``                | m/s   |
    | 3     | susp_defl    | suspension deflection ``x2 - x1``              | m     |
    | 4     | susp_vel     | suspension velocity ``x2' - x1'``              | m/s   |
    | 5     | motor_defl   | motor suspension deflection ``x3 - x1``        | m     |
    | 6     | tire_defl    | tire deflection ``x1 - y``                     | m     |
    | 7     | body_acc     | body vertical acceleration ``x2''``            | m/s^2 |
    | 8     | mr_force     | MR force applied over the last period, on the  | N     |
    |       |              | wheel (``-mr_force`` acts on the body)         |       |

    With ``observation_noise = s > 0``, Gaussian noise of standard deviation ``s`` times the
    passive car's stationary RMS on the standard road is added to entries 0-7.

    ## Rewards
    ``r = -(w_c a^2 / a_ref^2 + w_r F_t^2 / F_ref^2 + w_t d^2 / d_ref^2)`` with body acceleration
    ``a``, dynamic tire load ``F_t = k1 (x1 - y)`` and suspension deflection ``d`` at the end of
    the period; the references are the passive car's exact stationary RMS on class C at 20 m/s
    (Lyapunov), so a passive car scores about -1 per component per step on the default road.
    Components ``comfort``, ``road_holding``, ``travel`` are in ``info["reward_components"]``;
    weights ``reward_weights`` (default 1 each).

    ## Starting State
    Random road: road and car drawn from their joint stationary distribution (exact for the
    passive car; the episode does not begin with a transient from rest). Replayed profile: at
    rest in static equilibrium on the profile's first sample.

    ## Episode End
    Never terminates (no failure state); truncated after ``episode_seconds`` (the env itself
    truncates because the road for the episode is generated at reset for exactly that length).

    ## Arguments
    ``params`` (QuarterCarParams), ``road_class`` ("A"-"H", default "C"), ``speed`` (m/s,
    20), ``control_dt`` (s, 0.005), ``physics_dt`` (s, 0.001; must divide ``control_dt``),
    ``episode_seconds`` (s, 10), ``reward_weights`` (dict, keys ``comfort``,
    ``road_holding``, ``travel``), ``observation_noise`` (0), ``render_mode``
    (``"rgb_array"`` or ``"human"``).

    ``reset(options=...)`` keys, for that episode only: ``road_class``, ``speed``,
    ``road_profile`` (1-D elevations, m) with ``road_spacing`` (m between samples).

    ## Info
    Every step, SI units: ``body_acc, wheel_acc, susp_defl, susp_vel, tire_defl, tire_load``
    (dynamic, N), ``yield_force`` (commanded after clipping, N), ``applied_yield_force`` (after
    the MR lag, N), ``mr_force`` (applied controllable force F on the wheel, N), ``road`` (m),
    ``reward_components``.

    ## Version History
    * v0: initial version.

    Examples
    --------
    >>> import gymnasium as gym
    >>> import mr_suspension_env
    >>> env = gym.make("MRQuarterCar-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.action_space.shape
    ((9,), (1,))
    >>> obs, reward, terminated, truncated, info = env.step([300.0])
    >>> sorted(info["reward_components"])
    ['comfort', 'road_holding', 'travel']
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 50}

    def __init__(
        self,
        params: QuarterCarParams | None = None,
        road_class: str = "C",
        speed: float = 20.0,
        control_dt: float = 0.005,
        physics_dt: float = 0.001,
        episode_seconds: float = 10.0,
        reward_weights: Mapping[str, float] | None = None,
        observation_noise: float = 0.0,
        render_mode: str | None = None,
    ) -> None:
        self._setup(
            1,
            params,
            road_class,
            speed,
            control_dt,
            physics_dt,
            episode_seconds,
            reward_weights,
            observation_noise,
        )
        self.observation_space = self._single_obs_space
        self.action_space = self._single_act_space
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._renderer = None
        self._zero = np.zeros(1, dtype=np.int64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rp, profile, spacing = self._episode_road(options)
        self.sim.reset_cars(self._zero, [self.np_random], rp, profile, spacing)
        self._episode_speed = rp.speed
        obs = self._observe([self.np_random])[0]
        _, comp, info = self._reward(np.zeros(1))
        if self.render_mode == "human":
            self.render()
        return obs, _scalar_info(info, comp)

    def step(self, action):
        cmd = self._check_action(action, 1)
        if self.sim.done[0]:
            raise gym.error.ResetNeeded(
                "the episode is over (episode_seconds reached): call reset() before step()"
            )
        self.sim.step(cmd)
        reward, comp, info = self._reward(cmd)
        obs = self._observe([self.np_random])[0]
        truncated = bool(self.sim.step_index[0] >= self.config.n_steps)
        if self.render_mode == "human":
            self.render()
        return obs, float(reward[0]), False, truncated, _scalar_info(info, comp)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from .rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.params, human=self.render_mode == "human")
        sim, cfg = self.sim, self.config
        return self._renderer.draw(
            state=sim.state[0],
            road=sim.road[0],
            road_index=int(sim.step_index[0]) * cfg.n_sub,
            physics_dt=cfg.physics_dt,
            speed=self._episode_speed,
            mr_force=float(sim.out[0, model.OUT_MR_FORCE]),
            time=float(sim.step_index[0]) * cfg.control_dt,
        )

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _scalar_info(info: dict, comp: dict) -> dict:
    d = {k: float(v[0]) for k, v in info.items()}
    d["reward_components"] = {k: float(v[0]) for k, v in comp.items()}
    return d


class MRQuarterCarVectorEnv(_Shared, VectorEnv):
    """``num_envs`` cars of :class:`MRQuarterCarEnv` stepped in one batched call of the core.

    Same arguments, spaces (batched), rewards and info keys (arrays of shape ``(num_envs,)``;
    ``info["reward_components"]`` a dict of such arrays). Car ``i`` reset with seed ``s + i``
    follows exactly the trajectory of the scalar env reset with seed ``s + i``.

    ``autoreset_mode``: ``AutoresetMode.NEXT_STEP`` (Gymnasium's default: the step after an
    episode ends returns the new episode's first observation with reward 0, ignoring that
    step's action) or ``AutoresetMode.SAME_STEP`` (the ending step returns the new episode's
    first observation; the last one is in ``info["final_obs"]``, shape ``(num_envs, 9)``,
    valid where ``info["_final_obs"]``; the ending step's info values are those of the last
    step). ``reset(options={"reset_mask": mask, ...})`` resets only the masked cars.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        params: QuarterCarParams | None = None,
        road_class: str = "C",
        speed: float = 20.0,
        control_dt: float = 0.005,
        physics_dt: float = 0.001,
        episode_seconds: float = 10.0,
        reward_weights: Mapping[str, float] | None = None,
        observation_noise: float = 0.0,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
    ) -> None:
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the vector env does not render; use MRQuarterCarEnv")
        self._setup(
            int(num_envs),
            params,
            road_class,
            speed,
            control_dt,
            physics_dt,
            episode_seconds,
            reward_weights,
            observation_noise,
        )
        self.num_envs = int(num_envs)
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {mode}")
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.single_observation_space = self._single_obs_space
        self.single_action_space = self._single_act_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._rngs: list[np.random.Generator] | None = None
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._all = np.arange(self.num_envs)
        self._last_obs: np.ndarray | None = None
        self._last_cmd = np.zeros(self.num_envs)

    def _seed_rngs(self, seed) -> None:
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} seeds, got {len(seeds)}")
        self._rngs = [seeding.np_random(s)[0] for s in seeds]

    def reset(self, *, seed=None, options: dict[str, Any] | None = None):
        if seed is not None or self._rngs is None:
            self._seed_rngs(seed)
        mask = (options or {}).get("reset_mask")
        cars = self._all if mask is None else np.flatnonzero(np.asarray(mask, dtype=bool))
        rp, profile, spacing = self._episode_road(options)
        self.sim.reset_cars(cars, [self._rngs[i] for i in cars], rp, profile, spacing)
        self._needs_reset[cars] = False
        self._last_cmd[cars] = 0.0
        _, comp, info = self._reward(self._last_cmd)
        info = dict(info, reward_components=comp)
        if self._last_obs is None:
            self._last_obs = np.zeros((self.num_envs, len(OBSERVATION_NAMES)), np.float32)
        # noise only for the cars being reset: the others' streams stay untouched
        self._last_obs[cars] = self._observe(self._rngs, cars)
        return self._last_obs.copy(), info

    def step(self, actions):
        cmd = self._check_action(actions, self.num_envs)
        mode = self.metadata["autoreset_mode"]
        rewards = np.zeros(self.num_envs)
        if mode == AutoresetMode.NEXT_STEP and self._needs_reset.any():
            restart = np.flatnonzero(self._needs_reset)
            self.sim.reset_cars(restart, [self._rngs[i] for i in restart])
            cmd[restart] = 0.0
            running = np.flatnonzero(~self._needs_reset)
            self._needs_reset[:] = False
            if running.size:
                self.sim.step_subset(cmd, running)
            r, comp, info = self._reward(cmd)
            rewards[running] = r[running]
            for v in comp.values():
                v[restart] = 0.0
            truncated = self.sim.done.copy()
        else:
            self.sim.step(cmd)
            rewards, comp, info = self._reward(cmd)
            truncated = self.sim.done.copy()
        obs = self._observe(self._rngs)
        info = dict(info, reward_components=comp)
        if truncated.any():
            if mode == AutoresetMode.NEXT_STEP:
                self._needs_reset |= truncated
            else:
                ended = np.flatnonzero(truncated)
                info["final_obs"] = obs.copy()
                info["_final_obs"] = truncated.copy()
                self.sim.reset_cars(ended, [self._rngs[i] for i in ended])
                obs[ended] = self._observe(self._rngs, ended)
        terminated = np.zeros(self.num_envs, dtype=bool)
        self._last_obs, self._last_cmd = obs, cmd
        return obs.copy(), rewards, terminated, truncated, info

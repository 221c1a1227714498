"""Gymnasium environments: ``MRQuarterCar-v0`` (scalar) and its native vector version.

Both are thin shells over :class:`mr_suspension_env.simulator.Simulator`; the scalar env is the
batch of one, so scalar and vector cannot disagree.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numba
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
_COMPONENTS = ("comfort", "road_holding", "travel")

# Rows of the info array the compiled step writes: INFO_KEYS, the reward components, the reward.
_ROW_COMPONENTS = len(INFO_KEYS)
_ROW_REWARD = _ROW_COMPONENTS + len(_COMPONENTS)
_N_INFO_ROWS = _ROW_REWARD + 1
# The env's constants the compiled code reads, in one array.
_K_MAX_YIELD, _K_K1, _K_SCALE, _K_WEIGHT = 0, 1, 2, 5
_N_K = 8

# -- compiled observation, reward and info ----------------------------------------------------
# A step is two compiled calls, the physics (model.step_batch: checks, clipping, all cars)
# and _observe (every car's observation, reward and info into preallocated arrays), and a
# little Python: at N = 1 a step's cost is Python and dispatch overhead, not arithmetic, and
# at N = 1024 a dozen numpy passes over the batch would cost more than the physics. The
# formulas are the class docstrings', evaluated in the order numpy did.
#
# Compiled code here calls only compiled code of this module and reads only this module's
# constants: numba's on-disk cache notices edits to a function's own file only. So the rows of
# the simulator's buffer (model.ROW_*) are spelled out here, and checked against model's.
_V1, _V2, _V3, _X1, _X3 = 0, 1, 2, 3, 5  # wheel, body, motor velocity; wheel, motor position
_COMMAND = 7
_BODY_ACC, _WHEEL_ACC, _SUSP, _TIRE, _MR_FORCE, _YIELD, _ROAD = range(8, 15)
_OUTPUTS = (model.OUT_BODY_ACC, model.OUT_WHEEL_ACC, model.OUT_SUSP_DEFL, model.OUT_TIRE_DEFL)
_OUTPUTS += (model.OUT_MR_FORCE, model.OUT_YIELD, model.OUT_ROAD)
if (model.ROW_STATE, model.ROW_COMMAND, *(model.ROW_OUT + j for j in _OUTPUTS)) != (
    _V1,
    _COMMAND,
    *range(_BODY_ACC, _ROAD + 1),
):  # pragma: no cover - a guard for whoever edits model.ROW_*
    raise ImportError("env.py's copy of the simulator's buffer layout (model.ROW_*) is stale")


@numba.njit(cache=True, nogil=True)
def _observe(k, buf, obs, info):  # pragma: no cover - compiled
    """Every car's observation (row ``i`` of ``obs``) and info, reward components and reward
    (column ``i`` of ``info``)."""
    n = buf.shape[1]
    for i in range(n):
        obs[i, 0] = buf[_V2, i]
        obs[i, 1] = buf[_V1, i]
        obs[i, 2] = buf[_V3, i]
        obs[i, 3] = buf[_SUSP, i]
        obs[i, 4] = buf[_V2, i] - buf[_V1, i]
        obs[i, 5] = buf[_X3, i] - buf[_X1, i]
        obs[i, 6] = buf[_TIRE, i]
        obs[i, 7] = buf[_BODY_ACC, i]
        obs[i, 8] = buf[_MR_FORCE, i]
    # row by row: a loop with one output stream vectorises
    for row, src in ((0, _BODY_ACC), (1, _WHEEL_ACC), (2, _SUSP), (4, _TIRE), (6, _COMMAND)):
        info[row] = buf[src]
    for row, src in ((7, _YIELD), (8, _MR_FORCE), (9, _ROAD)):
        info[row] = buf[src]
    for i in range(n):
        info[3, i] = buf[_V2, i] - buf[_V1, i]
    for i in range(n):
        info[5, i] = k[_K_K1] * buf[_TIRE, i]
    for i in range(n):
        comfort, road_holding, travel = _components(k, buf, i)
        info[_ROW_COMPONENTS, i] = comfort
        info[_ROW_COMPONENTS + 1, i] = road_holding
        info[_ROW_COMPONENTS + 2, i] = travel
        info[_ROW_REWARD, i] = -(
            k[_K_WEIGHT] * comfort + k[_K_WEIGHT + 1] * road_holding + k[_K_WEIGHT + 2] * travel
        )


@numba.njit(cache=True, nogil=True, inline="always")
def _components(k, buf, i):  # pragma: no cover - compiled
    """Reward components of car ``i``: squared body acceleration, dynamic tire load and
    suspension deflection over their reference values."""
    body_acc, tire_load, susp = buf[_BODY_ACC, i], k[_K_K1] * buf[_TIRE, i], buf[_SUSP, i]
    return (
        body_acc * body_acc * k[_K_SCALE],
        tire_load * tire_load * k[_K_SCALE + 1],
        susp * susp * k[_K_SCALE + 2],
    )


def _info_dict(v) -> dict:
    """The info dict from the rows of an info array: Python floats (the scalar env: its info
    column as a list) or the rows themselves (the vector env: views of this step's fresh
    info array). A literal, three times faster than a dict built from INFO_KEYS, and
    checked against them below."""
    return {
        "body_acc": v[0],
        "wheel_acc": v[1],
        "susp_defl": v[2],
        "susp_vel": v[3],
        "tire_defl": v[4],
        "tire_load": v[5],
        "yield_force": v[6],
        "applied_yield_force": v[7],
        "mr_force": v[8],
        "road": v[9],
        "reward_components": {"comfort": v[10], "road_holding": v[11], "travel": v[12]},
    }


_probe = _info_dict(list(range(_N_INFO_ROWS)))
if (
    list(_probe) != [*INFO_KEYS, "reward_components"]
    or list(_probe.values())[:-1] != list(range(len(INFO_KEYS)))
    or list(_probe["reward_components"].items())
    != [(c, _ROW_COMPONENTS + j) for j, c in enumerate(_COMPONENTS)]
):  # pragma: no cover - a guard for whoever edits INFO_KEYS
    raise ImportError("env._info_dict is out of date with INFO_KEYS")
del _probe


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
        self._k = np.zeros(_N_K)
        self._k[_K_MAX_YIELD], self._k[_K_K1] = self.max_yield_force, self.params.k1
        self._k[_K_SCALE : _K_SCALE + 3] = self._reward_scale
        self._k[_K_WEIGHT : _K_WEIGHT + 3] = [weights[c] for c in _COMPONENTS]
        # Written in place by every step: the last observations (kept for partial resets);
        # the flags [active, truncated] of each car are the simulator's.
        self._obs = np.zeros((num_cars, len(OBSERVATION_NAMES)), dtype=np.float32)
        self._flags = self.sim.flags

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

    def _action_array(self, action, n: int) -> np.ndarray:
        """The action as a 1-D float array of ``n`` yield forces (N) for the step kernel, which
        checks that they are finite and clips them to the damper's range [0, Fy_max]."""
        a = action
        if type(a) is not np.ndarray or a.dtype.char not in "fd":
            a = np.asarray(a, dtype=np.float64)
        if a.size != n:
            raise ValueError(f"action must hold {n} yield force(s) in N, got shape {a.shape}")
        if a.ndim != 1 or a.strides[0] != a.itemsize:
            a = np.ascontiguousarray(a.reshape(n))
        return a

    def _step(self, a: np.ndarray, info: np.ndarray) -> int:
        """Step the active cars, then write observations and info; returns the number of
        truncated cars."""
        sim = self.sim
        status = model.step_batch(
            sim.coef,
            sim.n_sub,
            sim.n_steps,
            self.max_yield_force,
            a,
            sim.buf,
            sim.step_index,
            sim.road,
            self._flags,
        )
        if status == model.NOT_FINITE:
            raise ValueError(
                f"action (yield force, N) must be finite, got {np.asarray(a, dtype=np.float64)}"
            )
        if status == model.EPISODE_OVER:
            self._episode_over()
        _observe(self._k, sim.buf, self._obs, info)
        return status

    def _observe_cars(self, cars: np.ndarray, info: np.ndarray | None = None) -> None:
        """After resetting ``cars``: their observations (no noise yet) into the last
        observations, the others' are kept; with ``info``, every car's info into it."""
        obs = np.empty_like(self._obs)
        if info is None:
            info = np.empty((_N_INFO_ROWS, self.sim.n))
        _observe(self._k, self.sim.buf, obs, info)
        self._obs[cars] = obs[cars]

    def _add_noise(self, rngs, cars) -> None:
        """Observation noise for ``cars``, each from its own generator (``rngs`` by car)."""
        if self.observation_noise > 0:
            for car in cars:
                noise = rngs[car].standard_normal(len(OBSERVATION_NAMES))
                self._obs[car] += self._noise_std * noise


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
        self._info = np.zeros((_N_INFO_ROWS, 1))
        self._bind_views()

    def _bind_views(self) -> None:
        # views of the one car's column and row, made once (the step reads them every time)
        self._info_column = self._info[:, 0]
        self._obs_row = self._obs[0]

    # Pickling and deepcopy copy arrays, not views: rebind the views to the copy's arrays.
    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in ("_info_column", "_obs_row")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rp, profile, spacing = self._episode_road(options)
        sim = self.sim
        sim.reset_cars(self._zero, [self.np_random], rp, profile, spacing)
        self._episode_speed = rp.speed
        _observe(self._k, sim.buf, self._obs, self._info)
        self._add_noise([self.np_random], self._zero)
        if self.render_mode == "human":
            self.render()
        return self._obs_row.copy(), _info_dict(self._info_column.tolist())

    def step(self, action):
        truncated = self._step(self._action_array(action, 1), self._info) > 0
        if self.observation_noise > 0:
            self._add_noise([self.np_random], self._zero)
        if self.render_mode == "human":
            self.render()
        values = self._info_column.tolist()
        return self._obs_row.copy(), values[_ROW_REWARD], False, truncated, _info_dict(values)

    def _episode_over(self):
        raise gym.error.ResetNeeded(
            "the episode is over (episode_seconds reached): call reset() before step()"
        )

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
            road=sim.road[:, 0],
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
        self._all = np.arange(self.num_envs)
        self._restarting = False  # next-step autoreset: some cars start a new episode next step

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
        sim = self.sim
        sim.reset_cars(cars, [self._rngs[i] for i in cars], rp, profile, spacing)
        self._flags[0, cars] = True
        self._restarting = not self._flags[0].all()
        info = np.empty((_N_INFO_ROWS, self.num_envs))
        self._observe_cars(cars, info)
        # noise only for the cars being reset: the others' streams stay untouched
        self._add_noise(self._rngs, cars)
        return self._obs.copy(), _info_dict(tuple(info))

    def step(self, actions):
        a = self._action_array(actions, self.num_envs)
        info = np.empty((_N_INFO_ROWS, self.num_envs))
        n_truncated = self._step(a, info)
        sim, flags, rngs = self.sim, self._flags, self._rngs
        if self._restarting:
            # Next-step autoreset: the cars whose episode ended last step were not stepped
            # (their action is ignored); they start the new episode now, with reward 0.
            restart = np.flatnonzero(~flags[0])
            sim.reset_cars(restart, [rngs[i] for i in restart])
            self._observe_cars(restart, info)
            info[_ROW_COMPONENTS:, restart] = 0.0  # reward components and reward
            flags[0] = True
            self._restarting = False
        truncated = flags[1].copy()
        self._add_noise(rngs, self._all)
        info_dict = _info_dict(tuple(info))
        if n_truncated:
            if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
                flags[0] = ~truncated
                self._restarting = True
            else:
                ended = np.flatnonzero(truncated)
                info_dict["final_obs"] = self._obs.copy()
                info_dict["_final_obs"] = truncated.copy()
                sim.reset_cars(ended, [rngs[i] for i in ended])
                self._observe_cars(ended)
                self._add_noise(rngs, ended)
        terminated = np.zeros(self.num_envs, dtype=bool)
        return self._obs.copy(), info[_ROW_REWARD], terminated, truncated, info_dict

    def _episode_over(self):
        self.sim.raise_for(model.EPISODE_OVER)

"""Gymnasium environments: ``MRQuarterCar-v0`` (scalar) and its native vector version.

Both are thin shells over :class:`mr_suspension_env.simulator.Simulator`, configured by one
:class:`mr_suspension_env.config.EnvConfig`; the scalar env is the batch of one, so scalar
and vector cannot disagree.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core
from .config import DEFAULT_REWARD_WEIGHTS, EnvConfig
from .params import RoadParams
from .roads import check_road
from .sensors import OBSERVATION_NAMES as SENSOR_OBSERVATION_NAMES
from .sensors import SensorBank
from .simulator import Simulator
from .validation import choice, finite_array, integer

__all__ = [
    "DEFAULT_REWARD_WEIGHTS",
    "INFO_KEYS",
    "OBSERVATION_NAMES",
    "SENSOR_OBSERVATION_NAMES",
    "EnvConfig",
    "MRQuarterCarEnv",
    "MRQuarterCarVectorEnv",
]

OBSERVATION_NAMES = _core.OBS._fields
# the observation's entries by name: OBSERVATION_INDEX.body_vel == 0, ...
OBSERVATION_INDEX = _core.OBS
# info keys: every INFO row but the reward and its components (those go in reward_components)
INFO_KEYS = _core.INFO._fields[: _core.INFO.comfort]
_RESET_OPTIONS = ("road_class", "speed", "road_profile", "road_spacing", "road", "lateral_offset")
_ONE = np.zeros(1, dtype=np.int64)
_NATIVE_FLOATS = (np.dtype(np.float64), np.dtype(np.float32))
_SENSED_ROWS = [_core.INFO.body_acc, _core.INFO.wheel_acc, _core.INFO.susp_defl]
_SENSED_VELOCITIES = [_core.OBS.body_vel, _core.OBS.wheel_vel]
_RENDER_WINDOW = 3.5  # m of road either side of the tire kept for rendering


def _make_info_dict():
    """``_info_dict(values)``: the info dict from the rows of an info array (a list of floats
    for the scalar env, the rows of this step's info array for the vector env).

    Generated from the INFO layout's names as one dict literal: three times faster than a
    dict built in a loop, and the scalar env pays it at every step.
    """
    row = _core.INFO
    items = ", ".join(f"{k!r}: v[{getattr(row, k)}]" for k in INFO_KEYS)
    parts = ", ".join(f"{k!r}: v[{getattr(row, k)}]" for k in _core.COMPONENTS)
    source = f"lambda v: {{{items}, 'reward_components': {{{parts}}}}}"
    return eval(source)  # noqa: S307 - built from the layout's own names


_info_dict = _make_info_dict()


def _action_array(action, n: int) -> np.ndarray:
    """The action as a native float64/float32 array of ``n`` yield forces (N).

    Any real numeric array-like of that size is accepted (any byte order or width); bools,
    complex numbers, strings and objects are refused. Finiteness is checked by the core (a
    native float array of the right size, the usual case, is passed through unchecked here).
    """
    if type(action) is np.ndarray and action.dtype in _NATIVE_FLOATS and action.size == n:
        if action.ndim == 1 and action.strides[0] == action.itemsize:
            return action
        return np.ascontiguousarray(action.reshape(n))
    return finite_array("action", action, size=n, unit="N")


class _Shared:
    """Configuration, spaces and reset options, shared by the scalar and vector env."""

    def _setup(self, num_cars: int, config: EnvConfig | None, kwargs: dict, **sim) -> None:
        self.config = cfg = EnvConfig.from_kwargs(config, kwargs)
        self.params = cfg.params
        self.road_params = cfg.road_params
        self.reward_weights = dict(cfg.reward_weights)
        self.observation_noise = cfg.observation_noise
        self.sim = Simulator(num_cars, cfg, **sim)
        self.reference_rms = self.sim.reference_rms
        self.max_yield_force = cfg.params.max_yield_force
        preview = [f"road_ahead_{p + 1}" for p in range(cfg.n_preview)]
        self.observation_names = (*OBSERVATION_NAMES, *preview)
        self.sensors = None
        low = -np.inf
        if cfg.observation == "sensors":
            self.sensors = SensorBank(cfg.sensors, num_cars, cfg.control_dt)
            self.observation_names = cfg.sensors.observation_names
            self._sensed = np.zeros((num_cars, len(self.observation_names)), np.float32)
            self._sensed_vel = np.zeros((num_cars, 2))
            # the reception flags (Sensors(flag_invalid=True)) are 0 or 1
            low = np.full(len(self.observation_names), -np.inf, np.float32)
            low[len(SENSOR_OBSERVATION_NAMES) :] = 0.0
        n_obs = len(self.observation_names)
        high = np.inf if np.isscalar(low) else np.where(low == 0.0, 1.0, np.inf).astype(np.float32)
        self._single_obs_space = spaces.Box(low, high, (n_obs,), np.float32)
        self._single_act_space = spaces.Box(0.0, self.max_yield_force, (1,), np.float32)

    def _episode_road(self, options: dict | None):
        opts = {} if options is None else options
        if not isinstance(opts, dict):
            raise TypeError(f"options must be a dict, got {type(opts).__name__}")
        unknown = sorted(set(opts) - {*_RESET_OPTIONS, "reset_mask"})
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown}; allowed: {', '.join(_RESET_OPTIONS)}, "
                "reset_mask (vector env)"
            )
        rp = RoadParams(
            road_class=opts.get("road_class", self.road_params.road_class),
            speed=opts.get("speed", self.road_params.speed),
        )
        road = check_road("road", opts.get("road"))
        return (
            rp,
            opts.get("road_profile"),
            opts.get("road_spacing"),
            road,
            opts.get("lateral_offset"),
        )

    # -- production sensors (observation="sensors") -----------------------------------------
    def _sense(self, cars: np.ndarray, reset: bool) -> None:
        """Readings of ``cars`` after the core stepped (or reset) them, into ``_sensed``.

        The accelerometers read the mean acceleration over the period just ended, the
        velocity change over ``control_dt`` (a boxcar decimation filter: exact for any
        motion within the period); at a reset, or with ``Sensors(sampling="instant")``, the
        acceleration of the instant. With ``Sensors(flag_invalid=True)`` a dropped-out
        reading is 0 and its reception flag 0."""
        info, obs = self.sim.info, self.sim.obs
        true = info[_SENSED_ROWS][:, cars].T
        vel = obs[cars][:, _SENSED_VELOCITIES]
        bank = self.sensors
        if not reset and bank.sensors.sampling == "mean":
            true[:, :2] = (vel - self._sensed_vel[cars]) / self.config.control_dt
        self._sensed_vel[cars] = vel
        readings = bank.reset(cars, true) if reset else bank.advance(cars, true)
        if bank.sensors.flag_invalid:
            received = ~np.isnan(readings)
            self._sensed[cars, 4:] = received
            readings = np.where(received, readings, 0.0)
        self._sensed[cars, :3] = readings
        self._sensed[cars, 3] = info[_core.INFO.commanded_yield_force, cars]

    def _observation(self) -> np.ndarray:
        """This step's observations (all cars), a copy."""
        return (self.sim.obs if self.sensors is None else self._sensed).copy()


class MRQuarterCarEnv(_Shared, gym.Env):
    """Quarter car of an in-wheel-motor EV with a magneto-rheological semi-active damper.

    ## Description
    The 3-DOF model of the paper "Simulation of magneto-rheological semi-active suspension
    system of EV driven by in-wheel motor": wheel ``m1`` on the tire spring
    ``k1``; body ``m2`` on the suspension spring ``k2`` and the MR damper (viscous ``c2`` plus
    the controllable Bingham force, paper eq. 2); in-wheel motor ``m3`` hung on the wheel by
    ``k3, c3`` (paper eqs. 3-5). The car drives over an ISO 8608 random road (paper eq. 1) or a
    replayed profile. The agent sets the damper's field, i.e. its yield force; the damper,
    not the agent, picks the force's sign, opposing the relative velocity, so the MR element
    only dissipates energy.

    ## Action Space
    ``Box(0, Fy_max, (1,), float32)``: commanded yield force ``Fy`` in N, held for one control
    period. ``Fy_max = (3 L Ap / h + pi L D) tau_y`` (paper eq. 2) ~ 12.9 kN. Finite values
    outside the range are clipped to it (deliberately: the damper cannot do more, nor less than
    zero); non-finite values raise ``ValueError``. Any real numeric array-like of one element
    is accepted (any byte order, float or int width); bools, complex numbers, strings and
    objects raise ``TypeError``. With ``params.mr_time_constant > 0`` the produced yield force
    follows the command with that first-order lag (updated once per physics substep).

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
    | 8     | mr_force     | MR force ``F`` at the sample instant, on the   | N     |
    |       |              | wheel (``-mr_force`` acts on the body)         |       |

    With ``observation_noise = s > 0``, Gaussian noise of standard deviation ``s`` times the
    passive car's stationary RMS on the standard road is added to entries 0-7.

    With a road preview (``preview_distance = d > 0``, ``preview_points = P``), entries
    ``9 ... 8 + P`` (``road_ahead_1 ... road_ahead_P``, m) are the road elevation
    ``d/P, 2d/P, ..., d`` ahead of the tire relative to the road under it, from the same road
    the car drives (generated ahead of it; a replayed profile is held at its last elevation
    beyond its end). They carry no noise. The names are in ``env.observation_names``.

    ## Rewards
    ``r = -(w_c a^2 / a_ref^2 + w_r F_t^2 / F_ref^2 + w_t d^2 / d_ref^2)`` with body acceleration
    ``a``, dynamic tire load ``F_t = k1 (x1 - y)`` and suspension deflection ``d`` at the end of
    the period; the references are the passive car's exact stationary RMS on class C at 20 m/s
    (Lyapunov), so a passive car scores about -1 per component per step on the default road.
    Components ``comfort``, ``road_holding``, ``travel`` are in ``info["reward_components"]``;
    weights ``reward_weights`` (default 1 each).

    ## Starting State
    Random road: road and car drawn from their joint stationary distribution (exact for the
    passive car; the episode does not begin with a transient from rest). Replayed profile or
    measured road: at rest in static equilibrium on the road's first sample.

    ## Episode End
    Never terminates (no failure state); truncated after ``episode_seconds`` (a configuration
    field, so the env truncates itself; the registration sets no ``max_episode_steps``), or
    earlier where a measured road with ``ending="truncate"`` ends.
    ``step()`` after the end, or before the first ``reset()``, raises Gymnasium's
    ``ResetNeeded``.

    ## Arguments
    ``config`` (:class:`mr_suspension_env.config.EnvConfig`) or its fields as keywords:
    ``params`` (QuarterCarParams), ``road_class`` ("A"-"H", default "C"), ``speed`` (m/s,
    in (0, 1000], 20), ``control_dt`` (s, in (0, 1], 0.005), ``physics_dt`` (s, 0.001; must
    divide ``control_dt`` into at most 10 000 substeps and be at most 1/8 of the car's
    fastest mode's period), ``episode_seconds`` (s, in (0, 1e9], a whole number of control
    periods, 10), ``reward_weights`` (dict, keys ``comfort``, ``road_holding``, ``travel``,
    each in [0, 1e12]), ``observation_noise`` (in [0, 1e6], 0), ``damper`` (``"bingham"``,
    default, or ``"bouc_wen"``: the modified Bouc-Wen damper of Spencer et al. 1997 in place of
    the Bingham damper and its ``c2``), ``bouc_wen`` (a ``dampers.BoucWen``; default
    ``BoucWen.for_car(params)``), ``preview_distance`` (m, in [0, 50], 0 = no preview) and
    ``preview_points`` (1 to 64, 4); and ``render_mode`` (None, ``"rgb_array"`` or ``"human"``;
    frames at ``metadata["render_fps"] = 1 / control_dt``, the control rate). Bad values raise
    ``ValueError``/``TypeError`` naming the argument.

    With ``damper="bouc_wen"`` the action is still the commanded yield force: it sets the coil
    voltage through the inverse of the damper's quasi-static yield-force curve, held over the
    period (the damper's own voltage filter is its lag). ``mr_force`` (observation and info)
    is then the damper force at the sample instant less ``c2 (x2' - x1')``, the part beyond
    the passive car's damping (0 at zero command), and ``yield_force`` the quasi-static yield
    force of the filtered voltage. See ``docs/bouc_wen.md``.

    ``road`` (a :class:`mr_suspension_env.roads.RoadProfile` or a registered name such as
    ``"belgian_block"``, ``"speed_bump"``; default None, the random road): a measured or
    built road in place of the random one, every episode (``docs/roads.md``).

    ``reset(options=...)`` keys, for that episode only: ``road_class``, ``speed``,
    ``road_profile`` (1-D finite elevations, m, covering the episode) with ``road_spacing``
    (m between samples), ``road`` (as the argument) and ``lateral_offset`` (m, the road's
    track the car drives; default the road's ``default_offset``). A road that ends before
    ``episode_seconds`` either truncates the episode at its last control period (its
    ``ending="truncate"``) or loops (``"loop"``).

    ## Info
    Every step, SI units: ``body_acc, wheel_acc, susp_defl, susp_vel, tire_defl, tire_load``
    (dynamic, N), ``commanded_yield_force`` (the action after clipping, N), ``yield_force``
    (what the damper produces, after the MR lag, N), ``mr_force`` (the controllable force F on
    the wheel at the sample instant, N), ``road`` (m), ``reward_components``.

    ## Version History
    * v0: initial version. Later in v0: stick/slip events placed inside the substep, the road
      drawn as the car drives (other realisations for the same seed), ``yield_force`` renamed
      ``commanded_yield_force`` and ``applied_yield_force`` renamed ``yield_force``.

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

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 200}

    def __init__(
        self, config: EnvConfig | None = None, *, render_mode: str | None = None, **kwargs
    ) -> None:
        render_mode = choice("render_mode", render_mode, [None, *self.metadata["render_modes"]])
        cfg = EnvConfig.from_kwargs(config, kwargs)
        window = 0
        if render_mode is not None:  # keep the road around the tire for drawing
            window = math.ceil(_RENDER_WINDOW / (cfg.speed * cfg.physics_dt))
        self._setup(1, cfg, {}, ahead=window, behind=window)
        self.observation_space = self._single_obs_space
        self.action_space = self._single_act_space
        # the control rate: a recorded video plays in real time
        self.metadata = dict(self.metadata, render_fps=1.0 / cfg.control_dt)
        self.render_mode = render_mode
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rp, profile, spacing, road, offset = self._episode_road(options)
        sim = self.sim
        if seed is not None or not sim.seeded:
            sim.seed(_ONE, [self.np_random])
            if self.sensors is not None:
                self.sensors.seed(_ONE, [self.np_random])
        sim.reset(_ONE, rp, profile, spacing, road, offset)
        self._episode_speed = rp.speed
        if self.render_mode == "human":
            self.render()
        info = _info_dict(sim.info[:, 0].tolist())
        if self.sensors is None:
            return sim.obs[0].copy(), info
        self._sense(_ONE, reset=True)
        info["true_observation"] = sim.obs[0].copy()
        return self._sensed[0].copy(), info

    def step(self, action):
        sim = self.sim
        truncated = sim.step(_action_array(action, 1)) > 0
        if self.render_mode == "human":
            self.render()
        values = sim.info[:, 0].tolist()
        info = _info_dict(values)
        if self.sensors is None:
            return sim.obs[0].copy(), values[_core.INFO.reward], False, truncated, info
        self._sense(_ONE, reset=False)
        info["true_observation"] = sim.obs[0].copy()
        return self._sensed[0].copy(), values[_core.INFO.reward], False, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from .rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.params, human=self.render_mode == "human")
        sim, cfg = self.sim, self.config
        road, now = sim.road_window(0)
        return self._renderer.draw(
            state=sim.state[0],
            road=road,
            road_index=now,
            physics_dt=cfg.physics_dt,
            speed=self._episode_speed,
            mr_force=float(sim.buf[_core.CAR.mr_force, 0]),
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
        config: EnvConfig | None = None,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **kwargs,
    ) -> None:
        num_envs = integer("num_envs", num_envs, low=1, high=10_000_000)
        if render_mode is not None:
            raise ValueError(
                f"render_mode must be None: the vector env does not render (got {render_mode!r});"
                " use MRQuarterCarEnv"
            )
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NextStep or SameStep, got {autoreset_mode!r}")
        self._setup(int(num_envs), config, kwargs)
        self.num_envs = int(num_envs)
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.single_observation_space = self._single_obs_space
        self.single_action_space = self._single_act_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._all = np.arange(self.num_envs)
        self._restarting = False  # next-step autoreset: some cars start a new episode next step

    def _seed_all(self, seed) -> None:
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            try:
                seeds = list(seed)
            except TypeError:
                raise TypeError(
                    f"seed must be None, an int or a list of {self.num_envs} ints, got {seed!r}"
                ) from None
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} seeds, got {len(seeds)}")
        gens = [seeding.np_random(s)[0] for s in seeds]
        self.sim.seed(self._all, gens)
        if self.sensors is not None:
            self.sensors.seed(self._all, gens)

    def _mask_cars(self, mask) -> np.ndarray:
        if mask is None:
            return self._all
        m = np.asarray(mask)
        if m.dtype != np.bool_ or m.shape != (self.num_envs,):
            raise ValueError(
                f"reset_mask must be a bool array of shape ({self.num_envs},), "
                f"got dtype {m.dtype} shape {m.shape}"
            )
        return np.flatnonzero(m)

    def reset(self, *, seed=None, options: dict[str, Any] | None = None):
        rp, profile, spacing, road, offset = self._episode_road(options)
        cars = self._mask_cars((options or {}).get("reset_mask"))
        sim = self.sim
        if seed is not None or not sim.seeded:
            self._seed_all(seed)
        sim.reset(cars, rp, profile, spacing, road, offset)
        sim.flags[0, cars] = True
        self._restarting = not sim.flags[0].all()
        info = _info_dict(tuple(sim.info.copy()))
        if self.sensors is not None:
            self._sense(cars, reset=True)
            info["true_observation"] = sim.obs.copy()
        return self._observation(), info

    def step(self, actions):
        sim = self.sim
        stepped = np.flatnonzero(sim.flags[0]) if self.sensors is not None else None
        n_ended = sim.step(_action_array(actions, self.num_envs))
        flags = sim.flags
        if stepped is not None:
            self._sense(stepped, reset=False)
        if self._restarting:
            # Next-step autoreset: the cars whose episode ended last step were not stepped
            # (their action is ignored); they start the new episode now, with reward 0.
            restart = np.flatnonzero(~flags[0])
            info = sim.info.copy()
            sim.reset(restart)
            if stepped is not None:
                self._sense(restart, reset=True)
            info[:, restart] = sim.info[:, restart]
            info[_core.INFO.comfort :, restart] = 0.0  # reward components and reward
            flags[0] = True
            self._restarting = False
        else:
            info = sim.info.copy()
        truncated = flags[1].copy()
        info_dict = _info_dict(tuple(info))
        if stepped is not None:
            info_dict["true_observation"] = sim.obs.copy()
        if n_ended:
            if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
                flags[0] = ~truncated
                self._restarting = True
            else:
                info_dict["final_obs"] = self._observation()
                info_dict["_final_obs"] = truncated.copy()
                ended = np.flatnonzero(truncated)
                sim.reset(ended)
                if stepped is not None:
                    self._sense(ended, reset=True)
        terminated = np.zeros(self.num_envs, dtype=bool)
        return self._observation(), info[_core.INFO.reward], terminated, truncated, info_dict

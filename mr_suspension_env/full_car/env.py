"""Gymnasium environments: ``MRFullCar-v0`` (scalar) and its native vector version.

Both are shells over :class:`mr_suspension_env.full_car.simulator.FullCarSimulator`; the
scalar env is the batch of one, so scalar and vector cannot disagree.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..layout import layout
from ..params import RoadParams
from ..sensors import SensorBank
from ..validation import choice, finite_array, integer, real
from . import core
from .config import FullCarConfig
from .params import CORNERS
from .reward import COMPONENTS
from .simulator import FullCarSimulator

__all__ = ["OBS", "SENSOR_OBS", "MRFullCarEnv", "MRFullCarVectorEnv"]

# The observation of observation="state" (SI units: m/s, rad/s, m, m/s^2, rad/s^2, N).
OBS = layout(
    "heave_vel",
    "pitch_vel",
    "roll_vel",
    *(f"wheel_vel_{c}" for c in CORNERS),
    *(f"motor_vel_{c}" for c in CORNERS),
    *(f"susp_defl_{c}" for c in CORNERS),
    *(f"susp_vel_{c}" for c in CORNERS),
    *(f"motor_defl_{c}" for c in CORNERS),
    *(f"tire_defl_{c}" for c in CORNERS),
    "heave_acc",
    "pitch_acc",
    "roll_acc",
    *(f"mr_force_{c}" for c in CORNERS),
)
OBSERVATION_NAMES = OBS._fields
# The observation of observation="sensors": per corner the quarter car's three sensors (the
# body accelerometer on the body above the wheel, m/s^2; the wheel accelerometer, m/s^2; the
# ride height, the suspension deflection, m), then the four commands sent (N).
SENSOR_OBS = layout(
    *(f"body_acc_{c}" for c in CORNERS),
    *(f"wheel_acc_{c}" for c in CORNERS),
    *(f"ride_height_{c}" for c in CORNERS),
    *(f"last_command_{c}" for c in CORNERS),
)
INFO_KEYS = (
    "body_acc",
    "corner_acc",
    "wheel_acc",
    "susp_defl",
    "susp_vel",
    "tire_defl",
    "tire_load",
    "motor_defl",
    "mr_force",
    "yield_force",
    "commanded_yield_force",
    "road",
)
_RESET_OPTIONS = ("road_class", "road_profile", "road_spacing", "road")
_ROWS = {
    name: slice(getattr(core.OUT, name), getattr(core.OUT, name) + core.OUT.sizes[name])
    for name in INFO_KEYS
    if name not in ("tire_load", "commanded_yield_force")
}


class _Shared:
    def _setup(self, n: int, config: FullCarConfig | None, kwargs: dict) -> None:
        self.config = FullCarConfig.from_kwargs(config, kwargs)
        self.sim = FullCarSimulator(self.config, n)
        fy = np.array(self.config.params.max_yield_force, dtype=np.float32)
        self._fy_max = fy.astype(float)
        self._single_act_space = spaces.Box(np.zeros(4, np.float32), fy, dtype=np.float32)
        cfg = self.config
        self.bank = (
            None if cfg.observation == "state" else SensorBank(cfg.sensors, 4 * n, cfg.control_dt)
        )
        flags = 12 if self.bank is not None and cfg.sensors.flag_invalid else 0
        base = OBS.size if self.bank is None else SENSOR_OBS.size + flags
        size = base + 2 * cfg.wheelbase_preview_points + 2 * cfg.n_preview
        self._single_obs_space = spaces.Box(-np.inf, np.inf, (size,), dtype=np.float32)
        self._k1 = np.array([cfg.params.corner(i).k1 for i in range(4)])
        self._sensed = np.zeros((n, SENSOR_OBS.size + flags))
        self._end_step = np.full(n, cfg.n_steps, dtype=np.int64)  # a measured road may end
        self._prev_vel = np.zeros((n, 8))

    def _seed_sensors(self, cars: np.ndarray, seed: int | None) -> None:
        """Each corner's sensor streams: ``SeedSequence(seed, spawn_key=(car, 1, corner))``."""
        if self.bank is None:
            return
        gens = [
            np.random.default_rng(
                None
                if seed is None
                else np.random.SeedSequence(int(seed), spawn_key=(int(i), 1, c))
            )
            for i in cars
            for c in range(4)
        ]
        self.bank.seed((4 * np.asarray(cars)[:, None] + np.arange(4)).ravel(), gens)

    def _sense(self, cars: np.ndarray, reset: bool) -> None:
        """The sensors' readings of ``cars`` after the core stepped (or reset) them. As the
        quarter car's: the accelerometers read the mean acceleration over the period just
        ended (the velocity change over ``control_dt``; at a reset, that of the instant)."""
        if self.bank is None or len(cars) == 0:
            return
        sim, O = self.sim, core.OUT
        x = sim.x[cars]
        vel = np.hstack([x[:, :3] @ sim._uc.T, x[:, 3:7]])
        if reset or self.bank.sensors.sampling == "instant":
            acc = np.hstack(
                [
                    sim.out[O.corner_acc : O.corner_acc + 4, cars].T,
                    sim.out[O.wheel_acc : O.wheel_acc + 4, cars].T,
                ]
            )
        else:
            acc = (vel - self._prev_vel[cars]) / self.config.control_dt
        self._prev_vel[cars] = vel
        defl = sim.out[O.susp_defl : O.susp_defl + 4, cars].T
        true = np.stack([acc[:, :4], acc[:, 4:], defl], axis=-1).reshape(-1, 3)
        corners = (4 * np.asarray(cars)[:, None] + np.arange(4)).ravel()
        readings = (self.bank.reset if reset else self.bank.advance)(corners, true)
        r = readings.reshape(len(cars), 4, 3)
        sensed = self._sensed
        if self.bank.sensors.flag_invalid:  # a dropped-out reading reads 0, its flag 0
            received = ~np.isnan(r)
            r = np.where(received, r, 0.0)
            for j in range(3):
                first = SENSOR_OBS.size + 4 * j
                sensed[cars, first : first + 4] = received[:, :, j]
        sensed[cars, 0:4], sensed[cars, 4:8], sensed[cars, 8:12] = (
            r[:, :, 0],
            r[:, :, 1],
            r[:, :, 2],
        )
        sensed[cars, 12:16] = sim.cmd[cars]

    def _preview(self) -> np.ndarray:
        """``(n, 2P)``: for each rear wheel (RL, then RR) the road the front wheel on its track
        met at ``j L / P`` ahead of it, relative to the road under it (the front track's
        samples, linear between them)."""
        P = self.config.wheelbase_preview_points
        sim = self.sim
        rk, ring = sim.rk, sim.ring
        delay = rk[core.ROAD.delay_steps] + rk[core.ROAD.delay_frac]
        pos = sim.k_index[:, None] - delay[:, None] * (1.0 - np.arange(1, P + 1) / P)
        lo = np.floor(pos)
        w = pos - lo
        lo = lo.astype(np.int64)
        R = ring.shape[0]
        cars = np.arange(sim.n)[:, None]
        parts = []
        for t in range(2):
            ahead = (1.0 - w) * ring[lo % R, t, cars] + w * ring[(lo + 1) % R, t, cars]
            parts.append(ahead - sim.out[core.OUT.road + 2 + t][:, None])
        return np.hstack(parts)

    def _road_ahead(self) -> np.ndarray:
        """``(n, 2P)``: for each front wheel (FL, then FR) its track at ``j d / P`` ahead
        (``j = 1 ... P``, ``d`` the preview distance), relative to the road under it."""
        cfg, sim = self.config, self.sim
        P = cfg.n_preview
        steps = cfg.preview_distance / (cfg.speed * cfg.physics_dt)  # physics steps ahead
        pos = sim.k_index[:, None] + steps * (np.arange(1, P + 1) / P)
        lo = np.floor(pos)
        w = pos - lo
        lo = lo.astype(np.int64)
        ring = sim.ring
        R = ring.shape[0]
        cars = np.arange(sim.n)[:, None]
        parts = []
        for t in range(2):
            ahead = (1.0 - w) * ring[lo % R, t, cars] + w * ring[(lo + 1) % R, t, cars]
            parts.append(ahead - sim.out[core.OUT.road + t][:, None])
        return np.hstack(parts)

    def _observation(self) -> np.ndarray:
        cfg = self.config
        base = self.sim.obs if self.bank is None else self._sensed
        if not cfg.wheelbase_preview_points and not cfg.n_preview:
            return base.astype(np.float32)
        parts = [base]
        if cfg.wheelbase_preview_points:
            parts.append(self._preview())
        if cfg.n_preview:
            parts.append(self._road_ahead())
        return np.hstack(parts).astype(np.float32)

    def _info(self) -> dict[str, Any]:
        """Every metric of every car, from one copy of the core's outputs: arrays ``(n, 4)``
        (``body_acc``: ``(n, 3)``), and ``reward_components``."""
        sim, O = self.sim, core.OUT
        out = sim.out.T.copy()  # (n, rows)
        info: dict[str, Any] = {name: out[:, _ROWS[name]] for name in _ROWS}
        info["tire_load"] = self._k1 * info["tire_defl"]
        info["commanded_yield_force"] = sim.cmd.copy()
        terms = out[:, O.terms : O.terms + 3]
        info["reward_components"] = {c: terms[:, j] for j, c in enumerate(COMPONENTS)}
        return info

    def _episode_road(self, cars: np.ndarray, options: dict | None) -> None:
        opts = {} if options is None else options
        if not isinstance(opts, dict):
            raise TypeError(f"options must be a dict, got {type(opts).__name__}")
        unknown = sorted(set(opts) - set(_RESET_OPTIONS) - {"reset_mask"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; accepted: {list(_RESET_OPTIONS)}")
        cfg = self.config
        road = RoadParams(road_class=opts.get("road_class", cfg.road_class), speed=cfg.speed)
        self.sim.set_road(cars, road)
        self._end_step[cars] = cfg.n_steps
        road_opt = opts.get("road", cfg.road)
        profile = opts.get("road_profile")
        if road_opt is not None and profile is not None:
            raise ValueError("pass road or road_profile, not both")
        if road_opt is not None:
            if "road_spacing" in opts:
                raise ValueError("road_spacing is used only with road_profile (a road has its own)")
            profile, spacing, loops = self._measured(road_opt)
        elif profile is None:
            if "road_spacing" in opts:
                raise ValueError("road_spacing is used only with road_profile")
            self.sim.set_profile(cars, None)
            return
        else:
            profile = finite_array("road_profile", profile, ndim=2, max_abs=10.0, unit="m")
            if profile.shape[1] != 2 or profile.shape[0] < 2:
                raise ValueError(
                    "road_profile must be an (n, 2) array of left and right track heights, "
                    f"n >= 2, got shape {profile.shape}"
                )
            spacing = real(
                "road_spacing",
                opts.get("road_spacing", 0.01),
                low=0.0,
                low_open=True,
                high=100.0,
                unit="m",
            )
            loops = False
        need = cfg.params.wheelbase + cfg.speed * cfg.episode_seconds
        covered = spacing * (profile.shape[0] - 1)
        if covered < need and (loops or road_opt is None):
            raise ValueError(
                f"road_profile covers {covered:.3f} m but the episode needs {need:.3f} m (the "
                f"wheelbase, from the rear axle's start, plus {cfg.speed} m/s for "
                f"{cfg.episode_seconds} s); pass a longer profile"
            )
        if covered < need:  # a measured road that ends: the episode ends with it (truncated)
            last = int((covered - cfg.params.wheelbase) / (cfg.speed * cfg.control_dt) + 1e-9)
            if last < 1:
                raise ValueError(
                    f"road covers {covered:.3f} m: shorter than the wheelbase and one control "
                    "period"
                )
            self._end_step[cars] = min(cfg.n_steps, last)
        self.sim.set_profile(cars, self.sim.front_samples(profile, spacing, int(cars[0])))

    def _measured(self, road) -> tuple[np.ndarray, float, bool]:
        """A measured or built road (:mod:`mr_suspension_env.roads`: a registered name or a
        ``RoadProfile``) as the two tracks under the front wheels (at ``+-track_front / 2``,
        or the road's own two wheel tracks where it holds just those; the rear wheels follow
        the same tracks), looped to cover the episode where it loops."""
        from ..roads import check_road, resolve

        cfg = self.config
        prof = resolve(check_road("road", road), cfg.speed)
        half = cfg.params.track_front / 2.0
        sides = (half, -half)  # left (+y), right
        offsets = prof.lateral_offsets
        if offsets is not None and not prof.interpolate and len(offsets) == 2:
            sides = (max(offsets), min(offsets))  # a road of two separate wheel tracks
        need = cfg.params.wheelbase + cfg.speed * cfg.episode_seconds + 1.0
        if prof.ending == "loop":
            tracks = [prof.covering(need, v) for v in sides]
        else:
            tracks = [prof.track(v) for v in sides]
        return np.column_stack(tracks), prof.spacing, prof.ending == "loop"

    def _actions(self, action, n: int) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape not in ((n, 4),) + (((4,),) if n == 1 else ()):
            raise ValueError(
                f"action must have shape {(4,) if n == 1 else (n, 4)} (yield forces of FL, FR, "
                f"RL, RR, N), got {a.shape}"
            )
        a = a.reshape(n, 4)
        if not np.isfinite(a).all():
            raise ValueError("action must be finite (yield forces, N), got NaN or inf")
        # deliberate clipping to the dampers' physical range [0, Fy_max] (documented)
        return np.clip(a, 0.0, self._fy_max)


def _seed_sequence(seed: int | None, car: int):
    """Car ``car``'s streams of a run seeded ``seed``: ``SeedSequence(seed,
    spawn_key=(car,))``, so that no two cars (of one run or of two run seeds) share a road."""
    if seed is None:
        return np.random.SeedSequence(spawn_key=(car,))
    return np.random.SeedSequence(int(seed), spawn_key=(car,))


class MRFullCarEnv(_Shared, gym.Env):
    """The four-corner EV with four MR dampers (``MRFullCar-v0``).

    Action: ``Box(0, Fy_max, (4,))``, the yield forces of FL, FR, RL, RR in N, held over a
    control period; values outside the dampers' physical range are clipped to it (a
    semi-active damper cannot do otherwise), NaN or inf raise. Observation
    (``observation="state"``): :data:`OBS`, 34 named entries in SI units; with
    ``observation="sensors"`` :data:`SENSOR_OBS` (and the state in
    ``info["true_observation"]``); then, where configured, the wheelbase preview (``2 x
    wheelbase_preview_points``) and the road preview (``2 x preview_points``), see
    :class:`~mr_suspension_env.full_car.FullCarConfig`. Reward: see
    :mod:`mr_suspension_env.full_car.reward`. Episodes end by truncation after
    ``episode_seconds``, or where a measured road (``road=``) ends. ``info``: every metric per
    corner (:data:`INFO_KEYS`, arrays of 4, the body's three accelerations in ``body_acc``)
    and ``reward_components``. ``render_mode``: ``"rgb_array"`` or ``"human"`` (side and
    rear view).

    ``reset(options=...)``: ``road_class`` for that episode; ``road`` (a registered name or a
    ``RoadProfile``), or ``road_profile`` (an ``(n, 2)`` array of left and right track heights,
    m, sample 0 under the rear axle at the start) with ``road_spacing`` (m): a stored road,
    replayed from rest. Seeding: the env seeded ``s``
    draws from ``SeedSequence(s, spawn_key=(0,))``; car ``i`` of the vector env seeded ``s``
    from ``spawn_key=(i,)``.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 200}

    def __init__(
        self, config: FullCarConfig | None = None, render_mode: str | None = None, **kwargs
    ):
        render_mode = choice("render_mode", render_mode, [None, *self.metadata["render_modes"]])
        self._setup(1, config, kwargs)
        self.observation_space = self._single_obs_space
        self.action_space = self._single_act_space
        # the control rate: a recorded video plays in real time (as MRQuarterCar-v0)
        self.metadata = dict(self.metadata, render_fps=1.0 / self.config.control_dt)
        self.render_mode = render_mode
        self._renderer = None
        self._cars = np.zeros(1, dtype=np.int64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None or not self.sim.seeded:
            self.sim.seed(self._cars, [_seed_sequence(seed, 0)])
        if seed is not None or (self.bank is not None and self.bank.gens[0] is None):
            self._seed_sensors(self._cars, seed)
        self._episode_road(self._cars, options)
        self.sim.reset(self._cars)
        self._sense(self._cars, reset=True)
        if self.render_mode == "human":
            self.render()
        return self._observation()[0], self._one_info()

    def step(self, action):
        if self.sim.step_index[0] >= self._end_step[0]:
            raise RuntimeError("the episode is over (truncated): call reset() first")
        reward = self.sim.step(self._actions(action, 1))
        self._sense(self._cars, reset=False)
        truncated = bool(self.sim.step_index[0] >= self._end_step[0])
        if self.render_mode == "human":
            self.render()
        return self._observation()[0], float(reward[0]), False, truncated, self._one_info()

    def _one_info(self) -> dict:
        info = _one(self._info())
        if self.bank is not None:
            info["true_observation"] = self.sim.obs[0].copy()
        return info

    def render(self):
        """The frame of :class:`mr_suspension_env.full_car.rendering.FullCarRenderer` (side
        and rear views): an RGB array for ``"rgb_array"``, a window for ``"human"``."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from .rendering import FullCarRenderer, track_window

        if self._renderer is None:
            human = self.render_mode == "human"
            self._renderer = FullCarRenderer(self.config.params, human=human)
        sim, O = self.sim, core.OUT
        tracks, spacing, travelled, ahead = track_window(sim, 0)
        return self._renderer.draw(
            state=sim.x[0],
            tracks=tracks,
            spacing=spacing,
            travelled=travelled,
            road=sim.out[O.road : O.road + 4, 0],
            mr_force=sim.out[O.mr_force : O.mr_force + 4, 0],
            time=float(sim.step_index[0]) * self.config.control_dt,
            speed=float(sim.road_params[0].speed),
            ahead=ahead,
        )

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _one(info: dict) -> dict:
    out = {k: v[0] for k, v in info.items() if k != "reward_components"}  # (views of one copy)
    out["reward_components"] = {k: float(v[0]) for k, v in info["reward_components"].items()}
    return out


class MRFullCarVectorEnv(_Shared, VectorEnv):
    """``num_envs`` cars of :class:`MRFullCarEnv` stepped in one compiled call. Next-step
    autoreset (Gymnasium's default): the step after an episode ends returns the new
    episode's first observation with reward 0, ignoring that step's action."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self, num_envs: int = 1, config: FullCarConfig | None = None, *, render_mode=None, **kwargs
    ):
        num_envs = integer("num_envs", num_envs, low=1, high=10_000_000)
        if render_mode is not None:
            raise ValueError(f"render_mode must be None for the vector env, got {render_mode!r}")
        self._setup(int(num_envs), config, kwargs)
        self.num_envs = int(num_envs)
        self.single_observation_space = self._single_obs_space
        self.single_action_space = self._single_act_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._all = np.arange(self.num_envs)
        self._restart = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed=None, options: dict[str, Any] | None = None):
        if seed is not None or not self.sim.seeded:
            self.sim.seed(self._all, [_seed_sequence(seed, i) for i in self._all])
            self._seed_sensors(self._all, seed)
        self._episode_road(self._all, options)
        self.sim.reset(self._all)
        self._sense(self._all, reset=True)
        self._restart[:] = False
        return self._observation(), self._vector_info()

    def _vector_info(self) -> dict:
        info = self._info()
        if self.bank is not None:
            info["true_observation"] = self.sim.obs.copy()
        return info

    def step(self, actions):
        sim = self.sim
        commands = self._actions(actions, self.num_envs)
        live = ~self._restart
        sim.step(commands, live)
        self._sense(np.flatnonzero(live), reset=False)
        restart = np.flatnonzero(self._restart)
        if restart.size:
            sim.reset(restart)
            self._sense(restart, reset=True)
        info = self._vector_info()
        reward = sim.out[core.OUT.reward].copy()
        reward[restart] = 0.0
        for v in info["reward_components"].values():
            v[restart] = 0.0
        truncated = sim.step_index >= self._end_step
        truncated[restart] = False
        self._restart = truncated.copy()
        terminated = np.zeros(self.num_envs, dtype=bool)
        return self._observation(), reward, terminated, truncated, info

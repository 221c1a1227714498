"""Episodes of N cars: roads, settled starts and control-period stepping over the physics core.

Knows nothing of Gymnasium: :mod:`mr_suspension_env.env` builds both the scalar env (N = 1)
and the vector env on this one class, so they cannot diverge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from . import model, road
from .params import QuarterCarParams, RoadParams

__all__ = ["EpisodeConfig", "ResetNeeded", "Simulator"]


class ResetNeeded(RuntimeError):
    """Stepping a car whose episode has ended (its road is used up)."""


@dataclass(frozen=True)
class EpisodeConfig:
    """Timing of an episode.

    Parameters
    ----------
    control_dt : float
        Control period: the action is held this long, s. Default 5 ms.
    physics_dt : float
        Physics substep, s; must divide ``control_dt``. Default 1 ms: RMS error < 0.2 % for
        passive and sky-hook, < 0.8 % under random commands, against a 10x finer step
        (``make bench``).
    episode_seconds : float
        Episode length, s. Default 10.
    """

    control_dt: float = 0.005
    physics_dt: float = 0.001
    episode_seconds: float = 10.0

    def __post_init__(self) -> None:
        for name in ("control_dt", "physics_dt", "episode_seconds"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0 s, got {v!r}")
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ValueError(
                f"physics_dt ({self.physics_dt} s) must divide control_dt ({self.control_dt} s) "
                "into a whole number >= 1 of substeps"
            )
        steps = self.episode_seconds / self.control_dt
        if round(steps) < 1 or abs(steps - round(steps)) > 1e-9 * steps:
            raise ValueError(
                f"episode_seconds ({self.episode_seconds} s) must be a whole number of "
                f"control periods ({self.control_dt} s)"
            )

    @property
    def n_sub(self) -> int:
        return round(self.control_dt / self.physics_dt)

    @property
    def n_steps(self) -> int:
        return round(self.episode_seconds / self.control_dt)

    @property
    def n_road_samples(self) -> int:
        return self.n_steps * self.n_sub + 1


_RESET_GROUP = 8  # cars whose road recursions run side by side (independent chains)


@numba.njit(cache=True, nogil=True)
def _draw_normals(rng, out):  # pragma: no cover - compiled
    """``out.size`` standard normals from ``rng``, in order.

    The same draws as numpy's ``rng.standard_normal``, bit for bit (tests/test_fast_path.py),
    about 3x faster; a reset draws 10 007 of them per car.
    """
    for k in range(out.size):
        out[k] = rng.standard_normal()


@numba.njit(cache=True, nogil=True)
def _ou_roads(normals, cars, road, std, rho, innovation_std):  # pragma: no cover - compiled
    """:func:`mr_suspension_env.road.iso8608_road` (no ``initial``) of each listed car from
    its column of ``normals``, into its column of ``road`` (samples x cars).

    ``z[0] = std n[0]``, ``z[k] = n[k] innovation_std + rho z[k - 1]``: the arithmetic of the
    numpy version (``scipy.signal.lfilter`` evaluates ``e[k] + rho z[k - 1]``), so the same
    numbers bit for bit. The cars' recursions run side by side: each is a chain of dependent
    multiply-adds, which alone would leave the FPU idle most of the time.
    """
    g = cars.size
    z = np.empty(g)
    for j in range(g):
        z[j] = std * normals[0, j]
        road[0, cars[j]] = z[j]
    for k in range(1, road.shape[0]):
        for j in range(g):
            z[j] = normals[k, j] * innovation_std + rho * z[j]
            road[k, cars[j]] = z[j]


class Simulator:
    """``n`` independent cars, each with its own road and random stream.

    Each car's episode consumes its generator in the same order (road, then settled state),
    so car ``i`` of a batch matches a batch of one with the same generator exactly.

    Per-car quantities live in one structure-of-arrays buffer ``buf`` (rows ``model.ROW_*``);
    ``state`` (N, 6), ``yield_state``, ``command`` (N,) and ``out`` (N, 7) are views of it.
    ``road`` (samples, N) holds every car's road, column ``i`` for car ``i``.
    """

    def __init__(
        self,
        n: int,
        params: QuarterCarParams,
        road_params: RoadParams,
        config: EpisodeConfig,
    ) -> None:
        if not isinstance(params, QuarterCarParams):
            raise TypeError(f"params must be a QuarterCarParams, got {type(params).__name__}")
        self.n = int(n)
        self.params = params
        self.road_params = road_params
        self.config = config
        self.disc = model.discretize(params, config.physics_dt)
        self.coef = self.disc.period(config.n_sub)
        # the arguments of model.step_batch, looked up once (EpisodeConfig computes them)
        self.n_sub, self.n_steps = config.n_sub, config.n_steps
        self.buf = np.zeros((model.N_ROWS, self.n))
        self._bind_views()
        # samples x cars: a control period of all cars reads a few contiguous rows
        self.road = np.zeros((config.n_road_samples, self.n))
        self.step_index = np.zeros(self.n, dtype=np.int64)
        self.flags = np.ones((2, self.n), dtype=bool)  # [active, truncated] of step_batch
        _, _, self._C, self._D = model.state_space(params)
        self._settled: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}

    _VIEWS = ("state", "yield_state", "command", "out")

    def _bind_views(self) -> None:
        """The per-car views of ``buf`` (N, 6), (N,), (N,), (N, 7)."""
        b = self.buf
        self.state = b[model.ROW_STATE : model.ROW_STATE + 6].T
        self.yield_state = b[model.ROW_YIELD]
        self.command = b[model.ROW_COMMAND]
        self.out = b[model.ROW_OUT : model.ROW_OUT + model.N_OUT].T

    # Pickling and deepcopy copy arrays, not views: rebind the views to the copy's buffer.
    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()

    # -- episodes -------------------------------------------------------------------------
    def reset_cars(
        self,
        cars: np.ndarray,
        rngs: list[np.random.Generator],
        road_params: RoadParams | None = None,
        profile: np.ndarray | None = None,
        spacing: float | None = None,
    ) -> None:
        """Start new episodes for the listed cars.

        A random road (default) starts settled: road and car drawn from their joint stationary
        distribution (exact for the passive car). A replayed ``profile`` (elevations ``spacing``
        m apart) starts at rest in static equilibrium on its first sample.
        """
        rp = road_params or self.road_params
        cfg = self.config
        if (profile is None) != (spacing is None):
            raise ValueError("road_profile and road_spacing must be given together")
        if len(cars) != len(rngs):
            raise ValueError(f"one generator per car: {len(cars)} cars, {len(rngs)} generators")
        if profile is None:
            gain, chol = self._settled_distribution(rp)
            var = rp.stationary_variance
            rho = math.exp(-rp.decay_rate * cfg.physics_dt)
            std, innovation_std = math.sqrt(var), math.sqrt(var * (1.0 - rho * rho))
            m = cfg.n_road_samples
            # column j: car j's draws, the road's normals then the settled state's six
            normals = np.empty((m + 6, _RESET_GROUP))
            cars = np.asarray(cars, dtype=np.int64)
            for g0 in range(0, len(cars), _RESET_GROUP):
                group = cars[g0 : g0 + _RESET_GROUP]
                for j in range(len(group)):
                    _draw_normals(rngs[g0 + j], normals[:, j])
                _ou_roads(normals, group, self.road, std, rho, innovation_std)
                settle_normals = np.ascontiguousarray(normals[m:].T)  # (car, 6)
                for j, car in enumerate(group):
                    y0 = self.road[0, car : car + 1]
                    n = settle_normals[j : j + 1]
                    self.state[car] = model.settle(gain, chol, y0, n)[0]
        elif len(cars):
            y = road.replay(profile, spacing, rp.speed, cfg.physics_dt, cfg.n_road_samples)
            self.road[:, cars] = y[:, None]
            self.state[cars] = [0.0, 0.0, 0.0, y[0], y[0], y[0]]
        self.yield_state[cars] = 0.0
        self.command[cars] = 0.0
        self.step_index[cars] = 0
        # outputs at the start instant, with no MR force yet
        C, D = self._C, self._D
        x = self.state[cars]
        y0 = self.road[0, cars]
        # Row-wise products (not one matrix product) so each car's numbers do not depend on
        # how many cars are reset together: bit-identical to the batch of one.
        self.out[cars, :4] = (x[:, None, :] * C).sum(axis=-1) + y0[:, None] * D[:, 1]
        self.out[cars, model.OUT_MR_FORCE] = 0.0
        self.out[cars, model.OUT_YIELD] = 0.0
        self.out[cars, model.OUT_ROAD] = y0

    def _settled_distribution(self, rp: RoadParams) -> tuple[np.ndarray, np.ndarray]:
        """model.settled_distribution, once per road filter (a Lyapunov solve each)."""
        key = (rp.decay_rate, rp.diffusion)
        if key not in self._settled:
            self._settled[key] = model.settled_distribution(self.params, *key)
        return self._settled[key]

    # -- stepping -------------------------------------------------------------------------
    def step(self, command: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """Hold the yield-force ``command`` (N,) for one control period; returns the outputs
        (see :func:`mr_suspension_env.model.advance`). The commands are clipped to the
        damper's range ``[0, Fy_max]``; with ``active`` (N,) bool, only those cars move (the
        others hold still). ``flags[1]`` marks the cars whose episode has just ended."""
        command = np.ascontiguousarray(command, dtype=np.float64).reshape(self.n)
        self.flags[0] = True if active is None else active
        status = model.step_batch(
            self.coef,
            self.n_sub,
            self.n_steps,
            self.params.max_yield_force,
            command,
            self.buf,
            self.step_index,
            self.road,
            self.flags,
        )
        self.raise_for(status)
        return self.out

    @staticmethod
    def raise_for(status: int) -> None:
        """The error behind an error status of :func:`model.step_batch`."""
        if status == model.EPISODE_OVER:
            raise ResetNeeded(
                "episode is over (episode_seconds reached): reset before stepping again"
            )
        if status == model.NOT_FINITE:
            raise ValueError("yield-force commands must be finite")

    @property
    def done(self) -> np.ndarray:
        """Cars whose episode has reached ``episode_seconds``."""
        return self.step_index >= self.config.n_steps

"""Episodes of N cars: roads, settled starts and control-period stepping over the physics core.

Knows nothing of Gymnasium: :mod:`mr_suspension_env.env` builds both the scalar env (N = 1)
and the vector env on this one class, so they cannot diverge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
        Physics substep, s; must divide ``control_dt``. Default 1 ms (RMS error < 0.1 % for
        passive and sky-hook against a 10x finer step, see ``benchmarks/env_speed.py``).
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


class Simulator:
    """``n`` independent cars, each with its own road and random stream.

    Each car's episode consumes its generator in the same order (road, then settled state),
    so car ``i`` of a batch matches a batch of one with the same generator exactly.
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
        self.state = np.zeros((self.n, 6))
        self.yield_state = np.zeros(self.n)
        self.road = np.zeros((self.n, config.n_road_samples))
        self.step_index = np.zeros(self.n, dtype=np.int64)
        self.out = np.zeros((self.n, model.N_OUT))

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
        for car, rng in zip(cars, rngs, strict=True):
            if profile is None:
                y = road.iso8608_road(rp, cfg.physics_dt, cfg.n_road_samples, rng)
                x = model.settled_states(
                    self.params, rp.decay_rate, rp.diffusion, y[:1], rng.standard_normal((1, 6))
                )[0]
            else:
                y = road.replay(profile, spacing, rp.speed, cfg.physics_dt, cfg.n_road_samples)
                x = np.array([0.0, 0.0, 0.0, y[0], y[0], y[0]])
            self.road[car] = y
            self.state[car] = x
        self.yield_state[cars] = 0.0
        self.step_index[cars] = 0
        # outputs at the start instant, with no MR force yet
        A, B, C, D = model.state_space(self.params)
        x = self.state[cars]
        y0 = self.road[cars, 0]
        # Row-wise products (not one matrix product) so each car's numbers do not depend on
        # how many cars are reset together: bit-identical to the batch of one.
        self.out[cars, :4] = (x[:, None, :] * C).sum(axis=-1) + y0[:, None] * D[:, 1]
        self.out[cars, model.OUT_MR_FORCE] = 0.0
        self.out[cars, model.OUT_YIELD] = 0.0
        self.out[cars, model.OUT_ROAD] = y0

    # -- stepping -------------------------------------------------------------------------
    def step(self, command: np.ndarray) -> np.ndarray:
        """Hold the yield-force ``command`` (N,) for one control period; returns the outputs
        (see :func:`mr_suspension_env.model.advance`)."""
        if self.step_index.max() >= self.config.n_steps:
            raise ResetNeeded(
                "episode is over (episode_seconds reached): reset before stepping again"
            )
        n_sub = self.config.n_sub
        model.advance(
            self.disc,
            self.state,
            self.yield_state,
            command,
            self.road,
            self.step_index * n_sub,
            n_sub,
            self.out,
        )
        self.step_index += 1
        return self.out

    def step_subset(self, command: np.ndarray, cars: np.ndarray) -> None:
        """Step only ``cars`` (the others hold still), e.g. while the rest autoreset."""
        state, ys = self.state[cars], self.yield_state[cars]
        out = self.out[cars]
        n_sub = self.config.n_sub
        model.advance(
            self.disc,
            state,
            ys,
            np.ascontiguousarray(command[cars]),
            np.ascontiguousarray(self.road[cars]),
            self.step_index[cars] * n_sub,
            n_sub,
            out,
        )
        self.state[cars], self.yield_state[cars], self.out[cars] = state, ys, out
        self.step_index[cars] += 1

    @property
    def done(self) -> np.ndarray:
        """Cars whose episode has reached ``episode_seconds``."""
        return self.step_index >= self.config.n_steps

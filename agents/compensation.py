"""Feed-forward compensation of a damper's response lag, for a controller made for a prompt
damper.

With ``QuarterCarParams(mr_time_constant=tau)`` the damper's yield force follows the command
through a first-order lag, ``dFy/dt = (u - Fy) / tau``. Over a control period ``T`` with the
command ``u`` held, ``Fy(t) = u + (Fy0 - u) exp(-t / tau)``: its mean over the period is
``u (1 - w) + Fy0 w`` with ``w = (tau / T) (1 - exp(-T / tau))``. :class:`LagCompensated`
commands the ``u`` that makes that mean equal to the wrapped controller's yield force ``F*``:
``u = (F* - w Fy0) / (1 - w)``, clipped to the damper's range ``[0, Fy_max]``, and tracks
``Fy0`` with the same model (``Fy`` at the period's end is ``u + (Fy0 - u) exp(-T / tau)``;
the env integrates the lag exactly over its physics substeps, so the model's end value is
the env's when ``tau`` is the damper's).

The clip is where the inversion stops being exact: the lag brings a large force down no
faster than ``exp(-t / tau)`` however low the command, so a controller that switches fast
gets its force late on the way down whatever the compensation. ``python -m
benchmarks.lag_compensation`` measures what that leaves.
"""

from __future__ import annotations

import math

import numpy as np

from mr_suspension_env.params import QuarterCarParams

from .baselines import float32_cap

__all__ = ["LagCompensated"]


class LagCompensated:
    """``policy`` (the ``predict`` protocol, yield forces in N) driving a damper with a
    first-order lag of ``time_constant`` s, at a control period of ``control_dt`` s (the env's
    default 5 ms), commands clipped to ``[0, max_yield_force]`` (default: the nominal car's
    ``Fy_max``). See the module docstring for the law.

    Stateful, as SB3 recurrent policies are: ``state`` is ``(wrapped policy's state, model
    yield force per car)``; pass back the ``state`` it returns. Where ``episode_start`` is
    true the model restarts from zero force, as the env does at a reset.
    """

    def __init__(
        self,
        policy,
        time_constant: float,
        control_dt: float = 0.005,
        max_yield_force: float | None = None,
    ) -> None:
        fmax = QuarterCarParams().max_yield_force if max_yield_force is None else max_yield_force
        for name, value, unit in (
            ("time_constant", time_constant, "s"),
            ("control_dt", control_dt, "s"),
            ("max_yield_force", fmax, "N"),
        ):
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0 ({unit}), got {value!r}")
        self.policy = policy
        self.env_kwargs = getattr(policy, "env_kwargs", None) or {}
        self.time_constant, self.control_dt = float(time_constant), float(control_dt)
        self.max_yield_force = float(fmax)
        self._cap = float32_cap(self.max_yield_force)
        self.decay = math.exp(-self.control_dt / self.time_constant)  # Fy0's share at T
        self.mean_weight = self.time_constant / self.control_dt * (1.0 - self.decay)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)
        inner, model = (None, None) if state is None else state
        wanted, inner = self.policy.predict(
            obs, state=inner, episode_start=episode_start, deterministic=deterministic
        )
        wanted = np.asarray(wanted, dtype=np.float64).reshape(-1)
        if model is None:
            model = np.zeros_like(wanted)
        if episode_start is not None:
            model = np.where(np.reshape(episode_start, -1), 0.0, model)
        w = self.mean_weight
        command = np.clip((wanted - w * model) / (1.0 - w), 0.0, self._cap).astype(np.float32)
        sent = command.astype(np.float64)  # the model follows what the env receives
        model = sent + (model - sent) * self.decay
        action = command[:, None]
        return (action[0] if obs.ndim == 1 else action), (inner, model)

    def __repr__(self) -> str:
        return f"LagCompensated({self.policy!r}, time_constant={self.time_constant})"

"""Two ways to run a controller made for a prompt damper on a damper that responds late.

**Feed-forward inversion** (:class:`LagCompensated`). With
``QuarterCarParams(mr_time_constant=tau)`` the damper's yield force follows the command
through a first-order lag, ``dFy/dt = (u - Fy) / tau``. Over a control period ``T`` with the
command ``u`` held, ``Fy(t) = u + (Fy0 - u) exp(-t / tau)``: its mean over the period is
``u (1 - w) + Fy0 w`` with ``w = (tau / T) (1 - exp(-T / tau))``. :class:`LagCompensated`
commands the ``u`` that makes that mean equal to the wrapped controller's yield force ``F*``:
``u = (F* - w Fy0) / (1 - w)``, clipped to the damper's range ``[0, Fy_max]``, and tracks
``Fy0`` with the same model (``Fy`` at the period's end is ``u + (Fy0 - u) exp(-t / tau)``
at ``t = T``; the env integrates the lag exactly over its physics substeps, so the model's
end value is the env's when ``tau`` is the damper's). The clip is where the inversion stops
being exact: the lag brings a large force down no faster than ``exp(-t / tau)`` however low
the command, so a controller that switches fast gets its force late on the way down
whatever the compensation. ``python -m experiments.lag_compensation`` measures what that
leaves.

**State prediction** (:class:`StatePredictor`). Instead of changing the command, change
what the controller sees: the observation the car is predicted to give ``horizon`` seconds
later, so that the force that arrives late is the one meant for the moment it arrives (the
idea of a Smith predictor). The prediction is the car's own linear model (paper eq. 6, the
passive damping ``c2`` included) over the horizon with the MR force and the road elevation
held at their present values: exact for the passive car on a level road, and first order in
the horizon otherwise. ``python -m experiments.prediction`` chooses the horizon for a damper
on validation roads.
"""

from __future__ import annotations

import math

import numpy as np

from agents.controllers.baselines import float32_cap
from mr_suspension_env.env import OBSERVATION_INDEX
from mr_suspension_env.linalg import held_input_discretisation, state_space
from mr_suspension_env.params import QuarterCarParams

__all__ = ["LATE_DAMPER_HORIZON", "LagCompensated", "StatePredictor"]

LATE_DAMPER_HORIZON = 0.006
"""The prediction horizon (s) for the shipped generalist on a damper that responds late (a
response lag or the Bouc-Wen damper): ``python -m experiments.prediction`` on 200 validation
roads (seeds 2000-2199), the horizon whose smallest margin against sky-hook, in units of its
scatter over 20-road sets, is largest over the 15 ms lag and the Bouc-Wen cells together
(``docs/sim_to_real.md``). It is no worse than sky-hook there with lags of 5 to 30 ms as well.
On the prompt Bingham damper the shipped generalist runs without prediction."""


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


class StatePredictor:
    """``policy`` (the ``predict`` protocol) acting on the observation predicted ``horizon``
    seconds ahead (see the module docstring): the car's state ``X = [x1', x2', x3', x1, x2,
    x3]`` is rebuilt from the observation in the road's frame (``x1`` = tire deflection,
    ``x2 = x1 +`` suspension deflection, ``x3 = x1 +`` motor deflection), advanced by
    ``X(h) = exp(A h) X + (integral of exp(A s) ds over [0, h]) B_F F`` with ``A, B`` of
    :func:`mr_suspension_env.model.state_space` (``params``: the car the model assumes,
    default the nominal one) and ``F`` the observed MR force, and turned back into the
    observation's entries; the MR force entry is the held ``F``. Entries beyond the nine of
    the state (the road preview) are passed on unchanged. ``horizon = 0`` passes the
    observation on unchanged. The default horizon is :data:`LATE_DAMPER_HORIZON`.

    The wrapped policy's ``state`` is passed through, so a stateful policy (the generalist's
    running RMS) keeps its memory; its memory then holds the predicted observations.
    """

    def __init__(
        self, policy, horizon: float = LATE_DAMPER_HORIZON, params: QuarterCarParams | None = None
    ) -> None:
        number = isinstance(horizon, (int, float, np.integer, np.floating))
        number = number and not isinstance(horizon, bool)
        if not (number and math.isfinite(horizon) and 0.0 <= horizon <= 0.1):
            raise ValueError(f"horizon must be a number in [0, 0.1] (s), got {horizon!r}")
        params = QuarterCarParams() if params is None else params
        if not isinstance(params, QuarterCarParams):
            raise TypeError(f"params must be a QuarterCarParams, got {type(params).__name__}")
        self.policy = policy
        self.env_kwargs = getattr(policy, "env_kwargs", None) or {}
        self.horizon, self.params = float(horizon), params
        A, B, C, D = state_space(params)
        # the car over the horizon with the force held: exp(A h) and the held force's column
        self._phi, g_force = held_input_discretisation(A, B[:, 0], self.horizon)
        self._g_force = g_force[:, 0]
        self._acc_row, self._acc_force = C[0], D[0, 0]  # body acceleration = C[0] X + D F

    def predicted(self, observation) -> np.ndarray:
        """The observation (shape ``(9 + preview,)`` or ``(n, 9 + preview)``) predicted
        ``horizon`` ahead, float32 as the env's."""
        obs = np.asarray(observation)
        if self.horizon == 0.0:
            return obs
        out = self._predicted64(np.array(obs, dtype=np.float64, ndmin=2)).astype(np.float32)
        return out[0] if obs.ndim == 1 else out

    def matrix(self, width: int = OBSERVATION_INDEX.size) -> np.ndarray:
        """``(width, width)``: the prediction is linear in the observation, ``predicted(obs)
        = obs @ matrix().T`` (before the float32 rounding), for observations of ``width``
        entries (9, or 9 plus a road preview, which passes unchanged). What an exported
        graph applies first (``agents.export.onnx``)."""
        if not isinstance(width, int) or isinstance(width, bool) or width < OBSERVATION_INDEX.size:
            raise ValueError(f"width must be an int >= {OBSERVATION_INDEX.size}, got {width!r}")
        if self.horizon == 0.0:
            return np.eye(width)  # as predicted(): the observation itself
        return self._predicted64(np.eye(width)).T

    def _predicted64(self, o: np.ndarray) -> np.ndarray:
        if o.shape[-1] < OBSERVATION_INDEX.size:
            raise ValueError(
                f"observation must have at least {OBSERVATION_INDEX.size} entries, "
                f"got {o.shape[-1]}"
            )
        k = OBSERVATION_INDEX
        x1 = o[:, k.tire_defl]
        state = np.stack(
            [
                o[:, k.wheel_vel],
                o[:, k.body_vel],
                o[:, k.motor_vel],
                x1,
                x1 + o[:, k.susp_defl],
                x1 + o[:, k.motor_defl],
            ],
            axis=1,
        )
        force = o[:, k.mr_force]
        x = state @ self._phi.T + force[:, None] * self._g_force[None, :]
        out = o.copy()
        out[:, k.wheel_vel], out[:, k.body_vel], out[:, k.motor_vel] = x[:, 0], x[:, 1], x[:, 2]
        out[:, k.susp_defl] = x[:, 4] - x[:, 3]
        out[:, k.susp_vel] = x[:, 1] - x[:, 0]
        out[:, k.motor_defl] = x[:, 5] - x[:, 3]
        out[:, k.tire_defl] = x[:, 3]
        out[:, k.body_acc] = x @ self._acc_row + self._acc_force * force
        return out

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.policy.predict(
            self.predicted(observation),
            state=state,
            episode_start=episode_start,
            deterministic=deterministic,
        )

    def __repr__(self) -> str:
        return f"StatePredictor({self.policy!r}, horizon={self.horizon})"

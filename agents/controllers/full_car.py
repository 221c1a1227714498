"""Semi-active controllers for the four-corner car (``MRFullCar-v0``), behind SB3's
``predict``: the quarter car's laws at each corner, and the modal sky-hook.

Every controller maps the env's observation (``(34,)`` or a batch ``(N, 34)``,
:data:`mr_suspension_env.full_car.env.OBS`) to the four commanded yield forces (FL, FR, RL,
RR; ``(4,)`` or ``(N, 4)``, float32, each within ``[0, Fy_max]``). A corner's law reads the
body's velocity and acceleration *above that wheel*: ``z_i' = z' - x_i theta' + y_i phi'``
(the body-corner kinematics of :mod:`mr_suspension_env.full_car.params`). A desired force is
realised by the quarter car's one rule (:func:`agents.controllers.baselines.
realisable_yield_force`): the MR damper gives it where it has the damper's sign.

Gains are the quarter car's defaults (chosen there on training roads; not re-tuned for the
full car, so these rows are the quarter-car laws transplanted as they are).
"""

from __future__ import annotations

import numpy as np

from agents.controllers.baselines import Gains, float32_cap, realisable_yield_force
from mr_suspension_env.full_car import FullCarParams
from mr_suspension_env.full_car.env import OBS
from mr_suspension_env.layout import OBS as QUARTER_OBS
from mr_suspension_env.validation import real

__all__ = [
    "FullCarController",
    "ModalSkyhook",
    "PerCorner",
    "PerCornerADD",
    "PerCornerGroundhook",
    "PerCornerSHADD",
    "PerCornerSkyhook",
    "Passive",
    "corner_observations",
]

_VEL = [OBS.heave_vel, OBS.pitch_vel, OBS.roll_vel]
_ACC = [OBS.heave_acc, OBS.pitch_acc, OBS.roll_acc]


def _corner_map(params: FullCarParams) -> np.ndarray:
    """``(4, 3)``: body-corner height per unit heave, pitch and roll."""
    return np.array([[1.0, -x, y] for x, y in params.corner_positions])


class FullCarController(Gains):
    """Base: ``predict`` over ``yield_force(obs) -> (N, 4)`` for a float64 batch ``(N, 34)``,
    capped at each damper's ``Fy_max``."""

    def __init__(self, params: FullCarParams | None = None) -> None:
        self.params = FullCarParams() if params is None else params
        self._cap = np.array([float32_cap(f) for f in self.params.max_yield_force])
        self._E = _corner_map(self.params)

    def corner_velocity(self, obs: np.ndarray) -> np.ndarray:
        """``(N, 4)`` body velocity above each wheel, m/s."""
        return obs[:, _VEL] @ self._E.T

    def corner_acceleration(self, obs: np.ndarray) -> np.ndarray:
        """``(N, 4)`` body acceleration above each wheel, m/s^2."""
        return obs[:, _ACC] @ self._E.T

    @staticmethod
    def susp_vel(obs: np.ndarray) -> np.ndarray:
        return obs[:, OBS.susp_vel_FL : OBS.susp_vel_FL + 4]

    @staticmethod
    def wheel_vel(obs: np.ndarray) -> np.ndarray:
        return obs[:, OBS.wheel_vel_FL : OBS.wheel_vel_FL + 4]

    def yield_force(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Yield forces for ``(34,)`` or ``(N, 34)``; returns ``(action, state)``."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim not in (1, 2) or obs.shape[-1] != OBS.size:
            raise ValueError(
                f"observation must have shape ({OBS.size},) or (N, {OBS.size}), got {obs.shape}"
            )
        fy = self.yield_force(np.atleast_2d(obs))
        action = np.clip(fy, 0.0, self._cap).astype(np.float32)
        return (action[0] if obs.ndim == 1 else action), state


class Passive(FullCarController):
    """``Fy = 0`` at every corner: only each damper's inherent ``c2``."""

    def yield_force(self, obs):
        return np.zeros((obs.shape[0], 4))


class PerCornerSkyhook(FullCarController):
    """Clipped sky-hook (paper eqs. 7, 16, 17) at each corner on the body velocity above it:
    ``Fy_i = C_sky |z_i'|`` where ``z_i' d_i' >= 0``. Default ``C_sky`` 2000 N s/m (the
    paper's)."""

    def __init__(self, c_sky: float = 2000.0, params: FullCarParams | None = None) -> None:
        super().__init__(params)
        self.c_sky = real("c_sky", c_sky, low=0.0)

    def yield_force(self, obs):
        return realisable_yield_force(self.c_sky * self.corner_velocity(obs), self.susp_vel(obs))

    def _gains(self):
        return {"c_sky": self.c_sky}


class ModalSkyhook(FullCarController):
    """Modal sky-hook: sky-hook force and moments on the body's heave, pitch and roll
    (``-c_h z'``, ``-c_p theta'``, ``-c_r phi'``), distributed to the four corners by the
    least-squares (minimum-norm) solution of ``sum_i -u_i e_i = w`` (``e_i`` the corner's
    lever arms), each clipped to what its damper can give. Defaults: the per-corner sky-hook's
    own modal damping with ``C_sky`` = 2000 N s/m (``c_h = 4 C``, ``c_p = C sum x_i^2``, ``c_r =
    C sum y_i^2``) without its cross-coupling terms."""

    def __init__(
        self,
        c_heave: float | None = None,
        c_pitch: float | None = None,
        c_roll: float | None = None,
        params: FullCarParams | None = None,
    ) -> None:
        super().__init__(params)
        E = self._E
        c = 2000.0
        self.c_heave = real("c_heave", 4 * c if c_heave is None else c_heave, low=0.0)
        self.c_pitch = real(
            "c_pitch", c * (E[:, 1] ** 2).sum() if c_pitch is None else c_pitch, low=0.0
        )
        self.c_roll = real(
            "c_roll", c * (E[:, 2] ** 2).sum() if c_roll is None else c_roll, low=0.0
        )
        self._split = np.linalg.pinv(E.T)  # (4, 3): u = -pinv(E^T) w

    def yield_force(self, obs):
        w = -obs[:, _VEL] * np.array([self.c_heave, self.c_pitch, self.c_roll])
        u = -(w @ self._split.T)  # on the wheels (the body feels -u at each corner)
        return realisable_yield_force(u, self.susp_vel(obs))

    def _gains(self):
        return {"c_heave": self.c_heave, "c_pitch": self.c_pitch, "c_roll": self.c_roll}


class PerCornerGroundhook(FullCarController):
    """Clipped ground-hook at each corner: ``u_i = -c_gnd w_i'``. Default 200 N s/m (the
    quarter car's)."""

    def __init__(self, c_gnd: float = 200.0, params: FullCarParams | None = None) -> None:
        super().__init__(params)
        self.c_gnd = real("c_gnd", c_gnd, low=0.0)

    def yield_force(self, obs):
        return realisable_yield_force(-self.c_gnd * self.wheel_vel(obs), self.susp_vel(obs))

    def _gains(self):
        return {"c_gnd": self.c_gnd}


class _TwoState(FullCarController):
    def __init__(self, c_max: float, params: FullCarParams | None) -> None:
        super().__init__(params)
        self.c_max = real("c_max", c_max, low=0.0)
        self._c2 = np.array([self.params.corner(i).c2 for i in range(4)])
        if np.any(self.c_max < self._c2):
            raise ValueError(
                f"c_max must be >= every corner's c2 ({self._c2.max()} N s/m), got {c_max!r}"
            )

    def _on_force(self, obs, on):
        return np.where(on, (self.c_max - self._c2) * np.abs(self.susp_vel(obs)), 0.0)


class PerCornerADD(_TwoState):
    """The acceleration-driven damper (Savaresi et al. 2005) at each corner, on the body
    acceleration above it. Default ``c_max`` 2000 N s/m (the quarter car's)."""

    def __init__(self, c_max: float = 2000.0, params: FullCarParams | None = None) -> None:
        super().__init__(c_max, params)

    def yield_force(self, obs):
        return self._on_force(obs, self.corner_acceleration(obs) * self.susp_vel(obs) > 0.0)

    def _gains(self):
        return {"c_max": self.c_max}


class PerCornerSHADD(_TwoState):
    """Mixed sky-hook/ADD (Savaresi & Spelta 2007) at each corner; ``alpha`` defaults to the
    quarter car's ``sqrt(2 k2 / m2)`` with a quarter of the body mass per corner."""

    def __init__(
        self, c_max: float = 2000.0, alpha: float | None = None, params: FullCarParams | None = None
    ) -> None:
        super().__init__(c_max, params)
        if alpha is None:
            alpha = float(np.sqrt(2.0 * self.params.front.k2 / (self.params.body_mass / 4)))
        self.alpha = real("alpha", alpha, low=0.0)

    def yield_force(self, obs):
        vel, acc, v = self.corner_velocity(obs), self.corner_acceleration(obs), self.susp_vel(obs)
        use_sky = acc**2 - self.alpha**2 * vel**2 <= 0.0
        return self._on_force(obs, np.where(use_sky, vel * v > 0.0, acc * v > 0.0))

    def _gains(self):
        return {"c_max": self.c_max, "alpha": self.alpha}


def corner_observations(obs: np.ndarray, params: FullCarParams) -> np.ndarray:
    """``(N, 4, 9)``: what a quarter-car controller at each corner would observe
    (``MRQuarterCar-v0``'s observation order): the body velocity and acceleration above the
    wheel, the corner's wheel and motor velocities, deflections and MR force."""
    Q = QUARTER_OBS
    E = _corner_map(params)
    n = obs.shape[0]
    out = np.empty((n, 4, Q.size))
    out[:, :, Q.body_vel] = obs[:, _VEL] @ E.T
    out[:, :, Q.body_acc] = obs[:, _ACC] @ E.T
    for name, first in (
        ("wheel_vel", OBS.wheel_vel_FL),
        ("motor_vel", OBS.motor_vel_FL),
        ("susp_defl", OBS.susp_defl_FL),
        ("susp_vel", OBS.susp_vel_FL),
        ("motor_defl", OBS.motor_defl_FL),
        ("tire_defl", OBS.tire_defl_FL),
        ("mr_force", OBS.mr_force_FL),
    ):
        out[:, :, getattr(Q, name)] = obs[:, first : first + 4]
    return out


class PerCorner(FullCarController):
    """Any quarter-car policy (``predict`` on ``MRQuarterCar-v0`` observations) applied at each
    corner, zero-shot: e.g. the shipped generalist, ``PerCorner(load_pretrained("generalist"))``.
    The policy sees each corner as a quarter car (:func:`corner_observations`)."""

    def __init__(self, policy, params: FullCarParams | None = None, name: str = "policy") -> None:
        super().__init__(params)
        self.policy = policy
        self.name = name

    def yield_force(self, obs):
        q = corner_observations(obs, self.params).reshape(-1, 9).astype(np.float32)
        action, _ = self.policy.predict(q, deterministic=True)
        return np.asarray(action, dtype=np.float64).reshape(obs.shape[0], 4)

    def __repr__(self) -> str:
        return f"PerCorner({self.name})"

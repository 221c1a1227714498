"""Classic semi-active suspension controllers for the MR quarter car, behind SB3's ``predict``.

Every controller maps the env's raw observation (shape ``(9,)`` or a batch ``(N, 9)``, see
:data:`mr_suspension_env.env.OBSERVATION_NAMES`) to the commanded yield force ``Fy`` in N
(shape ``(1,)`` or ``(N, 1)``, float32, always in ``[0, Fy_max]``). The damper picks the force's
sign: the MR force is ``F = Fy sgn(x2' - x1')`` on the wheel and ``-F`` on the body (paper eq. 2),
so a controller can only choose *how much* the damper resists, and only ever dissipates energy.
The inherent viscous ``c2 (x2' - x1')`` always acts on top; ``Fy = 0`` is the passive car.

A desired force ``u`` on the wheel (``-u`` on the body) is *realisable* when it has the sign the
damper gives it, ``u (x2' - x1') >= 0``; then ``Fy = |u|``, otherwise the best the damper can
do is ``Fy = 0`` (the clipped-optimal rule of sky-hook, paper eq. 17). All continuous laws here
use that one rule (:func:`realisable_yield_force`).

Default gains: sky-hook keeps the paper's ``C_sky = 2000 N s/m``; the others come from a coarse
sweep on the standard benchmark scenario (class C, 20 m/s) with *training* roads (seeds 0-19,
never the evaluation seeds, :mod:`agents.seeds`), each class's docstring says how. The
criterion is the env's own scalar objective, the mean episode return (equal weights on body
acceleration, tire load and travel), unless it is optimal at "do nothing" (then the law's own
target). On this car no law lowers the RMS body acceleration below passive: ``Fy = 0`` already
leaves the inherent ``c2 = 1190 N s/m`` (damping ratio ~0.4) and any yield force only adds to
it. Even an ideal active sky-hook force ``-2000 x2'`` would lower it only 9 % (Lyapunov), and
the clipping's switching adds high-frequency force that outweighs that. What the laws buy is
travel (and return).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from mr_suspension_env.env import OBSERVATION_NAMES
from mr_suspension_env.layout import OBS, RELATIVE_IN_OBS
from mr_suspension_env.linalg import relative_state_space
from mr_suspension_env.params import QuarterCarParams, RoadParams
from mr_suspension_env.reward import performance_outputs
from mr_suspension_env.validation import real

__all__ = [
    "ADD",
    "SHADD",
    "BaselineController",
    "Gains",
    "ClippedLQR",
    "Groundhook",
    "Hybrid",
    "OnOffSkyhook",
    "Passive",
    "Skyhook",
    "float32_cap",
    "realisable_yield_force",
]


def float32_cap(max_yield_force: float) -> np.float32:
    """The largest float32 not above ``max_yield_force``: a float32 action clipped to it never
    leaves ``[0, Fy_max]``, so the env has nothing to clip."""
    cap = np.float32(max_yield_force)
    return cap if cap <= max_yield_force else np.nextafter(cap, np.float32(0))


def realisable_yield_force(u: np.ndarray, susp_vel: np.ndarray) -> np.ndarray:
    """Yield force that best realises a desired force ``u`` on the wheel (``-u`` on the body).

    ``Fy = |u|`` where ``u (x2' - x1') >= 0`` (the MR force has that sign), else 0; not capped.
    """
    return np.where(u * susp_vel >= 0.0, np.abs(u), 0.0)


class Gains:
    """The controllers' ``repr``: the class name and its gains (``_gains()``)."""

    def __repr__(self) -> str:
        gains = ", ".join(f"{k}={v:g}" for k, v in self._gains().items())
        return f"{type(self).__name__}({gains})"

    def _gains(self) -> dict[str, float]:
        return {}


class BaselineController(Gains):
    """Base of the hand-written controllers: SB3's ``predict`` over :meth:`yield_force`.

    Subclasses implement ``yield_force(obs) -> Fy`` for a float64 batch ``obs`` of shape
    ``(N, 9)``; ``predict`` handles shapes, dtype and the cap at ``Fy_max``. Stateless: the
    recurrent ``state`` is passed through unchanged.
    """

    def __init__(self, params: QuarterCarParams | None = None) -> None:
        self.params = QuarterCarParams() if params is None else params
        self.max_yield_force = self.params.max_yield_force
        self._cap = float32_cap(self.max_yield_force)

    def yield_force(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Commanded yield force for one observation ``(9,)`` or a batch ``(N, 9)``; in an env
        with road preview, the entries after the ninth (``(N, 9 + P)``) are ignored: these
        controllers do not look ahead.

        Returns ``(action, state)``: ``action`` float32 of shape ``(1,)`` or ``(N, 1)`` in N,
        within ``[0, Fy_max]``; ``state`` as given (these controllers have none).
        """
        obs = np.asarray(observation, dtype=np.float64)
        n = len(OBSERVATION_NAMES)
        if obs.ndim not in (1, 2) or obs.shape[-1] < n:
            raise ValueError(
                f"observation must have shape ({n},) or (N, {n}) (or {n} + preview points), "
                f"got {obs.shape}"
            )
        fy = self.yield_force(np.atleast_2d(obs))
        action = np.clip(fy, 0.0, self._cap).astype(np.float32)[:, None]
        return (action[0] if obs.ndim == 1 else action), state


class Passive(BaselineController):
    """The passive car: ``Fy = 0``, only the MR damper's inherent ``c2`` acts (paper Fig. 1b)."""

    def yield_force(self, obs):
        return np.zeros(obs.shape[0])


class Skyhook(BaselineController):
    """Clipped continuous sky-hook, exactly paper eqs. 7, 16, 17 (Karnopp et al. 1974).

    Desired body force ``Fd = -C_sky x2'`` (eq. 7); the MR damper realises it when
    ``x2' (x2' - x1') >= 0``, so ``Fy = min(C_sky |x2'|, Fy_max)`` there and 0 otherwise
    (eq. 17). ``c_sky`` in N s/m; the paper's 2000 N s/m is its compromise of Fig. 3.
    """

    def __init__(self, c_sky: float = 2000.0, params: QuarterCarParams | None = None) -> None:
        super().__init__(params)
        self.c_sky = real("c_sky", c_sky, low=0.0)

    def yield_force(self, obs):
        return realisable_yield_force(self.c_sky * obs[:, OBS.body_vel], obs[:, OBS.susp_vel])

    def _gains(self):
        return {"c_sky": self.c_sky}


class OnOffSkyhook(BaselineController):
    """On-off sky-hook (Karnopp, Crosby & Harwood 1974): ``Fy = f_on`` when
    ``x2' (x2' - x1') > 0``, else 0.

    ``f_on`` in N. Default 100 N, the best mean return of a sweep over 25-800 N (-4 % vs
    passive; body acceleration rises and travel falls monotonically with ``f_on``, and above
    ~200 N the return worsens fast: 400 N is +28 % body acceleration). It is of the order of
    the paper's sky-hook's typical force ``C_sky rms(x2')`` ~ 2000 x 0.10 = 200 N while on: the
    scale of "a few hundred newtons" that matters on this road (``docs/usage.md``, action maps).
    """

    def __init__(self, f_on: float = 100.0, params: QuarterCarParams | None = None) -> None:
        super().__init__(params)
        self.f_on = real("f_on", f_on, low=0.0)

    def yield_force(self, obs):
        on = obs[:, OBS.body_vel] * obs[:, OBS.susp_vel] > 0.0
        return np.where(on, self.f_on, 0.0)

    def _gains(self):
        return {"f_on": self.f_on}


class Groundhook(BaselineController):
    """Clipped ground-hook (Valasek et al. 1997): a damper from the wheel to the ground.

    Desired wheel force ``u = -c_gnd x1'``, realisable when ``-x1' (x2' - x1') >= 0``:
    ``Fy = c_gnd |x1'|`` there, else 0. ``c_gnd`` in N s/m. Default 200 N s/m: the return
    only worsens with ``c_gnd`` here, so the law's own target decides: the lowest RMS tire load
    of a sweep over 100-4000 N s/m lies at 100-300 (-0.4 %); above ~1000 the tire load rises
    too and body acceleration grows ~4 % per 100 N s/m.
    """

    def __init__(self, c_gnd: float = 200.0, params: QuarterCarParams | None = None) -> None:
        super().__init__(params)
        self.c_gnd = real("c_gnd", c_gnd, low=0.0)

    def yield_force(self, obs):
        return realisable_yield_force(-self.c_gnd * obs[:, OBS.wheel_vel], obs[:, OBS.susp_vel])

    def _gains(self):
        return {"c_gnd": self.c_gnd}


class Hybrid(BaselineController):
    """Hybrid sky-hook/ground-hook (Ahmadian & Pare 2000, J. Intell. Mater. Syst. Struct. 11).

    ``Fy = alpha Fy_sky + (1 - alpha) Fy_gnd`` with each component clipped to what the damper
    can realise on its own: ``Fy_sky = C_sky |x2'|`` where ``x2' (x2' - x1') >= 0`` and
    ``Fy_gnd = c_gnd |x1'|`` where ``-x1' (x2' - x1') >= 0`` (0 otherwise). Both realisable
    components push the same way (the damper's), so their magnitudes add. ``alpha = 1`` is
    :class:`Skyhook`, ``alpha = 0`` :class:`Groundhook`. Defaults: the sky-hook and
    ground-hook defaults and the even mix ``alpha = 0.5``.
    """

    def __init__(
        self,
        c_sky: float = 2000.0,
        c_gnd: float = 200.0,
        alpha: float = 0.5,
        params: QuarterCarParams | None = None,
    ) -> None:
        super().__init__(params)
        self.c_sky = real("c_sky", c_sky, low=0.0)
        self.c_gnd = real("c_gnd", c_gnd, low=0.0)
        self.alpha = real("alpha", alpha, low=0.0)
        if self.alpha > 1:
            raise ValueError(f"alpha must be in [0, 1], got {alpha!r}")

    def yield_force(self, obs):
        v = obs[:, OBS.susp_vel]
        sky = realisable_yield_force(self.c_sky * obs[:, OBS.body_vel], v)
        gnd = realisable_yield_force(-self.c_gnd * obs[:, OBS.wheel_vel], v)
        return self.alpha * sky + (1.0 - self.alpha) * gnd

    def _gains(self):
        return {"c_sky": self.c_sky, "c_gnd": self.c_gnd, "alpha": self.alpha}


class _TwoState(BaselineController):
    """Two-state damper ``c in {c_min, c_max}`` (Savaresi et al.) on the MR damper.

    ``c_min`` is the inherent ``c2`` (``Fy = 0``); ``c_max`` is emulated by the yield force
    ``Fy = (c_max - c2) |x2' - x1'|``, so the damper's total force is ``c_max (x2' - x1')``
    (up to the ``Fy_max`` cap).
    """

    def __init__(self, c_max: float, params: QuarterCarParams | None) -> None:
        super().__init__(params)
        self.c_max = real("c_max", c_max, low=0.0)
        if self.c_max < self.params.c2:
            raise ValueError(
                f"c_max must be >= the damper's inherent c2 = {self.params.c2} N s/m, got {c_max!r}"
            )

    def _on_force(self, obs, on):
        return np.where(on, (self.c_max - self.params.c2) * np.abs(obs[:, OBS.susp_vel]), 0.0)


class ADD(_TwoState):
    """Acceleration-driven damper (Savaresi, Silani & Bittanti 2005, ASME JDSMC 127(2)).

    Two-state law: ``c = c_max`` when ``x2'' (x2' - x1') > 0``, else ``c_min`` (= ``c2``,
    ``Fy = 0``); ``c_max`` is realised as ``Fy = (c_max - c2) |x2' - x1'|``. ``x2''`` is the
    measured body acceleration (observation ``body_acc``, which includes the damper's own
    force). ``c_max`` in N s/m; default 2000 (the paper's ``C_sky``, ~1.7 ``c2``). ADD assumes a
    small ``c_min``; here ``c_min = c2`` dominates ``x2'' = -(k2 d + c2 v + F)/m2``, so its
    condition holds only ~10 % of the time on the standard road and ADD stays near passive:
    every ``c_max`` of a sweep over 1500-12 000 is worse than passive on body acceleration
    (+0.2 % at 2000, +8 % at 12 000), and the return is flat up to ~2000.
    """

    def __init__(self, c_max: float = 2000.0, params: QuarterCarParams | None = None) -> None:
        super().__init__(c_max, params)

    def yield_force(self, obs):
        return self._on_force(obs, obs[:, OBS.body_acc] * obs[:, OBS.susp_vel] > 0.0)

    def _gains(self):
        return {"c_max": self.c_max}


class SHADD(_TwoState):
    """Mixed sky-hook / ADD (Savaresi & Spelta 2007, ASME JDSMC 129(4), "Mixed Sky-Hook and
    ADD: approaching the filtering limits of a semi-active suspension").

    Per step: where ``x2''^2 - alpha^2 x2'^2 <= 0`` (body motion dominated by low frequency)
    use the two-state sky-hook test ``x2' (x2' - x1') > 0``, else the ADD test
    ``x2'' (x2' - x1') > 0``; ``c = c_max`` when the chosen test holds, ``c_min`` otherwise
    (realised as in :class:`ADD`). ``alpha`` (rad/s) is the crossover frequency between the
    SH and ADD filtering. Defaults: ``c_max`` = 2000 N s/m (as :class:`ADD`) and ``alpha =
    sqrt(2 k2 / m2)`` (14.0 rad/s, 2.2 Hz with the paper's car), the damping-invariant frequency
    of the body mode: below it more damping filters the body better (SH's domain), above it
    less does (ADD's). A sweep of ``alpha`` over 2 pi (0.5-8 Hz) on training roads trades body
    acceleration (+0.2 % to +6 %) against travel (-1 % to -15 %); the return improves towards
    pure two-state SH (large ``alpha``), so the default keeps Savaresi & Spelta's crossover.
    """

    def __init__(
        self,
        c_max: float = 2000.0,
        alpha: float | None = None,
        params: QuarterCarParams | None = None,
    ) -> None:
        super().__init__(c_max, params)
        if alpha is None:
            alpha = np.sqrt(2.0 * self.params.k2 / self.params.m2)
        self.alpha = real("alpha", alpha, low=0.0)

    def yield_force(self, obs):
        vel, acc, v = obs[:, OBS.body_vel], obs[:, OBS.body_acc], obs[:, OBS.susp_vel]
        use_sky = acc**2 - self.alpha**2 * vel**2 <= 0.0
        on = np.where(use_sky, vel * v > 0.0, acc * v > 0.0)
        return self._on_force(obs, on)

    def _gains(self):
        return {"c_max": self.c_max, "alpha": self.alpha}


class ClippedLQR(BaselineController):
    """Clipped-optimal LQR (Tseng & Hedrick 1994 "clipped optimal"; Butsuen 1989).

    Design (linear, active, full state): state ``z = [x1', x2', x3', x2 - x1, x3 - x1, x1 - y]``
    (:func:`mr_suspension_env.linalg.relative_state_space`), input ``u`` the force on the wheel
    (``-u`` on the body), cost

        J = E[ q_a (x2''/a_ref)^2 + q_t (k1 (x1 - y)/F_ref)^2 + q_d ((x2 - x1)/d_ref)^2
               + r (u/u_ref)^2 ]

    normalised by the passive car's exact stationary RMS on the design road
    (:func:`mr_suspension_env.model.passive_stationary_rms`: ``a_ref, F_ref, d_ref``, and
    ``u_ref = c2 rms(x2' - x1')``, the passive damper's RMS force), so ``q = (1, 1, 1)`` is the
    env's default reward. ``x2''`` depends on ``u`` (``-u/m2``), which gives the cross term
    passed to ``scipy.linalg.solve_continuous_are``; ``u* = -K z``.

    The road (paper eq. 1) is ``y' = -2 pi f0 y + sigma w``: with the filter state ``y`` appended
    the Riccati equation is block triangular (``y`` does not depend on ``z``, the cost not on
    ``y``), so the optimal gain on ``z`` is exactly the one computed here; what is left out is
    the feedforward on the absolute elevation ``y``, which the car cannot measure (and which
    is weighted by ``2 pi f0 = 0.63 rad/s``, far below the body mode). Every entry of ``z`` is
    an observation entry, so the law is translation invariant.

    Clipping: the MR force is ``Fy sgn(x2' - x1')``, so ``Fy = |u*|`` where
    ``u* (x2' - x1') >= 0``, else 0, capped at ``Fy_max``. ``road_class`` and ``speed`` only set
    the normalisation. Defaults ``q = (1, 1, 1)`` (the reward's weights) and ``r = 1``: a
    sweep of ``r`` over 0.01-10 on training roads gave the best return at 0.1-1 (-6.4 % vs
    passive) and lower body acceleration at the larger ``r``; of the weightings tried, none
    lowers the body acceleration below passive once clipped (``q = (1, 0, 0)``: +0.7 %).
    """

    def __init__(
        self,
        q_body_acc: float = 1.0,
        q_tire_load: float = 1.0,
        q_susp_defl: float = 1.0,
        r_force: float = 1.0,
        road_class: str = "C",
        speed: float = 20.0,
        params: QuarterCarParams | None = None,
    ) -> None:
        super().__init__(params)
        self.weights = {
            "q_body_acc": real("q_body_acc", q_body_acc, low=0.0),
            "q_tire_load": real("q_tire_load", q_tire_load, low=0.0),
            "q_susp_defl": real("q_susp_defl", q_susp_defl, low=0.0),
            "r_force": real("r_force", r_force, low=0.0),
        }
        if self.weights["r_force"] == 0 and self.weights["q_body_acc"] == 0:
            raise ValueError("r_force and q_body_acc cannot both be 0 (the control is free)")
        self.road_class, self.speed = road_class, float(speed)
        self.A, self.B, self.G, _, _ = relative_state_space(self.params)
        w = self.weights
        Ce, De, u_ref, _ = performance_outputs(self.params, RoadParams(road_class, speed))
        W = np.diag([w["q_body_acc"], w["q_tire_load"], w["q_susp_defl"]])
        Q = Ce.T @ W @ Ce
        R = np.array([[De @ W @ De + w["r_force"] / u_ref**2]])
        N = (Ce.T @ W @ De)[:, None]
        Bc = self.B[:, None]
        P = scipy.linalg.solve_continuous_are(self.A, Bc, Q, R, s=N)
        self.K = np.linalg.solve(R, Bc.T @ P + N.T)[0]
        self.closed_loop = self.A - np.outer(self.B, self.K)

    def desired_force(self, obs: np.ndarray) -> np.ndarray:
        """Unclipped LQR force ``u* = -K z`` on the wheel, N, for a batch ``(N, 9)``."""
        return -np.asarray(obs, dtype=np.float64)[..., RELATIVE_IN_OBS] @ self.K

    def yield_force(self, obs):
        return realisable_yield_force(self.desired_force(obs), obs[:, OBS.susp_vel])

    def _gains(self):
        return dict(self.weights)

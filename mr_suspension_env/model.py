"""State-space model of the MR quarter car and its exact, batched time stepping.

This module discretises the car for the project's one physics core, the compiled
:mod:`mr_suspension_env._core`: the envs step their cars through
:class:`~mr_suspension_env.simulator.Simulator` (one compiled call per control period,
``_core.step``), and :func:`advance` runs the same compiled period on a given road for the
figures and the tests. Layouts of every vector are in :mod:`mr_suspension_env.layout`, the
linear algebra (state space, held-input discretisation, Lyapunov solve) in
:mod:`mr_suspension_env.linalg`.

Equations of motion (paper eqs. 3-5; ``F`` is the MR controllable force)::

    m1 x1'' = -(c2+c3) x1' + c2 x2' + c3 x3' - (k1+k2+k3) x1 + k2 x2 + k3 x3 + k1 y + F
    m2 x2'' = -c2 (x2'-x1') - k2 (x2-x1) - F
    m3 x3'' = -c3 (x3'-x1') - k3 (x3-x1)

State ``X = [x1', x2', x3', x1, x2, x3]`` (m/s, m), input ``U = [F, y]`` (N, m), paper eq. 6.
Fixes to the print: ``B`` is 6x2 (the print shows a stray seventh row) and the output matrix
gives the true unsprung *acceleration* (the printed second row of ``C`` would give ``x1'``).

MR damper, Bingham model (paper eq. 2): ``F = Fy sgn(x2' - x1')`` with yield force ``Fy`` set
by the field. At zero relative velocity the element is set-valued: it sticks while the force
needed to hold it is within ``Fy``. Between such events the car is linear in one of two modes
(slip with a constant force, stick with body and wheel moving together), each discretised
exactly here (:func:`discretize`); the compiled core (:mod:`mr_suspension_env._core`) steps
the cars and places every stick/slip event inside its substep by bisection on these
propagators. See ``docs/model.md`` and ``docs/speed.md`` (accuracy and events).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _core
from .linalg import held_input_discretisation, road_augmented_system, state_space
from .linalg import stationary_covariance as _lyapunov
from .params import QuarterCarParams

__all__ = [
    "OUTPUT_NAMES",
    "STATE_NAMES",
    "Discretization",
    "OUTPUT",
    "advance",
    "discretize",
    "energy",
    "passive_stationary_rms",
    "road_augmented_system",
    "settle",
    "settled_distribution",
    "settled_states",
    "state_space",
    "stick_system",
    "stationary_covariance",
]

STATE_NAMES = _core.STATE_NAMES
OUTPUT_NAMES = _core.OUT._fields  # rows of C x + D [F, y]


def energy(params: QuarterCarParams, state: np.ndarray, road: np.ndarray | float = 0.0):
    """Mechanical energy (kinetic + spring potential about static equilibrium), J.

    ``state`` has shape ``(..., 6)``; ``road`` is the elevation under the tire.
    """
    p = params
    v1, v2, v3, x1, x2, x3 = np.moveaxis(np.asarray(state), -1, 0)
    kinetic = 0.5 * (p.m1 * v1**2 + p.m2 * v2**2 + p.m3 * v3**2)
    potential = 0.5 * (p.k1 * (x1 - road) ** 2 + p.k2 * (x2 - x1) ** 2 + p.k3 * (x3 - x1) ** 2)
    return kinetic + potential


def _foh(A: np.ndarray, b_force: np.ndarray, b_road: np.ndarray, dt: float):
    """Exact discretisation of ``x' = A x + b_force F + b_road y`` over ``dt`` with ``F``
    held and ``y`` linear from ``y0`` to ``y1``: ``(Phi, g_force, g_road0, g_road1)`` with
    ``x(dt) = Phi x + g_force F + g_road0 y0 + g_road1 y1``."""
    # Inputs [F, y, s] with F' = 0, y' = s, s' = 0: x(dt) = Phi x + g_F F + g_y y(0) + g_s s
    # with s = (y1 - y0)/dt (the road's slope in time).
    hold = np.zeros((3, 3))
    hold[1, 2] = 1.0
    B = np.zeros((6, 3))
    B[:, 0], B[:, 1] = b_force, b_road
    Phi, Gamma = held_input_discretisation(A, B, dt, input_dynamics=hold)
    g_force, g_y, g_s = Gamma.T
    g_road1 = g_s / dt
    return Phi, g_force, g_y - g_road1, g_road1


def stick_system(params: QuarterCarParams):
    """The locked damper: ``(K_x, K_y, A_stick, b_road_stick)``.

    With ``x2' = x1'`` held, the MR force is the constraint force ``F_c = K_x x + K_y y``
    that makes ``d(x2' - x1')/dt = 0`` in paper eq. 6, and the car follows
    ``x' = A_stick x + b_road_stick y`` (``A + b_F K_x``; its relative velocity stays 0).
    """
    A, B, _, _ = state_space(params)
    # d(x2' - x1')/dt = (A1 - A0) x + (B1F - B0F) F + (B1y - B0y) y, with B1F - B0F < 0
    gain_f = B[1, 0] - B[0, 0]
    k_x = -(A[1] - A[0]) / gain_f
    k_y = -(B[1, 1] - B[0, 1]) / gain_f
    return k_x, k_y, A + np.outer(B[:, 0], k_x), B[:, 1] + B[:, 0] * k_y


@dataclass(frozen=True)
class Discretization:
    """The car over one physics substep ``dt``, both damper modes, every bisection level.

    Slip: ``x(tau) = Phi(tau) x + g_force(tau) F + g_road0(tau) y0 + g_road1(tau) y1``; stick:
    the same with :func:`stick_system`'s matrices and no ``F``; ``tau = dt / 2^l`` for
    ``l = 0 ... _core.LEVELS``. :meth:`period` packs it all for the compiled core.
    """

    params: QuarterCarParams
    dt: float
    Phi: np.ndarray
    g_force: np.ndarray
    g_road0: np.ndarray
    g_road1: np.ndarray
    _periods: dict = field(default_factory=dict, repr=False, compare=False)

    def period(self, n_sub: int) -> np.ndarray:
        """Every coefficient of a control period of ``n_sub`` substeps, packed in one array
        of layout :data:`mr_suspension_env._core.COEF` (its length encodes ``n_sub``).

        Besides the substep propagators it holds the exact map of a whole period of the
        passive car, ``X[n] = Phi^n X[0] + sum_r W_r y[r]``.
        """
        coef = self._periods.get(n_sub)
        if coef is None:
            coef = self._pack(int(n_sub))
            self._periods[n_sub] = coef
        return coef

    def _pack(self, n: int) -> np.ndarray:
        p, dt = self.params, self.dt
        A, B, C, D = state_space(p)
        k_x, k_y, A_stick, b_stick = stick_system(p)
        L = _core.COEF
        c = np.zeros(L.period_w + 6 * (n + 1))

        def put(name, blocks):
            flat = np.concatenate([np.ravel(b) for b in blocks])
            assert flat.size == type(L).sizes.get(name, flat.size)
            c[getattr(L, name) : getattr(L, name) + flat.size] = flat

        slip = [_foh(A, B[:, 0], B[:, 1], dt / 2**lv) for lv in range(_core.LEVELS + 1)]
        zero = np.zeros(6)
        stick = [_foh(A_stick, zero, b_stick, dt / 2**lv) for lv in range(_core.LEVELS + 1)]
        put("slip_phi", [s[0] for s in slip])
        put("slip_gf", [s[1] for s in slip])
        put("slip_g0", [s[2] for s in slip])
        put("slip_g1", [s[3] for s in slip])
        put("stick_phi", [s[0] for s in stick])
        put("stick_g0", [s[2] for s in stick])
        put("stick_g1", [s[3] for s in stick])
        put("out_c", [C[: _core.OUT.size]])
        put("out_d", [D[: _core.OUT.size]])
        put("stick_kx", [k_x])
        put("stick_ky", [[k_y]])
        put("share_wheel", [[p.m1 / (p.m1 + p.m2)]])
        put("share_body", [[p.m2 / (p.m1 + p.m2)]])
        put("rel_gain", [[1.0 / p.m1 + 1.0 / p.m2]])
        put("dt", [[dt]])
        tau = p.mr_time_constant
        put("lag", [[float(np.exp(-dt / tau)) if tau > 0 else 0.0]])
        put("max_yield", [[p.max_yield_force]])
        powers = [np.eye(6)]
        for _ in range(n):
            powers.append(self.Phi @ powers[-1])
        weights = np.zeros((n + 1, 6))
        for s in range(n):  # substep s adds Phi^(n-1-s) (g_road0 y[s] + g_road1 y[s+1])
            weights[s] += powers[n - 1 - s] @ self.g_road0
            weights[s + 1] += powers[n - 1 - s] @ self.g_road1
        put("stick_fc_rate", [k_x @ A_stick, [k_x @ b_stick]])
        put("period_phi", [powers[n]])
        c[L.period_w :] = weights.ravel()
        return c


def discretize(params: QuarterCarParams, dt: float) -> Discretization:
    """Exact ZOH (MR force) / FOH (road) discretisation of paper eq. 6 over ``dt`` seconds."""
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"physics_dt must be a finite number > 0 s, got {dt!r}")
    A, B, _, _ = state_space(params)
    Phi, g_force, g_road0, g_road1 = _foh(A, B[:, 0], B[:, 1], float(dt))
    return Discretization(params, float(dt), Phi, g_force, g_road0, g_road1)


# Columns of the per-car output array of advance.
OUTPUT = _core.layout(*_core.OUT._fields, "mr_force", "yield_force", "road")


def advance(
    disc: Discretization,
    state: np.ndarray,
    yield_state: np.ndarray,
    command: np.ndarray,
    road: np.ndarray,
    start: np.ndarray | None = None,
    n_sub: int | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Advance ``N`` cars over one control period on given road samples, in place.

    The same compiled period as the envs' (:func:`mr_suspension_env._core.step`), for
    analyses and tests that supply their own road.

    Parameters
    ----------
    disc : Discretization
        The physics substep, from :func:`discretize`.
    state : ndarray, shape (N, 6)
        Car states ``[x1', x2', x3', x1, x2, x3]``; overwritten with the states at the end.
    yield_state : ndarray, shape (N,)
        Yield force the damper currently produces, N; overwritten (differs from the command
        only with a first-order MR lag).
    command : ndarray, shape (N,)
        Commanded yield force ``Fy >= 0`` held over the control period, N.
    road : ndarray, shape (N, M)
        Road elevation under each tire at the physics substep instants, m.
    start : ndarray of int, shape (N,), optional
        Index into ``road`` of the current instant for each car. Without it, ``road`` holds
        exactly this control period's ``n_sub + 1`` samples.
    n_sub : int, optional
        Substeps per control period; required with ``start``.
    out : ndarray, shape (N, OUTPUT.size), optional
        Written with, per car, at the end of the period (columns :data:`OUTPUT`): body and
        wheel acceleration (m/s^2), suspension deflection ``x2 - x1`` and tire deflection
        ``x1 - y`` (m), the MR force ``F`` on the wheel at that instant (N; ``-F`` acts on the
        body), the yield force (N) and the road elevation (m).

    Returns
    -------
    out : ndarray, shape (N, OUTPUT.size)
    """
    state = np.asarray(state)
    n = state.shape[0]
    if out is None:
        out = np.empty((n, OUTPUT.size))
    if start is None:
        start = np.zeros(n, dtype=np.int64)
        n_sub = road.shape[1] - 1
    elif n_sub is None:
        raise ValueError("n_sub is required with start")
    buf = np.zeros((_core.CAR.size, n))
    buf[:6] = state.T
    buf[_core.CAR.yield_force] = yield_state
    buf[_core.CAR.command] = command
    start = np.asarray(start, dtype=np.int64)
    first = int(start.min()) if n else 0
    # only this period's window of the road, sample-major
    window = np.asarray(road)[:, first : int(start.max(initial=0)) + int(n_sub) + 1]
    road_t = np.ascontiguousarray(window.T, dtype=np.float64)
    _core.advance_given_road(disc.period(int(n_sub)), buf, road_t, start - first)
    state[:] = buf[:6].T
    yield_state[:] = buf[_core.CAR.yield_force]
    car = _core.CAR
    for name in OUTPUT._fields:
        row = car.yield_force if name == "yield_force" else getattr(car, name)
        out[:, getattr(OUTPUT, name)] = buf[row]
    return out


def stationary_covariance(
    params: QuarterCarParams, decay_rate: float, diffusion: float
) -> np.ndarray:
    """Stationary covariance (7x7) of ``[X; y]`` for the passive car on the paper-eq.-1 road:
    the solution of ``A_aug P + P A_aug^T + G G^T = 0``."""
    A_aug, G = road_augmented_system(params, decay_rate, diffusion)
    return _lyapunov(A_aug, G)


def settled_distribution(
    params: QuarterCarParams, decay_rate: float, diffusion: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(gain, L)`` of the passive car's stationary state given the road elevation ``y``:
    ``X | y = gain y + L n`` with ``n`` standard normal (see :func:`settled_states`).

    Costs a Lyapunov solve; callers that start many episodes compute it once.
    """
    P = stationary_covariance(params, decay_rate, diffusion)
    gain = P[:6, 6] / P[6, 6]
    cond = P[:6, :6] - np.outer(P[:6, 6], P[6, :6]) / P[6, 6]
    L = np.linalg.cholesky(cond + 1e-30 * np.eye(6))
    return gain, L


def settle(gain: np.ndarray, L: np.ndarray, road_now: np.ndarray, normals: np.ndarray):
    """States ``gain y + L n`` for road elevations ``road_now`` (N,) and normals (N, 6), with
    ``(gain, L)`` from :func:`settled_distribution`."""
    return np.asarray(road_now)[:, None] * gain + normals @ L.T


def settled_states(
    params: QuarterCarParams,
    decay_rate: float,
    diffusion: float,
    road_now: np.ndarray,
    normals: np.ndarray,
) -> np.ndarray:
    """Car states drawn from the passive car's stationary distribution given the current road
    elevation: ``X | y ~ N(P_xy y / P_yy, P_xx - P_xy P_yx / P_yy)``.

    ``normals`` (shape (N, 6)) are standard normal draws from the caller's generator, so the
    result is reproducible per seed. Exact for the passive car (no start-up transient).
    """
    gain, L = settled_distribution(params, decay_rate, diffusion)
    return settle(gain, L, road_now, normals)


def passive_stationary_rms(params: QuarterCarParams, road_params) -> dict[str, float]:
    """Exact RMS of the passive car's signals on an ISO 8608 road (Lyapunov), in SI units.

    Keys: ``wheel_vel, body_vel, motor_vel, susp_defl, susp_vel, motor_defl, tire_defl,
    tire_load, body_acc, wheel_acc``. The envs use these as reward and noise scales.
    """
    P = stationary_covariance(params, road_params.decay_rate, road_params.diffusion)
    A, B, C, D = state_space(params)
    rows = {
        "wheel_vel": np.eye(7)[0],
        "body_vel": np.eye(7)[1],
        "motor_vel": np.eye(7)[2],
        "susp_defl": np.eye(7)[4] - np.eye(7)[3],
        "susp_vel": np.eye(7)[1] - np.eye(7)[0],
        "motor_defl": np.eye(7)[5] - np.eye(7)[3],
        "tire_defl": np.eye(7)[3] - np.eye(7)[6],
        "body_acc": np.append(C[0], D[0, 1]),
        "wheel_acc": np.append(C[1], D[1, 1]),
    }
    rms = {k: float(np.sqrt(v @ P @ v)) for k, v in rows.items()}
    rms["tire_load"] = params.k1 * rms["tire_defl"]
    return rms

"""State-space model of the MR quarter car and its exact, batched time stepping.

This module is the project's one physics core: the envs, the baselines, the figures and the
tests all step cars through :func:`advance`.

Equations of motion (seed eqs. 3-5; ``F`` is the MR controllable force)::

    m1 x1'' = -(c2+c3) x1' + c2 x2' + c3 x3' - (k1+k2+k3) x1 + k2 x2 + k3 x3 + k1 y + F
    m2 x2'' = -c2 (x2'-x1') - k2 (x2-x1) - F
    m3 x3'' = -c3 (x3'-x1') - k3 (x3-x1)

State ``X = [x1', x2', x3', x1, x2, x3]`` (m/s, m), input ``U = [F, y]`` (N, m), seed eq. 6.
Fixes to the print: ``B`` is 6x2 (the print shows a stray seventh row) and the output matrix
gives the true unsprung *acceleration* (the printed second row of ``C`` would give ``x1'``).

MR damper, Bingham model (seed eq. 2): ``F = Fy sgn(x2' - x1')`` with yield force ``Fy`` set
by the field. At zero relative velocity the element is set-valued: it sticks while the force
needed to hold it is below ``Fy``. :func:`advance` uses the standard implicit (Moreau) time
stepping of Coulomb friction on the exactly discretised linear car: over each physics substep
``F`` is constant and chosen so that ``F`` lies in ``Fy Sgn(v_end)``, where ``v_end`` is the
relative velocity at the end of the substep. For one friction element this complementarity
problem has the closed-form solution ``F = clip(v_free / |w|, -Fy, Fy)``: no chattering at any
step size, ``|F| <= Fy`` and ``F v_end >= 0`` by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.linalg

from .params import QuarterCarParams

__all__ = [
    "OUTPUT_NAMES",
    "STATE_NAMES",
    "Discretization",
    "advance",
    "discretize",
    "energy",
    "passive_stationary_rms",
    "road_augmented_system",
    "settled_states",
    "state_space",
    "stationary_covariance",
]

STATE_NAMES = ("wheel_vel", "body_vel", "motor_vel", "wheel_pos", "body_pos", "motor_pos")
OUTPUT_NAMES = ("body_acc", "wheel_acc", "susp_defl", "tire_defl")

# Columns of the per-car output array written by ``advance``.
OUT_BODY_ACC, OUT_WHEEL_ACC, OUT_SUSP_DEFL, OUT_TIRE_DEFL, OUT_MR_FORCE, OUT_YIELD, OUT_ROAD = (
    range(7)
)
N_OUT = 7


def state_space(params: QuarterCarParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of seed eq. 6 (with the print's misprints fixed).

    ``dX/dt = A X + B U``, ``Y = C X + D U`` with ``X = [x1', x2', x3', x1, x2, x3]``,
    ``U = [F, y]`` and ``Y = [x2'', x1'', x2 - x1, x1 - y]`` (body acceleration, unsprung
    acceleration, suspension deflection, tire deflection).
    """
    p = params
    m1, m2, m3 = p.m1, p.m2, p.m3
    A = np.zeros((6, 6))
    A[0, :] = [
        -(p.c2 + p.c3) / m1,
        p.c2 / m1,
        p.c3 / m1,
        -(p.k1 + p.k2 + p.k3) / m1,
        p.k2 / m1,
        p.k3 / m1,
    ]
    A[1, :] = [p.c2 / m2, -p.c2 / m2, 0.0, p.k2 / m2, -p.k2 / m2, 0.0]
    A[2, :] = [p.c3 / m3, 0.0, -p.c3 / m3, p.k3 / m3, 0.0, -p.k3 / m3]
    A[3:, :3] = np.eye(3)
    B = np.zeros((6, 2))
    B[0] = [1.0 / m1, p.k1 / m1]
    B[1] = [-1.0 / m2, 0.0]
    C = np.zeros((4, 6))
    D = np.zeros((4, 2))
    C[0], D[0] = A[1], B[1]
    C[1], D[1] = A[0], B[0]
    C[2, 3], C[2, 4] = -1.0, 1.0
    C[3, 3], D[3, 1] = 1.0, -1.0
    return A, B, C, D


def road_augmented_system(
    params: QuarterCarParams, decay_rate: float, diffusion: float
) -> tuple[np.ndarray, np.ndarray]:
    """Passive car driven by the road filter of seed eq. 1: ``(A_aug, G)`` of the 7-state SDE
    ``d[X; y] = A_aug [X; y] dt + G dW``."""
    A, B, _, _ = state_space(params)
    A_aug = np.zeros((7, 7))
    A_aug[:6, :6] = A
    A_aug[:6, 6] = B[:, 1]
    A_aug[6, 6] = -decay_rate
    G = np.zeros((7, 1))
    G[6, 0] = diffusion
    return A_aug, G


def energy(params: QuarterCarParams, state: np.ndarray, road: np.ndarray | float = 0.0):
    """Mechanical energy (kinetic + spring potential about static equilibrium), J.

    ``state`` has shape ``(..., 6)``; ``road`` is the elevation under the tire.
    """
    p = params
    v1, v2, v3, x1, x2, x3 = np.moveaxis(np.asarray(state), -1, 0)
    kinetic = 0.5 * (p.m1 * v1**2 + p.m2 * v2**2 + p.m3 * v3**2)
    potential = 0.5 * (p.k1 * (x1 - road) ** 2 + p.k2 * (x2 - x1) ** 2 + p.k3 * (x3 - x1) ** 2)
    return kinetic + potential


@dataclass(frozen=True)
class Discretization:
    """Exact discretisation of the linear car over one physics substep ``dt``.

    Over a substep the MR force is held (zero-order hold) and the road elevation is linear
    between its samples (first-order hold), so
    ``X[k+1] = Phi X[k] + g_force F + g_road0 y[k] + g_road1 y[k+1]``.
    """

    dt: float
    Phi: np.ndarray
    g_force: np.ndarray
    g_road0: np.ndarray
    g_road1: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inv_w: float  # 1 / |change of the end relative velocity per newton of F over a substep|
    inv_u: float  # 1 / |change of the suspension deflection per newton of F over a substep|
    lag: float  # exp(-dt / tau) of the MR first-order lag (0 for the ideal damper)


def discretize(params: QuarterCarParams, dt: float) -> Discretization:
    """Exact ZOH (MR force) / FOH (road) discretisation of seed eq. 6 over ``dt`` seconds."""
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"physics_dt must be a finite number > 0 s, got {dt!r}")
    A, B, C, D = state_space(params)
    # Augmented state [X, F, y, s] with dF/dt = 0, dy/dt = s, ds/dt = 0: its exponential gives
    # X(dt) = Phi X + g_F F + g_y y(0) + g_s s with s = (y1 - y0)/dt (the road's slope in time).
    M = np.zeros((9, 9))
    M[:6, :6] = A
    M[:6, 6] = B[:, 0]
    M[:6, 7] = B[:, 1]
    M[7, 8] = 1.0
    E = scipy.linalg.expm(M * dt)
    Phi, g_force, g_y, g_s = E[:6, :6], E[:6, 6], E[:6, 7], E[:6, 8]
    g_road1 = g_s / dt
    g_road0 = g_y - g_road1
    w = g_force[1] - g_force[0]  # d(x2' - x1')/dF at the end of the substep, < 0
    u = g_force[4] - g_force[3]  # d(x2 - x1)/dF at the end of the substep, < 0
    tau = params.mr_time_constant
    lag = float(np.exp(-dt / tau)) if tau > 0 else 0.0
    return Discretization(
        dt=float(dt),
        Phi=np.ascontiguousarray(Phi),
        g_force=np.ascontiguousarray(g_force),
        g_road0=np.ascontiguousarray(g_road0),
        g_road1=np.ascontiguousarray(g_road1),
        C=np.ascontiguousarray(C),
        D=np.ascontiguousarray(D),
        inv_w=float(-1.0 / w),
        inv_u=float(-1.0 / u),
        lag=lag,
    )


@numba.njit(cache=True, nogil=True)
def _advance_kernel(
    Phi,
    g_force,
    g_road0,
    g_road1,
    C,
    D,
    inv_w,
    inv_u,
    lag,
    state,
    yield_state,
    command,
    road,
    start,
    n_sub,
    out,
):  # pragma: no cover - compiled
    x = np.empty(6)
    xf = np.empty(6)
    for i in range(state.shape[0]):
        r0 = start[i]
        for j in range(6):
            x[j] = state[i, j]
        fy = yield_state[i]
        cmd = command[i]
        force = 0.0
        y1 = road[i, r0]
        for s in range(n_sub):
            fy = lag * fy + (1.0 - lag) * cmd
            y0 = road[i, r0 + s]
            y1 = road[i, r0 + s + 1]
            for j in range(6):
                acc = g_road0[j] * y0 + g_road1[j] * y1
                for k in range(6):
                    acc += Phi[j, k] * x[k]
                xf[j] = acc
            # Implicit Bingham force, two ways: f_vel makes F Sgn-consistent with the relative
            # velocity at the substep's end, f_disp with the deflection change over the substep
            # (which is the sign of the MR element's work, as F is held). The smaller force of a
            # common sign satisfies both, so the element never injects energy; if they disagree
            # in sign, F = 0 satisfies both.
            f_vel = (xf[1] - xf[0]) * inv_w
            f_disp = (xf[4] - xf[3] - x[4] + x[3]) * inv_u
            if f_vel * f_disp <= 0.0:
                force = 0.0
            else:
                force = f_vel if abs(f_vel) < abs(f_disp) else f_disp
                if force > fy:
                    force = fy
                elif force < -fy:
                    force = -fy
            for j in range(6):
                x[j] = xf[j] + g_force[j] * force
        for j in range(6):
            state[i, j] = x[j]
        yield_state[i] = fy
        for r in range(4):
            acc = D[r, 0] * force + D[r, 1] * y1
            for k in range(6):
                acc += C[r, k] * x[k]
            out[i, r] = acc
        out[i, 4] = force
        out[i, 5] = fy
        out[i, 6] = y1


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
    """Advance ``N`` cars over one control period, in place.

    Parameters
    ----------
    disc : Discretization
        The physics substep, from :func:`discretize`.
    state : ndarray, shape (N, 6), float64, C-contiguous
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
    out : ndarray, shape (N, 7), optional
        Written with, per car, at the end of the period: body acceleration (m/s^2), wheel
        acceleration (m/s^2), suspension deflection ``x2 - x1`` (m), tire deflection ``x1 - y``
        (m), MR controllable force ``F`` acting on the wheel (N; ``-F`` acts on the body),
        applied yield force (N), road elevation (m).

    Returns
    -------
    out : ndarray, shape (N, 7)
    """
    n = state.shape[0]
    if out is None:
        out = np.empty((n, N_OUT))
    if start is None:
        start = np.zeros(n, dtype=np.int64)
        n_sub = road.shape[1] - 1
    elif n_sub is None:
        raise ValueError("n_sub is required with start")
    _advance_kernel(
        disc.Phi,
        disc.g_force,
        disc.g_road0,
        disc.g_road1,
        disc.C,
        disc.D,
        disc.inv_w,
        disc.inv_u,
        disc.lag,
        state,
        yield_state,
        command,
        road,
        start,
        int(n_sub),
        out,
    )
    return out


def stationary_covariance(
    params: QuarterCarParams, decay_rate: float, diffusion: float
) -> np.ndarray:
    """Stationary covariance (7x7) of ``[X; y]`` for the passive car on the seed-eq.-1 road:
    the solution of ``A_aug P + P A_aug^T + G G^T = 0``."""
    A_aug, G = road_augmented_system(params, decay_rate, diffusion)
    return scipy.linalg.solve_continuous_lyapunov(A_aug, -G @ G.T)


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
    P = stationary_covariance(params, decay_rate, diffusion)
    gain = P[:6, 6] / P[6, 6]
    cond = P[:6, :6] - np.outer(P[:6, 6], P[6, :6]) / P[6, 6]
    L = np.linalg.cholesky(cond + 1e-30 * np.eye(6))
    return np.asarray(road_now)[:, None] * gain + normals @ L.T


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

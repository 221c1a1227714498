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

Implementation (:func:`advance_cars`, compiled with numba): the cars of a batch are stepped in
blocks, laid out one SIMD lane per car, with the substeps' arithmetic in a fixed order, so a
car's numbers do not depend on the batch it is in. A car whose yield force is zero takes the
whole control period in one exact step: the substep scheme's force is then zero at every
substep, and the period is the passive car's linear map (same numbers up to rounding,
tests/test_fast_path.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.linalg

from .params import QuarterCarParams

__all__ = [
    "OUTPUT_NAMES",
    "STATE_NAMES",
    "Discretization",
    "advance",
    "advance_cars",
    "step_batch",
    "discretize",
    "energy",
    "passive_stationary_rms",
    "road_augmented_system",
    "settle",
    "settled_distribution",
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
    _periods: dict = field(default_factory=dict, repr=False, compare=False)

    def period(self, n_sub: int) -> np.ndarray:
        """Every coefficient of a control period of ``n_sub`` substeps, packed in one array.

        The compiled core reads only this array: numba's call overhead grows with the number
        of arguments, and the scalar env pays it at every step. Layout: the ``_PHI`` ...
        ``_ROAD_N`` offsets below. Besides the substep matrices it holds the exact map of a
        whole period of the passive car, ``X[n] = Phi^n X[0] + sum_r W_r y[r]``, which
        :func:`advance` uses for the cars without yield force.
        """
        coef = self._periods.get(n_sub)
        if coef is None:
            n = int(n_sub)
            powers = [np.eye(6)]
            for _ in range(n):
                powers.append(self.Phi @ powers[-1])
            weights = np.zeros((n + 1, 6))
            for s in range(n):  # substep s adds Phi^(n-1-s) (g_road0 y[s] + g_road1 y[s+1])
                weights[s] += powers[n - 1 - s] @ self.g_road0
                weights[s + 1] += powers[n - 1 - s] @ self.g_road1
            coef = np.concatenate(
                [
                    self.Phi.ravel(),
                    self.g_road0,
                    self.g_road1,
                    self.g_force,
                    self.C.ravel(),
                    self.D.ravel(),
                    [self.inv_w, self.inv_u, self.lag],
                    powers[n].ravel(),
                    weights.ravel(),
                ]
            )
            assert coef.size == _ROAD_N + 6 * (n + 1)
            self._periods[n_sub] = coef
        return coef


# Offsets into Discretization.period(n_sub).
_PHI = 0  # Phi, 6x6 row-major
_G_ROAD0 = 36
_G_ROAD1 = 42
_G_FORCE = 48
_C = 54  # output matrix, 4x6 row-major
_D = 78  # feed-through, 4x2 row-major
_INV_W = 86
_INV_U = 87
_LAG = 88
_PHI_N = 89  # Phi^n_sub, 6x6 row-major
_ROAD_N = 125  # W_0 ... W_n_sub, 6 each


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


# -- the compiled core ----------------------------------------------------------------------
# advance_cars steps the cars in blocks of _BLOCK. Each block is copied into a workspace laid
# out structure-of-arrays with a fixed row length (one row per state, output or road sample,
# one column per car): the substep loop then has a branch-free body over unit-stride rows that
# cannot alias each other, which LLVM vectorises (one SIMD lane per car), and which it would
# not do on the caller's arrays. A car's arithmetic is the same in every lane and batch size,
# so a car in a batch of 4096 gets exactly the numbers of a batch of one. No fastmath: it
# would reorder the sums. Compiled code here calls only compiled code of this module: numba's
# on-disk cache (cache=True) notices edits to a function's own file only.
_BLOCK = 128  # cars per block: the workspace (~30 kB) stays in L1 between substeps


@numba.njit(cache=True, nogil=True, inline="always")
def _free_row(coef, j, y0, y1, x0, x1, x2, x3, x4, x5):  # pragma: no cover - compiled
    """Row ``j`` of ``Phi x + g_road0 y0 + g_road1 y1``: the state after a substep without
    MR force."""
    p = _PHI + 6 * j
    return (
        coef[_G_ROAD0 + j] * y0
        + coef[_G_ROAD1 + j] * y1
        + coef[p] * x0
        + coef[p + 1] * x1
        + coef[p + 2] * x2
        + coef[p + 3] * x3
        + coef[p + 4] * x4
        + coef[p + 5] * x5
    )


@numba.njit(cache=True, nogil=True, inline="always")
def _output_row(coef, r, force, y, x0, x1, x2, x3, x4, x5):  # pragma: no cover - compiled
    """Output ``r`` of ``C x + D [F, y]``."""
    c = _C + 6 * r
    return (
        coef[_D + 2 * r] * force
        + coef[_D + 2 * r + 1] * y
        + coef[c] * x0
        + coef[c + 1] * x1
        + coef[c + 2] * x2
        + coef[c + 3] * x3
        + coef[c + 4] * x4
        + coef[c + 5] * x5
    )


@numba.njit(cache=True, nogil=True, inline="always")
def _substep(coef, s, m, wcmd, wx, wfy, wf, wy):  # pragma: no cover - compiled
    """Substep ``s`` of the ``m`` cars in the workspace: commands ``wcmd``, states ``wx``,
    yield forces ``wfy``, MR forces ``wf``, road samples ``wy``."""
    lag, inv_w, inv_u = coef[_LAG], coef[_INV_W], coef[_INV_U]
    for k in range(m):
        y0, y1 = wy[s, k], wy[s + 1, k]
        x0, x1, x2, x3, x4, x5 = wx[0, k], wx[1, k], wx[2, k], wx[3, k], wx[4, k], wx[5, k]
        fy = lag * wfy[k] + (1.0 - lag) * wcmd[k]
        a0 = _free_row(coef, 0, y0, y1, x0, x1, x2, x3, x4, x5)
        a1 = _free_row(coef, 1, y0, y1, x0, x1, x2, x3, x4, x5)
        a2 = _free_row(coef, 2, y0, y1, x0, x1, x2, x3, x4, x5)
        a3 = _free_row(coef, 3, y0, y1, x0, x1, x2, x3, x4, x5)
        a4 = _free_row(coef, 4, y0, y1, x0, x1, x2, x3, x4, x5)
        a5 = _free_row(coef, 5, y0, y1, x0, x1, x2, x3, x4, x5)
        # Implicit Bingham force, two ways: f_vel makes F Sgn-consistent with the relative
        # velocity at the substep's end, f_disp with the deflection change over the substep
        # (which is the sign of the MR element's work, as F is held). The smaller force of a
        # common sign satisfies both, so the element never injects energy; if they disagree
        # in sign, F = 0 satisfies both.
        f_vel = (a1 - a0) * inv_w
        f_disp = (a4 - a3 - x4 + x3) * inv_u
        f = f_vel if abs(f_vel) < abs(f_disp) else f_disp
        if f > fy:
            f = fy
        elif f < -fy:
            f = -fy
        if f_vel * f_disp <= 0.0:
            f = 0.0
        wx[0, k] = a0 + coef[_G_FORCE] * f
        wx[1, k] = a1 + coef[_G_FORCE + 1] * f
        wx[2, k] = a2 + coef[_G_FORCE + 2] * f
        wx[3, k] = a3 + coef[_G_FORCE + 3] * f
        wx[4, k] = a4 + coef[_G_FORCE + 4] * f
        wx[5, k] = a5 + coef[_G_FORCE + 5] * f
        wfy[k] = fy
        wf[k] = f


@numba.njit(cache=True, nogil=True, inline="always")
def _passive_period(coef, n_sub, m, wx, wy, acc):  # pragma: no cover - compiled
    """The whole period in one exact step, for a group of cars without yield force.

    With ``Fy = 0`` the substep scheme's force is 0 at every substep (the clip to
    ``[-Fy, Fy]``), so the period is the passive car's linear map
    ``x <- Phi^n x + sum_r W_r y[r]``: one 6x6 product instead of ``n`` of them, plus the
    road terms. Same numbers as the substeps up to rounding (tests/test_fast_path.py).
    """
    for k in range(m):
        x0, x1, x2, x3, x4, x5 = wx[0, k], wx[1, k], wx[2, k], wx[3, k], wx[4, k], wx[5, k]
        for j in range(6):
            p = _PHI_N + 6 * j
            acc[j, k] = (
                coef[p] * x0
                + coef[p + 1] * x1
                + coef[p + 2] * x2
                + coef[p + 3] * x3
                + coef[p + 4] * x4
                + coef[p + 5] * x5
            )
    for r in range(n_sub + 1):
        for j in range(6):
            c = coef[_ROAD_N + 6 * r + j]
            for k in range(m):
                acc[j, k] += c * wy[r, k]
    for j in range(6):
        for k in range(m):
            wx[j, k] = acc[j, k]


@numba.njit(cache=True, nogil=True)
def advance_cars(coef, n_sub, x, ys, cmd, road, start, active, out):  # pragma: no cover
    """The physics core: advance the ``active`` cars over one control period, in place.

    Structure-of-arrays form of :func:`advance` (see there for the quantities), callable from
    other compiled code: ``coef = disc.period(n_sub)``; ``x`` (6, N) states; ``ys`` (N,)
    yield forces; ``cmd`` (N,) commands; ``road`` (M, N) road samples (sample-major: one
    period of cars at one instant reads contiguous rows); ``start`` (N,) int64 road index of
    the current instant; ``active`` (N,) bool, the other cars keep their state, yield force
    and outputs; ``out`` (7, N) outputs.

    Each block of cars is split in two groups, each gathered into the workspace and stepped
    on its own: cars without yield force (one exact period map, :func:`_passive_period`) and
    the others (substeps). A car's path and numbers thus depend on that car alone.
    """
    n = x.shape[1]
    # The workspace: rows of one group. Fresh arrays with a fixed row length, so LLVM can
    # prove that the rows a loop writes do not overlap those it reads (it cannot for the
    # caller's arrays, and then does not vectorise).
    wx, wout, acc = np.empty((6, _BLOCK)), np.empty((N_OUT, _BLOCK)), np.empty((6, _BLOCK))
    w3 = np.empty((3, _BLOCK))
    wfy, wcmd, wf = w3[0], w3[1], w3[2]
    wy = np.empty((n_sub + 1, _BLOCK))
    groups = np.empty((2, _BLOCK), dtype=np.int64)
    substepped, passive = groups[0], groups[1]
    lag = coef[_LAG]
    for b0 in range(0, n, _BLOCK):
        b1 = min(b0 + _BLOCK, n)
        n_substepped = n_passive = 0
        for i in range(b0, b1):
            if not active[i]:
                continue
            # without a lag the yield force is the command; with one it must have decayed too
            if cmd[i] == 0.0 and (lag == 0.0 or ys[i] == 0.0):
                passive[n_passive] = i
                n_passive += 1
            else:
                substepped[n_substepped] = i
                n_substepped += 1
        for group in range(2):
            cars, m = (substepped, n_substepped) if group == 0 else (passive, n_passive)
            if m == 0:
                continue
            # Gather the group into the workspace. Usually the group is a run of neighbouring
            # cars (the whole block) at one instant: then every copy is unit-stride, and
            # vectorised, and the road samples are contiguous rows of the (samples x cars)
            # road; otherwise, car by car.
            i0 = cars[0]
            run = m == cars[m - 1] - i0 + 1
            together = run
            for k in range(m):
                together &= start[cars[k]] == start[i0]
            for s in range(n_sub + 1):
                if together:
                    wy[s, :m] = road[start[i0] + s, i0 : i0 + m]
                else:
                    for k in range(m):
                        wy[s, k] = road[start[cars[k]] + s, cars[k]]
            if run:
                wx[:, :m] = x[:, i0 : i0 + m]
                wfy[:m] = ys[i0 : i0 + m]
                wcmd[:m] = cmd[i0 : i0 + m]
            else:
                for j in range(6):
                    for k in range(m):
                        wx[j, k] = x[j, cars[k]]
                for k in range(m):
                    wfy[k] = ys[cars[k]]
                    wcmd[k] = cmd[cars[k]]
            for k in range(m):
                wf[k] = 0.0
            if group == 1:
                _passive_period(coef, n_sub, m, wx, wy, acc)
                for k in range(m):
                    wfy[k] = 0.0  # as the substeps' lag update gives: lag * 0 + (1 - lag) * 0
            else:
                for s in range(n_sub):
                    _substep(coef, s, m, wcmd, wx, wfy, wf, wy)
            for k in range(m):
                f, y1 = wf[k], wy[n_sub, k]
                x0, x1, x2, x3, x4, x5 = wx[0, k], wx[1, k], wx[2, k], wx[3, k], wx[4, k], wx[5, k]
                for r in range(4):
                    wout[r, k] = _output_row(coef, r, f, y1, x0, x1, x2, x3, x4, x5)
                wout[OUT_MR_FORCE, k] = f
                wout[OUT_YIELD, k] = wfy[k]
                wout[OUT_ROAD, k] = y1
            if run:
                x[:, i0 : i0 + m] = wx[:, :m]
                ys[i0 : i0 + m] = wfy[:m]
                out[:, i0 : i0 + m] = wout[:, :m]
            else:
                for k in range(m):
                    i = cars[k]
                    for j in range(6):
                        x[j, i] = wx[j, k]
                    ys[i] = wfy[k]
                    for j in range(N_OUT):
                        out[j, i] = wout[j, k]


@numba.njit(cache=True, nogil=True)
def _advance_rows(coef, n_sub, state, yield_state, command, road, start, out):  # pragma: no cover
    """:func:`advance_cars` on row-per-car arrays (the layout of :func:`advance`)."""
    x = np.ascontiguousarray(state.T)
    o = np.ascontiguousarray(out.T)
    active = np.ones(state.shape[0], dtype=np.bool_)
    advance_cars(coef, n_sub, x, yield_state, command, road, start, active, o)
    state[:] = x.T
    out[:] = o.T


# -- a batch of cars in one array, stepped with its episode clock -----------------------------
# Rows of a batch buffer: the per-car quantities the compiled step reads and writes, stored
# structure-of-arrays (one row per quantity, one column per car) so it does so in unit stride.
ROW_STATE = 0  # 6 rows: [x1', x2', x3', x1, x2, x3]
ROW_YIELD = 6  # yield force the damper produces, N
ROW_COMMAND = 7  # commanded yield force held over the last period (after clipping), N
ROW_OUT = 8  # N_OUT rows: the outputs of advance
N_ROWS = ROW_OUT + N_OUT
NOT_FINITE, EPISODE_OVER = -1, -2  # error status of step_batch


@numba.njit(cache=True, nogil=True)
def step_batch(coef, n_sub, n_steps, max_yield, actions, buf, step_index, road, flags):
    """One control period of a batch of cars with their step counters (the simulator's step).

    ``actions`` (N,) commanded yield forces, clipped to ``[0, max_yield]`` into
    ``buf[ROW_COMMAND]``; ``buf`` (N_ROWS, N) the cars; ``step_index`` (N,) control periods
    done, an episode has ``n_steps``; ``road`` (M, N) as for :func:`advance_cars`;
    ``flags`` (2, N) bool: row 0 the cars to advance (the others hold still), row 1 set where
    an advanced car's episode just ended.
    Returns the number of episodes that just ended (>= 0), or NOT_FINITE (an action is not
    finite) / EPISODE_OVER (an active car's episode is over) having changed nothing.
    """  # pragma: no cover - compiled
    n = buf.shape[1]
    active = flags[0]
    for i in range(n):  # the action first (the envs report it before a finished episode)
        if not math.isfinite(actions[i]):
            return NOT_FINITE
    for i in range(n):
        if active[i] and step_index[i] >= n_steps:
            return EPISODE_OVER
    cmd = buf[ROW_COMMAND]
    start = np.empty(n, dtype=np.int64)
    for i in range(n):
        # The damper's physical range: a yield force is >= 0 and at most the full-field value
        # (evaluated as np.clip does, so the numbers are np.clip's).
        a = float(actions[i])
        a = a if a > 0.0 else 0.0
        cmd[i] = a if a < max_yield else max_yield
        start[i] = step_index[i] * n_sub
    advance_cars(
        coef,
        n_sub,
        buf[ROW_STATE : ROW_STATE + 6],
        buf[ROW_YIELD],
        cmd,
        road,
        start,
        active,
        buf[ROW_OUT : ROW_OUT + N_OUT],
    )
    n_ended = 0
    for i in range(n):
        step_index[i] += active[i]
        ended = active[i] and step_index[i] >= n_steps
        flags[1, i] = ended
        n_ended += ended
    return n_ended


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
    n_sub = int(n_sub)
    _advance_rows(disc.period(n_sub), n_sub, state, yield_state, command, road.T, start, out)
    return out


def stationary_covariance(
    params: QuarterCarParams, decay_rate: float, diffusion: float
) -> np.ndarray:
    """Stationary covariance (7x7) of ``[X; y]`` for the passive car on the seed-eq.-1 road:
    the solution of ``A_aug P + P A_aug^T + G G^T = 0``."""
    A_aug, G = road_augmented_system(params, decay_rate, diffusion)
    return scipy.linalg.solve_continuous_lyapunov(A_aug, -G @ G.T)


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

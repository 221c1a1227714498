"""The four-corner car's equations of motion, its modes and their exact discretisation.

Generalised coordinates ``q = [z, theta, phi, w_FL, w_FR, w_RL, w_RR, m_FL, ..., m_RR]``
(body heave, pitch, roll; wheel and motor heights; :data:`Q`), state ``x = [q', q]``
(velocities first, as the quarter car's paper eq. 6). Every element is a spring or damper
between two points, so the matrices are assembled element by element:

    M q'' + C q' + K q = K_r r + G F

with ``r`` the four road heights, ``F`` the four controllable MR forces (on the wheel; minus it
on the body corner) and ``G = -U``, ``U`` the columns ``u_i`` with ``d_i = u_i^T q`` the
suspension deflection of corner ``i`` (body corner minus wheel, the quarter car's ``x2 -
x1``). Each corner holds the paper's elements (eqs. 3-5): tire ``k1`` between wheel and road,
suspension ``k2, c2`` across ``d_i``, motor mount ``k3, c3`` between wheel and motor; an
anti-roll bar adds ``k_arb (u_L - u_R)(u_L - u_R)^T`` per axle.

The Bingham damper (paper eq. 2) makes the car piecewise linear: corner ``i`` slips with ``F_i
= sgn(d_i') Fy_i`` or sticks with ``d_i' = 0`` held by the force ``lambda_i`` that the
constraint needs. For a set ``S`` of stuck corners (a *mode*, one of 16), the constrained
accelerations are ``q'' = M^-1 (f + G_S lambda)`` with ``lambda = -(U_S^T M^-1 G_S)^-1 U_S^T
M^-1 f`` and ``f = -C q' - K q + K_r r + G F``: linear in ``x``, ``F`` and ``r``, so each mode
is discretised exactly (the road first-order held, the forces zero-order held) by the
package's one discretisation, :func:`mr_suspension_env.linalg.held_input_discretisation`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..layout import layout
from ..linalg import held_input_discretisation
from .params import CORNERS, FullCarParams

__all__ = [
    "MODES",
    "Q",
    "STATE",
    "FullCarModel",
    "matrices",
    "mode_system",
    "state_space",
]

Q = layout(
    "heave",
    "pitch",
    "roll",
    *(f"wheel_{c}" for c in CORNERS),
    *(f"motor_{c}" for c in CORNERS),
)
NQ = Q.size  # 11 degrees of freedom
STATE = layout(*(f"{n}_vel" for n in Q._fields), *(f"{n}_pos" for n in Q._fields))
MODES = 16  # stuck-corner sets, bit i for corner i


def matrices(p: FullCarParams):
    """``(M, C, K, K_r, U)``: mass, damping and stiffness matrices (11 x 11), the road's input
    matrix (11 x 4) and the suspension-deflection columns ``U`` (11 x 4, ``d = U^T q``)."""
    M = np.zeros((NQ, NQ))
    C = np.zeros((NQ, NQ))
    K = np.zeros((NQ, NQ))
    Kr = np.zeros((NQ, 4))
    U = np.zeros((NQ, 4))
    M[Q.heave, Q.heave] = p.body_mass
    M[Q.pitch, Q.pitch] = p.pitch_inertia
    M[Q.roll, Q.roll] = p.roll_inertia
    for i, (x, y) in enumerate(p.corner_positions):
        c = p.corner(i)
        w, m = Q.wheel_FL + i, Q.motor_FL + i
        M[w, w], M[m, m] = c.m1, c.m3
        U[[Q.heave, Q.pitch, Q.roll], i] = 1.0, -x, y  # body corner height (see params)
        U[w, i] = -1.0
        K += c.k2 * np.outer(U[:, i], U[:, i])
        C += c.c2 * np.outer(U[:, i], U[:, i])
        mount = np.zeros(NQ)
        mount[m], mount[w] = 1.0, -1.0
        K += c.k3 * np.outer(mount, mount)
        C += c.c3 * np.outer(mount, mount)
        K[w, w] += c.k1
        Kr[w, i] = c.k1
    for k_arb, (left, right) in ((p.anti_roll_front, (0, 1)), (p.anti_roll_rear, (2, 3))):
        diff = U[:, left] - U[:, right]
        K += k_arb * np.outer(diff, diff)
    return M, C, K, Kr, U


def state_space(p: FullCarParams):
    """The passive car's ``x' = A x + B_F F + B_r r`` (``x = [q', q]``, 22 states): ``(A, B_F,
    B_r)``."""
    return mode_system(p, 0)[:3]


def mode_system(p: FullCarParams, mode: int):
    """Mode ``mode`` (bit ``i`` set: corner ``i`` stuck): ``(A, B_F, B_r, L_x, L_F, L_r, P)``
    with ``x' = A x + B_F F + B_r r``, the stuck corners' holding forces ``lambda = L_x x + L_F
    F + L_r r`` (4 rows, zero for slipping corners; the ``F`` of a stuck corner has no effect),
    and ``P`` (11 x 11) the mass-weighted projection of the velocities onto the mode's
    constraints (an inelastic impulse: it never adds kinetic energy)."""
    M, C, K, Kr, U = matrices(p)
    Minv = np.linalg.inv(M)
    G = -U
    stuck = [i for i in range(4) if mode >> i & 1]
    Fx = np.hstack([-C, -K])  # f = Fx x + G F + Kr r
    Lx, LF, Lr = np.zeros((4, 2 * NQ)), np.zeros((4, 4)), np.zeros((4, 4))
    P = np.eye(NQ)
    GF = G.copy()
    if stuck:
        Us, Gs = U[:, stuck], G[:, stuck]
        GF[:, stuck] = 0.0  # a stuck corner's force is its holding force, not the input
        W = Us.T @ Minv @ Gs
        solve = -np.linalg.solve(W, Us.T @ Minv)  # lambda = solve @ f
        Lx[stuck], LF[stuck], Lr[stuck] = solve @ Fx, solve @ GF, solve @ Kr
        P = np.eye(NQ) - Minv @ Us @ np.linalg.solve(Us.T @ Minv @ Us, Us.T)
    acc_x = Minv @ (Fx + G @ Lx)
    acc_F = Minv @ (GF + G @ LF)
    acc_r = Minv @ (Kr + G @ Lr)
    A = np.zeros((2 * NQ, 2 * NQ))
    A[:NQ] = acc_x
    A[NQ:, :NQ] = np.eye(NQ)
    B_F = np.vstack([acc_F, np.zeros((NQ, 4))])
    B_r = np.vstack([acc_r, np.zeros((NQ, 4))])
    return A, B_F, B_r, Lx, LF, Lr, P


def _held(A, B_F, B_r, tau):
    """``(Phi, Gamma_F, g0, g1)`` over ``tau``: forces held, road linear from ``r0`` to ``r1``
    (``x+ = Phi x + Gamma_F F + g0 r0 + g1 r1``)."""
    n = A.shape[0]
    S = np.zeros((12, 12))
    S[4:8, 8:12] = np.eye(4)  # [F, r, r']: r' drives r; F and r' held
    B = np.hstack([B_F, B_r, np.zeros((n, 4))])
    Phi, Gam = held_input_discretisation(A, B, tau, input_dynamics=S)
    GF, Gr, Gs = Gam[:, :4], Gam[:, 4:8], Gam[:, 8:12]
    return Phi, GF, Gr - Gs / tau, Gs / tau


@dataclass(frozen=True)
class FullCarModel:
    """Every mode of a car discretised at ``h / 2^l``, ``l = 0 .. levels``, and the matrices
    the compiled core reads (arrays indexed ``[mode, level, ...]``)."""

    params: FullCarParams
    dt: float
    levels: int
    phi: np.ndarray  # (16, L, 22, 22)
    gf: np.ndarray  # (16, L, 22, 4)
    g0: np.ndarray  # (16, L, 22, 4)
    g1: np.ndarray  # (16, L, 22, 4)
    acc: np.ndarray  # (16, 11, 22 + 4 + 4): q'' = acc @ [x, F, r]
    hold: np.ndarray  # (16, 4, 22 + 4 + 4): lambda = hold @ [x, F, r]
    holdrate: np.ndarray  # (16, 4, 22 + 4 + 4 + 4): lambda' = holdrate @ [x, F, r, r']
    proj: np.ndarray  # (16, 11, 11)

    def kink_responses(self, frac: float) -> np.ndarray:
        """``(16, L, 22, 2)``: per mode and level, the response at a chunk's end to a tent of
        unit height on each rear road input, zero at the chunk's ends and peaking at
        ``frac(frac 2^l)`` of it (where the rear tracks' breakpoint lies in the one aligned
        chunk of level ``l`` that holds it). Two first-order holds: up to the peak, then down."""
        L = self.levels + 1
        out = np.zeros((MODES, L, 2 * NQ, 2))
        if frac <= 0.0:
            return out
        for mode in range(MODES):
            A, B_F, B_r, *_ = mode_system(self.params, mode)
            for lev in range(L):
                tau = self.dt / 2**lev
                u = (frac * 2**lev) % 1.0
                if u <= 0.0:
                    continue
                _, _, _, up = _held(A, B_F, B_r, u * tau)
                phi2, _, down, _ = _held(A, B_F, B_r, (1.0 - u) * tau)
                out[mode, lev] = (phi2 @ up + down)[:, 2:4]
        return out

    @classmethod
    def build(cls, params: FullCarParams, dt: float, levels: int) -> FullCarModel:
        L = levels + 1
        phi = np.zeros((MODES, L, 2 * NQ, 2 * NQ))
        gf, g0, g1 = (np.zeros((MODES, L, 2 * NQ, 4)) for _ in range(3))
        acc = np.zeros((MODES, NQ, 2 * NQ + 8))
        hold = np.zeros((MODES, 4, 2 * NQ + 8))
        holdrate = np.zeros((MODES, 4, 2 * NQ + 12))
        proj = np.zeros((MODES, NQ, NQ))
        for mode in range(MODES):
            A, B_F, B_r, Lx, LF, Lr, P = mode_system(params, mode)
            acc[mode] = np.hstack([A[:NQ], B_F[:NQ], B_r[:NQ]])
            hold[mode] = np.hstack([Lx, LF, Lr])
            # lambda' = Lx x' + Lr r' (F held), x' = A x + B_F F + B_r r
            holdrate[mode] = np.hstack([Lx @ A, Lx @ B_F, Lx @ B_r, Lr])
            proj[mode] = P
            for lev in range(L):
                phi[mode, lev], gf[mode, lev], g0[mode, lev], g1[mode, lev] = _held(
                    A, B_F, B_r, dt / 2**lev
                )
        return cls(params, dt, levels, phi, gf, g0, g1, acc, hold, holdrate, proj)

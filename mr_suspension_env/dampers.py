"""The modified Bouc-Wen MR damper of Spencer, Dyke, Sain & Carlson (1997), standalone.

Source: B. F. Spencer Jr., S. J. Dyke, M. K. Sain, J. D. Carlson, "Phenomenological model for
magnetorheological dampers", J. Eng. Mech. 123(3), 1997: its "modified Bouc-Wen" model and
the parameters it identified for it (a table in N, cm, s, V).

Model
-----
The piston displacement ``x`` drives an internal displacement ``y`` and an evolutionary
(hysteretic) variable ``z``; both ``y`` and ``z`` are lengths here. With ``w = x - y``::

    F   = c1 y' + k1 (x - x0)                                           (force, N)
    y'  = (alpha z + c0 x' + k0 (x - y)) / (c0 + c1)
    z'  = -gamma |w'| z |z|^(n-1) - beta w' |z|^n + A w'
    alpha = alpha_a + alpha_b u,  c0 = c0a + c0b u,  c1 = c1a + c1b u
    u'  = -eta (u - v)                                     (filtered coil voltage, V)

``z`` is bounded by ``z_max = (A / (beta + gamma))^(1/n)``.

Integration (:func:`bouc_wen_step`)
-----------------------------------
The ``z`` equation is stiff in time (rate ``n (beta + gamma) |w'| z_max^(n-1)``, ~2e4 1/s at
the paper's 24 cm/s peak velocity and unbounded as the velocity grows) but *rate independent*:
``dz/dw = A - (beta + gamma sgn(w' z)) |z|^n`` depends on the path of ``w`` only. For the
paper's ``n = 2`` that is a Riccati equation with a closed-form solution (``tanh``, or ``tan``
when ``gamma > beta``), so ``z`` is advanced exactly along any monotone increment of ``w``:
``|z| <= z_max`` holds by construction and no velocity can make it blow up. What remains stiff
is the pre-yield relaxation of ``w`` through the ``c0 + c1`` dashpots (rate
``(alpha A + k0) / (c0 + c1)``, 1.6e3 1/s at 2.25 V); it is integrated with the trapezoidal
rule, whose implicit equation in the increment of ``w`` is a scalar, strictly monotone
equation, solved by safeguarded Newton iteration inside a bracket that always contains the
root. The filter ``u`` is integrated exactly (``v`` is held over each interval). Each sample
interval is split into :meth:`BoucWen.substeps` equal substeps so that the relaxation rate
times the substep stays below :data:`RATE_STEP`; across a yield transition, where ``z`` swings
from one bound to the other within a fraction of a millisecond, substeps are shortened further
so that ``z`` moves by at most :data:`Z_STEP` ``z_max`` in one. Measured against a
tight-tolerance ``scipy.integrate.solve_ivp`` (Radau) solution at 1 ms samples (details and
tests in ``tests/test_bouc_wen.py``): largest force error 0.16 % of the peak force, largest
error of the interval-mean force 0.17 %; second order in the substep.

All compiled functions take the parameter array of :meth:`BoucWen.as_array` and nothing else
but floats, so they can be called from another compiled core, per car and per substep.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields, replace

import numba
import numpy as np

__all__ = [
    "MAX_REFINE",
    "RATE_STEP",
    "Z_STEP",
    "BoucWen",
    "bouc_wen_step",
    "bouc_wen_voltage",
    "bouc_wen_yield_force",
]

RATE_STEP = 1.0
"""Largest pre-yield relaxation rate times substep, ``lambda tau`` (dimensionless), that
:meth:`BoucWen.substeps` allows: 2 substeps per 1 ms sample with the paper's parameters. The
scheme is second order; with this choice the force at 1 ms samples stays within 0.2 % of the
peak force of a tight-tolerance reference solution (``tests/test_bouc_wen.py``), at about
75 ns per substep."""

Z_STEP = 0.1
"""Largest change of ``z`` in one substep, as a fraction of ``z_max``: substeps are shortened
to it across yield transitions (at most :data:`MAX_REFINE` times)."""

MAX_REFINE = 32
"""Most a substep is shortened by :data:`Z_STEP`: bounds the cost at extreme velocities, where
the exact ``z`` update keeps the scheme bounded without it."""

# Layout of the parameter array (BoucWen.as_array): the compiled code reads only this array.
P_C0A, P_C0B, P_K0, P_C1A, P_C1B, P_K1, P_X0, P_ALPHA_A, P_ALPHA_B = range(9)
P_A, P_ETA, P_ZMAX, P_B_LOAD, P_C_UNLOAD, P_A_UNLOAD, P_B_UNLOAD, P_VMAX = range(9, 17)
N_PARAMS = 17

_CM = 1e-2  # m per cm: the paper's parameter table is in N, cm, s, V


def _p(default: float, unit: str, doc: str):
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class BoucWen:
    """Modified Bouc-Wen MR damper (Spencer et al. 1997), SI units.

    Defaults are the paper's identified parameters (its table in N, cm, s, V) converted to SI.
    Force coefficients (``c0*``, ``c1*``, ``k*``, ``alpha_*``) scale together with
    :meth:`scaled`, which scales the force exactly and leaves ``y`` and ``z`` unchanged.

    Parameters
    ----------
    c0a, c0b : float
        ``c0 = c0a + c0b u``: viscous damping at large velocities, N s/m and N s/(m V).
        Paper: 21.0 N s/cm, 3.50 N s/(cm V).
    k0 : float
        Stiffness at large velocities, N/m. Paper: 46.9 N/cm.
    c1a, c1b : float
        ``c1 = c1a + c1b u``: the dashpot that gives the roll-off at low velocities, N s/m and
        N s/(m V). Paper: 283 N s/cm, 2.95 N s/(cm V).
    k1 : float
        Accumulator stiffness, N/m. Paper: 5.00 N/cm.
    x0 : float
        Initial displacement of the accumulator spring ``k1``, m. Paper: 14.3 cm.
    alpha_a, alpha_b : float
        ``alpha = alpha_a + alpha_b u``: hysteretic force per unit ``z``, N/m and N/(m V).
        Paper: 140 N/cm, 695 N/(cm V).
    gamma, beta : float
        Shape of the hysteresis loop, m^-n. Paper: 363 cm^-2 each (3.63e6 m^-2).
    A : float
        Pre-yield slope ``dz/dw`` at ``z = 0``, dimensionless. Paper: 301.
    n : float
        Exponent of the loop's smoothness, dimensionless. Paper: 2, the only value implemented
        (the exact ``z`` update is the closed-form solution for ``n = 2``).
    eta : float
        Rate of the first-order filter on the coil voltage, 1/s. Paper: 190 (5.3 ms).
    max_voltage : float
        Largest command voltage, V. Paper: 2.25 (the range the parameters were identified on).

    Raises
    ------
    ValueError
        For a non-real or non-finite field, or a non-physical one (the message names it).
    """

    c0a: float = _p(21.0 / _CM, "N s/m", "c0 at 0 V")
    c0b: float = _p(3.50 / _CM, "N s/(m V)", "c0 per volt")
    k0: float = _p(46.9 / _CM, "N/m", "stiffness at large velocities")
    c1a: float = _p(283.0 / _CM, "N s/m", "c1 at 0 V")
    c1b: float = _p(2.95 / _CM, "N s/(m V)", "c1 per volt")
    k1: float = _p(5.00 / _CM, "N/m", "accumulator stiffness")
    x0: float = _p(14.3 * _CM, "m", "accumulator spring's initial displacement")
    alpha_a: float = _p(140.0 / _CM, "N/m", "alpha at 0 V")
    alpha_b: float = _p(695.0 / _CM, "N/(m V)", "alpha per volt")
    gamma: float = _p(363.0 / _CM**2, "m^-2", "loop shape gamma")
    beta: float = _p(363.0 / _CM**2, "m^-2", "loop shape beta")
    A: float = _p(301.0, "-", "pre-yield slope of z")
    n: float = _p(2.0, "-", "loop smoothness exponent")
    eta: float = _p(190.0, "1/s", "voltage filter rate")
    max_voltage: float = _p(2.25, "V", "largest command voltage")

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            # numbers.Real admits numpy scalars of every width; bool is an int, not a number.
            if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{f.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{f.name} must be finite, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        unit = {f.name: f.metadata["unit"] for f in fields(self)}
        rules = {
            "c0a": (lambda x: x > 0, "> 0"),
            "c1a": (lambda x: x > 0, "> 0"),
            "A": (lambda x: x > 0, "> 0"),
            "gamma": (lambda x: x > 0, "> 0"),
            "eta": (lambda x: x > 0, "> 0"),
            "max_voltage": (lambda x: x > 0, "> 0"),
            "n": (lambda x: x == 2.0, "== 2 (the closed-form z update is for n = 2)"),
            # beta > -gamma keeps z bounded (z_max finite); gamma > 0 keeps dz/dw > 0 when
            # unloading, so z never sticks at its bound.
            "beta": (lambda x: x > -self.gamma, f"> -gamma = {-self.gamma:g}"),
        }
        for name in ("c0b", "c1b", "k0", "k1", "alpha_a", "alpha_b"):
            rules[name] = (lambda x: x >= 0, ">= 0")
        for name, (ok, allowed) in rules.items():
            value = getattr(self, name)
            if not ok(value):
                raise ValueError(f"{name} must be {allowed} ({unit[name]}), got {value!r}")
        grid = np.linspace(0.0, self.max_voltage, 1001)
        if not np.all(np.diff(self.yield_force(grid)) > 0):
            raise ValueError(
                "alpha_a, alpha_b, c0b, c1b must make the yield force increase with voltage "
                f"over [0, {self.max_voltage:g}] V (alpha_b={self.alpha_b!r}, c0b={self.c0b!r})"
            )

    # -- derived quantities ------------------------------------------------------------------
    @property
    def z_max(self) -> float:
        """Bound of the evolutionary variable, ``(A / (beta + gamma))^(1/n)``, m."""
        return (self.A / (self.beta + self.gamma)) ** (1.0 / self.n)

    def as_array(self) -> np.ndarray:
        """The float64 parameter array the compiled functions read (layout ``P_*``)."""
        p = np.zeros(N_PARAMS)
        p[P_C0A], p[P_C0B], p[P_K0] = self.c0a, self.c0b, self.k0
        p[P_C1A], p[P_C1B], p[P_K1], p[P_X0] = self.c1a, self.c1b, self.k1, self.x0
        p[P_ALPHA_A], p[P_ALPHA_B], p[P_A], p[P_ETA] = self.alpha_a, self.alpha_b, self.A, self.eta
        p[P_ZMAX] = self.z_max
        # Loading (sgn(w' z) >= 0): dz/dw = A - (beta + gamma) z^2 = A (1 - (z/z_max)^2),
        # solved by z_max tanh(b w) with b = sqrt(A (beta + gamma)).
        p[P_B_LOAD] = math.sqrt(self.A * (self.beta + self.gamma))
        # Unloading: dz/dw = A - (beta - gamma) z^2: tanh for beta > gamma, tan for beta <
        # gamma, a straight line for beta = gamma (the paper's case).
        c_un = self.beta - self.gamma
        p[P_C_UNLOAD] = c_un
        if c_un != 0.0:
            p[P_A_UNLOAD] = math.sqrt(self.A / abs(c_un))
            p[P_B_UNLOAD] = math.sqrt(self.A * abs(c_un))
        p[P_VMAX] = self.max_voltage
        return p

    def relaxation_rate(self) -> float:
        """Largest pre-yield relaxation rate of ``w = x - y``, ``(alpha g + k0) / (c0 + c1)``,
        1/s, over the voltage range, with ``g`` the largest ``dz/dw`` (``A``, or
        ``2 A gamma / (beta + gamma)`` when unloading with ``gamma > beta``)."""
        g = self.A * max(1.0, 2.0 * self.gamma / (self.beta + self.gamma))
        # A ratio of affine functions of u is monotone: its extremes are at the range's ends.
        return max(
            (self.alpha(u) * g + self.k0) / (self.c0(u) + self.c1(u))
            for u in (0.0, self.max_voltage)
        )

    def substeps(self, dt: float) -> int:
        """Substeps per sample interval ``dt`` (s): ``ceil(dt * relaxation_rate / RATE_STEP)``."""
        dt = _positive("dt", dt, "s")
        return max(1, math.ceil(dt * self.relaxation_rate() / RATE_STEP))

    def c0(self, voltage):
        """``c0a + c0b u``, N s/m."""
        return self.c0a + self.c0b * voltage

    def c1(self, voltage):
        """``c1a + c1b u``, N s/m."""
        return self.c1a + self.c1b * voltage

    def alpha(self, voltage):
        """``alpha_a + alpha_b u``, N/m."""
        return self.alpha_a + self.alpha_b * voltage

    def post_yield_damping(self, voltage):
        """Slope of the quasi-static post-yield force-velocity line, ``c0 c1 / (c0 + c1)``,
        N s/m: the dashpots ``c0`` and ``c1`` in series."""
        v = self._voltage(voltage)
        return self.c0(v) * self.c1(v) / (self.c0(v) + self.c1(v))

    def yield_force(self, voltage):
        """Quasi-static yield force ``Fy(u) = alpha z_max c1 / (c0 + c1)``, N (vectorised).

        Why this definition: at a constant piston velocity ``V`` above the roll-off
        (``c1 V > alpha z_max``) and with the slow springs ``k0``, ``k1`` left out, the model
        settles to ``z = z_max`` and ``F = Fy + c0 c1 / (c0 + c1) V``: a Bingham line. ``Fy`` is
        its zero-velocity intercept, which is what the Bingham model's yield force is, so a
        controller's commanded Bingham yield force maps onto it one to one. Below the roll-off
        velocity the force follows the steep ``c1`` dashpot (the paper's roll-off).
        """
        return _map(bouc_wen_yield_force, self._voltage(voltage), self.as_array())

    def voltage_for_yield_force(self, yield_force):
        """Inverse of :meth:`yield_force`: the voltage (V) whose quasi-static yield force is
        ``yield_force`` (N), vectorised; forces outside ``[Fy(0), Fy(max_voltage)]`` map to
        0 V and ``max_voltage`` (the damper can produce neither less nor more)."""
        f = np.asarray(yield_force, dtype=np.float64)
        if not np.all(np.isfinite(f)):
            raise ValueError(f"yield_force must be finite (N), got {yield_force!r}")
        return _map(bouc_wen_voltage, f, self.as_array())

    def scaled(self, force_scale: float) -> BoucWen:
        """A copy whose force is ``force_scale`` times this one's for every displacement and
        voltage history: every force coefficient (``c0*``, ``c1*``, ``k0``, ``k1``,
        ``alpha_*``) times ``force_scale``. ``y``, ``z`` and ``u`` evolve exactly as before,
        because ``y'`` is a ratio of force coefficients."""
        s = _positive("force_scale", force_scale, "-")
        names = ("c0a", "c0b", "k0", "c1a", "c1b", "k1", "alpha_a", "alpha_b")
        return replace(self, **{k: getattr(self, k) * s for k in names})

    def scaled_to_yield_force(self, max_yield_force: float) -> BoucWen:
        """:meth:`scaled` so that the yield force at ``max_voltage`` is ``max_yield_force`` (N),
        e.g. a car's Bingham ``QuarterCarParams.max_yield_force``."""
        target = _positive("max_yield_force", max_yield_force, "N")
        return self.scaled(target / float(self.yield_force(self.max_voltage)))

    # -- simulation --------------------------------------------------------------------------
    def force_history(self, displacement, dt: float, voltage=0.0) -> np.ndarray:
        """Damper force at each sample instant for a sampled piston displacement.

        Parameters
        ----------
        displacement : array_like, shape (N,)
            Piston displacement ``x`` at ``t_k = k dt``, m, linear between samples. The damper
            starts at rest at ``t_0``: ``y = x[0]``, ``z = 0``, ``u = 0``.
        dt : float
            Sample spacing, s.
        voltage : float or array_like, shape (N,)
            Command voltage ``v`` in ``[0, max_voltage]``, V: one value, or one per sample,
            held over the interval after it (the last one is unused).

        Returns
        -------
        numpy.ndarray, shape (N,)
            Force ``F(t_k)``, N. ``F`` contains ``c0 c1 / (c0 + c1) x'``, so it jumps where the
            piston velocity does; ``F(t_k)`` uses the velocity of the interval ending at
            ``t_k`` (zero at ``t_0``, the damper being at rest).
        """
        x = np.asarray(displacement, dtype=np.float64)
        if x.ndim != 1 or x.size < 1:
            raise ValueError(f"displacement must be a non-empty 1-D array (m), shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("displacement must be finite (m)")
        n_sub = self.substeps(dt)
        v = self._voltage(voltage)
        if v.ndim > 1 or v.size not in (1, x.size):
            raise ValueError(
                f"voltage must be a scalar or one value per sample ({x.size}), shape {v.shape}"
            )
        v = np.broadcast_to(v.reshape(-1), x.shape).astype(np.float64)
        return _history(x, float(dt), v, self.as_array(), n_sub)

    def _voltage(self, voltage):
        v = np.asarray(voltage, dtype=np.float64)
        if not np.all(np.isfinite(v)) or np.any(v < 0) or np.any(v > self.max_voltage):
            raise ValueError(
                f"voltage must be finite and within [0, {self.max_voltage:g}] V, got {voltage!r}"
            )
        return v


def _positive(name: str, value, unit: str) -> float:
    if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a real number ({unit}), got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0 ({unit}), got {value!r}")
    return float(value)


def _map(kernel, values: np.ndarray, p: np.ndarray):
    flat = np.ascontiguousarray(values, dtype=np.float64).ravel()
    out = _map_loop(kernel, flat, p).reshape(np.shape(values))
    return float(out) if out.ndim == 0 else out


# -- compiled kernels -----------------------------------------------------------------------
@numba.njit(cache=True, nogil=True)
def bouc_wen_yield_force(voltage, p):  # pragma: no cover - compiled
    """Quasi-static yield force ``alpha z_max c1 / (c0 + c1)`` (N) at ``voltage`` (V)."""
    c0 = p[P_C0A] + p[P_C0B] * voltage
    c1 = p[P_C1A] + p[P_C1B] * voltage
    return (p[P_ALPHA_A] + p[P_ALPHA_B] * voltage) * p[P_ZMAX] * c1 / (c0 + c1)


@numba.njit(cache=True, nogil=True)
def bouc_wen_voltage(yield_force, p):  # pragma: no cover - compiled
    """Voltage (V) of the quasi-static yield force ``yield_force`` (N), clipped to the range.

    ``Fy (c0 + c1) = z_max alpha c1`` is a quadratic ``a u^2 + b u + c = 0`` in ``u`` with
    ``a >= 0`` and, for ``Fy >= Fy(0)``, ``c <= 0``: its non-negative root, in the form that
    does not cancel.
    """
    if yield_force <= bouc_wen_yield_force(0.0, p):
        return 0.0
    vmax = p[P_VMAX]
    if yield_force >= bouc_wen_yield_force(vmax, p):
        return vmax
    zm = p[P_ZMAX]
    a = zm * p[P_ALPHA_B] * p[P_C1B]
    b = zm * (p[P_ALPHA_A] * p[P_C1B] + p[P_ALPHA_B] * p[P_C1A]) - yield_force * (
        p[P_C0B] + p[P_C1B]
    )
    c = zm * p[P_ALPHA_A] * p[P_C1A] - yield_force * (p[P_C0A] + p[P_C1A])
    root = math.sqrt(b * b - 4.0 * a * c)
    u = -2.0 * c / (b + root) if b > 0.0 else (root - b) / (2.0 * a)
    return min(max(u, 0.0), vmax)


@numba.njit(cache=True, nogil=True)
def _map_loop(kernel, values, p):  # pragma: no cover - compiled
    out = np.empty_like(values)
    for i in range(values.size):
        out[i] = kernel(values[i], p)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _z_along(z0, d, p):  # pragma: no cover - compiled
    """``z`` after a monotone increment ``d`` (m) of ``w = x - y`` from ``z0``, exactly (n = 2),
    and ``dz/dw`` there."""
    if d == 0.0:
        sgn = 1.0 if z0 >= 0.0 else -1.0
        return z0, _slope(z0, sgn, p)
    sgn = 1.0 if d > 0.0 else -1.0
    # In the frame zeta = sgn z, the increment is positive and zeta < 0 means unloading.
    zeta, dist = sgn * z0, abs(d)
    zm, b_load = p[P_ZMAX], p[P_B_LOAD]
    if zeta < 0.0:
        c_un, a_un, b_un = p[P_C_UNLOAD], p[P_A_UNLOAD], p[P_B_UNLOAD]
        # Distance along w at which zeta reaches 0; beyond it the loading branch takes over.
        if c_un == 0.0:
            to_zero = -zeta / p[P_A]
        elif c_un > 0.0:
            to_zero = math.atanh(-zeta / a_un) / b_un
        else:
            to_zero = math.atan(-zeta / a_un) / b_un
        if dist < to_zero:
            if c_un == 0.0:
                zeta = zeta + p[P_A] * dist
            elif c_un > 0.0:
                q, t = zeta / a_un, math.tanh(b_un * dist)
                zeta = a_un * (q + t) / (1.0 + q * t)  # tanh addition theorem
            else:
                q, t = zeta / a_un, math.tan(b_un * dist)
                zeta = a_un * (q + t) / (1.0 - q * t)  # tan addition theorem
            zeta = min(zeta, 0.0)
            return sgn * zeta, _slope(zeta, -1.0, p)
        dist -= to_zero
        zeta = 0.0
    q, t = zeta / zm, math.tanh(b_load * dist)
    zeta = min(zm * (q + t) / (1.0 + q * t), zm)
    return sgn * zeta, _slope(zeta, 1.0, p)


@numba.njit(cache=True, nogil=True, inline="always")
def _slope(zeta, branch, p):  # pragma: no cover - compiled
    """``dz/dw`` at ``|z| = |zeta|`` on the loading (``branch`` 1) or unloading (-1) branch."""
    if branch > 0.0:
        r = zeta / p[P_ZMAX]
        return max(p[P_A] * (1.0 - r * r), 0.0)
    return p[P_A] - p[P_C_UNLOAD] * zeta * zeta


@numba.njit(cache=True, nogil=True)
def bouc_wen_step(y, z, u, x_start, x_end, dt, v, p, n_sub):  # pragma: no cover - compiled
    """Advance the damper over one interval of length ``dt`` (s) with the piston moving
    linearly from ``x_start`` to ``x_end`` (m) and the command voltage ``v`` (V) held.

    Parameters
    ----------
    y, z, u : float
        State at the interval's start: internal displacement (m), evolutionary variable (m),
        filtered voltage (V).
    x_start, x_end, dt, v : float
        Piston path and command over the interval.
    p : numpy.ndarray
        :meth:`BoucWen.as_array`.
    n_sub : int
        Equal substeps (:meth:`BoucWen.substeps`).

    Returns
    -------
    tuple of float
        ``(y, z, u, force_end, force_mean)``: the state at the interval's end, the force there
        (with this interval's velocity) and the force averaged over the interval (trapezoidal
        over the substeps, consistent with the scheme), N.
    """
    c0a, c0b, k0, c1a, c1b = p[P_C0A], p[P_C0B], p[P_K0], p[P_C1A], p[P_C1B]
    k1, x0, al_a, al_b = p[P_K1], p[P_X0], p[P_ALPHA_A], p[P_ALPHA_B]
    tau_base = dt / n_sub
    tau_min = tau_base / MAX_REFINE
    s = (x_end - x_start) / dt
    eta, zm, u_start = p[P_ETA], p[P_ZMAX], u
    # State of the substep's start: w = x - y and the relaxation velocity r = w'.
    w = x_start - y
    c0, c1, al = c0a + c0b * u, c1a + c1b * u, al_a + al_b * u
    r0 = (c1 * s - al * z - k0 * w) / (c0 + c1)
    f_prev = c1 * (s - r0) + k1 * (x_start - x0)
    impulse, t = 0.0, 0.0
    while t < dt:
        # Substeps of tau_base, shortened so that z moves by at most Z_STEP z_max in one:
        # across a yield transition (z from one bound to the other within ~2 z_max / A of w)
        # the force changes by 2 alpha z_max, faster than the relaxation rate says.
        g = _slope(z if r0 >= 0.0 else -z, 1.0 if r0 * z >= 0.0 else -1.0, p)
        tau = tau_base
        z_rate = abs(r0) * g
        if z_rate * tau > Z_STEP * zm:
            tau = max(Z_STEP * zm / z_rate, tau_min)
        if t + tau >= dt * (1.0 - 1e-12):
            tau = dt - t
            t = dt
            x = x_end
        else:
            t += tau
            x = x_start + s * t
        half = 0.5 * tau
        u = v + (u_start - v) * math.exp(-eta * t)  # exact: v is held
        c0, c1, al = c0a + c0b * u, c1a + c1b * u, al_a + al_b * u
        inv = 1.0 / (c0 + c1)
        # Trapezoidal rule d = tau/2 (r0 + r1(d)), r1 decreasing in d: f(d) = d - tau/2
        # (r0 + r1(d)) increases strictly, f(0) = -a, and the root lies between 0 and a.
        a = half * (r0 + (c1 * s - al * z - k0 * w) * inv)
        lo, hi = min(0.0, a), max(0.0, a)
        # First guess: one Newton step from d = 0 on the branch the increment enters.
        g = _slope(z if a >= 0.0 else -z, 1.0 if a * z >= 0.0 else -1.0, p)
        d = a / (1.0 + half * (al * g + k0) * inv)
        z1, g = _z_along(z, d, p)
        for _ in range(60):
            fd = d - half * (r0 + (c1 * s - al * z1 - k0 * (w + d)) * inv)
            if fd > 0.0:
                hi = d
            else:
                lo = d
            step = fd / (1.0 + half * (al * g + k0) * inv)
            if abs(step) <= 1e-12 * abs(d):
                break
            d = d - step
            if not (lo < d < hi):
                d = 0.5 * (lo + hi)
            z1, g = _z_along(z, d, p)
        w += d
        z = z1
        r0 = (c1 * s - al * z - k0 * w) * inv
        f = c1 * (s - r0) + k1 * (x - x0)
        impulse += half * (f_prev + f)
        f_prev = f
    return x_end - w, z, u, f_prev, impulse / dt


@numba.njit(cache=True, nogil=True)
def _history(x, dt, v, p, n_sub):  # pragma: no cover - compiled
    out = np.empty_like(x)
    y, z, u = x[0], 0.0, 0.0
    out[0] = p[P_K1] * (x[0] - p[P_X0])  # at rest: y' = 0
    for k in range(x.size - 1):
        y, z, u, out[k + 1], _ = bouc_wen_step(y, z, u, x[k], x[k + 1], dt, v[k], p, n_sub)
    return out

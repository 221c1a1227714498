"""Physical parameters of the quarter car, its MR damper and the road, with units and sources.

Every default is the value of the paper "Simulation of magneto-rheological semi-active
suspension system of EV driven by in-wheel motor" ("Simulation model" section) unless a
comment says otherwise. All quantities are SI.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, fields

import numpy as np

from .linalg import road_augmented_system, state_space, stationary_covariance
from .validation import real

__all__ = [
    "GRAVITY",
    "ISO8608_G0",
    "MAX_PHYSICS_DT_FRACTION",
    "MAX_YIELD_FORCE_LIMIT",
    "QuarterCarParams",
    "RoadParams",
    "check_physics_dt",
    "road_roughness",
]

GRAVITY = 9.81  # m/s^2

# Largest accepted max_yield_force, N: about 800 times the paper's damper's 12.9 kN and beyond
# any automotive MR damper, small enough that forces, powers and Gymnasium's Box bounds
# (float32) stay finite.
MAX_YIELD_FORCE_LIMIT = 1e7
# Smallest positive max_yield_force, N: the action space Box(0, Fy_max) is float32, and a
# yield force far below a micronewton is no damper; 0 (no controllable force) stays valid.
MIN_YIELD_FORCE = 1e-6

# Largest physics substep as a fraction of the fastest passive mode's period: the core locates
# stick/slip events inside a substep from its end states and a cubic bound of the relative
# velocity between them, which needs the substep well inside the fastest oscillation (an
# eighth: about 8 substeps per period of the fastest mode).
MAX_PHYSICS_DT_FRACTION = 1.0 / 8.0

# ISO 8608 degree of roughness Gd(n0) at n0 = 0.1 cycles/m, geometric mean of each class, m^3.
ISO8608_G0: dict[str, float] = {
    c: g * 1e-6
    for c, g in zip("ABCDEFGH", (16, 64, 256, 1024, 4096, 16384, 65536, 262144), strict=True)
}


def road_roughness(road_class: str) -> float:
    """ISO 8608 ``Gd(n0)`` in m^3 for a class letter ``"A"`` … ``"H"`` (either case)."""
    if not isinstance(road_class, str):
        raise TypeError(
            f"road_class must be a str, one of {', '.join(ISO8608_G0)} (ISO 8608), "
            f"got {road_class!r} ({type(road_class).__name__})"
        )
    key = road_class.upper()
    if key not in ISO8608_G0:
        raise ValueError(
            f"road_class must be one of {', '.join(ISO8608_G0)} (ISO 8608), got {road_class!r}"
        )
    return ISO8608_G0[key]


def _check_fields(obj) -> None:
    """Every numeric field through :func:`real` against its metadata's range; the checked
    Python float replaces the value (numpy scalars become floats, so arithmetic downstream
    runs in float64 whatever width came in)."""
    for f in fields(obj):
        if "unit" not in f.metadata:
            continue
        low, high, low_open = f.metadata["range"]
        value = real(
            f.name,
            getattr(obj, f.name),
            low=low,
            high=high,
            low_open=low_open,
            unit=f.metadata["unit"],
        )
        object.__setattr__(obj, f.name, value)


def _p(default: float, unit: str, doc: str, low: float, high: float, *, strict: bool = True):
    """A numeric field with its unit and its accepted range (``> low`` when ``strict``, else
    ``>= low``; ``<= high``)."""
    return field(default=default, metadata={"unit": unit, "doc": doc, "range": (low, high, strict)})


@dataclass(frozen=True)
class QuarterCarParams:
    """The 3-DOF quarter car of an in-wheel-motor EV with an MR damper (paper Fig. 1, eqs. 2-6).

    Parameters
    ----------
    m1 : float
        Unsprung mass (wheel, hub), kg. Paper: 17.
    m2 : float
        Sprung mass (quarter body), kg. Paper: 150.
    m3 : float
        In-wheel motor mass, hung on the wheel by its own suspension, kg. Paper: 28.
    k1 : float
        Tire stiffness, N/m. Paper: 360 000.
    k2 : float
        Suspension spring stiffness, N/m. Paper: 14 740.
    k3 : float
        Motor suspension stiffness, N/m. Paper: 41 000.
    c2 : float
        MR damper inherent (off-state, viscous) damping; also the passive damper, N s/m.
        Paper: 1190.
    c3 : float
        Motor suspension damping, N s/m. Paper: 600.
    piston_area : float
        MR piston effective area ``Ap``, m^2. Paper: 15 cm^2.
    cylinder_diameter : float
        Cylinder diameter ``D``, m. Paper: 0.1.
    piston_length : float
        Piston length ``L``, m. Paper: 8.4 cm.
    gap : float
        Gap between piston and cylinder ``h``, m. Paper: 2 mm.
    yield_stress : float
        MR fluid shear yield stress at full field ``tau_y``, Pa. Paper: 60 kPa.
    viscosity : float
        MR fluid plastic viscosity ``eta`` (the paper prints it as "h" too), Pa s. Paper: 1.3.
    mr_time_constant : float
        First-order lag of the yield force behind its command, s. 0 (default) is the paper's
        ideal damper; real MR dampers respond in 5-20 ms.

    Raises
    ------
    TypeError
        A field is not a real number (strings such as ``"150"``, ``None``, ``bool``,
        ``complex``); Python and numpy ints and floats of any width are real numbers and are
        stored as Python floats.
    ValueError
        A field outside its range, or a car without a stationary state (below); the message
        names the field or the failed condition.

    Notes
    -----
    Accepted ranges (SI): masses in [1e-6, 1e6] kg; stiffnesses ``k1, k2, k3`` in (0, 1e10]
    N/m; dampings ``c2, c3`` in [0, 1e8] N s/m; ``piston_area`` in (0, 1] m^2;
    ``cylinder_diameter`` in [1e-6, 10] m; ``piston_length`` in (0, 10] m; ``gap`` in
    [1e-6, 1] m; ``yield_stress`` in [0, 1e9] Pa with ``max_yield_force`` at most
    ``MAX_YIELD_FORCE_LIMIT`` (1e7 N); ``viscosity`` in (0, 1e6] Pa s; ``mr_time_constant``
    in [0, 1e3] s. The bounds are far beyond any car; they keep every
    derived quantity finite in float64 (and the action space's bound in float32), and the
    lower bounds on masses and on the lengths that divide (``D``, ``h``) keep the state
    matrix within what an eigenvalue solver resolves.

    ``k2 = 0`` or ``k3 = 0`` is refused: without the spring the body (motor) has no static
    equilibrium, the passive car's state matrix has a zero eigenvalue and the stationary
    state the envs start from and scale their rewards by does not exist.

    Beyond the ranges the passive car (``Fy = 0``) must have a stationary state on the
    standard road (class C, 20 m/s), the one the envs start episodes from and scale rewards
    by: its state matrix must be Hurwitz (every eigenvalue's real part below
    ``-1e-12`` times the largest eigenvalue's modulus, i.e. negative beyond rounding; an
    undamped car, ``c2 = c3 = 0``, is not) and the stationary covariance of car and road
    (the Lyapunov equation ``A P + P A^T + G G^T = 0``) must be finite and positive definite.
    Checking costs one 6x6 eigenvalue problem and one 7x7 Lyapunov solve (a few hundred
    microseconds) per construction; the results are kept on the instance.
    """

    m1: float = _p(17.0, "kg", "unsprung mass", 1e-6, 1e6, strict=False)
    m2: float = _p(150.0, "kg", "sprung mass", 1e-6, 1e6, strict=False)
    m3: float = _p(28.0, "kg", "in-wheel motor mass", 1e-6, 1e6, strict=False)
    k1: float = _p(360_000.0, "N/m", "tire stiffness", 0.0, 1e10)
    k2: float = _p(14_740.0, "N/m", "suspension stiffness", 0.0, 1e10)
    k3: float = _p(41_000.0, "N/m", "motor suspension stiffness", 0.0, 1e10)
    c2: float = _p(1_190.0, "N s/m", "MR damper inherent damping", 0.0, 1e8, strict=False)
    c3: float = _p(600.0, "N s/m", "motor suspension damping", 0.0, 1e8, strict=False)
    piston_area: float = _p(15e-4, "m^2", "MR piston area Ap", 0.0, 1.0)
    cylinder_diameter: float = _p(0.1, "m", "cylinder diameter D", 1e-6, 10.0, strict=False)
    piston_length: float = _p(0.084, "m", "piston length L", 0.0, 10.0)
    gap: float = _p(2e-3, "m", "piston-cylinder gap h", 1e-6, 1.0, strict=False)
    yield_stress: float = _p(60e3, "Pa", "MR yield stress at full field", 0.0, 1e9, strict=False)
    viscosity: float = _p(1.3, "Pa s", "MR fluid viscosity", 0.0, 1e6)
    mr_time_constant: float = _p(
        0.0, "s", "MR force response time constant", 0.0, 1e3, strict=False
    )

    def __post_init__(self) -> None:
        _check_fields(self)
        if self.max_yield_force > MAX_YIELD_FORCE_LIMIT:
            raise ValueError(
                f"max_yield_force = (3 L Ap / h + pi L D) yield_stress = {self.max_yield_force:.4g}"
                f" N exceeds {MAX_YIELD_FORCE_LIMIT:g} N: yield_stress ({self.yield_stress!r} Pa) "
                "or the damper geometry is too large"
            )
        if 0.0 < self.max_yield_force < MIN_YIELD_FORCE:
            raise ValueError(
                f"max_yield_force = {self.max_yield_force:.4g} N is below {MIN_YIELD_FORCE:g} N "
                f"(yield_stress {self.yield_stress!r} Pa): use yield_stress = 0 for a damper "
                "without a controllable force (the action space is float32)"
            )
        object.__setattr__(self, "_passive", _passive_analysis(self))

    @property
    def passive_state_matrix(self) -> np.ndarray:
        """``A`` of paper eq. 6 (state ``[x1', x2', x3', x1, x2, x3]``), 6x6, 1/s and 1/s^2:
        the passive car, MR force zero. A fresh copy."""
        return self._passive[0].copy()

    @property
    def passive_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of :attr:`passive_state_matrix`, 1/s (all with negative real part:
        the constructor refuses any other car)."""
        return self._passive[1].copy()

    @property
    def fastest_mode_period(self) -> float:
        """``2 pi / max |lambda|`` over the passive car's eigenvalues, s (~41 ms for the paper's
        car: the wheel hop). A physics substep must resolve it: see :func:`check_physics_dt`."""
        return 2.0 * math.pi / float(np.max(np.abs(self._passive[1])))

    @property
    def yield_force_factor(self) -> float:
        """``3 L Ap / h + pi L D`` of paper eq. 2, m^2: yield force per unit yield stress."""
        L, Ap, h, D = self.piston_length, self.piston_area, self.gap, self.cylinder_diameter
        return 3.0 * L * Ap / h + math.pi * L * D

    @property
    def max_yield_force(self) -> float:
        """Largest controllable MR force, paper eq. 2 at full yield stress, N (~12.9 kN)."""
        return self.yield_force_factor * self.yield_stress

    @property
    def viscous_damping_from_geometry(self) -> float:
        """Parallel-plate viscous damping ``12 eta L Ap^2 / (pi D h^3)``, N s/m (~1173).

        The paper's ``c2 = 1190`` is this value rounded; ``c2`` stays the default so the
        paper's numbers are reproduced exactly.
        """
        L, Ap, h, D = self.piston_length, self.piston_area, self.gap, self.cylinder_diameter
        return 12.0 * self.viscosity * L * Ap**2 / (math.pi * D * h**3)

    @property
    def static_tire_load(self) -> float:
        """Static wheel load ``(m1 + m2 + m3) g``, N."""
        return (self.m1 + self.m2 + self.m3) * GRAVITY

    def scaled(self, mass: float = 1.0, stiffness: float = 1.0) -> QuarterCarParams:
        """A copy with all three masses times ``mass`` and all three stiffnesses times
        ``stiffness`` (used for robustness studies)."""
        from dataclasses import replace

        return replace(
            self,
            m1=self.m1 * mass,
            m2=self.m2 * mass,
            m3=self.m3 * mass,
            k1=self.k1 * stiffness,
            k2=self.k2 * stiffness,
            k3=self.k3 * stiffness,
        )


@dataclass(frozen=True)
class RoadParams:
    """Random road of paper eq. 1: ISO 8608 roughness as filtered white noise.

    ``dz/dt = -2 pi f0 z + 2 pi n0 sqrt(G0 V) w(t)`` where ``w`` has a *one-sided* PSD of 1
    (two-sided 1/2), so that the elevation's one-sided spatial PSD is
    ``Gd(n) = G0 n0^2 / (n^2 + (f0/V)^2)``, i.e. ISO 8608's ``G0 (n/n0)^-2`` above the cut-off.
    The paper drops ``n0`` from the printed equation; with it restored, ``G0`` has the units m^3
    the ISO table gives.

    Parameters
    ----------
    road_class : str
        ISO 8608 class ``"A"`` … ``"H"``. Paper: ``"C"``.
    speed : float
        Vehicle speed V, m/s. Paper: 20.
    cutoff_frequency : float
        Lower cut-off ``f0``, Hz. Paper: 0.1.
    n0 : float
        Reference spatial frequency, cycles/m. ISO 8608: 0.1.

    Notes
    -----
    Accepted: ``road_class`` a str, either case; ``speed`` in (0, 1e3] m/s;
    ``cutoff_frequency`` in [1e-4, 1e3] Hz (the elevation's variance grows as ``1/f0``);
    ``n0`` in (0, 10] cycles/m. Within them the worst road (class H, 1 km/s, f0 = 1e-4 Hz,
    n0 = 10) has an elevation RMS near 2e4 m: absurd, but finite in every derived quantity.
    Non-numbers raise ``TypeError``, values out of range ``ValueError``, naming the field.
    """

    road_class: str = "C"
    speed: float = _p(20.0, "m/s", "vehicle speed", 0.0, 1e3)
    cutoff_frequency: float = _p(0.1, "Hz", "lower cut-off f0", 1e-4, 1e3, strict=False)
    n0: float = _p(0.1, "cycles/m", "reference spatial frequency", 0.0, 10.0)

    def __post_init__(self) -> None:
        road_roughness(self.road_class)
        _check_fields(self)

    @property
    def G0(self) -> float:
        """ISO 8608 ``Gd(n0)``, m^3."""
        return road_roughness(self.road_class)

    @property
    def decay_rate(self) -> float:
        """``2 pi f0``, 1/s: the filter's pole."""
        return 2.0 * math.pi * self.cutoff_frequency

    @property
    def diffusion(self) -> float:
        """``sigma`` of ``dz = -a z dt + sigma dW`` (W standard Brownian motion), m/sqrt(s).

        ``2 pi n0 sqrt(G0 V)`` times ``1/sqrt(2)``: unit one-sided white noise has two-sided
        intensity 1/2.
        """
        return 2.0 * math.pi * self.n0 * math.sqrt(self.G0 * self.speed / 2.0)

    @property
    def stationary_variance(self) -> float:
        """Variance of the elevation, ``sigma^2 / (2 a) = pi n0^2 G0 V / (2 f0)``, m^2."""
        return self.diffusion**2 / (2.0 * self.decay_rate)


def _passive_analysis(p: QuarterCarParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, eigenvalues, P)`` of the passive car, or a ``ValueError`` naming the condition
    that fails. ``P`` is the stationary covariance (7x7) of ``[X; y]`` on the standard road.

    ``A`` is :func:`mr_suspension_env.linalg.state_space`'s (eq. 6 of the paper).
    """
    A = state_space(p)[0]
    if not np.isfinite(A).all():  # pragma: no cover - the field ranges exclude it
        raise ValueError(f"the passive car's state matrix is not finite for {p!r}")
    lam = np.linalg.eigvals(A)
    worst = lam[np.argmax(lam.real)]
    if not worst.real < -1e-12 * np.abs(lam).max():
        raise ValueError(
            "the passive car (Fy = 0) is not asymptotically stable: its state matrix has the "
            f"eigenvalue {complex(worst):.4g} (real part not negative beyond rounding), so it "
            f"has no stationary state on a random road; damping c2 = {p.c2!r}, c3 = {p.c3!r} "
            "N s/m (an undamped car, c2 = c3 = 0, is refused)"
        )
    road = RoadParams()
    A_aug, G = road_augmented_system(p, road.decay_rate, road.diffusion)
    GGt = G @ G.T
    with warnings.catch_warnings():
        # scipy warns and perturbs when lambda_i + lambda_j is near 0: judged below instead
        warnings.simplefilter("ignore", RuntimeWarning)
        P = stationary_covariance(A_aug, G)
    reason = _not_positive_definite(A_aug, GGt, P)
    if reason:
        raise ValueError(
            "the passive car (Fy = 0) has no usable stationary covariance on the standard road "
            f"(class C, 20 m/s): the solution P of A P + P A^T + G G^T = 0 {reason}; the car's "
            "time scales are too far apart to resolve in float64, or some state is barely "
            f"damped or not excited by the road ({p!r})"
        )
    return A, lam, P


def _not_positive_definite(A: np.ndarray, GGt: np.ndarray, P: np.ndarray) -> str:
    """Why ``P`` is not an accurate, positive definite solution of the Lyapunov equation
    (empty if it is)."""
    if not np.isfinite(P).all():
        return "is not finite"
    scale = np.abs(A).max() * np.abs(P).max()
    residual = np.abs(A @ P + P @ A.T + GGt).max() / scale
    if not residual <= 1e-10:  # an accurate solve leaves ~1e-16
        return f"is inaccurate (relative residual {residual:.3g})"
    d = np.sqrt(np.diag(P).clip(min=0.0))
    if not (d > 0).all():
        return "has a zero or negative variance"
    # Positive definite iff the correlation matrix is; it is scale-free, so positions (mm)
    # and accelerations (m/s^2) count alike.
    corr = P / np.outer(d, d)
    try:
        smallest = np.linalg.eigvalsh(0.5 * (corr + corr.T))[0]
    except np.linalg.LinAlgError:
        return "has a correlation matrix whose eigenvalues do not converge"
    if not smallest > 1e-10:
        return f"is not positive definite (smallest correlation eigenvalue {smallest:.3g})"
    return ""


def check_physics_dt(
    params: QuarterCarParams, physics_dt: float, *, fraction: float = MAX_PHYSICS_DT_FRACTION
) -> float:
    """``physics_dt`` as a float if it resolves the car's fastest mode, else a ``ValueError``.

    The substep must not exceed ``fraction`` times :attr:`QuarterCarParams.fastest_mode_period`
    (default :data:`MAX_PHYSICS_DT_FRACTION`, 1/8): the core finds stick/slip events from the
    relative velocity at a substep's ends and a cubic bound between them, which assumes a
    substep well inside the fastest mode's period.

    Parameters
    ----------
    params : QuarterCarParams
        The car.
    physics_dt : float
        Physics substep, s.
    fraction : float
        Largest ``physics_dt`` as a fraction of the fastest period.
    """
    physics_dt = real("physics_dt", physics_dt, low=0.0, low_open=True, unit="s")
    limit = fraction * params.fastest_mode_period
    if physics_dt > limit:
        raise ValueError(
            f"physics_dt must be <= {limit:.4g} s for this car ({fraction:g} of its fastest "
            f"passive mode's period, {params.fastest_mode_period:.4g} s), got {physics_dt!r}; "
            "pass a smaller physics_dt"
        )
    return physics_dt

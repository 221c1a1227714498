"""Physical parameters of the quarter car, its MR damper and the road, with units and sources.

Every default is the seed paper's value (``shared/seed``, "Simulation model" section) unless a
comment says otherwise. All quantities are SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

__all__ = [
    "GRAVITY",
    "ISO8608_G0",
    "QuarterCarParams",
    "RoadParams",
    "road_roughness",
]

GRAVITY = 9.81  # m/s^2

# ISO 8608 degree of roughness Gd(n0) at n0 = 0.1 cycles/m, geometric mean of each class, m^3.
ISO8608_G0: dict[str, float] = {
    c: g * 1e-6
    for c, g in zip("ABCDEFGH", (16, 64, 256, 1024, 4096, 16384, 65536, 262144), strict=True)
}


def road_roughness(road_class: str) -> float:
    """ISO 8608 ``Gd(n0)`` in m^3 for a class letter ``"A"`` … ``"H"``."""
    key = str(road_class).upper()
    if key not in ISO8608_G0:
        raise ValueError(
            f"road_class must be one of {', '.join(ISO8608_G0)} (ISO 8608), got {road_class!r}"
        )
    return ISO8608_G0[key]


def _check_fields(obj, positive: tuple[str, ...], nonnegative: tuple[str, ...]) -> None:
    for f in fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, str):
            continue
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ValueError(f"{f.name} must be a real number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{f.name} must be finite, got {value!r}")
        if f.name in positive and value <= 0:
            raise ValueError(f"{f.name} must be > 0 ({f.metadata.get('unit', '')}), got {value!r}")
        if f.name in nonnegative and value < 0:
            raise ValueError(f"{f.name} must be >= 0 ({f.metadata.get('unit', '')}), got {value!r}")


def _p(default: float, unit: str, doc: str):
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class QuarterCarParams:
    """The 3-DOF quarter car of an in-wheel-motor EV with an MR damper (seed Fig. 1, eqs. 2-6).

    Parameters
    ----------
    m1 : float
        Unsprung mass (wheel, hub), kg. Seed: 17.
    m2 : float
        Sprung mass (quarter body), kg. Seed: 150.
    m3 : float
        In-wheel motor mass, hung on the wheel by its own suspension, kg. Seed: 28.
    k1 : float
        Tire stiffness, N/m. Seed: 360 000.
    k2 : float
        Suspension spring stiffness, N/m. Seed: 14 740.
    k3 : float
        Motor suspension stiffness, N/m. Seed: 41 000.
    c2 : float
        MR damper inherent (off-state, viscous) damping; also the passive damper, N s/m. Seed: 1190.
    c3 : float
        Motor suspension damping, N s/m. Seed: 600.
    piston_area : float
        MR piston effective area ``Ap``, m^2. Seed: 15 cm^2.
    cylinder_diameter : float
        Cylinder diameter ``D``, m. Seed: 0.1.
    piston_length : float
        Piston length ``L``, m. Seed: 8.4 cm.
    gap : float
        Gap between piston and cylinder ``h``, m. Seed: 2 mm.
    yield_stress : float
        MR fluid shear yield stress at full field ``tau_y``, Pa. Seed: 60 kPa.
    viscosity : float
        MR fluid plastic viscosity ``eta`` (the seed prints it as "h" too), Pa s. Seed: 1.3.
    mr_time_constant : float
        First-order lag of the yield force behind its command, s. 0 (default) is the seed's
        ideal damper; real MR dampers respond in 5-20 ms.
    """

    m1: float = _p(17.0, "kg", "unsprung mass")
    m2: float = _p(150.0, "kg", "sprung mass")
    m3: float = _p(28.0, "kg", "in-wheel motor mass")
    k1: float = _p(360_000.0, "N/m", "tire stiffness")
    k2: float = _p(14_740.0, "N/m", "suspension stiffness")
    k3: float = _p(41_000.0, "N/m", "motor suspension stiffness")
    c2: float = _p(1_190.0, "N s/m", "MR damper inherent damping")
    c3: float = _p(600.0, "N s/m", "motor suspension damping")
    piston_area: float = _p(15e-4, "m^2", "MR piston area Ap")
    cylinder_diameter: float = _p(0.1, "m", "cylinder diameter D")
    piston_length: float = _p(0.084, "m", "piston length L")
    gap: float = _p(2e-3, "m", "piston-cylinder gap h")
    yield_stress: float = _p(60e3, "Pa", "MR yield stress at full field")
    viscosity: float = _p(1.3, "Pa s", "MR fluid viscosity")
    mr_time_constant: float = _p(0.0, "s", "MR force response time constant")

    def __post_init__(self) -> None:
        _check_fields(
            self,
            positive=(
                "m1",
                "m2",
                "m3",
                "k1",
                "piston_area",
                "cylinder_diameter",
                "piston_length",
                "gap",
                "viscosity",
            ),
            nonnegative=("k2", "k3", "c2", "c3", "yield_stress", "mr_time_constant"),
        )

    @property
    def yield_force_factor(self) -> float:
        """``3 L Ap / h + pi L D`` of seed eq. 2, m^2: yield force per unit yield stress."""
        L, Ap, h, D = self.piston_length, self.piston_area, self.gap, self.cylinder_diameter
        return 3.0 * L * Ap / h + math.pi * L * D

    @property
    def max_yield_force(self) -> float:
        """Largest controllable MR force, seed eq. 2 at full yield stress, N (~12.9 kN)."""
        return self.yield_force_factor * self.yield_stress

    @property
    def viscous_damping_from_geometry(self) -> float:
        """Parallel-plate viscous damping ``12 eta L Ap^2 / (pi D h^3)``, N s/m (~1173).

        The seed's ``c2 = 1190`` is this value rounded; ``c2`` stays the default so the
        seed's numbers are reproduced exactly.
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
    """Random road of seed eq. 1: ISO 8608 roughness as filtered white noise.

    ``dz/dt = -2 pi f0 z + 2 pi n0 sqrt(G0 V) w(t)`` where ``w`` has a *one-sided* PSD of 1
    (two-sided 1/2), so that the elevation's one-sided spatial PSD is
    ``Gd(n) = G0 n0^2 / (n^2 + (f0/V)^2)``, i.e. ISO 8608's ``G0 (n/n0)^-2`` above the cut-off.
    The seed drops ``n0`` from the printed equation; with it restored, ``G0`` has the units m^3
    the ISO table gives.

    Parameters
    ----------
    road_class : str
        ISO 8608 class ``"A"`` … ``"H"``. Seed: ``"C"``.
    speed : float
        Vehicle speed V, m/s. Seed: 20.
    cutoff_frequency : float
        Lower cut-off ``f0``, Hz. Seed: 0.1.
    n0 : float
        Reference spatial frequency, cycles/m. ISO 8608: 0.1.
    """

    road_class: str = "C"
    speed: float = _p(20.0, "m/s", "vehicle speed")
    cutoff_frequency: float = _p(0.1, "Hz", "lower cut-off f0")
    n0: float = _p(0.1, "cycles/m", "reference spatial frequency")

    def __post_init__(self) -> None:
        road_roughness(self.road_class)
        _check_fields(self, positive=("speed", "cutoff_frequency", "n0"), nonnegative=())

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

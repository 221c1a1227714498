import math
import pickle

import numpy as np
import pytest
import scipy.linalg
from conftest import first_order, mck

from mr_suspension_env import QuarterCarParams, RoadParams
from mr_suspension_env.params import (
    MAX_PHYSICS_DT_FRACTION,
    MAX_YIELD_FORCE_LIMIT,
    check_physics_dt,
    road_roughness,
)


def test_defaults_are_the_seed_values(seed_values):
    p = QuarterCarParams()
    for name, value in seed_values.items():
        assert getattr(p, name) == value
    assert p.piston_area == pytest.approx(15e-4)
    assert p.yield_stress == 60e3


def test_yield_force_by_hand():
    # paper eq. 2: (3 L Ap / h + pi L D) tau = (3*0.084*15e-4/2e-3 + pi*0.084*0.1) * 60e3
    by_hand = (0.189 + math.pi * 0.0084) * 60e3
    assert QuarterCarParams().max_yield_force == pytest.approx(by_hand, rel=1e-12)
    assert 12.9e3 < by_hand < 12.95e3


def test_viscous_damping_from_geometry_near_c2():
    # 12 eta L Ap^2 / (pi D h^3) = 12*1.3*0.084*2.25e-6 / (pi*0.1*8e-9)
    by_hand = 12 * 1.3 * 0.084 * 2.25e-6 / (math.pi * 0.1 * 8e-9)
    p = QuarterCarParams()
    assert p.viscous_damping_from_geometry == pytest.approx(by_hand, rel=1e-12)
    assert abs(by_hand - p.c2) / p.c2 < 0.02


@pytest.mark.parametrize(
    "field, value",
    [
        ("m1", 0.0),
        ("m2", -1.0),
        ("k1", 0.0),
        ("k2", -5.0),
        ("c2", -1.0),
        ("c3", float("nan")),
        ("gap", 0.0),
        ("yield_stress", -1.0),
        ("m3", float("inf")),
        ("mr_time_constant", -0.01),
    ],
)
def test_invalid_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        QuarterCarParams(**{field: value})


def test_frozen():
    p = QuarterCarParams()
    with pytest.raises(AttributeError):
        p.m1 = 3.0


def test_road_classes_and_errors():
    assert road_roughness("c") == 256e-6
    assert road_roughness("H") == 262144e-6
    with pytest.raises(ValueError, match="road_class"):
        RoadParams(road_class="Z")
    with pytest.raises(ValueError, match="speed"):
        RoadParams(speed=0.0)


def test_road_variance_by_hand():
    # one-sided temporal PSD n0^2 G0 V / (f^2 + f0^2) integrates to pi n0^2 G0 V / (2 f0)
    r = RoadParams()
    assert r.stationary_variance == pytest.approx(math.pi * 0.01 * 256e-6 * 20 / (2 * 0.1))


# -- types: numpy scalars are numbers, other things are not -----------------------------------


@pytest.mark.parametrize(
    "value", [np.float16(150.0), np.float32(150.0), np.float64(150.0), np.int16(150), 150]
)
def test_numpy_scalars_of_any_width_are_numbers(value):
    p = QuarterCarParams(m2=value)
    assert type(p.m2) is float and p.m2 == 150.0
    assert QuarterCarParams(m2=value) == QuarterCarParams()


def test_float32_values_keep_their_float32_value():
    p = RoadParams(speed=np.float32(20.1))
    assert p.speed == float(np.float32(20.1)) and type(p.speed) is float


@pytest.mark.parametrize("value", ["150", None, True, np.bool_(True), 150 + 0j, np.array([150.0])])
def test_non_numbers_are_type_errors_naming_the_field(value):
    with pytest.raises(TypeError, match=r"m2 must be a real number .*kg"):
        QuarterCarParams(m2=value)


@pytest.mark.parametrize("value", ["20", None, False, np.array([20.0])])
def test_road_speed_must_be_a_number(value):
    with pytest.raises(TypeError, match="speed"):
        RoadParams(speed=value)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(speed=2e3), "speed"),
        (dict(cutoff_frequency=0.0), "cutoff_frequency"),
        (dict(n0=-0.1), "n0"),
        (dict(road_class=3), "road_class must be a str"),
    ],
)
def test_road_ranges(kwargs, match):
    with pytest.raises((TypeError, ValueError), match=match):
        RoadParams(**kwargs)


def test_road_class_is_case_insensitive_and_accepts_numpy_strings():
    assert RoadParams(road_class=np.str_("d")).G0 == road_roughness("D") == 1024e-6


# -- cars without a stationary state ------------------------------------------------------------


@pytest.mark.parametrize("field", ["k2", "k3"])
def test_zero_suspension_or_motor_spring_is_refused(field):
    # no static equilibrium for the body (motor): a zero eigenvalue, no stationary state
    with pytest.raises(ValueError, match=rf"{field} must be > 0"):
        QuarterCarParams(**{field: 0.0})


def test_undamped_car_is_refused_as_not_stable():
    with pytest.raises(ValueError, match="not asymptotically stable"):
        QuarterCarParams(c2=0.0, c3=0.0)


def test_one_damper_suffices():
    # either damper alone damps every mode (each mode moves the wheel against the other mass)
    for kwargs in (dict(c2=0.0), dict(c3=0.0)):
        p = QuarterCarParams(**kwargs)
        assert (p.passive_eigenvalues.real < 0).all()


def test_time_scales_too_far_apart_are_refused_with_the_reason():
    # a 1 g body on a 1e10 N/m spring: the Lyapunov solve cannot resolve it in float64
    with pytest.raises(ValueError, match="stationary covariance"):
        QuarterCarParams(k2=1e10, m2=1e-3)


@pytest.mark.parametrize("value", [1e300, 1e10])
def test_yield_stress_beyond_range_is_refused(value):
    with pytest.raises(ValueError, match="yield_stress"):
        QuarterCarParams(yield_stress=value)


def test_max_yield_force_is_capped():
    # 1e9 Pa is within yield_stress's range but gives 2.15e8 N with the paper's geometry
    assert QuarterCarParams(yield_stress=7e5).max_yield_force < MAX_YIELD_FORCE_LIMIT
    with pytest.raises(ValueError, match=r"max_yield_force .* exceeds 1e\+07 N"):
        QuarterCarParams(yield_stress=1e9)


def test_passive_state_matrix_is_the_textbook_companion_form(seed_values):
    p = QuarterCarParams()
    A = first_order(*mck(**seed_values))
    np.testing.assert_allclose(p.passive_state_matrix, A, rtol=1e-15, atol=0)
    # a copy: the cached analysis cannot be edited from outside
    p.passive_state_matrix[0, 0] = 1.0
    np.testing.assert_allclose(p.passive_state_matrix, A, rtol=1e-15, atol=0)


def test_fastest_mode_period_is_the_wheel_hop(seed_values):
    lam = np.linalg.eigvals(first_order(*mck(**seed_values)))
    period = QuarterCarParams().fastest_mode_period
    assert period == pytest.approx(2 * np.pi / np.abs(lam).max(), rel=1e-12)
    assert 1 / 30 < period < 1 / 20  # wheel hop between 20 and 30 Hz


def test_pickle_keeps_the_analysis():
    p = QuarterCarParams(k1=2e5)
    q = pickle.loads(pickle.dumps(p))
    assert q == p and q.fastest_mode_period == p.fastest_mode_period


# -- physics substep ------------------------------------------------------------------------------


def _relative_velocity_per_newton(p: QuarterCarParams, dt: float) -> float:
    """d(x2' - x1')/dF at the end of a substep of constant MR force F, from rest: the gain of
    the implicit damper update, derived here from the companion form (ZOH integral)."""
    A = p.passive_state_matrix
    b = np.array([1 / p.m1, -1 / p.m2, 0, 0, 0, 0])  # F pushes the wheel up, the body down
    M = np.zeros((7, 7))
    M[:6, :6], M[:6, 6] = A, b
    x = scipy.linalg.expm(M * dt)[:6, 6]
    return x[1] - x[0]


def test_physics_dt_limit_keeps_the_damper_gain_negative():
    # The stiff car of the fuzz campaign: at 1 ms the implicit damper injected energy.
    stiff = QuarterCarParams(k1=1e8, m1=5.0)
    period = stiff.fastest_mode_period
    with pytest.raises(ValueError, match=r"physics_dt must be <= 0.0001756 s"):
        check_physics_dt(stiff, 1e-3)
    assert check_physics_dt(stiff, 1e-4) == 1e-4
    ratios = np.linspace(0.01, 1.0, 100)
    gains = np.array([_relative_velocity_per_newton(stiff, r * period) for r in ratios])
    assert (gains[ratios <= MAX_PHYSICS_DT_FRACTION] < 0).all()
    # the gain does turn positive below one period: the limit is not vacuous
    assert (gains > 0).any()
    assert ratios[np.argmax(gains > 0)] > 4 * MAX_PHYSICS_DT_FRACTION * 0.9


def test_default_car_allows_the_default_substeps():
    p = QuarterCarParams()
    limit = MAX_PHYSICS_DT_FRACTION * p.fastest_mode_period
    assert 0.005 < limit < 0.006
    assert check_physics_dt(p, np.float32(0.001)) == float(np.float32(0.001))
    assert check_physics_dt(p, 0.005) == 0.005
    with pytest.raises(ValueError, match="physics_dt"):
        check_physics_dt(p, 0.006)
    with pytest.raises(TypeError, match="physics_dt"):
        check_physics_dt(p, "0.001")

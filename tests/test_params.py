import math

import pytest

from mr_suspension_env import QuarterCarParams, RoadParams
from mr_suspension_env.params import road_roughness


def test_defaults_are_the_seed_values(seed_values):
    p = QuarterCarParams()
    for name, value in seed_values.items():
        assert getattr(p, name) == value
    assert p.piston_area == pytest.approx(15e-4)
    assert p.yield_stress == 60e3


def test_yield_force_by_hand():
    # seed eq. 2: (3 L Ap / h + pi L D) tau = (3*0.084*15e-4/2e-3 + pi*0.084*0.1) * 60e3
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

"""The four-corner car's controllers against the quarter car's laws they transplant, and the
full car's benchmark command."""

from __future__ import annotations

import numpy as np
import pytest

from agents.controllers.baselines import Skyhook
from agents.controllers.full_car import (
    ModalSkyhook,
    Passive,
    PerCorner,
    PerCornerADD,
    PerCornerGroundhook,
    PerCornerSHADD,
    PerCornerSkyhook,
    corner_observations,
)
from mr_suspension_env.full_car import FullCarParams
from mr_suspension_env.full_car.env import OBS, MRFullCarEnv
from mr_suspension_env.metrics import AXIS_FACTORS, we_response


def _observations(n=200, seed=0, high=3000.0):
    env = MRFullCarEnv(episode_seconds=n * 0.005)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        obs, *_ = env.step(rng.uniform(0, high, 4).astype(np.float32))
        rows.append(obs)
    return np.array(rows, dtype=np.float64)


def test_per_corner_sky_hook_is_the_quarter_car_law_at_each_corner():
    """Each corner's command equals MRQuarterCar-v0's Skyhook on that corner's observation."""
    obs = _observations()
    p = FullCarParams()
    got, _ = PerCornerSkyhook(params=p).predict(obs)
    q = corner_observations(obs, p)
    quarter = Skyhook()
    for c in range(4):
        want, _ = quarter.predict(q[:, c])
        np.testing.assert_array_equal(got[:, c], want[:, 0])
    assert np.count_nonzero(got) > 100  # the law is on much of the time


def test_corner_kinematics_of_the_observation():
    """The body velocity above each wheel is z' - x theta' + y phi' (params' conventions):
    checked against the wheel's velocity plus the suspension's relative velocity."""
    obs = _observations(50)
    p = FullCarParams()
    v = PerCornerSkyhook(params=p).corner_velocity(obs)
    wheel = obs[:, OBS.wheel_vel_FL : OBS.wheel_vel_FL + 4]
    rel = obs[:, OBS.susp_vel_FL : OBS.susp_vel_FL + 4]
    np.testing.assert_allclose(v, wheel + rel, rtol=1e-5, atol=1e-6)


def test_modal_sky_hook_on_pure_heave_equals_per_corner_sky_hook():
    """For a body moving in pure heave (no pitch or roll rate) the modal law's corner forces
    are the per-corner sky-hook's (c_h = 4 C distributed evenly)."""
    p = FullCarParams.symmetric()
    obs = _observations(100)
    obs[:, OBS.pitch_vel] = 0.0
    obs[:, OBS.roll_vel] = 0.0
    a, _ = ModalSkyhook(params=p).predict(obs)
    b, _ = PerCornerSkyhook(params=p).predict(obs)
    np.testing.assert_allclose(a, b, rtol=1e-5)


def test_modal_sky_hook_realises_the_demanded_wrench_when_every_corner_can():
    """Where all four desired forces have the dampers' signs, the corners' forces on the body
    sum to the demanded heave force, pitch and roll moments."""
    p = FullCarParams()
    ctrl = ModalSkyhook(params=p)
    obs = _observations(300, high=0.0)  # the passive car: no damper sticks
    fy, _ = ctrl.predict(obs)
    v = obs[:, OBS.susp_vel_FL : OBS.susp_vel_FL + 4]
    # every damper slipping (a stuck one gives its holding force instead) and on, below its cap
    all_on = (fy > 0).all(axis=1) & (fy < ctrl._cap).all(axis=1) & (v != 0).all(axis=1)
    assert all_on.sum() > 5
    force_on_wheel = fy[all_on] * np.sign(v[all_on])
    E = np.array([[1.0, -x, y] for x, y in p.corner_positions])
    wrench = -(force_on_wheel @ E)
    want = -obs[all_on][:, [OBS.heave_vel, OBS.pitch_vel, OBS.roll_vel]] * [
        ctrl.c_heave,
        ctrl.c_pitch,
        ctrl.c_roll,
    ]
    np.testing.assert_allclose(wrench, want, rtol=1e-4, atol=1e-3)


@pytest.mark.parametrize(
    "ctrl", [Passive(), PerCornerGroundhook(), PerCornerADD(), PerCornerSHADD(), ModalSkyhook()]
)
def test_commands_are_within_the_dampers_range_in_both_shapes(ctrl):
    obs = _observations(40)
    batch, _ = ctrl.predict(obs)
    one, _ = ctrl.predict(obs[3])
    assert batch.shape == (40, 4) and one.shape == (4,) and batch.dtype == np.float32
    np.testing.assert_array_equal(one, batch[3])
    assert batch.min() >= 0 and np.all(batch <= np.array(FullCarParams().max_yield_force))
    with pytest.raises(ValueError, match="shape"):
        ctrl.predict(obs[:, :9])


def test_a_quarter_car_policy_at_each_corner():
    """PerCorner feeds each corner's quarter-car observation to the policy and returns its
    four commands in corner order."""

    class Echo:  # commands the corner's body velocity (scaled): shows which corner it saw
        def predict(self, obs, deterministic=True):
            return (1000.0 * np.abs(obs[:, :1])).astype(np.float32), None

    obs = _observations(20)
    got, _ = PerCorner(Echo()).predict(obs)
    want = 1000.0 * np.abs(PerCornerSkyhook().corner_velocity(obs))
    np.testing.assert_allclose(got, want, rtol=1e-5)


def test_we_weighting_matches_iso_2631_table_values():
    """ISO 2631-1:1997 Table 3, column We (x 1000): 2 Hz 512, 4 Hz 253, 8 Hz 125, 16 Hz 62.5;
    and the seated comfort axis factors of rotations, 0.63 (roll) and 0.40 (pitch) m/rad."""
    f = np.array([2.0, 4.0, 8.0, 16.0])
    np.testing.assert_allclose(np.abs(we_response(f)), [0.512, 0.253, 0.125, 0.0625], rtol=0.01)
    assert AXIS_FACTORS == {"heave": 1.0, "roll": 0.63, "pitch": 0.40}


def test_full_car_benchmark_command(tmp_path, capsys):
    from agents.cli.main import main

    assert (
        main(["evaluate", "--env", "MRFullCar-v0", "--n-roads", "2", "--out", str(tmp_path)]) == 0
    )
    table = (tmp_path / "full_car_table.md").read_text()
    for row in ("passive", "sky-hook (per corner)", "modal sky-hook", "generalist"):
        assert row in table
    assert "ISO 2631" in capsys.readouterr().out

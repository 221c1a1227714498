"""Frames of the four-corner car (:mod:`mr_suspension_env.full_car.rendering`): shape, that
heave, pitch and roll move the body as the sign conventions say, and the env's render."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mr_suspension_env
from mr_suspension_env.full_car import FullCarParams
from mr_suspension_env.full_car.env import MRFullCarEnv
from mr_suspension_env.full_car.model import NQ, Q
from mr_suspension_env.full_car.rendering import FullCarRenderer, track_window
from mr_suspension_env.rendering import BODY_COLOUR, VERTICAL_EXAGGERATION

P = FullCarParams()
TRACKS = 0.005 * np.sin(np.arange(200)[:, None] * np.array([[0.1, 0.13]]))


@pytest.fixture(scope="module")
def renderer():
    return FullCarRenderer(P)


def frame(r, heave=0.0, pitch=0.0, roll=0.0, road=None, travelled=3.0):
    x = np.zeros(2 * NQ)
    x[NQ + Q.heave], x[NQ + Q.pitch], x[NQ + Q.roll] = heave, pitch, roll
    road = np.zeros(4) if road is None else road
    return r.draw(x, TRACKS, 0.02, travelled, road, np.zeros(4), 1.0, 20.0)


def body_top(f, col):
    """Top row of the body colour in pixel column ``col``."""
    rows = np.flatnonzero(np.all(f[:, col] == np.asarray(BODY_COLOUR, np.uint8), axis=-1))
    return rows.min()


def test_frame_is_an_rgb_image_with_both_views(renderer):
    f = frame(renderer)
    assert f.shape == (480, 960, 3) and f.dtype == np.uint8 and f.flags.writeable
    assert len(np.unique(f.reshape(-1, 3), axis=0)) > 10
    body = np.all(f == np.asarray(BODY_COLOUR, np.uint8), axis=-1)
    assert body[:, :480].sum() > 5000 and body[:, 480:].sum() > 5000  # a bar in each view
    assert FullCarRenderer(P, width=640, height=300).draw(
        np.zeros(22), TRACKS, 0.02, 0.0, np.zeros(4), np.zeros(4), 0.0, 20.0
    ).shape == (300, 640, 3)
    with pytest.raises(ValueError, match="width"):
        FullCarRenderer(P, width=100)


def test_heave_pitch_and_roll_move_the_body_as_the_conventions_say(renderer):
    # side view: 480 px over the wheelbase plus 1.2 m each side; vertical 10x that
    v = VERTICAL_EXAGGERATION * 480.0 / (P.wheelbase + 2.4)
    mid = int(round(240.0))
    rear_col, front_col = 90, 390  # near the body bar's rear and front ends (72, 407 px)
    f0 = frame(renderer)
    assert body_top(f0, mid) - body_top(frame(renderer, heave=0.01), mid) == pytest.approx(
        v * 0.01, abs=1.5
    )
    # pitch, positive nose down: the body above a point X m ahead of the centre of gravity
    # drops X theta (front down, rear up); the centre of gravity sits 1.2 m + b from the
    # side view's left edge
    x_cg = (1.2 + P.b) * 480.0 / (P.wheelbase + 2.4)
    theta = 0.005
    fp = frame(renderer, pitch=theta)
    for col in (rear_col, front_col):
        ahead = (col - x_cg) * (P.wheelbase + 2.4) / 480.0
        drop = body_top(fp, col) - body_top(f0, col)
        assert drop == pytest.approx(v * ahead * theta, abs=1.5)
    assert abs(v * ahead * theta) > 5
    # roll, positive left side up: in the rear view (the car's left on the frame's left,
    # 480 px over the wider track + 2 x 0.45 m + 0.6 m, centred at 720 px) the body above a
    # point y m to the left rises y phi; the side view (the left side) rises as a whole
    phi = 0.006
    fr = frame(renderer, roll=phi)
    rear_px = 480.0 / (max(P.track_front, P.track_rear) + 1.5)
    for col in (480 + 80, 960 - 80):
        y = (720 - col) / rear_px
        rise = body_top(f0, col) - body_top(fr, col)
        assert rise == pytest.approx(v * y * phi, abs=1.5)
    assert abs(v * y * phi) > 5
    rise = body_top(f0, mid) - body_top(fr, mid)
    assert rise == pytest.approx(v * phi * (P.track_front + P.track_rear) / 4, abs=1.5)


def test_the_road_scrolls_and_odd_inputs_do_not_crash(renderer):
    assert not np.array_equal(frame(renderer, travelled=3.0), frame(renderer, travelled=3.2))
    x = np.full(22, np.nan)
    x[NQ] = 1e9
    f = renderer.draw(x, TRACKS[:1], 0.0, 0.0, [np.inf, 0, 0, 0], [np.inf] * 4, 0.0, 20.0)
    assert f.shape == (480, 960, 3)


def test_env_frames_change_as_the_car_moves():
    env = MRFullCarEnv(render_mode="rgb_array", episode_seconds=0.5)
    assert env.metadata["render_fps"] == pytest.approx(1.0 / env.config.control_dt)
    env.reset(seed=2)
    a = env.render()
    for _ in range(10):
        env.step(np.full(4, 500.0, dtype=np.float32))
    b = env.render()
    env.close()
    assert a.shape == b.shape == (480, 960, 3) and a.dtype == np.uint8
    assert not np.array_equal(a, b)


def test_check_env_with_the_render_check_and_gym_make():
    env = MRFullCarEnv(render_mode="rgb_array", episode_seconds=0.1)
    check_env(env)  # the render check included
    made = gym.make(mr_suspension_env.FULL_CAR_ENV_ID, render_mode="rgb_array")
    made.reset(seed=0)
    assert made.render().shape == (480, 960, 3)
    made.close()
    with pytest.raises(ValueError, match="render_mode"):
        MRFullCarEnv(render_mode="ansi")
    assert MRFullCarEnv().render() is None  # no mode: a warning, no frame


def test_human_mode_opens_and_closes_a_window():
    script = textwrap.dedent(
        """
        import warnings
        import numpy as np
        from mr_suspension_env.full_car.env import MRFullCarEnv
        warnings.simplefilter("ignore")  # Agg cannot show a window; it says so
        env = MRFullCarEnv(render_mode="human", episode_seconds=0.05)
        env.reset(seed=0)
        env.step(np.zeros(4, dtype=np.float32))
        import matplotlib.pyplot as plt
        assert plt.get_fignums()
        assert env.render() is None
        env.close()
        assert not plt.get_fignums()
        """
    )
    env = dict(os.environ, MPLBACKEND="Agg")
    subprocess.run([sys.executable, "-c", script], check=True, env=env, timeout=120)


@pytest.mark.parametrize("preview", [0.0, 1.0])
def test_the_track_window_holds_the_road_under_every_wheel(preview):
    """The drawn tracks, read at the front axle (``ahead`` m into the window) and a wheelbase
    behind it, are the env's road heights under the four wheels (``info["road"]``)."""
    env = MRFullCarEnv(render_mode="rgb_array", episode_seconds=0.5, preview_distance=preview)
    env.reset(seed=4)
    for _ in range(7):
        *_, info = env.step(np.full(4, 200.0, dtype=np.float32))
    tracks, spacing, travelled, ahead = track_window(env.sim, 0)
    assert spacing == pytest.approx(20.0 * env.config.physics_dt)
    assert travelled == pytest.approx(7 * 0.005 * 20.0)
    assert preview <= ahead <= preview + 2 * spacing + 1e-12  # the preview, whole samples
    dist = spacing * np.arange(tracks.shape[0]) - ahead  # m behind the front axle
    for t in range(2):
        assert np.interp(0.0, dist, tracks[:, t]) == pytest.approx(info["road"][t], abs=1e-12)
        rear = np.interp(P.wheelbase, dist, tracks[:, t])
        assert rear == pytest.approx(info["road"][2 + t], abs=1e-9)
    assert np.ptp(tracks) > 1e-4
    env.close()

"""Frames of :class:`mr_suspension_env.rendering.Renderer`: shape, content, and that what is
drawn follows the state and the MR force."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mr_suspension_env.params import QuarterCarParams
from mr_suspension_env.rendering import (
    BODY_COLOUR,
    MR_OFF_COLOUR,
    MR_ON_COLOUR,
    VERTICAL_EXAGGERATION,
    Renderer,
    mr_colour,
)

ROAD = 0.01 * np.sin(np.arange(2001) * 0.05)  # a gentle wave, 1 ms samples


@pytest.fixture(scope="module")
def renderer():
    return Renderer(QuarterCarParams())


def frame(r, state=None, mr_force=0.0, road=ROAD, road_index=1000, time=1.0):
    state = np.zeros(6) if state is None else np.asarray(state, dtype=float)
    return r.draw(state, road, road_index, 0.001, 20.0, mr_force, time)


def mask(f, colour):
    return np.all(f == np.asarray(colour, dtype=np.uint8), axis=-1)


def test_frame_shape_and_content(renderer):
    f = frame(renderer)
    assert f.shape == (480, 480, 3)
    assert f.dtype == np.uint8
    assert f.flags.writeable
    assert len(np.unique(f.reshape(-1, 3), axis=0)) > 10
    assert mask(f, BODY_COLOUR).sum() > 5000  # the body box is there, in its colour


def test_other_size():
    f = frame(Renderer(QuarterCarParams(), width=640, height=360))
    assert f.shape == (360, 640, 3)


def test_bad_size():
    with pytest.raises(ValueError):
        Renderer(QuarterCarParams(), width=10)


def test_different_states_give_different_frames(renderer):
    a = frame(renderer)
    b = frame(renderer, [0.1, 0.2, 0.0, 0.005, 0.02, -0.01])
    assert not np.array_equal(a, b)


def test_road_scrolls(renderer):
    assert not np.array_equal(frame(renderer, road_index=1000), frame(renderer, road_index=1010))


def test_body_moves_up_with_x2(renderer):
    def body_rows(x2):
        rows = np.flatnonzero(mask(frame(renderer, [0, 0, 0, 0, x2, 0]), BODY_COLOUR).any(axis=1))
        return rows.min(), rows.max()

    top0, bottom0 = body_rows(0.0)
    top1, bottom1 = body_rows(0.01)
    # 1 cm up: VERTICAL_EXAGGERATION * (480 / 6 m) px/m * 0.01 m = 8 px at 10x.
    expected = VERTICAL_EXAGGERATION * 80.0 * 0.01
    assert top0 - top1 == pytest.approx(expected, abs=1.5)
    assert bottom0 - bottom1 == pytest.approx(expected, abs=1.5)


def test_mr_force_shades_the_damper(renderer):
    off = frame(renderer, mr_force=0.0)
    on = frame(renderer, mr_force=-2000.0)  # the sign does not matter, only |F|
    # The cylinder (~26 x 80 px) turns from the off colour to the full colour; the legend's
    # few pixels of each colour are in both frames and cancel.
    assert mask(off, MR_OFF_COLOUR).sum() - mask(on, MR_OFF_COLOUR).sum() > 1000
    assert mask(on, MR_ON_COLOUR).sum() - mask(off, MR_ON_COLOUR).sum() > 1000
    assert mr_colour(1000.0) not in (MR_OFF_COLOUR, MR_ON_COLOUR)
    assert mr_colour(5000.0) == MR_ON_COLOUR


def test_survives_odd_inputs(renderer):
    # Diverging or non-finite states and road edges must not crash the drawing.
    assert frame(renderer, [0, 0, 0, 1e9, -1e9, np.nan], mr_force=np.inf).shape == (480, 480, 3)
    assert frame(renderer, road_index=0).shape == (480, 480, 3)
    assert frame(renderer, road=np.zeros(0), road_index=0).shape == (480, 480, 3)


def test_matplotlib_only_in_human_mode():
    script = textwrap.dedent(
        """
        import sys, warnings
        import numpy as np
        from mr_suspension_env.params import QuarterCarParams
        from mr_suspension_env.rendering import Renderer
        args = (np.zeros(6), np.zeros(11), 5, 0.001, 20.0, 0.0, 0.0)
        assert Renderer(QuarterCarParams()).draw(*args).shape == (480, 480, 3)
        assert "matplotlib" not in sys.modules
        r = Renderer(QuarterCarParams(), human=True)
        warnings.simplefilter("ignore")  # Agg cannot show a window; it says so
        assert r.draw(*args) is None and r.draw(*args) is None
        import matplotlib.pyplot as plt
        assert plt.get_fignums()
        r.close()
        assert not plt.get_fignums()
        """
    )
    env = dict(os.environ, MPLBACKEND="Agg")
    subprocess.run([sys.executable, "-c", script], check=True, env=env, timeout=60)


def test_env_render_rgb_array():
    gym = pytest.importorskip("gymnasium")
    import mr_suspension_env

    env = gym.make(mr_suspension_env.ENV_ID, render_mode="rgb_array")
    try:
        env.reset(seed=0)
        env.step(np.array([1000.0], dtype=np.float32))
        f = env.render()
    finally:
        env.close()
    assert isinstance(f, np.ndarray)
    assert f.shape == (480, 480, 3)
    assert f.dtype == np.uint8
    assert len(np.unique(f.reshape(-1, 3), axis=0)) > 10

"""Frames of the four-corner car for ``MRFullCarEnv.render()``: a side view and a rear view
side by side.

A schematic in the quarter car's style (:mod:`mr_suspension_env.rendering`, whose colours,
springs, MR shading, legend and window it reuses): every element sits at a fixed nominal
height and moves by its displacement times :data:`~mr_suspension_env.rendering.
VERTICAL_EXAGGERATION` (10) times the side view's horizontal scale; the vertical scale is the
same in both views. The camera height is the mean of the four road heights under the wheels
(the road's drift removed; every element shares the offset, so all relative motions are drawn
exactly).

- Left panel, the car's left side (x forward to the right of the frame): the left track's
  road, the front-left and rear-left wheels on their tires ``k1``, each corner's spring
  ``k2`` and MR damper (shaded by its force as the quarter car's), the in-wheel motors hung
  on ``k3`` from a bracket on the wheel, and the body as a rigid bar through the two left
  body corners, so it pitches (nose down when the front corner is lower). The road drawn is
  what the simulator holds: the front tracks' samples from the front axle back a wheelbase
  (exact under both axles) and, with a road preview, the road generated ahead of the front
  axle; beyond (not yet drawn from its random process, or behind the rear axle) it is held
  at its end values. Marks every 0.5 m show the motion.
- Right panel, from behind (the car's left on the frame's left): the rear axle, its road
  points joined by a straight cross-section, both rear corners and the body bar through the
  two rear body corners, so it rolls (left side up for positive roll). Its horizontal scale
  fits the track to the panel (smaller exaggeration of the roll angle than of the pitch).
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from ..rendering import (
    BODY_COLOUR,
    BRACKET_COLOUR,
    GROUND_COLOUR,
    INK,
    MOTOR_COLOUR,
    ROAD_COLOUR,
    SKY_COLOUR,
    VERTICAL_EXAGGERATION,
    WHEEL_COLOUR,
    _box,
    _Canvas,
    _zigzag,
    mr_colour,
)
from . import core
from .model import NQ
from .params import FullCarParams

__all__ = ["FullCarRenderer", "track_window"]

_DESIGN = 480.0  # one panel's layout, in pixels of a 480 x 480 panel (y downwards)
_MARGIN = 1.2  # side view: road shown beyond each axle, m
_ROAD_Y, _WHEEL_Y, _BODY_Y, _MOTOR_Y = 420.0, 350.0, 170.0, 352.0
_WHEEL_HH, _BODY_HH, _MOTOR_HH = 18.0, 26.0, 13.0
_OVERHANG = 0.45  # body bar beyond the axles (side) and the wheels (rear), m
_ARM_RISE = 55.0
INK_ON = (255, 255, 255)  # labels on the body


def track_window(sim, car: int = 0):
    """``(tracks, spacing, travelled, ahead)`` of car ``car`` of a
    :class:`~mr_suspension_env.full_car.simulator.FullCarSimulator`: the left and right
    front-track heights (``(n, 2)``, m) generated so far and still held, sample ``j`` lying
    ``j * spacing - ahead`` m behind the front axle, from ``ahead`` m ahead of it (the road
    generated for a road preview; 0 without one) back past the rear axle (the samples the
    rear wheels read); ``spacing`` m between samples; ``travelled`` the front axle's distance
    since the episode's start, m."""
    k = int(sim.k_index[car])
    n = int(sim.rk[core.ROAD.delay_steps, car])
    first = int(sim.rk[core.ROAD.ahead, car])
    idx = (k + first - np.arange(first + n + 2)) % sim.ring.shape[0]
    spacing = float(sim.road_params[car].speed) * sim.config.physics_dt
    return sim.ring[idx, :, car].copy(), spacing, k * spacing, first * spacing


class FullCarRenderer(_Canvas):
    """Draws frames of one four-corner car; used by ``MRFullCarEnv.render()``.

    Parameters
    ----------
    params : FullCarParams
        The car: its geometry places the wheels (``a``, ``b``, tracks); the elements are
        schematic (labelled, not drawn to their parameters' values).
    human : bool
        If True, :meth:`draw` shows each frame in a matplotlib window (imported only then) and
        returns None; otherwise it returns the frame.
    width, height : int
        Frame size in pixels, at least 128 x 64; each view takes half the width.
    """

    _title = "MRFullCar-v0"

    def __init__(
        self, params: FullCarParams, human: bool = False, width: int = 960, height: int = 480
    ) -> None:
        if int(width) == width and width < 128:
            raise ValueError(f"width must be an integer >= 128 pixels (two views), got {width!r}")
        super().__init__(human, width, height, lambda w, h: min(w / 2, h) / _DESIGN)
        self.params = params
        u = self._u
        half = self.width / 2
        self.px_per_m = half / (params.wheelbase + 2 * _MARGIN)
        self.vertical_px_per_m = VERTICAL_EXAGGERATION * self.px_per_m
        track = max(params.track_front, params.track_rear)
        self.rear_px_per_m = half / (track + 2 * _OVERHANG + 0.6)
        self._y0 = 0.5 * (self.height - _DESIGN * u)
        self._x_rear = _MARGIN * self.px_per_m
        self._x_front = self._x_rear + params.wheelbase * self.px_per_m
        self._centre = half + half / 2
        step = max(2.0, 4.0 * u)
        self._cols = np.arange(0.0, half + step, step)
        self._background = self._make_background()

    def _make_background(self) -> Image.Image:
        img = Image.new("RGB", (self.width, self.height), SKY_COLOUR)
        d = ImageDraw.Draw(img)
        u, half = self._u, self.width / 2
        self._legend(d)
        d.line([(half, 0), (half, self.height)], fill=INK, width=max(1, round(u)))
        self._label(d, half / 2, 48 * u, "left side: RL, FL (front to the right)", INK)
        self._label(d, 1.5 * half, 48 * u, "from behind: RL (left), RR", INK)
        return img

    def render_frame(
        self, state, tracks, spacing, travelled, road, mr_force, time, speed, ahead=0.0
    ):
        """The frame as an RGB ``uint8`` array ``(height, width, 3)``; same arguments as
        :meth:`draw`, never opens a window."""
        p, u = self.params, self._u
        x = np.nan_to_num(np.asarray(state, dtype=np.float64).reshape(2 * NQ))
        tracks = np.nan_to_num(np.asarray(tracks, dtype=np.float64).reshape(-1, 2))
        road = np.nan_to_num(np.asarray(road, dtype=np.float64).reshape(4))
        force = np.nan_to_num(np.asarray(mr_force, dtype=np.float64).reshape(4))
        spacing = max(float(spacing), 1e-12)
        q = x[NQ:]
        corner = np.array([q[0] - cx * q[1] + cy * q[2] for cx, cy in p.corner_positions])
        wheel, motor = q[3:7], q[7:11]
        ref = float(road.mean())
        V, limit = self.vertical_px_per_m, 0.5 * self.height

        def y_px(nominal, h):
            return self._y0 + nominal * u - V * np.clip(np.asarray(h) - ref, -limit / V, limit / V)

        img = self._background.copy()
        d = ImageDraw.Draw(img)
        lw = max(1, round(2 * u))

        # -- side view (left track) -----------------------------------------------------
        px, xf, xr = self.px_per_m, self._x_front, self._x_rear
        dist = spacing * np.arange(tracks.shape[0]) - float(ahead)
        cols = self._cols
        left = np.interp((xf - cols) / px, dist, tracks[:, 0])
        surface = np.column_stack([cols, y_px(_ROAD_Y, left)]).ravel().tolist()
        half = self.width / 2
        d.polygon(surface + [cols[-1], self.height, 0, self.height], fill=GROUND_COLOUR)
        d.line(surface, fill=ROAD_COLOUR, width=max(1, round(3 * u)))
        span = half / px
        marks = np.arange(np.ceil((travelled - span) / 0.5), np.floor((travelled + 1.0) / 0.5) + 1)
        mark_x = xf + (marks * 0.5 - travelled) * px
        keep = (mark_x >= 0) & (mark_x <= half)
        mark_x = mark_x[keep]
        mark_y = y_px(_ROAD_Y, np.interp((xf - mark_x) / px, dist, tracks[:, 0]))
        for mx, my in zip(mark_x.tolist(), mark_y.tolist(), strict=True):
            d.line([(mx, my + 3 * u), (mx - 5 * u, my + 11 * u)], fill=ROAD_COLOUR, width=lw)
        # the body bar through the two left corners (front FL, rear RL)
        hf, hr = corner[0], corner[2]
        ext = _OVERHANG * px
        slope = (hf - hr) / (xf - xr)
        bx = np.array([xr - ext, xf + ext])
        bottom = y_px(_BODY_Y + _BODY_HH, hr + slope * (bx - xr))
        for i, xc in ((0, xf), (2, xr)):
            self._corner(
                d,
                xc,
                float(y_px(_ROAD_Y, road[i])),
                float(y_px(_WHEEL_Y, wheel[i])),
                float(y_px(_BODY_Y + _BODY_HH, corner[i])),
                float(y_px(_MOTOR_Y, motor[i])),
                force[i],
                motor_dx=62.0,
                wheel_hw=36.0,
                motor_hw=16.0,
                lw=lw,
            )
        self._bar(d, bx, bottom)
        self._label(d, 0.5 * (xr + xf), float(bottom.mean()) - _BODY_HH * u, "body", INK_ON)

        # -- rear view ------------------------------------------------------------------
        pr, c = self.rear_px_per_m, self._centre
        tr = p.track_rear
        xl, xrr = c - tr / 2 * pr, c + tr / 2 * pr  # RL on the left, RR on the right
        yl, yr = (float(y_px(_ROAD_Y, road[i])) for i in (2, 3))
        k = (yr - yl) / (xrr - xl)
        ends = (half, yl + k * (half - xl)), (self.width, yl + k * (self.width - xl))
        d.polygon(
            [ends[0], ends[1], (self.width, self.height), (half, self.height)], fill=GROUND_COLOUR
        )
        d.line(list(ends), fill=ROAD_COLOUR, width=max(1, round(3 * u)))
        for i, xc, side in ((2, xl, 1.0), (3, xrr, -1.0)):  # motors inboard
            self._corner(
                d,
                xc,
                yl if i == 2 else yr,
                float(y_px(_WHEEL_Y, wheel[i])),
                float(y_px(_BODY_Y + _BODY_HH, corner[i])),
                float(y_px(_MOTOR_Y, motor[i])),
                force[i],
                motor_dx=side * 44.0,
                wheel_hw=16.0,
                motor_hw=14.0,
                lw=lw,
            )
        ext = _OVERHANG * pr
        slope = (corner[3] - corner[2]) / (xrr - xl)
        bx = np.array([xl - ext, xrr + ext])
        bottom = y_px(_BODY_Y + _BODY_HH, corner[2] + slope * (bx - xl))
        self._bar(d, bx, bottom)
        self._label(d, c, float(bottom.mean()) - _BODY_HH * u, "body", INK_ON)

        # -- read-out -------------------------------------------------------------------
        d.text((8 * u, 6 * u), f"t = {float(time):7.3f} s", font=self._font, fill=INK)
        d.text((8 * u, 22 * u), f"v = {float(speed):.1f} m/s", font=self._small, fill=INK)
        forces = "  ".join(
            f"{n} {round(f) + 0:+5d}" for n, f in zip(("FL", "FR", "RL", "RR"), force, strict=True)
        )
        d.text((half + 8 * u, 6 * u), f"F_MR (N)  {forces}", font=self._small, fill=INK)
        return np.asarray(img).copy()

    def _bar(self, d, bx, bottom) -> None:
        """The rigid body: a bar of constant thickness whose underside runs through the two
        body corners (``bottom`` at the bar's ends ``bx``)."""
        t = 2 * _BODY_HH * self._u
        (x0, x1), (y0, y1) = bx.tolist(), bottom.tolist()
        d.polygon([(x0, y0), (x1, y1), (x1, y1 - t), (x0, y0 - t)], fill=BODY_COLOUR, outline=INK)

    def _corner(
        self, d, x, y_road, y_wheel, y_body, y_motor, force, motor_dx, wheel_hw, motor_hw, lw
    ) -> None:
        """One corner at column ``x``: tire ``k1`` from the road to the wheel, spring ``k2``
        and the MR damper from the wheel to the body's underside (``y_body``), the motor
        hung on ``k3`` from a bracket on the wheel, ``motor_dx`` design px to the side."""
        u = self._u
        wb, wt = y_wheel + _WHEEL_HH * u, y_wheel - _WHEEL_HH * u
        d.line(_zigzag(x, wb, y_road, 8 * u, 4), fill=INK, width=lw)
        r = 3 * u
        d.ellipse([x - r, y_road - r, x + r, y_road + r], fill=INK)
        d.line(_zigzag(x - 12 * u, y_body, wt, 9 * u, 6), fill=INK, width=lw)
        xd, cyl_top = x + 12 * u, wt - 60 * u
        piston = float(np.clip(y_body + 76 * u, cyl_top + 3 * u, wt - 3 * u))
        d.rectangle(
            [xd - 7 * u, cyl_top, xd + 7 * u, wt], fill=mr_colour(force), outline=INK, width=lw
        )
        d.rectangle(_box(xd - 2 * u, y_body, xd + 2 * u, piston), fill=BRACKET_COLOUR)
        d.rectangle([xd - 5 * u, piston - 2 * u, xd + 5 * u, piston + 2 * u], fill=INK)
        # motor: bracket post on the wheel's edge towards the motor, arm, k3, motor box
        side = 1.0 if motor_dx >= 0 else -1.0
        post, xm = x + side * (wheel_hw + 2) * u, x + motor_dx * u
        arm = y_wheel - _ARM_RISE * u
        d.line(
            [(post, wt), (post, arm), (xm + side * 6 * u, arm)],
            fill=BRACKET_COLOUR,
            width=max(1, round(3 * u)),
        )
        mt = y_motor - _MOTOR_HH * u
        d.line(_zigzag(xm, arm, mt, 6 * u, 3), fill=INK, width=lw)
        d.rectangle(
            [xm - motor_hw * u, mt, xm + motor_hw * u, y_motor + _MOTOR_HH * u], fill=MOTOR_COLOUR
        )
        d.rectangle([x - wheel_hw * u, wt, x + wheel_hw * u, wb], fill=WHEEL_COLOUR)

    def draw(self, state, tracks, spacing, travelled, road, mr_force, time, speed, ahead=0.0):
        """Draw one frame of the car.

        Parameters
        ----------
        state : array_like, shape (22,)
            ``x = [q', q]`` (:data:`mr_suspension_env.full_car.model.STATE`): velocities and
            heights from static equilibrium (m, rad; heave, pitch nose down, roll left up).
        tracks : array_like, shape (n, 2)
            Left and right track heights, m, sample ``j`` lying ``j * spacing - ahead`` m
            behind the front axle (:func:`track_window`); held at their ends beyond them.
        spacing, travelled : float
            Metres between track samples; the front axle's distance since the start.
        road : array_like, shape (4,)
            Road height under each wheel (FL, FR, RL, RR), m.
        mr_force : array_like, shape (4,)
            Each corner's MR force on its wheel, N: shades its damper.
        time, speed : float
            Episode time (s) and speed (m/s), printed.
        ahead : float
            How far ahead of the front axle the first track sample lies, m (default 0).

        Returns
        -------
        numpy.ndarray or None
            RGB ``uint8`` ``(height, width, 3)``; None when ``human``.
        """
        frame = self.render_frame(
            state, tracks, spacing, travelled, road, mr_force, time, speed, ahead
        )
        if not self.human:
            return frame
        self._show(frame)
        return None

"""Side-view drawing of the MR quarter car for ``MRQuarterCarEnv.render()``.

The frame is a schematic, not a scale drawing: the masses sit at fixed nominal heights and
move about them by their displacements ``x1, x2, x3`` times a vertical scale of
:data:`VERTICAL_EXAGGERATION` (10) times the horizontal scale, because the real motions (mm to
a few cm) would be invisible next to a 6 m road window. The road profile is drawn with the
same vertical scale, so what the eye reads as tire, suspension and motor deflection is the
true deflection times 10.

The vertical reference (the "camera height") is the mean road elevation over the visible
window. An ISO 8608 road drifts by tens of centimetres over an episode at long wavelengths,
which at 10x would carry the whole car out of the frame; the window mean removes that drift
while every element (road and the three masses) shares the same offset, so all the relative
motions are drawn exactly.

Elements: the road (scrolling to the left as the car drives to the right, with marks every
0.5 m so that the motion shows on a smooth road), the tire as the spring ``k1`` from the road
to the wheel box ``m1``, the body box ``m2`` on the spring ``k2`` in parallel with the MR
damper, whose cylinder is shaded from grey (no force) to orange at ``|F| >=``
:data:`FULL_COLOUR_FORCE`, and the motor box ``m3`` hung from a bracket on the wheel by
``k3`` and ``c3``. Pillow draws a frame in about a millisecond; matplotlib is only imported
for ``human=True``.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .params import QuarterCarParams

__all__ = [
    "BODY_COLOUR",
    "FULL_COLOUR_FORCE",
    "MOTOR_COLOUR",
    "MR_OFF_COLOUR",
    "MR_ON_COLOUR",
    "VERTICAL_EXAGGERATION",
    "WHEEL_COLOUR",
    "Renderer",
    "mr_colour",
]

VERTICAL_EXAGGERATION = 10.0
"""Vertical displacements are drawn this many times larger than horizontal distances."""
FULL_COLOUR_FORCE = 2000.0
"""``|mr_force|`` (N) at which the MR cylinder reaches :data:`MR_ON_COLOUR`."""
HALF_WINDOW = 3.0
"""Road shown ahead of and behind the tire in a square frame, m."""

SKY_COLOUR = (236, 242, 250)
GROUND_COLOUR = (168, 140, 108)
ROAD_COLOUR = (70, 58, 46)
INK = (35, 35, 40)
BODY_COLOUR = (66, 110, 190)
WHEEL_COLOUR = (58, 58, 64)
MOTOR_COLOUR = (52, 150, 92)
BRACKET_COLOUR = (110, 110, 118)
DASHPOT_COLOUR = (175, 175, 182)
MR_OFF_COLOUR = (205, 205, 215)
MR_ON_COLOUR = (240, 80, 16)

_DESIGN = 480.0  # the layout below is in pixels of a 480 x 480 frame, scaled to the real size
# Nominal (zero-displacement) layout, design pixels, y downwards. ``x`` is relative to the
# tire's column; the motor sits to the right of the wheel so the three springs do not overlap.
_ROAD_Y = 420.0
_WHEEL_Y, _WHEEL_HW, _WHEEL_HH = 320.0, 60.0, 22.0
_BODY_Y, _BODY_HW, _BODY_HH = 120.0, 120.0, 35.0
_MOTOR_X, _MOTOR_Y, _MOTOR_HW, _MOTOR_HH = 170.0, 330.0, 40.0, 22.0
_ARM_RISE = 80.0  # motor bracket: height of its arm above the wheel centre
_POST_X = 54.0  # bracket post, on the wheel's right edge
_K2_X, _DAMPER_X = -45.0, 20.0
_CYL_HW, _CYL_LEN, _ROD_LEN = 13.0, 80.0, 103.0  # MR cylinder on the wheel, rod on the body
_K3_X, _C3_X = -18.0, 18.0  # relative to the motor's column
_TIRE_X_FRACTION = 0.5  # tire column: frame centre minus 40 design px (room for the motor)


def mr_colour(mr_force: float) -> tuple[int, int, int]:
    """Fill of the MR cylinder: :data:`MR_OFF_COLOUR` blended towards :data:`MR_ON_COLOUR`
    by ``|mr_force| / FULL_COLOUR_FORCE`` (clipped to 1).

    Parameters
    ----------
    mr_force : float
        MR controllable force, N (sign ignored; non-finite counts as full force).

    Returns
    -------
    tuple of int
        RGB colour.
    """
    a = abs(float(mr_force)) / FULL_COLOUR_FORCE
    a = 1.0 if not np.isfinite(a) else min(a, 1.0)
    pairs = zip(MR_OFF_COLOUR, MR_ON_COLOUR, strict=True)
    return tuple(round((1.0 - a) * lo + a * hi) for lo, hi in pairs)


def _load_font(size: float):
    # Pillow >= 10.1 scales its bundled default font; older ones only have the bitmap font.
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # pragma: no cover - Pillow < 10.1
        return ImageFont.load_default()


def _box(x0: float, y0: float, x1: float, y1: float) -> list:
    """Rectangle corners in the order Pillow requires; a rod or dashpot of a (wildly) over-
    compressed element would otherwise come out upside down and make Pillow raise."""
    return [min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)]


def _zigzag(x: float, y_top: float, y_bottom: float, half_width: float, coils: int) -> list:
    """Flat point list ``[x0, y0, x1, y1, ...]`` of a spring between two heights: straight
    end leads and ``coils`` zigzags that stretch and squeeze with the distance, so the drawn
    length follows the deflection."""
    span = y_bottom - y_top
    lead = 0.12 * span
    n = 2 * coils
    ys = y_top + lead + (span - 2.0 * lead) * (np.arange(n) + 0.5) / n
    xs = x + half_width * np.where(np.arange(n) % 2 == 0, -1.0, 1.0)
    pts = np.empty((n + 4, 2))
    pts[0] = (x, y_top)
    pts[1] = (x, y_top + lead)
    pts[2:-2, 0], pts[2:-2, 1] = xs, ys
    pts[-2] = (x, y_bottom - lead)
    pts[-1] = (x, y_bottom)
    return pts.ravel().tolist()


class _Canvas:
    """What every renderer of the package shares: the frame size, the fonts, centred labels,
    the MR force's colour legend and the matplotlib window of ``human`` mode. ``u`` is the
    layout's pixels per design pixel."""

    _title = "MRQuarterCar-v0"

    def __init__(self, human: bool, width: int, height: int, u_of_size) -> None:
        for name, v in (("width", width), ("height", height)):
            if int(v) != v or v < 64:
                raise ValueError(f"{name} must be an integer >= 64 pixels, got {v!r}")
        self.human = bool(human)
        self.width, self.height = int(width), int(height)
        u = u_of_size(self.width, self.height)
        self._u = u
        self._font = _load_font(max(8.0, 13.0 * u))
        self._small = _load_font(max(7.0, 11.0 * u))
        self._label_size = {}
        self._fig = None
        self._image = None

    def _legend(self, d: ImageDraw.ImageDraw) -> None:
        """The colour scale of the MR force and the scale note, at the frame's top right."""
        u = self._u
        x1 = self.width - 8.0 * u
        x0 = x1 - 110.0 * u
        y0, y1 = 8.0 * u, 18.0 * u
        n = max(2, int(x1 - x0))
        for i in range(n):
            d.line(
                [(x0 + i, y0), (x0 + i, y1)],
                fill=mr_colour(FULL_COLOUR_FORCE * i / (n - 1)),
            )
        d.rectangle([x0, y0, x1, y1], outline=INK)
        d.text((x0, y1 + 2 * u), "|F_MR|  0", font=self._small, fill=INK)
        kn = f"{FULL_COLOUR_FORCE / 1000:g} kN"
        d.text((x1 - self._size(kn, self._small)[0], y1 + 2 * u), kn, font=self._small, fill=INK)
        note = f"vertical x{VERTICAL_EXAGGERATION:g}"
        d.text(
            (x1 - self._size(note, self._small)[0], y1 + 16 * u), note, font=self._small, fill=INK
        )

    def _size(self, text: str, font) -> tuple[float, float, float]:
        """``(width, height, top offset)`` of a label, cached: labels are drawn every frame and
        centring them by hand works with the bitmap fallback font too (no anchors there)."""
        key = (text, id(font))
        if key not in self._label_size:
            left, top, right, bottom = font.getbbox(text)
            self._label_size[key] = (right - left, bottom - top, top)
        return self._label_size[key]

    def _label(self, d: ImageDraw.ImageDraw, cx: float, cy: float, text: str, fill, font=None):
        font = font or self._font
        w, h, top = self._size(text, font)
        d.text((cx - w / 2, cy - h / 2 - top), text, font=font, fill=fill)

    def _show(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt  # only here: rgb_array use must not need a GUI stack

        if self._fig is None or not plt.fignum_exists(self._fig.number):
            plt.ion()
            dpi = 100
            self._fig = plt.figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
            ax = self._fig.add_axes((0, 0, 1, 1))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
            manager = self._fig.canvas.manager
            if manager is not None:
                manager.set_window_title(self._title)
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        plt.pause(1 / 50)  # the env's render_fps; also lets the GUI process its events

    def close(self) -> None:
        """Close the window of ``human`` mode, if open (no-op otherwise)."""
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
            self._image = None


class Renderer(_Canvas):
    """Draws frames of one quarter car; used by ``MRQuarterCarEnv.render()``.

    Parameters
    ----------
    params : QuarterCarParams
        The car. Kept for reference only: the drawing is schematic, its elements are labelled
        by name (``k1``, ``m2``, ...), not drawn to the parameters' values.
    human : bool
        If True, :meth:`draw` shows each frame in a matplotlib window (imported only then)
        and returns None; otherwise it returns the frame.
    width, height : int
        Frame size in pixels (at least 64 each). The layout scales with ``min(width,
        height)``; a wider frame shows more road.

    Notes
    -----
    Horizontal scale ``s = min(width, height) / 6`` px/m (a square frame shows the road
    ``HALF_WINDOW`` = 3 m ahead of and behind the tire); vertical displacements are drawn at
    ``VERTICAL_EXAGGERATION * s`` px/m about the fixed nominal heights, relative to the mean
    road elevation in the window (see the module docstring).
    """

    def __init__(
        self,
        params: QuarterCarParams,
        human: bool = False,
        width: int = 480,
        height: int = 480,
    ) -> None:
        super().__init__(human, width, height, lambda w, h: min(w, h) / _DESIGN)
        self.params = params
        u = self._u
        self.px_per_m = min(self.width, self.height) / (2.0 * HALF_WINDOW)
        self.vertical_px_per_m = VERTICAL_EXAGGERATION * self.px_per_m
        self._x_tire = _TIRE_X_FRACTION * self.width - 40.0 * u
        self._y0 = 0.5 * (self.height - _DESIGN * u)  # centres the design vertically
        self._background = self._make_background()
        # Road sampled every few pixels: smooth enough, and a short point list keeps it fast.
        step = max(2.0, 4.0 * u)
        self._road_cols = np.arange(0.0, self.width + step, step)

    # -- static parts ---------------------------------------------------------------------
    def _make_background(self) -> Image.Image:
        """Sky with the colour legend of the MR force and the scale note, drawn once."""
        img = Image.new("RGB", (self.width, self.height), SKY_COLOUR)
        self._legend(ImageDraw.Draw(img))
        return img

    # -- one frame ------------------------------------------------------------------------
    def _road_heights(self, road, road_index, metres_per_sample, cols):
        """Road elevation (m) under pixel columns ``cols``; held at the episode's ends."""
        j = road_index + (cols - self._x_tire) / (self.px_per_m * metres_per_sample)
        return np.interp(j, np.arange(road.size), road)

    def render_frame(self, state, road, road_index, physics_dt, speed, mr_force, time):
        """The frame as an RGB ``uint8`` array of shape ``(height, width, 3)``.

        Same arguments as :meth:`draw`; never opens a window.
        """
        state = np.nan_to_num(np.asarray(state, dtype=np.float64).reshape(6))
        road = np.asarray(road, dtype=np.float64).ravel()
        if road.size == 0:
            road = np.zeros(1)
        road = np.nan_to_num(road)
        metres_per_sample = max(float(speed) * float(physics_dt), 1e-12)
        u, V = self._u, self.vertical_px_per_m
        xt, y0 = self._x_tire, self._y0

        cols = self._road_cols
        heights = self._road_heights(road, road_index, metres_per_sample, cols)
        ref = float(heights.mean())  # camera height: drift removed, relative motion exact
        limit = 0.5 * self.height  # keeps a diverging car's coordinates sane for Pillow

        def y_px(nominal: float, displacement):
            """Pixel row of an element at design height ``nominal`` displaced by ``displacement``
            metres (scalar or array)."""
            return y0 + nominal * u - np.clip(V * (displacement - ref), -limit, limit)

        x1, x2, x3 = (float(v) for v in state[3:])
        y_road = float(y_px(_ROAD_Y, np.interp(road_index, np.arange(road.size), road)))
        yw, yb, ym = (float(y_px(n, x)) for n, x in ((_WHEEL_Y, x1), (_BODY_Y, x2), (_MOTOR_Y, x3)))

        img = self._background.copy()
        d = ImageDraw.Draw(img)
        lw = max(1, round(2 * u))

        # Road: ground polygon under the profile, then the surface line and distance marks.
        surface = np.column_stack([cols, y_px(_ROAD_Y, heights)]).ravel().tolist()
        d.polygon(surface + [cols[-1], self.height, cols[0], self.height], fill=GROUND_COLOUR)
        d.line(surface, fill=ROAD_COLOUR, width=max(1, round(3 * u)))
        travelled = road_index * metres_per_sample
        half = self.width / (2 * self.px_per_m) + 1.0
        marks = np.arange(np.ceil((travelled - half) / 0.5), np.floor((travelled + half) / 0.5) + 1)
        mark_x = xt + (marks * 0.5 - travelled) * self.px_per_m
        mark_y = y_px(_ROAD_Y, self._road_heights(road, road_index, metres_per_sample, mark_x))
        for mx, my in zip(mark_x.tolist(), mark_y.tolist(), strict=True):
            d.line([(mx, my + 3 * u), (mx - 5 * u, my + 11 * u)], fill=ROAD_COLOUR, width=lw)

        # Tire: spring k1 from the contact point to the wheel's underside.
        wheel_bottom, wheel_top = yw + _WHEEL_HH * u, yw - _WHEEL_HH * u
        d.line(_zigzag(xt, wheel_bottom, y_road, 11 * u, 5), fill=INK, width=lw)
        r = 4 * u
        d.ellipse([xt - r, y_road - r, xt + r, y_road + r], fill=INK)
        self._label(d, xt + 24 * u, 0.5 * (wheel_bottom + y_road), "k1", INK, self._small)

        # Suspension: spring k2 and the MR damper between wheel top and body underside.
        body_bottom = yb + _BODY_HH * u
        xk2 = xt + _K2_X * u
        d.line(_zigzag(xk2, body_bottom, wheel_top, 14 * u, 7), fill=INK, width=lw)
        self._label(d, xk2 - 28 * u, 0.5 * (body_bottom + wheel_top), "k2", INK, self._small)
        xd = xt + _DAMPER_X * u
        cyl_top = wheel_top - _CYL_LEN * u
        # The piston stays inside the cylinder even when exaggerated travel would pull it out.
        piston = float(np.clip(body_bottom + _ROD_LEN * u, cyl_top + 3 * u, wheel_top - 3 * u))
        d.rectangle(
            [xd - _CYL_HW * u, cyl_top, xd + _CYL_HW * u, wheel_top],
            fill=mr_colour(mr_force),
            outline=INK,
            width=lw,
        )
        d.rectangle(_box(xd - 2.5 * u, body_bottom, xd + 2.5 * u, piston), fill=BRACKET_COLOUR)
        d.rectangle(
            [xd - (_CYL_HW - 3) * u, piston - 3 * u, xd + (_CYL_HW - 3) * u, piston + 3 * u],
            fill=INK,
        )
        self._label(d, xd - 27 * u, 0.5 * (cyl_top + wheel_top), "MR", INK, self._small)

        # Motor: bracket on the wheel, k3 and c3 hanging from it, motor box below.
        arm_y = yw - _ARM_RISE * u
        xm = xt + _MOTOR_X * u
        post = xt + _POST_X * u
        d.line(
            [(post, wheel_top), (post, arm_y), (xm + 30 * u, arm_y)],
            fill=BRACKET_COLOUR,
            width=max(1, round(4 * u)),
        )
        motor_top = ym - _MOTOR_HH * u
        d.line(_zigzag(xm + _K3_X * u, arm_y, motor_top, 8 * u, 4), fill=INK, width=lw)
        self._dashpot(d, xm + _C3_X * u, arm_y, motor_top, lw)
        self._label(d, xm - 42 * u, 0.5 * (arm_y + motor_top), "k3", INK, self._small)
        self._label(d, xm + 42 * u, 0.5 * (arm_y + motor_top), "c3", INK, self._small)

        # Masses last, so that springs end under their edges.
        for cx, cy, hw, hh, colour, text in (
            (xt, yw, _WHEEL_HW, _WHEEL_HH, WHEEL_COLOUR, "wheel m1"),
            (xt, yb, _BODY_HW, _BODY_HH, BODY_COLOUR, "body m2"),
            (xm, ym, _MOTOR_HW, _MOTOR_HH, MOTOR_COLOUR, "motor m3"),
        ):
            d.rectangle([cx - hw * u, cy - hh * u, cx + hw * u, cy + hh * u], fill=colour)
            self._label(d, cx, cy, text, (255, 255, 255))

        # Read-out.
        d.text((8 * u, 6 * u), f"t = {float(time):7.3f} s", font=self._font, fill=INK)
        d.text((8 * u, 22 * u), f"F_MR = {float(mr_force):+7.0f} N", font=self._font, fill=INK)
        d.text((8 * u, 38 * u), f"v = {float(speed):.1f} m/s", font=self._small, fill=INK)
        return np.asarray(img).copy()  # a writable array that owns its memory

    def _dashpot(self, d, x, y_top, y_bottom, lw) -> None:
        """Plain viscous damper (``c3``): cylinder on the lower mass, piston rod from above."""
        u = self._u
        span = y_bottom - y_top
        cyl_top = y_top + 0.45 * span
        d.rectangle(_box(x - 6 * u, cyl_top, x + 6 * u, y_bottom), fill=DASHPOT_COLOUR, outline=INK)
        piston = y_top + 0.7 * span
        d.line([(x, y_top), (x, piston)], fill=INK, width=lw)
        d.line([(x - 4 * u, piston), (x + 4 * u, piston)], fill=INK, width=max(1, round(3 * u)))

    def draw(self, state, road, road_index, physics_dt, speed, mr_force, time):
        """Draw one frame of the car.

        Parameters
        ----------
        state : array_like, shape (6,)
            ``[x1', x2', x3', x1, x2, x3]``: wheel, body and motor velocities (m/s) and
            positions (m, upward, from static equilibrium).
        road : array_like, 1-D
            The episode's road elevations, m, at physics-substep instants.
        road_index : int
            Index of "now" in ``road``; sample ``j`` lies ``(j - road_index) * physics_dt *
            speed`` m ahead of the tire (negative: behind). Beyond the array's ends the road
            is held at its end values.
        physics_dt : float
            Time between road samples, s.
        speed : float
            Vehicle speed, m/s.
        mr_force : float
            MR controllable force on the wheel, N (signed); shades the MR cylinder.
        time : float
            Episode time, s, printed in the corner.

        Returns
        -------
        numpy.ndarray or None
            RGB ``uint8`` frame of shape ``(height, width, 3)``; None when ``human``.
        """
        frame = self.render_frame(state, road, road_index, physics_dt, speed, mr_force, time)
        if not self.human:
            return frame
        self._show(frame)
        return None

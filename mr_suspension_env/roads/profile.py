"""A road as the car drives it: :class:`RoadProfile`, heights along the road on a uniform
distance grid, one track per lateral position, and what happens where it ends.

Heights are in metres, distances in metres along the road. The car reads a track at the
physics substep instants by linear interpolation (:func:`mr_suspension_env.road.replay`),
which is exact for a profile that is itself piecewise linear between its samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..road import MAX_ELEVATION
from ..validation import choice, finite_array, real

__all__ = [
    "DEFAULT_BLEND",
    "ENDINGS",
    "MAX_DEVIATION",
    "MAX_STEP",
    "RoadProfile",
    "loop",
    "rolling_circle",
]

# Largest height change between two adjacent samples, m. The car's tire is a point-contact
# spring (the paper's model): a step beyond about a third of a passenger car tire's radius
# (0.3 m) is not a road a car drives over but a wall, or a gap in the data; 0.2 m is far above
# any kerb (100-150 mm) and far below a millimetre profile's steps.
MAX_STEP = 0.2
# Largest deviation of a track from its best straight line, m. Road roughness stays within
# centimetres of a straight line over a record (the Belgian block: +-5 cm); a record in
# millimetres read as metres deviates by tens of "metres". Hilly records may raise it.
MAX_DEVIATION = 0.5
# Raised-cosine crossfade at the seam of a looped road, m (see :func:`loop`).
DEFAULT_BLEND = 0.5
ENDINGS = ("truncate", "loop")
# What a derived profile (replace, padded, enveloped) takes over from its source.
_COPIED = ("name", "ending", "blend", "default_offset", "interpolate", "lead_in")
# Lateral offsets (m) closer than this count as the same track.
_SAME_OFFSET = 1e-9


def _line_fit(heights: np.ndarray, spacing: float) -> np.ndarray:
    """The least-squares straight line of each track (rows of ``heights``) against distance."""
    x = spacing * np.arange(heights.shape[-1])
    x = x - x.mean()  # centred: the slope and the mean are then independent sums
    slope = (heights * x).sum(axis=-1, keepdims=True) / (x * x).sum()
    return heights.mean(axis=-1, keepdims=True) + slope * x


class RoadProfile:
    """Heights of a road along a uniform distance grid, one track per lateral position.

    Parameters
    ----------
    heights : array-like, shape (n_samples,) or (n_tracks, n_samples)
        Elevations, m, ``spacing`` m apart along the road, the first at distance 0.
    spacing : float
        Distance between samples, m, in (0, 1000].
    lateral_offsets : sequence of float, optional
        The lateral position of each track, m (positive to the left, as in OpenCRG), strictly
        increasing. None (default, one track only): the road is the same at every lateral
        position (an event across the lane, a single measured track).
    name : str
        A label for messages and tables.
    ending : str
        What an episode longer than the road does: ``"truncate"`` (default): the episode ends
        (truncated) at the last control period the tire is still on the road; ``"loop"``: the
        road repeats, with a raised-cosine crossfade of ``blend`` m at each seam (:func:`loop`).
    blend : float
        Crossfade length of a looped road, m: one sample to half the road. Default 0.5 m.
    default_offset : float, optional
        The lateral position the quarter car drives; default the first track's (0 for a road
        without offsets).
    interpolate : bool
        Between two stored tracks: True (default), the height is interpolated linearly across
        the road (the long sections of a surface, as OpenCRG evaluates its grid); False, only
        the stored offsets are roads (separate wheel tracks, metres apart) and any other
        offset is an error.
    lead_in : float
        Distance at the start driven once before a looped road repeats, m (the level lead-in
        of :meth:`padded`); the rest loops. Default 0.
    max_step : float
        Largest accepted height change between adjacent samples, m (default :data:`MAX_STEP`).
    max_deviation : float
        Largest accepted deviation of a track from its best straight line, m (default
        :data:`MAX_DEVIATION`); beyond it the profile "looks like millimetres".

    Raises
    ------
    ValueError
        Naming the parameter: non-finite heights, fewer than 2 samples, a height change above
        ``max_step`` between samples, a deviation above ``max_deviation``, offsets that do not
        match the tracks or are not increasing.
    TypeError
        Heights that are not numeric.
    """

    __slots__ = (
        "_heights",
        "spacing",
        "lateral_offsets",
        "name",
        "ending",
        "blend",
        "default_offset",
        "interpolate",
        "lead_in",
    )

    def __init__(
        self,
        heights,
        spacing: float,
        lateral_offsets: Sequence[float] | None = None,
        *,
        name: str = "",
        ending: str = "truncate",
        blend: float = DEFAULT_BLEND,
        default_offset: float | None = None,
        interpolate: bool = True,
        lead_in: float = 0.0,
        max_step: float = MAX_STEP,
        max_deviation: float = MAX_DEVIATION,
    ) -> None:
        # a copy: the profile keeps its own, read-only heights (the caller's array stays writable)
        h = np.array(finite_array("heights", heights, max_abs=MAX_ELEVATION, unit="m"))
        if h.ndim == 1:
            h = h[None, :]
        if h.ndim != 2 or h.shape[1] < 2:
            raise ValueError(
                "heights must be a 1-D array of >= 2 elevations or a 2-D array (n_tracks, "
                f">= 2 samples), got shape {np.shape(heights)}"
            )
        self.spacing = real("spacing", spacing, low=0.0, low_open=True, high=1e3, unit="m")
        if lateral_offsets is None:
            if h.shape[0] != 1:
                raise ValueError(
                    f"lateral_offsets must give the position of each of the {h.shape[0]} tracks"
                )
            offsets = None
        else:
            offsets = finite_array("lateral_offsets", lateral_offsets, ndim=1, unit="m")
            if offsets.size != h.shape[0]:
                raise ValueError(
                    f"lateral_offsets must hold one position per track ({h.shape[0]}), "
                    f"got {offsets.size}"
                )
            if offsets.size > 1 and not np.all(np.diff(offsets) > 0):
                raise ValueError(f"lateral_offsets must be strictly increasing, got {offsets}")
            offsets = tuple(float(v) for v in offsets)
        self.lateral_offsets = offsets
        if not isinstance(interpolate, (bool, np.bool_)):
            raise TypeError(f"interpolate must be True or False, got {interpolate!r}")
        self.interpolate = bool(interpolate)
        self.name = str(name)
        self.ending = choice("ending", ending, ENDINGS)
        max_step = real("max_step", max_step, low=0.0, low_open=True, unit="m")
        max_deviation = real("max_deviation", max_deviation, low=0.0, low_open=True, unit="m")
        self._check_units(h, max_deviation)
        self._check_steps(h, max_step)
        self._heights = h
        h.setflags(write=False)  # validated once: nobody changes it behind the checks' back
        self.blend = real("blend", blend, low=0.0, low_open=True, high=1e5, unit="m")
        self.lead_in = real("lead_in", lead_in, low=0.0, high=self.length, unit="m")
        if self.ending == "loop":
            _blend_samples(self.blend, self.spacing, self.n_samples - self._lead_samples)
        if default_offset is None:
            default_offset = 0.0 if offsets is None else offsets[0]
        self.default_offset = self._check_offset(default_offset, "default_offset")

    # -- checks ---------------------------------------------------------------------------
    def _where(self, track: int) -> str:
        if self.lateral_offsets is None:
            return ""
        return f" (track at lateral offset {self.lateral_offsets[track]:g} m)"

    def _check_units(self, h: np.ndarray, limit: float) -> None:
        dev = h - _line_fit(h, self.spacing)
        track, at = np.unravel_index(np.argmax(np.abs(dev)), dev.shape)
        peak = abs(float(dev[track, at]))
        if peak > limit:
            rms = float(np.sqrt(np.mean(dev[track] ** 2)))
            raise ValueError(
                f"heights deviate up to {peak:.4g} m (RMS {rms:.4g} m) from their best straight "
                f"line{self._where(track)}, above max_deviation = {limit:g} m: this looks like "
                "millimetres; give heights in metres (divide by 1000), or raise max_deviation "
                "for a hilly record"
            )

    def _check_steps(self, h: np.ndarray, limit: float) -> None:
        dh = np.abs(np.diff(h, axis=1))
        track, at = np.unravel_index(np.argmax(dh), dh.shape)
        if dh[track, at] > limit:
            raise ValueError(
                f"heights change by {dh[track, at]:.4g} m between the samples at "
                f"{at * self.spacing:.4g} and {(at + 1) * self.spacing:.4g} m{self._where(track)}, "
                f"above max_step = {limit:g} m "
                "(a step the tire cannot follow, or a gap in the data); pass max_step to accept it"
            )

    def _check_offset(self, v, name: str = "lateral_offset") -> float:
        v = real(name, v, low=-1e3, high=1e3, unit="m")
        offsets = self.lateral_offsets
        if offsets is not None and not offsets[0] - _SAME_OFFSET <= v <= offsets[-1] + _SAME_OFFSET:
            raise ValueError(
                f"{name} must be within the road's tracks, >= {offsets[0]:g} and "
                f"<= {offsets[-1]:g} m, got {v!r}"
            )
        separate = offsets is not None and not self.interpolate
        if separate and min(abs(v - o) for o in offsets) > _SAME_OFFSET:
            raise ValueError(
                f"{name} must be one of the road's tracks {list(offsets)} m (it holds "
                f"separate tracks, not a surface between them), got {v!r}"
            )
        return v

    # -- what it holds ----------------------------------------------------------------------
    @property
    def _lead_samples(self) -> int:
        return round(self.lead_in / self.spacing)

    @property
    def heights(self) -> np.ndarray:
        """All tracks, (n_tracks, n_samples), m (read-only)."""
        return self._heights

    @property
    def n_samples(self) -> int:
        return self._heights.shape[1]

    @property
    def length(self) -> float:
        """Distance from the first to the last sample, m."""
        return self.spacing * (self.n_samples - 1)

    @property
    def distance(self) -> np.ndarray:
        """Distance of each sample along the road, m."""
        return self.spacing * np.arange(self.n_samples)

    def profile(self, lateral_offsets: Sequence[float] | float | None = None) -> np.ndarray:
        """One track per requested lateral position, (len(lateral_offsets), n_samples), m.

        Between two stored tracks the height is interpolated linearly across the road (as
        OpenCRG evaluates its grid) where ``interpolate``; outside them, a ``ValueError``.
        Default: the quarter car's track ``[default_offset]``.
        """
        if lateral_offsets is None:
            lateral_offsets = [self.default_offset]
        elif np.ndim(lateral_offsets) == 0:
            lateral_offsets = [lateral_offsets]
        wanted = [self._check_offset(v) for v in lateral_offsets]
        h, offsets = self._heights, self.lateral_offsets
        if offsets is None:
            return np.repeat(h, len(wanted), axis=0)
        out = np.empty((len(wanted), self.n_samples))
        grid = np.asarray(offsets)
        for k, v in enumerate(wanted):
            j = int(np.clip(np.searchsorted(grid, v, side="right") - 1, 0, len(grid) - 1))
            if abs(grid[j] - v) <= _SAME_OFFSET or j == len(grid) - 1:
                out[k] = h[j]
            else:
                w = (v - grid[j]) / (grid[j + 1] - grid[j])
                out[k] = (1.0 - w) * h[j] + w * h[j + 1]
        return out

    def track(self, lateral_offset: float | None = None) -> np.ndarray:
        """The one track at ``lateral_offset`` (default ``default_offset``), (n_samples,), m."""
        return self.profile(None if lateral_offset is None else [lateral_offset])[0]

    def covering(self, length: float, lateral_offset: float | None = None) -> np.ndarray:
        """The track at ``lateral_offset``, looped with its blend to cover ``length`` m if the
        road loops; as it is if it truncates."""
        track = self.track(lateral_offset)
        if self.ending == "loop":
            n = self._lead_samples
            rest = loop(track[n:], self.spacing, self.blend, max(length - n * self.spacing, 0.0))
            return np.concatenate([track[:n], rest])
        return track

    # -- new profiles from this one --------------------------------------------------------
    def tracks(self, lateral_offsets: Sequence[float], **changes) -> RoadProfile:
        """A profile of only the tracks at ``lateral_offsets`` (ascending), separate tracks
        (``interpolate=False``): e.g. a surface's two wheel tracks."""
        offsets = sorted(self._check_offset(v) for v in lateral_offsets)
        kwargs = {k: getattr(self, k) for k in _COPIED}
        kwargs.update(interpolate=False, **changes)
        if self.lateral_offsets is None:
            return RoadProfile(self._heights, self.spacing, None, **kwargs)
        return RoadProfile(self.profile(offsets), self.spacing, offsets, **kwargs)

    def replace(self, **changes) -> RoadProfile:
        """A copy with some of ``name, ending, blend, default_offset, interpolate`` changed."""
        allowed = _COPIED
        unknown = sorted(set(changes) - set(allowed))
        if unknown:
            raise TypeError(f"replace() takes {list(allowed)}, got {unknown}")
        kwargs = {k: getattr(self, k) for k in allowed}
        kwargs.update(changes)
        return RoadProfile(self._heights, self.spacing, self.lateral_offsets, **kwargs)

    def padded(self, lead_in: float, run_out: float, **changes) -> RoadProfile:
        """This road with ``lead_in`` m before it and ``run_out`` m after it.

        The lead-in rises from 0 to each track's first height along a raised cosine (zero
        slope at both ends), so the car, starting at rest on level ground, meets the surface
        without a step; the run-out holds each track's last height. Both are rounded up to
        whole samples.
        """
        lead_in = real("lead_in", lead_in, low=0.0, high=1e5, unit="m")
        run_out = real("run_out", run_out, low=0.0, high=1e5, unit="m")
        n_in, n_out = (math.ceil(x / self.spacing - 1e-9) for x in (lead_in, run_out))
        h = self._heights
        ramp = 0.5 * (1.0 - np.cos(np.pi * np.arange(n_in) / max(n_in, 1)))
        parts = [h[:, :1] * ramp, h, np.repeat(h[:, -1:], n_out, axis=1)]
        kwargs = {k: getattr(self, k) for k in _COPIED}
        kwargs.update(lead_in=self.lead_in + n_in * self.spacing, **changes)
        return RoadProfile(np.hstack(parts), self.spacing, self.lateral_offsets, **kwargs)

    def enveloped(self, radius: float) -> RoadProfile:
        """The road as a rigid wheel of ``radius`` m sees it (:func:`rolling_circle`)."""
        h = rolling_circle(self._heights, self.spacing, radius)
        kwargs = {k: getattr(self, k) for k in _COPIED}
        return RoadProfile(h, self.spacing, self.lateral_offsets, **kwargs)

    def __repr__(self) -> str:
        tracks = "1 track" if self.lateral_offsets is None else f"{self.heights.shape[0]} tracks"
        return (
            f"RoadProfile({self.name!r}, {tracks}, {self.length:g} m at {self.spacing:g} m, "
            f"ending={self.ending!r})"
        )


def loop(heights, spacing: float, blend: float, length: float) -> np.ndarray:
    """A road repeated to cover ``length`` m, with a raised-cosine crossfade at each seam.

    Of a record ``x[0 .. n-1]`` with ``b = round(blend / spacing)`` blend samples, one lap is
    ``x[0 .. n-b-1]`` with its first ``b`` samples crossfaded from the record's tail:
    ``lap[k] = w[k] x[k] + (1 - w[k]) x[n-b+k]``, ``w[k] = (1 - cos(pi k / b)) / 2``. The lap
    ends on ``x[n-b-1]`` and the next lap begins on ``x[n-b]`` (``w[0] = 0``): across every
    seam the road steps as the record itself does between two neighbours, with no jump. The
    first lap begins as the record does (``x[0 .. b-1]``, not crossfaded), so a lead-in that
    ends on the record's first height joins it without a step. The
    crossfade mixes two stretches of road, so over its ``blend`` m the roughness of an
    uncorrelated surface dips (its RMS by up to a factor ``1/sqrt(2)`` in the middle); the
    period is ``(n - b) spacing``.

    Returns the looped heights, ``ceil(length / spacing) + 1`` samples along the last axis.
    """
    h = np.asarray(heights, dtype=np.float64)
    n = h.shape[-1]
    spacing = real("spacing", spacing, low=0.0, low_open=True, unit="m")
    length = real("length", length, low=0.0, high=1e9, unit="m")
    b = _blend_samples(real("blend", blend, low=0.0, low_open=True, unit="m"), spacing, n)
    period = n - b
    w = 0.5 * (1.0 - np.cos(np.pi * np.arange(b) / b))
    lap = h[..., :period].copy()
    lap[..., :b] = w * h[..., :b] + (1.0 - w) * h[..., period:]
    total = math.ceil(length / spacing - 1e-9) + 1
    reps = -(-total // period)
    out = np.concatenate([lap] * reps, axis=-1)[..., :total]
    out[..., : min(b, total)] = h[..., : min(b, total)]
    return out


def _blend_samples(blend: float, spacing: float, n: int) -> int:
    """Samples of a ``blend`` m crossfade on a road of ``n`` samples: 1 to half the road (a lap
    must hold its crossfaded head)."""
    b = round(blend / spacing)
    if not 1 <= b <= n // 2:
        raise ValueError(
            f"blend must span 1 to {n // 2} samples (half the road) at spacing {spacing:g} m, "
            f">= {spacing:g} and <= {(n // 2) * spacing:g} m, got {blend!r} m ({b} samples)"
        )
    return b


def rolling_circle(heights, spacing: float, radius: float) -> np.ndarray:
    """The effective road under a point-contact tire for a rigid wheel of ``radius`` m.

    The wheel touches the profile ``h`` from above: its centre rides at
    ``c(x) = max over |s - x| <= R of h(s) + sqrt(R^2 - (s - x)^2)``, and the road the
    point-contact model sees is ``c(x) - R``. A flat road is unchanged; a step becomes a
    circular arc of the wheel's radius; a gap narrower than the wheel is bridged, the wheel
    dropping only ``R - sqrt(R^2 - (w/2)^2)`` into a gap of width ``w`` (2 mm for a 70 mm
    flangeway under a 0.3 m wheel). The tire's own deflection over its contact patch, which
    smooths a real tire's path further, is left out (a simplification).
    """
    h = np.asarray(heights, dtype=np.float64)
    spacing = real("spacing", spacing, low=0.0, low_open=True, unit="m")
    radius = real("radius", radius, low=0.0, low_open=True, high=10.0, unit="m")
    m = int(radius / spacing)
    n = h.shape[-1]
    pad = [(0, 0)] * (h.ndim - 1) + [(m, m)]
    hp = np.pad(h, pad, mode="edge")  # the road continues level beyond its ends
    centre = np.full(h.shape, -np.inf)
    for k in range(-m, m + 1):
        lift = math.sqrt(max(radius * radius - (k * spacing) ** 2, 0.0))
        np.maximum(centre, hp[..., m + k : m + k + n] + lift, out=centre)
    return centre - radius

"""Where measured roads come from: an OpenCRG file (:func:`read_crg`, with ``pycrg``), a CSV
profile (:func:`read_csv`) or a numpy array (:func:`from_array`); each gives a
:class:`~mr_suspension_env.roads.profile.RoadProfile`."""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence

import numpy as np

from ..validation import finite_array, real
from .profile import RoadProfile

__all__ = ["CSV_TOLERANCE", "INSTALL_HINT", "from_array", "read_crg", "read_csv"]

INSTALL_HINT = 'pip install "mr_suspension_env[roads]"'
# A CSV's distance steps may differ from their median by this fraction (rounding of the
# written distances, a logger's jitter) and still count as uniform.
CSV_TOLERANCE = 0.01
_UNITS = {"m": 1.0, "mm": 1e-3}


def from_array(heights, spacing: float, lateral_offsets=None, **kwargs) -> RoadProfile:
    """A profile from an array of heights (m), ``spacing`` m apart: ``RoadProfile(...)``."""
    return RoadProfile(heights, spacing, lateral_offsets, **kwargs)


def _pycrg():
    try:
        import pycrg
    except ImportError:
        raise ImportError(f"reading an OpenCRG (.crg) road needs pycrg: {INSTALL_HINT}") from None
    return pycrg


def read_crg(
    path: str | os.PathLike,
    lateral_offsets: Sequence[float] | None = None,
    *,
    detrend: bool = True,
    name: str | None = None,
    **kwargs,
) -> RoadProfile:
    """The tracks of an OpenCRG road surface along its reference line.

    The file is loaded with OpenCRG's consistency check on (``pycrg.DataSet.open(path,
    check=True)``: a damaged file is an error, not a road) and its modifiers applied. Each
    track is the surface at a fixed lateral offset ``v`` from the reference line, evaluated by
    OpenCRG (``uv_to_z``, bilinear in its grid) at every cross section ``u`` of the grid, so
    the spacing is the file's ``u`` increment.

    Parameters
    ----------
    path : path
        The ``.crg`` file.
    lateral_offsets : sequence of float, optional
        Lateral positions ``v`` of the tracks, m (positive to the left), within the file's
        ``v`` range. Default: every long section of the grid (any ``v`` between them is then
        interpolated linearly across, as OpenCRG does).
    detrend : bool
        Default True: remove from each track the reference line's elevation and banking
        (OpenCRG's ``ref_z + bank v`` channels), then its least-squares straight line against
        ``u``, i.e. the slope and offset the grid itself holds. What remains is the roughness
        the suspension responds to; a constant cross slope between tracks goes with it. False:
        the absolute elevations OpenCRG returns.
    name : str, optional
        Label; default the file's name.
    **kwargs
        Passed to :class:`RoadProfile` (``ending``, ``blend``, ``default_offset``, ...).

    Raises
    ------
    ImportError
        ``pycrg`` is missing (``pip install "mr_suspension_env[roads]"``).
    pycrg.OpenCRGCheckError, pycrg.OpenCRGLoadError
        The file fails OpenCRG's check or cannot be read.
    ValueError
        An offset outside the file's ``v`` range; non-finite elevations.
    """
    pycrg = _pycrg()
    with pycrg.DataSet.open(path, check=True) as ds:
        grid = ds.grid()
        v_min, v_max = ds.v_range()
        u_inc, _ = ds.increments()
        if lateral_offsets is None:
            v = grid.v.copy()
        else:
            v = finite_array("lateral_offsets", lateral_offsets, ndim=1, unit="m")
            for x in v:
                real("lateral_offsets", float(x), low=v_min, high=v_max, unit="m")
        with ds.create_contact_point() as cp:
            z = cp.uv_to_z_many(grid.u[None, :], v[:, None])
    z = finite_array("elevation", z, unit="m")
    if detrend:
        z = z - grid.ref_z[None, :] - grid.bank[None, :] * v[:, None]
        x = grid.u - grid.u.mean()
        slope = (z * x).sum(axis=1, keepdims=True) / (x * x).sum()
        z = z - z.mean(axis=1, keepdims=True) - slope * x
    label = os.path.basename(os.fspath(path)) if name is None else name
    return RoadProfile(z, float(u_inc), tuple(float(a) for a in v), name=label, **kwargs)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _header(path, rows) -> tuple[str, list[str], list[float]]:
    """The first column's kind (``distance`` or ``time``), the height columns' names and their
    factors to metres, from the header row."""
    try:
        header = next(rows)
    except StopIteration:
        raise ValueError(f"{path}: the CSV file is empty") from None
    cells = [c.strip() for c in header]
    example = "e.g. 'distance_m,height_m' or 'time_s,left_mm,right_mm'"
    first = cells[0].lower() if cells else ""
    if _is_number(first):
        raise ValueError(f"{path}: a header row is required ({example}), got {header}")
    if first not in ("distance_m", "time_s") or len(cells) < 2:
        raise ValueError(
            f"{path}: the first column must be 'distance_m' or 'time_s', followed by one height "
            f"column per track ({example}), got {header}"
        )
    names, factors = [], []
    for c in cells[1:]:
        stem, _, unit = c.rpartition("_")
        if not stem or unit.lower() not in _UNITS:
            raise ValueError(
                f"{path}: height column {c!r} must state its unit as a suffix _m or _mm ({example})"
            )
        names.append(stem)
        factors.append(_UNITS[unit.lower()])
    return first.partition("_")[0], names, factors


def read_csv(
    path: str | os.PathLike,
    *,
    lateral_offsets: Sequence[float] | None = None,
    speed: float | None = None,
    resample: bool = False,
    name: str | None = None,
    **kwargs,
) -> RoadProfile:
    """A profile from a CSV file: a header row, a distance or time column, one height column per
    track.

    Format: lines starting with ``#`` are comments; the header names the columns with their
    units, ``distance_m`` (m along the road) or ``time_s`` (s, recorded at ``speed``), then
    each track's heights as ``<name>_m`` or ``<name>_mm`` (millimetres are converted)::

        # Belgian block, left and right wheel tracks
        distance_m,left_m,right_m
        0.00,0.0012,-0.0031
        0.01,0.0015,-0.0029

    Distances must increase strictly (a repeated or backward distance is an error). Steps
    within :data:`CSV_TOLERANCE` (1 %) of their median are uniform up to rounding, and the
    heights are interpolated linearly onto the exact grid of the median step. A larger
    deviation (a gap in the record) is an error, unless ``resample=True``: then the record is
    interpolated linearly onto the median step across it.

    Parameters
    ----------
    lateral_offsets : sequence of float, optional
        The tracks' lateral positions, m, ascending; required for more than one height column.
        The tracks are separate (``interpolate=False``: no road between them) unless
        ``interpolate=True`` is passed.
    speed : float, optional
        The speed the record was taken at, m/s; required with a ``time_s`` column.
    resample : bool
        Interpolate across gaps instead of refusing them.
    **kwargs
        Passed to :class:`RoadProfile` (``ending``, ``blend``, ``max_step``, ...).
    """
    with open(path, newline="") as f:
        rows = csv.reader(line for line in f if line.strip() and not line.lstrip().startswith("#"))
        kind, names, factors = _header(path, rows)
        data = []
        for i, row in enumerate(rows, start=2):
            if len(row) != len(names) + 1:
                raise ValueError(
                    f"{path}: data row {i} has {len(row)} cells, the header names {len(names) + 1}"
                )
            try:
                data.append([float(c) for c in row])
            except ValueError:
                raise ValueError(
                    f"{path}: data row {i} holds a cell that is not a number: {row}"
                ) from None
    table = np.asarray(data, dtype=np.float64).reshape(-1, len(names) + 1)
    if table.shape[0] < 2:
        raise ValueError(f"{path}: a profile needs >= 2 data rows, got {table.shape[0]}")
    x = finite_array(kind, table[:, 0], unit="m" if kind == "distance" else "s")
    heights = finite_array("heights", table[:, 1:].T * np.asarray(factors)[:, None], unit="m")
    if kind == "time":
        if speed is None:
            raise ValueError(
                f"{path}: a time_s column needs the speed it was recorded at (speed=, m/s)"
            )
        x = x * real("speed", speed, low=0.0, low_open=True, high=1e3, unit="m/s")
    step = np.diff(x)
    if not np.all(step > 0):
        bad = int(np.flatnonzero(step <= 0)[0])
        raise ValueError(
            f"{path}: the {kind} column must increase strictly, got {x[bad + 1]!r} after "
            f"{x[bad]!r} (data row {bad + 3})"
        )
    spacing = float(np.median(step))
    off = np.abs(step - spacing)
    worst = int(np.argmax(off))
    if off[worst] > CSV_TOLERANCE * spacing and not resample:
        raise ValueError(
            f"{path}: the {kind} steps are not uniform: {step[worst]:.6g} between data rows "
            f"{worst + 2} and {worst + 3}, the median is {spacing:.6g} (tolerance 1 %); pass "
            "resample=True to interpolate linearly across the gap"
        )
    n = int(round((x[-1] - x[0]) / spacing)) + 1
    grid = x[0] + spacing * np.arange(n)
    grid[-1] = min(grid[-1], x[-1])  # rounding must not ask np.interp to extrapolate
    tracks = np.stack([np.interp(grid, x, h) for h in heights])
    if tracks.shape[0] > 1 and lateral_offsets is None:
        raise ValueError(
            f"{path}: {tracks.shape[0]} height columns {names} need lateral_offsets (m), one each"
        )
    label = os.path.basename(os.fspath(path)) if name is None else name
    kwargs.setdefault("interpolate", False)  # a CSV's columns are wheel tracks, not a surface
    return RoadProfile(tracks, spacing, lateral_offsets, name=label, **kwargs)

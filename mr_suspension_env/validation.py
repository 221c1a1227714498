"""Validators for the public boundary: every argument is checked once, where it enters.

Each validator returns the value in the one form the rest of the package computes with
(a Python ``float``/``int``, a ``float64`` array, a ``dict``) or raises ``TypeError`` (wrong
kind of object) or ``ValueError`` (right kind, value out of range), with a message that names
the parameter, repeats the value and states what is accepted.

Numbers: Python ``int``/``float`` and numpy integer and floating scalars of any width are
numbers (``np.float32(0.005)`` is a valid time step); so are 0-d numeric arrays, which numpy
itself treats as scalars. ``bool`` is not a number here (``True`` as a speed is a bug, not 1 m/s),
nor are strings, complex numbers, ``None`` or arrays with ``ndim >= 1`` (numpy deprecates
converting those to a scalar).
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Callable, Collection, Iterable, Mapping
from typing import Any

import numpy as np

__all__ = ["choice", "finite_array", "integer", "mapping", "real"]

# numpy dtype kinds that are numbers: signed and unsigned integers, floats. Bools ("b"),
# complex ("c"), objects ("O"), strings ("U", "S"), datetimes ("M", "m") and records ("V")
# are refused.
_NUMERIC_KINDS = frozenset("iuf")


def _fmt(value: Any) -> str:
    """``repr`` of a value, shortened: an error message must stay one readable line."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _range_text(low, high, low_open: bool, high_open: bool, unit: str) -> str:
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {low:g}")
    if high is not None:
        parts.append(f"{'<' if high_open else '<='} {high:g}")
    text = " and ".join(parts)
    return f"{text} {unit}".rstrip() if text else ""


def _as_scalar(name: str, value: Any, what: str) -> Any:
    """``value`` if it is a real number (bools excluded), else a ``TypeError``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
            return value[()]
        raise TypeError(f"{name} must be {what}, got {_fmt(value)} ({type(value).__name__})")
    return value


def real(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    unit: str = "",
) -> float:
    """``value`` as a finite Python float in ``[low, high]`` (open ends on request).

    Parameters
    ----------
    name : str
        The parameter's name, as the caller spells it (it leads every message).
    value
        A real number: Python or numpy int/float of any width, or a 0-d numeric array.
    low, high : float, optional
        Bounds; ``None`` leaves that side open to any finite value.
    low_open, high_open : bool
        Exclude the bound itself (``low=0, low_open=True`` means ``> 0``).
    unit : str
        Unit for the message (``"s"``, ``"m/s"``).

    Raises
    ------
    TypeError
        ``value`` is not a real number (``bool``, ``str``, ``complex``, ``None``, an array...).
    ValueError
        ``value`` is not finite or outside the bounds.
    """
    rng = _range_text(low, high, low_open, high_open, unit)
    if type(value) is not float:
        value = _as_scalar(name, value, f"a real number {rng}".rstrip())
        try:
            with np.errstate(over="ignore"):
                value = float(value)
        except OverflowError:  # an int beyond float range: as out of range as inf
            value = math.inf if value > 0 else -math.inf
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite real number {rng}, got {value!r}".rstrip())
    if low is not None and (value <= low if low_open else value < low):
        raise ValueError(f"{name} must be {rng}, got {value!r}")
    if high is not None and (value >= high if high_open else value > high):
        raise ValueError(f"{name} must be {rng}, got {value!r}")
    return value


def integer(name: str, value: Any, *, low: int | None = None, high: int | None = None) -> int:
    """``value`` as a Python int in ``[low, high]``.

    Integers are what ``operator.index`` accepts (Python and numpy integers, 0-d integer
    arrays), bools excluded. A float is refused even when whole (``4.0``), as ``range(4.0)``
    refuses it: a float count is usually a unit mistake upstream.
    """
    if type(value) is not int:
        if isinstance(value, (bool, np.bool_)):
            raise TypeError(f"{name} must be an integer, got {value!r} (bool)")
        try:
            value = operator.index(value)
        except TypeError:
            raise TypeError(
                f"{name} must be an integer, got {_fmt(value)} ({type(value).__name__})"
            ) from None
    if (low is not None and value < low) or (high is not None and value > high):
        rng = _range_text(low, high, False, False, "")
        raise ValueError(f"{name} must be an integer {rng}, got {value!r}")
    return value


def choice(name: str, value: Any, choices: Collection[Any]) -> Any:
    """``value`` if it equals one of ``choices``, else a ``ValueError`` listing them.

    Values compare only with choices of their own kind (strings with strings, including
    numpy's ``str_``), so ``1`` does not pass for ``True`` nor ``3`` for a string choice; an
    unhashable value (a list, an array) is a ``TypeError``.
    """
    try:
        hash(value)
    except TypeError:
        raise TypeError(
            f"{name} must be one of {list(choices)!r}, got {_fmt(value)} ({type(value).__name__})"
        ) from None
    for c in choices:
        if value is c:
            return value
        same_kind = type(value) is type(c) or (isinstance(value, str) and isinstance(c, str))
        if same_kind and value == c:
            return value
    raise ValueError(f"{name} must be one of {list(choices)!r}, got {_fmt(value)}")


def finite_array(
    name: str,
    value: Any,
    *,
    shape: tuple[int, ...] | None = None,
    ndim: int | None = None,
    size: int | None = None,
    max_abs: float | None = None,
    unit: str = "",
) -> np.ndarray:
    """``value`` as a C-contiguous, native-byte-order ``float64`` array of finite numbers.

    Accepts any numeric array-like (lists, tuples, numpy arrays and scalars of any integer or
    float width and byte order, objects with ``__array__``); refuses bools, complex, strings,
    objects (``None`` inside a list, ragged lists, dicts) with a ``TypeError``.

    Parameters
    ----------
    name : str
        The parameter's name.
    value
        The array-like.
    shape : tuple of int, optional
        Required exact shape.
    ndim : int, optional
        Required number of dimensions.
    size : int, optional
        Required number of elements, any shape; the result is then 1-D of that length
        (the envs take an action of shape ``(1,)``, ``()`` or ``(1, 1)`` alike).
    max_abs : float, optional
        Largest accepted magnitude; values beyond it are refused (they would overflow later).
    unit : str
        Unit for the message.

    Notes
    -----
    The fast path, a native ``float64`` ndarray already of the required size, costs one
    finiteness reduction; everything else pays for one conversion.
    """
    if type(value) is np.ndarray and value.dtype.isnative and value.dtype.char in "df":
        a = value if value.dtype.char == "d" else value.astype(np.float64)
    else:
        a = _convert(name, value)
    if shape is not None and a.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got shape {a.shape}")
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must be a {ndim}-D array, got shape {a.shape}")
    if size is not None:
        if a.size != size:
            raise ValueError(f"{name} must hold {size} value(s), got shape {a.shape}")
        if a.ndim != 1:
            a = a.reshape(size)
    if not a.flags.c_contiguous:
        a = np.ascontiguousarray(a)
    if not _all_finite(a):
        bad = np.flatnonzero(~np.isfinite(a))[0]
        raise ValueError(
            f"{name} must hold only finite numbers, got {float(a.flat[bad])!r} at flat index {bad}"
        )
    if max_abs is not None and a.size:
        peak = float(np.max(np.abs(a)))
        if peak > max_abs:
            raise ValueError(
                f"{name} must hold values with |value| <= {max_abs:g} {unit}".rstrip()
                + f", got {peak!r}"
            )
    return a


def _all_finite(a: np.ndarray) -> bool:
    """Whether every element of the float64 array ``a`` is finite; the size-1 case (the scalar
    env's action, every step) without a ufunc call, ten times cheaper."""
    if a.size == 1:
        return math.isfinite(a.item())
    return bool(np.isfinite(a).all())


def _convert(name: str, value: Any) -> np.ndarray:
    try:
        a = np.asarray(value)
    except (ValueError, TypeError, OverflowError) as exc:  # ragged nests, odd __array__
        raise TypeError(f"{name} must be a numeric array-like, got {_fmt(value)}: {exc}") from None
    if a.dtype.kind not in _NUMERIC_KINDS:
        # dicts, sets, strings and None end up here too, as 0-d object or string arrays
        what = f"dtype {a.dtype}" if isinstance(value, np.ndarray) else type(value).__name__
        raise TypeError(
            f"{name} must be a numeric array-like of integers or floats, got {_fmt(value)} ({what})"
        )
    with np.errstate(over="ignore"):  # float128 beyond float64 range becomes inf: refused later
        return np.ascontiguousarray(a, dtype=np.float64)


def mapping(
    name: str,
    value: Any,
    allowed_keys: Iterable[str],
    value_check: Callable[[str, Any], Any],
) -> dict[str, Any]:
    """``value`` (a mapping, or ``None`` for an empty one) as a plain ``dict`` whose keys are
    among ``allowed_keys`` and whose values passed ``value_check(f"{name}[{key!r}]", v)``."""
    allowed = tuple(allowed_keys)
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise TypeError(
            f"{name} must be a mapping with keys among {list(allowed)}, got {_fmt(value)} "
            f"({type(value).__name__})"
        )
    out = {}
    for key, v in value.items():
        if not isinstance(key, str) or key not in allowed:
            raise ValueError(f"{name} keys must be among {list(allowed)}, got {key!r}")
        out[key] = value_check(f"{name}[{key!r}]", v)
    return out

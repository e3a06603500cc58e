"""Checks shared by the container and its builders: arrays, shapes, times, scale, target.

Each ``check_*`` returns a float64 copy of what it was given, or raises the
:mod:`lyapcert.errors` class that says what was expected and what was got (see
:mod:`lyapcert.data` for which class means what).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from typing import Any

import numpy as np

from ..errors import DataError, DimensionError, InvalidInputError

#: Largest accepted magnitude of a position, velocity, time or target entry. Squares and
#: differences of such values stay finite in float64 (``(2e150)^2 = 4e300``), so distances,
#: the default scale and finite differences cannot overflow to inf or NaN.
MAX_ABS = 1e150


def printable(text: str) -> str:
    """``text`` with every character that is not printable (``str.isprintable``: controls such
    as ESC, BEL, CR, NUL, format characters such as bidirectional overrides, line separators)
    but the space replaced by its escape ``\\xNN`` / ``\\uNNNN``, so that a name
    read from a file cannot move the cursor, recolour or rewrite what a terminal shows."""
    if all(c.isprintable() or c == " " for c in text):
        return text
    out = []
    for c in text:
        if not (c.isprintable() or c == " "):
            code = ord(c)
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")
        else:
            out.append(c)
    return "".join(out)


def is_finite_real(value: Any) -> bool:
    """Whether ``value`` is a finite real number (``bool`` excluded); an ``int`` beyond float's
    range is not (it cannot be used as one)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    try:  # math, not numpy: np.isfinite raised TypeError on a Fraction or an int beyond float's range
        return math.isfinite(value)
    except OverflowError:  # an int beyond float's range
        return False


def as_float(a: Any, what: str) -> np.ndarray:
    """A float64 copy of ``a``; InvalidInputError if ``a`` is not real-numeric."""
    try:
        raw = np.asarray(a)
    except (TypeError, ValueError) as exc:  # ragged nested lists, ...
        raise InvalidInputError(f"{what} must be a numeric array; got {type(a).__name__} ({exc})") from None
    if raw.dtype.kind not in "biuf":
        kind = "complex" if raw.dtype.kind == "c" else f"dtype {raw.dtype}"
        raise InvalidInputError(f"{what} must be a real numeric array; got {kind}")
    return np.array(raw, dtype=np.float64, copy=True)


def _check_finite(arr: np.ndarray, what: str) -> None:
    """InvalidInputError unless every entry of ``arr`` is finite and at most :data:`MAX_ABS`."""
    bad = ~np.isfinite(arr)
    if bad.any():
        n_nan = int(np.isnan(arr).sum())
        n_inf = int(bad.sum()) - n_nan
        raise InvalidInputError(f"{what} must be finite; got {n_nan} NaN and {n_inf} infinite entries (of {arr.size})")
    big = np.abs(arr) > MAX_ABS
    if big.any():
        raise InvalidInputError(
            f"{what} must have entries of magnitude at most {MAX_ABS:g} (larger ones overflow "
            f"float64 in distances and scaling); got {int(big.sum())} larger entries, the "
            f"largest {float(np.abs(arr).max()):.4g}"
        )


def demo_list(seq: Any, what: str, item_ndim: int) -> list[Any]:
    """Split ``seq`` (a sequence of per-demo arrays or one stacked array) into a list."""
    if isinstance(seq, np.ndarray):
        if seq.ndim != item_ndim + 1:
            shape = "(L, T, n)" if item_ndim == 2 else "(L, T)"
            raise DimensionError(
                f"{what} as one array must be {item_ndim + 1}-D {shape}; got shape {seq.shape}"
                + (" (wrap a single demo in a list)" if seq.ndim == item_ndim else "")
            )
        items = list(seq)
    elif isinstance(seq, (str, bytes)) or not isinstance(seq, Iterable):
        raise InvalidInputError(f"{what} must be a list of arrays or a stacked array; got {type(seq).__name__}")
    else:
        items = list(seq)
    if not items:
        raise InvalidInputError(f"{what} must hold at least one demo; got an empty list")
    return items


def check_positions(p: Any, k: int, n: int | None) -> np.ndarray:
    """Positions of demo ``k``: ``(T, n)`` with ``T >= 2``, ``n >= 2`` (and ``n`` as given), finite."""
    arr = as_float(p, f"positions of demo {k}")
    if arr.ndim != 2:
        raise DimensionError(f"positions of demo {k} must be 2-D (T, n); got shape {arr.shape}")
    T, m = arr.shape
    if m < 2:
        raise DimensionError(f"state dimension must be >= 2; got n={m} (demo {k}, shape {arr.shape})")
    if n is not None and m != n:
        raise DimensionError(f"all demos must have dimension n={n}; demo {k} has n={m}")
    if T < 2:
        raise InvalidInputError(f"every demo needs at least 2 samples; demo {k} has {T}")
    _check_finite(arr, f"positions of demo {k}")
    return arr


def check_velocities(v: Any, k: int, shape: tuple[int, ...]) -> np.ndarray:
    """Velocities of demo ``k``: shaped like its positions, finite."""
    arr = as_float(v, f"velocities of demo {k}")
    if arr.shape != shape:
        raise DimensionError(f"velocities of demo {k} must have the positions' shape {shape}; got {arr.shape}")
    _check_finite(arr, f"velocities of demo {k}")
    return arr


def check_times(t: Any, k: int, T: int) -> np.ndarray:
    """Times of demo ``k``: ``(T,)``, finite, strictly increasing."""
    arr = as_float(t, f"times of demo {k}")
    if arr.shape != (T,):
        raise DimensionError(f"times of demo {k} must have shape ({T},) to match its positions; got {arr.shape}")
    _check_finite(arr, f"times of demo {k}")
    dt = np.diff(arr)
    if (dt <= 0).any():
        i = int(np.argmax(dt <= 0))
        raise DataError(
            f"times of demo {k} must be strictly increasing; got t[{i}]={arr[i]:.6g} "
            f"followed by t[{i + 1}]={arr[i + 1]:.6g}"
        )
    return arr


def check_scale(scale: Any) -> float:
    """The scale of the scaled coordinates as a float: a positive finite number."""
    if isinstance(scale, bool) or not isinstance(scale, numbers.Real):
        raise InvalidInputError(f"scale must be a positive finite number; got {scale!r}")
    s = float(scale)
    if not (np.isfinite(s) and s > 0):
        raise InvalidInputError(f"scale must be a positive finite number; got {s}")
    return s


def check_units(units: Any) -> str | None:
    """The length unit of the positions (``"mm"``): a one-line string of at most 32 characters,
    stripped, or None (no unit known); an empty string is None."""
    if units is None:
        return None
    if not isinstance(units, str):
        raise InvalidInputError(f"units must be a str such as 'mm' or None; got {type(units).__name__}")
    text = units.strip()
    if len(text) > 32 or printable(text) != text:
        raise InvalidInputError(
            f"units must be a short one-line name of printable characters such as 'mm' (at most 32 "
            f"characters); got {units!r}"
        )
    return text or None


def check_target(target: Any, n: int) -> np.ndarray:
    """The common target: ``(n,)``, finite."""
    arr = as_float(target, "target")
    if arr.shape != (n,):
        raise DimensionError(f"target must have shape ({n},); got {arr.shape}")
    _check_finite(arr, "target")
    return arr


def check_scaled(pos: list[np.ndarray], vel: list[np.ndarray], target: np.ndarray, scale: float) -> None:
    """InvalidInputError if the scaled coordinates ``(x - target) / scale``, ``v / scale``
    would overflow float64 (a ``scale`` far smaller than the data)."""
    x_ext = max(float(np.abs(p - target).max()) for p in pos)
    v_ext = max(float(np.abs(v).max()) for v in vel)
    if not (np.isfinite(x_ext / scale) and np.isfinite(v_ext / scale)):
        raise InvalidInputError(
            f"scale {scale:.4g} is too small for these data: the scaled positions (x - target) / scale "
            f"or velocities v / scale overflow float64 (largest |x - target| {x_ext:.4g}, largest |v| "
            f"{v_ext:.4g}); pass a larger scale="
        )


def readonly(arr: np.ndarray) -> np.ndarray:
    """``arr`` itself, made read-only."""
    arr.flags.writeable = False
    return arr

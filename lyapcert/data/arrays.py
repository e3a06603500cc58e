"""Building :class:`~lyapcert.data.Demonstrations` from arrays in data units.

:func:`from_arrays` fills in what the arrays leave out -- times ``arange(T_i) * dt``,
velocities by finite differences, the target as the mean of the final points, the scale
``max |x - target|`` -- and checks that every demo ends at the common target.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import DataError, DimensionError, InvalidInputError
from .demonstrations import Demonstrations
from .validation import (
    as_float,
    check_positions,
    check_scale,
    check_scaled,
    check_target,
    check_times,
    check_units,
    check_velocities,
    demo_list,
    is_finite_real,
)

#: Default ``target_tol`` of :func:`from_arrays` and the file loaders.
DEFAULT_TARGET_TOL = 1e-2


def _times_list(times: Any, lengths: list[int], dt: Any) -> list[Any]:
    """One (unchecked) time vector per demo, from ``times`` in any accepted layout or ``dt``."""
    if times is None:
        if dt is None:
            raise DataError(
                "the demonstrations have no time information: give times= (time stamps per sample) or dt= "
                "(the sample period, in seconds); velocities and the rollout horizon depend on it, and assuming "
                "dt = 1 would make 100 Hz data 100x off"
            )
        if not (is_finite_real(dt) and dt > 0):
            raise InvalidInputError(f"dt must be a positive finite number; got {dt!r}")
        return [np.arange(T, dtype=np.float64) * float(dt) for T in lengths]
    if dt is not None:
        raise InvalidInputError("give either times or dt, not both")
    per_demo = isinstance(times, (list, tuple)) and len(times) > 0 and np.ndim(times[0]) == 1
    if not per_demo:
        arr = as_float(times, "times")
        if arr.ndim == 1:  # one time vector shared by every demo
            if len(set(lengths)) > 1:
                raise DimensionError(
                    f"a single times vector needs demos of equal length; got lengths {lengths}"
                )
            return [arr] * len(lengths)
        if arr.ndim != 2:
            raise DimensionError(f"times must be (T,), (L, T) or a list of (T_i,); got shape {arr.shape}")
        times = list(arr)
    if len(times) != len(lengths):
        raise DataError(f"times must hold one entry per demo ({len(lengths)}); got {len(times)}")
    return list(times)


def _finite_differences(p: np.ndarray, t: np.ndarray, k: int) -> np.ndarray:
    """``np.gradient(p, t, axis=0)``; InvalidInputError if it overflows (time steps far
    smaller than the position steps)."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        v = np.gradient(p, t, axis=0)
    if not np.isfinite(v).all():
        raise InvalidInputError(
            f"the finite-difference velocities of demo {k} overflow float64: its smallest time step "
            f"{float(np.diff(t).min()):.4g} is too small for its position steps (up to "
            f"{float(np.abs(np.diff(p, axis=0)).max()):.4g}); give velocities or times in larger units"
        )
    return v


def _check_common_target(pos: list[np.ndarray], target: np.ndarray, target_tol: float, given: bool) -> None:
    """Raise DataError if a demo ends farther than ``target_tol * max |x - target|`` from ``target``."""
    extent = max(float(np.linalg.norm(p - target, axis=1).max()) for p in pos)
    tol = target_tol * extent
    bad = []
    for k, p in enumerate(pos):
        d = float(np.linalg.norm(p[-1] - target))
        if d > tol:
            ratio = f"{d / tol:.3g}x" if tol > 0 else "infinitely many times"
            bad.append(f"demo {k} ends at distance {d:.4g} from the target ({ratio} the tolerance)")
    if bad:
        origin = "given target" if given else "target (mean of the final points)"
        raise DataError(
            f"the demos do not share a common {origin} {np.array2string(target, precision=4)}: "
            f"tolerance {tol:.4g} = target_tol {target_tol:g} x data extent {extent:.4g}; "
            + "; ".join(bad)
            + ". Pass target= explicitly (lyapcert fit: --target X,Y), raise target_tol (--target-tol), or drop demos with subset()."
        )


def from_arrays(
    positions: Any,
    velocities: Any = None,
    times: Any = None,
    dt: float | None = None,
    target: Any = None,
    name: str = "demonstrations",
    target_tol: float | None = DEFAULT_TARGET_TOL,
    scale: float | None = None,
    units: str | None = None,
) -> Demonstrations:
    """Build :class:`~lyapcert.data.Demonstrations` from arrays in data units.

    Args:
        positions: a list of ``(T_i, n)`` arrays, or one ``(L, T, n)`` array.
        velocities: same layout as ``positions``; if None, computed per demo by
            ``np.gradient(pos, t, axis=0)`` (central differences inside, one-sided at ends).
        times: a list of ``(T_i,)`` arrays, an ``(L, T)`` array, or one ``(T,)`` array shared
            by all demos. If None, ``times = arange(T_i) * dt``.
        dt: sample period used when ``times`` is None. Not with ``times``; one of the two is
            required (DataError otherwise: there is no default sample period).
        target: ``(n,)`` common end point; if None, the mean of the demos' final points.
        name: label of the set.
        target_tol: every demo must end within ``target_tol * max|x - target|`` of the
            target (DataError naming the demo and the distance otherwise); None skips it.
        scale: length of the scaled coordinates; default ``max |x - target|``.
        units: the length unit of the positions (``"mm"``), for axis labels; None: unknown.
    """
    pos_in = demo_list(positions, "positions", 2)
    pos: list[np.ndarray] = []
    n = None
    for k, p in enumerate(pos_in):
        arr = check_positions(p, k, n)
        n = arr.shape[1]
        pos.append(arr)
    lengths = [p.shape[0] for p in pos]

    tim = [check_times(t, k, lengths[k]) for k, t in enumerate(_times_list(times, lengths, dt))]

    if velocities is None:
        vel = [_finite_differences(p, t, k) for k, (p, t) in enumerate(zip(pos, tim))]
    else:
        vel_in = demo_list(velocities, "velocities", 2)
        if len(vel_in) != len(pos):
            raise DataError(f"velocities must hold one entry per demo ({len(pos)}); got {len(vel_in)}")
        vel = [check_velocities(v, k, pos[k].shape) for k, v in enumerate(vel_in)]

    given = target is not None
    tgt = check_target(target, n) if given else np.mean([p[-1] for p in pos], axis=0)

    if target_tol is not None:
        if not (is_finite_real(target_tol) and target_tol >= 0):
            raise InvalidInputError(f"target_tol must be a finite number >= 0 or None; got {target_tol!r}")
        _check_common_target(pos, tgt, float(target_tol), given)

    if scale is None:
        scale = max(float(np.linalg.norm(p - tgt, axis=1).max()) for p in pos)
        if scale <= 0:
            raise InvalidInputError(
                "every sample coincides with the target, so the default scale max|x - target| "
                "is 0; pass scale= explicitly"
            )
    check_scaled(pos, vel, tgt, check_scale(scale))
    return Demonstrations(tuple(pos), tuple(vel), tuple(tim), tgt, scale, name, check_units(units))

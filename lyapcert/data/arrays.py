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

#: A sample farther from the target, or faster, than this many times the data's typical
#: distance or speed (their 90th percentile) is refused as an outlier (:func:`from_arrays`).
OUTLIER_RATIO = 1e6

#: Smallest accepted extent of the positions around the target (largest ``|x_i - target_i|``):
#: below it squared distances underflow float64 (``(1e-150)^2 = 1e-300``).
MIN_EXTENT = 1e-150

#: How many offending demos or samples an error message lists (it says how many there are).
SHOWN = 3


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
                raise DimensionError(f"a single times vector needs demos of equal length; got lengths {lengths}")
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
    """Raise DataError if a demo ends farther than ``target_tol * max |x - target|`` from
    ``target``: one line naming how many demos do, the first few, and the fixes (the
    ``--target-tol`` that would accept them all)."""
    extent = max(float(np.linalg.norm(p - target, axis=1).max()) for p in pos)
    tol = target_tol * extent
    ends = np.array([float(np.linalg.norm(p[-1] - target)) for p in pos])
    bad = np.flatnonzero(ends > tol)
    if not bad.size:
        return
    shown = [
        f"demo {k} ends at distance {ends[k]:.4g}" + (f" ({ends[k] / tol:.3g}x the tolerance)" if tol > 0 else "")
        for k in bad[:SHOWN]
    ]
    more = f", ... ({bad.size - SHOWN} more)" if bad.size > SHOWN else ""
    origin = "given target" if given else "target (mean of the final points)"
    raise DataError(
        f"the demos do not share a common {origin} {np.array2string(target, precision=4, threshold=8)}: "
        f"{bad.size} of {len(pos)} end farther than the tolerance {tol:.4g} = target_tol {target_tol:g} x data extent "
        f"{extent:.4g}; {'; '.join(shown)}{more}. Give the target (lyapcert fit --target "
        f"X,Y,...; Python target=), raise the tolerance (--target-tol {_above(ends.max() / extent)} accepts them all; "
        f"target_tol=), or drop those demos from the data (Python: Demonstrations.subset)"
    )


def _above(x: float) -> str:
    """A short decimal a little above ``x`` (a tolerance that accepts ``x``)."""
    return f"{float(f'{x * 1.01:.2g}'):g}" if float(f"{x * 1.01:.2g}") > x else f"{x * 1.1:.3g}"


def _check_extent(pos: list[np.ndarray], target: np.ndarray, scale_given: bool) -> None:
    """InvalidInputError for positions whose extent around the target is 0 (without an
    explicit scale) or below :data:`MIN_EXTENT` (their squares underflow float64)."""
    extent = max(float(np.abs(p - target).max()) for p in pos)
    if extent == 0 and not scale_given:
        raise InvalidInputError(
            "every sample coincides with the target, so the data have no extent and no default scale "
            "(max |x - target| = 0): check the data; if that is intended, give the scale (store a 'scale' "
            "entry in the .npz file, or in Python pass scale= explicitly)"
        )
    if 0 < extent < MIN_EXTENT:
        raise InvalidInputError(
            f"the positions lie within {extent:.3g} of the target (largest |x_i - target_i|), too close to 0 for "
            f"float64 (distances square to below 1e-300 and underflow; at least {MIN_EXTENT:g} is needed): store "
            f"them in a smaller length unit, e.g. multiplied by {10.0 ** -np.floor(np.log10(extent)):.0e}"
        )


def _check_outliers(pos: list[np.ndarray], vel: list[np.ndarray], target: np.ndarray) -> None:
    """InvalidInputError naming the samples whose distance from the target or whose speed is
    more than :data:`OUTLIER_RATIO` times the data's typical one (the 90th percentile over all
    samples): a stray entry such as a velocity of 1e149 among speeds of 1 trains to a loss of
    1e295 and ruins the fit without a word."""
    for what, arrays, origin in (("distance from the target", pos, target), ("speed", vel, 0.0)):
        mags = [np.linalg.norm(a - origin, axis=1) for a in arrays]
        typical = float(np.percentile(np.concatenate(mags), 90))
        if typical <= 0:
            continue
        hits = [
            (k, int(i), float(m[i])) for k, m in enumerate(mags) for i in np.flatnonzero(m > OUTLIER_RATIO * typical)
        ]
        if hits:
            shown = "; ".join(f"demo {k} sample {i}: {v:.4g}" for k, i, v in hits[:SHOWN])
            more = f"; ... ({len(hits) - SHOWN} more)" if len(hits) > SHOWN else ""
            raise InvalidInputError(
                f"{len(hits)} sample(s) have a {what} more than {OUTLIER_RATIO:g} times the data's typical one "
                f"({typical:.4g}, the 90th percentile): {shown}{more}; correct or remove them in the data (a unit "
                f"mix-up or a corrupt entry?)"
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

    Refused besides shapes and values (InvalidInputError): positions whose extent around the
    target is below :data:`MIN_EXTENT` (or 0 without ``scale``), and outliers: a sample whose
    distance from the target or whose speed exceeds :data:`OUTLIER_RATIO` times the data's
    typical one (the message names the demo and the sample).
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
    tgt = check_target(target, pos[0].shape[1]) if given else np.mean([p[-1] for p in pos], axis=0)
    _check_extent(pos, tgt, scale is not None)
    _check_outliers(pos, vel, tgt)

    if target_tol is not None:
        if not (is_finite_real(target_tol) and target_tol >= 0):
            raise InvalidInputError(f"target_tol must be a finite number >= 0 or None; got {target_tol!r}")
        _check_common_target(pos, tgt, float(target_tol), given)

    if scale is None:
        scale = max(float(np.linalg.norm(p - tgt, axis=1).max()) for p in pos)
    check_scaled(pos, vel, tgt, check_scale(scale))
    return Demonstrations(tuple(pos), tuple(vel), tuple(tim), tgt, scale, name, check_units(units))

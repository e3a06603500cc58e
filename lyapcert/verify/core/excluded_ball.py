"""The radius ``r_min`` of the open ball around the target that the verifiers leave out: one
rule for :func:`~lyapcert.verify.certify`, :func:`~lyapcert.verify.audit` and the sublevel-set
entry points (:func:`~lyapcert.verify.certify_sublevel`, :func:`~lyapcert.verify.largest_sublevel`).

``r_min`` is a finite real number (``True`` is not a radius, nor is ``"0.1"``), ``> 0``, and
less than the box's radius ``R`` (its farthest point from the target) by the verifiers' relative
margin (:data:`~lyapcert.verify.core.norms.MARGIN`): a ball that covers the box leaves nothing to
search, and a certificate of the empty set would read "certified". A sublevel set needs more,
the cube ``[-r_min, r_min]^n`` inside the box (``ball_inside``); the audit needs less noise,
``r_min >= 1e-12 R`` (``min_ratio``). Left out (None), ``r_min`` is 0.01 x the box's diameter.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...errors import InvalidInputError
from ...options import Real, refusal
from .norms import MARGIN, row_norms, scaled_diameter

#: What a default ``r_min`` is, as the reports say it.
DEFAULT_RULE = "default: 0.01 x box diameter"
#: ``r_min`` declared once (:mod:`lyapcert.options`): what every verifier accepts before the box
#: is known; :func:`checked_r_min` adds the rules against the box.
R_MIN = Real(
    "r_min",
    None,
    optional=True,
    above=0,
    refused="r_min must be a finite number > 0 (the radius of the ball left out around the target)",
    help="radius of the excluded ball around the target, in model coordinates (default 0.01 x box "
    "diameter); less than the box's radius (its farthest point from the target)",
)


def box_radius(lo: np.ndarray, hi: np.ndarray) -> float:
    """``R = max |x|`` over the box ``[lo, hi]`` (its farthest corner), without overflow."""
    far = np.maximum(np.abs(np.asarray(lo, float)), np.abs(np.asarray(hi, float)))
    return float(row_norms(far[None, :])[0])


def as_radius(r_min: Any) -> float | None:
    """``r_min`` as a float when it is a real number that float64 holds finitely (an ``int``,
    ``float`` or numpy scalar; not a ``bool``), else None."""
    if isinstance(r_min, (bool, np.bool_)) or not isinstance(r_min, (int, float, np.integer, np.floating)):
        return None
    try:
        value = float(r_min)
    except OverflowError:  # an int beyond float64
        return None
    return value if math.isfinite(value) else None


def checked_r_min(
    r_min: Any,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    ball_inside: bool = False,
    min_ratio: float = 0.0,
    fix: str = "give a smaller r_min",
) -> tuple[float, str]:
    """``(r_min, rule)``: the given ``r_min`` checked against the box ``[lo, hi]``, or the default
    (``rule`` says which). Raises :class:`~lyapcert.errors.InvalidInputError` naming the value,
    the bound and the fix (``fix``: what the caller's user should do)."""
    if r_min is None:
        value, rule = scaled_diameter(lo, hi, 0.01), DEFAULT_RULE
        if not value > 0:
            raise InvalidInputError(
                f"the default r_min (0.01 x the box diameter) underflows to 0 for the box "
                f"{np.asarray(lo).tolist()} .. {np.asarray(hi).tolist()}; give r_min"
            )
    else:
        given, rule = as_radius(r_min), "given"
        if given is None or not R_MIN.admits(r_min):
            raise refusal(R_MIN, r_min, "the verifier")
        value = given
    radius = box_radius(lo, hi)
    if not value <= radius * (1.0 - MARGIN):
        raise InvalidInputError(
            f"r_min {value:.4g} is not less than the box's radius {radius:.4g} (its farthest point from the target): "
            f"the excluded ball |x| < r_min covers the whole box and leaves nothing to search; {fix}"
        )
    if ball_inside and not (np.all(np.asarray(lo) < -value) and np.all(np.asarray(hi) > value)):
        raise InvalidInputError(
            f"the cube [-r_min, r_min]^n around the target (r_min = {value:.4g}) must lie inside the box "
            f"lo = {np.asarray(lo).tolist()}, hi = {np.asarray(hi).tolist()}: a sublevel set is certified around the "
            f"target (the origin); {fix}"
        )
    if value < min_ratio * radius:
        raise InvalidInputError(
            f"r_min {value:.4g} is below {min_ratio:g} x the box's radius {radius:.4g}: the local positivity shells "
            f"down to r_min/100 would lie where V is rounding noise next to V(0); "
            f"give r_min >= {min_ratio * radius:.3g}"
        )
    return value, rule

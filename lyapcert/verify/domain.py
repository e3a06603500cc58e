"""The region a certificate is checked on: a box of the state space in model coordinates."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import DimensionError, InvalidInputError


def domain_from_demos(demos: Any, margin: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """The audit box of a model trained on ``demos``: their bounding box in the scaled
    (training) coordinates, pushed out by ``margin`` times its width on each side."""
    return demos.bounding_box(scaled=True, margin=margin)


def resolve_domain(domain: Any, n: int, energy: Any, field: Any) -> tuple[np.ndarray, np.ndarray, str]:
    """``(lo, hi, rule)``: the box ``domain`` names for an ``n``-dimensional energy and field.

    ``domain`` is ``(lo, hi)``, an object with ``bounding_box`` (demonstrations: their box with a
    10% margin, see :func:`domain_from_demos`), or ``None`` (the demonstrations the field or the
    energy carries). ``rule`` says which, for the report.
    """
    if domain is None:
        for obj in (field, energy):
            demos = getattr(obj, "demos", None)
            if demos is not None and hasattr(demos, "bounding_box"):
                lo, hi = domain_from_demos(demos)
                return lo, hi, f"bounding box of the demonstrations {getattr(demos, 'name', '')!r} (margin 0.1)"
        raise InvalidInputError(
            "audit needs a domain: pass domain=(lo, hi), a box of the state space in the model's coordinates, "
            "or domain=lyapcert.verify.domain_from_demos(demos) for a model trained on demos "
            "(neither the energy nor the field carries data to take it from)"
        )
    if hasattr(domain, "bounding_box"):
        lo, hi = domain_from_demos(domain)
        return lo, hi, f"bounding box of the demonstrations {getattr(domain, 'name', '')!r} (margin 0.1)"
    try:
        lo, hi = (np.asarray(b, dtype=float).reshape(-1) for b in domain)
    except (TypeError, ValueError):
        raise InvalidInputError(f"domain must be a box (lo, hi) of two arrays of length {n}; got {domain!r}") from None
    if lo.shape != (n,) or hi.shape != (n,):
        raise DimensionError(f"domain (lo, hi) must hold two arrays of length {n}; got shapes {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InvalidInputError("domain bounds must be finite")
    if np.any(hi <= lo):
        raise InvalidInputError(f"domain needs lo < hi on every axis; got lo = {lo.tolist()}, hi = {hi.tolist()}")
    return lo, hi, "given"

"""The region a certificate is checked on: a box of the state space in model coordinates.

**One box convention.** A box is ``(lo, hi)``: two arrays of length ``n``, the lower corner
then the upper corner (``domain=([-1, -1], [1, 1])``). Also accepted, because they cannot be
misread: a :class:`Box` (``Box(lo, hi)``, or ``Box.from_axes([(lo_1, hi_1), ...])`` for
per-axis pairs, named as such), a ``scipy.optimize.Bounds`` (its ``lb`` and ``ub``), a pair
of 1-D arrays ``(lo, hi)`` as code computes them, and demonstrations (their bounding box with
a 10% margin). Numbers nested by hand that read as a valid box both as ``(lo, hi)`` and as
per-axis pairs, the two boxes being different (``[(-1, 1), (0.5, 2)]`` in 2-D), are refused
with a message showing both spellings; so is a list of ``n`` per-axis pairs in ``n != 2``
dimensions that is not named with :meth:`Box.from_axes`.
The CLI's ``--box LO_1,...,LO_n,HI_1,...,HI_n`` is the same convention, flattened.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ...errors import DimensionError, InvalidInputError


class Box(NamedTuple):
    """An axis-aligned box ``[lo_1, hi_1] x ... x [lo_n, hi_n]``; unpacks as ``lo, hi``."""

    lo: Any
    hi: Any

    @classmethod
    def from_axes(cls, pairs: Sequence[Sequence[float]]) -> Box:
        """The box of per-axis ``(lo_i, hi_i)`` pairs (the form of ``scipy.optimize.minimize``'s ``bounds``)."""
        try:
            a = np.asarray(pairs, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"Box.from_axes needs a sequence of (lo, hi) pairs; got {pairs!r}") from None
        if a.ndim != 2 or a.shape[1] != 2:
            raise DimensionError(f"Box.from_axes needs n pairs (lo_i, hi_i), an (n, 2) array; got shape {a.shape}")
        return cls(a[:, 0].copy(), a[:, 1].copy())


class SublevelSet(NamedTuple):
    """The domain ``{x in within : V(x) <= c}`` of a sublevel-set certificate: ``c`` a level of the
    certified energy ``V``, ``within`` a box in any accepted form (module docstring). Given as
    ``certify_sublevel(V, f, SublevelSet(c, within=box))`` (:mod:`lyapcert.verify.sublevel.proof`)."""

    c: float
    within: Any


def _valid(lo: np.ndarray, hi: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo))


def _two_arrays(domain: Any) -> bool:
    """``(lo, hi)`` given as two array objects (what code computes), not as nested numbers."""
    return (
        isinstance(domain, (tuple, list))
        and len(domain) == 2
        and all(hasattr(b, "shape") and getattr(b, "ndim", 0) == 1 for b in domain)
    )


def _corners(domain: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` of a box given in one of the accepted forms (module docstring)."""
    if isinstance(domain, Box):
        return tuple(np.asarray(b, dtype=float).reshape(-1) for b in domain)  # type: ignore[return-value]
    if hasattr(domain, "lb") and hasattr(domain, "ub"):  # scipy.optimize.Bounds
        lo, hi = (np.broadcast_to(np.asarray(b, dtype=float), (n,)).copy() for b in (domain.lb, domain.ub))
        return lo, hi
    try:
        a = np.asarray(domain, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"domain must be a box (lo, hi) of two arrays of length {n}; got {domain!r}") from None
    if a.shape == (n, 2) and n != 2:
        raise InvalidInputError(
            f"domain looks like {n} per-axis (lo, hi) pairs; the convention is (lo, hi), two arrays of length {n}. "
            f"Write domain=Box.from_axes({a.tolist()}) for per-axis pairs, "
            f"or domain=({a[:, 0].tolist()}, {a[:, 1].tolist()})"
        )
    if a.shape != (2, n):
        raise DimensionError(f"domain (lo, hi) must hold two arrays of length {n}; got an array of shape {a.shape}")
    lo, hi = a[0].copy(), a[1].copy()
    if (
        n == 2
        and not _two_arrays(domain)
        and _valid(lo, hi)
        and _valid(a[:, 0], a[:, 1])
        and not (np.array_equal(lo, a[:, 0]) and np.array_equal(hi, a[:, 1]))
    ):
        raise InvalidInputError(
            f"domain {a.tolist()} is ambiguous: as (lo, hi) it is the box lo = {lo.tolist()}, hi = {hi.tolist()}; as "
            f"per-axis pairs it is lo = {a[:, 0].tolist()}, hi = {a[:, 1].tolist()}. Write Box(lo={lo.tolist()}, "
            f"hi={hi.tolist()}) or Box.from_axes({a.tolist()}) (lyapcert.verify.Box)"
        )
    return lo, hi


def domain_from_demos(demos: Any, margin: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """The audit box of a model trained on ``demos``: their bounding box in the scaled
    (training) coordinates, pushed out by ``margin`` times its width on each side."""
    return demos.bounding_box(scaled=True, margin=margin)


def resolve_domain(domain: Any, n: int, energy: Any, field: Any) -> tuple[np.ndarray, np.ndarray, str]:
    """``(lo, hi, rule)``: the box ``domain`` names for an ``n``-dimensional energy and field.

    ``domain`` is a box in one of the forms of the module docstring, an object with
    ``bounding_box`` (demonstrations: their box with a 10% margin, see
    :func:`domain_from_demos`), or ``None`` (the demonstrations the field or the energy
    carries). ``rule`` says which, for the report.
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
    lo, hi = _corners(domain, n)
    if lo.shape != (n,) or hi.shape != (n,):
        raise DimensionError(
            f"domain (lo, hi) must hold two arrays of length {n}; got shapes {lo.shape} and {hi.shape}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InvalidInputError("domain bounds must be finite")
    if np.any(hi <= lo):
        raise InvalidInputError(f"domain needs lo < hi on every axis; got lo = {lo.tolist()}, hi = {hi.tolist()}")
    check_magnitude(lo, hi, energy)
    return lo, hi, "given"


#: The audit's far shell lies up to this factor beyond the box (``far_factor``).
FAR_SHELL_ROOM = 10.0


def magnitude_limit(energy: Any) -> float:
    """The largest ``max_i |x_i|`` of a box the verifiers accept for a lyapcert energy:
    ``sqrt(far_threshold) / 10``; ``inf`` for an energy given as a CasADi Function or a callable.

    The audit's searches, the CasADi twin and the interval bounds evaluate a lyapcert energy's
    ordinary formulas, which are finite up to its ``far_threshold`` (``2^(768/p)`` for
    ``V ~ |x|^p``); the guard ``G = gamma V^2 / |x|^2`` squares ``V`` (hence the square root),
    and the far shell of the audit lies up to 10x beyond the box. For a quadratic that is
    ``2^192 / 10 ~ 6e56``, for REF in 2-D ``2^128 / 10 ~ 3.4e37``: far beyond any data, and
    all of R^n is :func:`lyapcert.verify.certify_global`'s. A user's own function is taken at
    any scale: the interval bounds treat an overflow as "not proved", never as a proof.
    """
    threshold = getattr(energy, "far_threshold", None)
    if threshold is None:
        return math.inf
    return math.sqrt(float(threshold)) / FAR_SHELL_ROOM


def check_magnitude(lo: np.ndarray, hi: np.ndarray, energy: Any) -> None:
    """InvalidInputError if the box reaches beyond :func:`magnitude_limit`, where the
    verifiers' float64 arithmetic would overflow (and a search would see NaN, not a proof)."""
    limit = magnitude_limit(energy)
    reach = float(max(np.abs(lo).max(), np.abs(hi).max()))
    if reach > limit:
        raise InvalidInputError(
            f"the domain reaches max_i |x_i| = {reach:.3g}, beyond {limit:.3g}, where the verifiers' float64 "
            f"arithmetic for {type(energy).__name__} overflows; give a box within [-{limit:.3g}, {limit:.3g}] on "
            "every axis (for all of R^n use lyapcert.verify.certify_global)"
        )

"""The check that a network rebuilt as CasADi computes what its source computes.

:func:`~lyapcert.verify.from_torch` and :func:`~lyapcert.verify.from_onnx` rebuild a network
node by node; before the verifiers may use the result, it is evaluated beside its source (the
torch module, ONNX Runtime) at random points of a box and refused where a row differs by more
than ``rtol (|reference| + scale)``, ``scale`` being the largest ``|reference|`` of that output
over the points (NaN agrees with NaN only, an infinity with the same infinity).

This check is a sample, not a proof: a misread op whose effect vanishes on the sampled box
(a term multiplied by a ReLU that is off there, an ``alpha`` applied to a column that is zero
there) passes it. The argument that the rebuilt function is the source's is the op-by-op
reading against each op's definition (the ONNX schema of every attribute and input, torch's
signature of every argument), which the converters' tests check op by op; the sample catches
what that reading missed on the box it is given. So the box should be the one the function
is certified on: pass it as ``check_box``, or call :func:`recheck` with the certification
box before certifying.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

#: The attribute under which a converted function carries its own check (see :func:`recheck`).
RECHECK_ATTRIBUTE = "lyapcert_recheck"


def sample_box(dim: int, check_box: Any, n: int, seed: int) -> np.ndarray:
    """``max(n, 1)`` points ``(n, dim)`` drawn uniformly from ``check_box = (lo, hi)``
    (default ``[-1, 1]^dim``) with ``numpy.random.default_rng(seed)``."""
    lo, hi = (-np.ones(dim), np.ones(dim)) if check_box is None else (np.asarray(b, dtype=float) for b in check_box)
    return np.random.default_rng(seed).uniform(lo, hi, size=(max(int(n), 1), dim))


def first_mismatch(reference: np.ndarray, rebuilt: np.ndarray, rtol: float) -> int | None:
    """The index of the first row where ``rebuilt`` differs from ``reference`` (both
    ``(points, outputs)``) beyond the module docstring's tolerance, or None when none does."""
    finite = np.where(np.isfinite(reference), np.abs(reference), np.nan)
    scale = np.nanmax(np.vstack([finite, np.zeros((1, reference.shape[1]))]), axis=0) + 1e-300
    with np.errstate(invalid="ignore"):
        close = (np.abs(reference - rebuilt) <= rtol * (np.abs(reference) + scale)) | (reference == rebuilt)
    close |= np.isnan(reference) & np.isnan(rebuilt)
    bad = np.flatnonzero(~close.all(axis=1))
    return int(bad[0]) if bad.size else None


def attach_recheck(fn: Any, check: Callable[..., None]) -> Any:
    """``fn`` carrying ``check(box, n=..., seed=...)``, its conversion check on another box."""
    setattr(fn, RECHECK_ATTRIBUTE, check)
    return fn


def recheck(fn: Any, box: Any, points: int = 1024, seed: int = 1) -> bool:
    """Re-run the conversion check of a function made by ``from_torch`` / ``from_onnx`` at
    ``points`` random points of ``box = (lo, hi)`` (the box it is about to be certified on).

    Returns True when ``fn`` carries a check (and it passed), False when it carries none (a
    function built otherwise: nothing to do).

    Raises:
        InvalidInputError: the rebuilt function differs from its source at a point of ``box``.
    """
    check = getattr(fn, RECHECK_ATTRIBUTE, None)
    if check is None:
        return False
    check(box, n=points, seed=seed)
    return True

"""The sublevel search's sum-of-squares routes for an SOS energy: ``V`` on the box's faces
(condition 2) and the guard of lyapcert's field on the whole box (condition 1).

**The faces.**
For an SOS energy ``V = m^T Q m`` the interval bounds on a face of an ``n``-D box are those of
a degree-``2d`` polynomial on an ``(n - 1)``-D box, and they are loose past three dimensions:
the 8-D SOS default's faces were bounded at ``-0.21`` after 150 s of bisection, while ``V`` sampled
on them stays above ``0.026``, so no sublevel set could be proved. Here each of the ``2 n``
faces gets, once, before the search, a proved lower bound
(:func:`~lyapcert.verify.core.putinar.putinar_lower_bound`: a Putinar certificate with the
solver's Gram matrices made positive semidefinite by construction and the residual bounded in
exact rational arithmetic), and every face box of that face starts with it as its lower bound
of ``V`` (:func:`apply_floors`): a bound that holds on the whole face holds on every part of it,
and the search keeps the larger of it and the interval bound of each part.

**The guard** (:func:`guard_certificate`). For lyapcert's projected field with the relative
guard ``G = gamma V^2 / |x|^2`` on a box holding the target, one certificate
(:func:`~lyapcert.verify.core.putinar.euler_margin`) proves ``x . gradV > sqrt(gamma) V`` on all
of the box minus the target; with ``V > 0`` there (``Q`` positive definite), ``|gradV|^2 > G``,
so Eq. 9 gives ``Vdot <= -rho < 0``: condition 1 on every interior box at once, as the global
route does on all of ``R^n`` (:mod:`lyapcert.verify.sublevel.proof`). In 8-D the engine's boxes
cannot show it near the target (``V``'s interval bounds of a box next to the origin stay below
0 after 38 000 boxes), while one SDP of 45 + 8 x 8 Gram entries does (a few seconds).

Only an exact SOS family with a positive definite float64 ``Q`` is trusted to be the polynomial
``m^T Q m`` its twin evaluates (:func:`~lyapcert.verify.globally.families.declares_gram_bound`).
"""

from __future__ import annotations

import dataclasses
import time
from fractions import Fraction
from typing import Any

import numpy as np

from ...energies.base import numpy_weights
from ...errors import InvalidInputError
from ..core.problem import Problem
from ..core.putinar import EulerMargin, PutinarBound, euler_margin, gram_polynomial, putinar_lower_bound
from ..globally.families import declares_gram_bound
from .boxes import LevelBoxes

#: ``route_counts`` code of the interior leaves whose condition 1 the guard's certificate proved.
ROUTE_GUARD_SOS = 101


@dataclasses.dataclass(frozen=True)
class FaceFloor:
    """``V >= bound.lower`` on the face ``x_axis = value`` of the box (a proof, :class:`PutinarBound`)."""

    axis: int
    value: float
    bound: PutinarBound

    def describe(self) -> str:
        b = self.bound
        return (
            f"x{self.axis + 1} = {self.value:g}: V >= {b.lower:.6g} (solver {b.proposed:.6g}, exact residual "
            f"<= {b.residual:.2g}, {b.seconds:.2f} s)"
        )


def use_face_sos(choice: Any, energy: Any, n: int) -> bool:
    """Whether the faces get sum-of-squares bounds: ``True`` requires an energy the certificate
    can be trusted for (else an error), ``"auto"`` takes it for such an energy past two
    dimensions (a 2-D box's faces are segments, where bisection is exact enough)."""
    trusted = declares_gram_bound(energy)
    if choice is True and not trusted:
        raise InvalidInputError(
            "face_sos=True needs an exact lyapcert SOS energy with a positive definite float64 Gram matrix "
            f"(the polynomial its twin evaluates); got {type(energy).__name__}"
        )
    return bool(trusted and (choice is True or (choice == "auto" and n >= 3)))


def sos_face_floors(energy: Any, lo: np.ndarray, hi: np.ndarray) -> list[FaceFloor]:
    """The proved lower bound of ``V`` on each of the ``2 n`` faces of ``[lo, hi]``."""
    poly = gram_polynomial(energy.exponents, numpy_weights(energy.Q))
    out = []
    for axis in range(lo.size):
        for value in (lo[axis], hi[axis]):
            a, b = lo.copy(), hi.copy()
            a[axis] = b[axis] = value
            out.append(FaceFloor(axis, float(value), putinar_lower_bound(poly, a, b)))
    return out


def apply_floors(faces: LevelBoxes, floors: list[FaceFloor]) -> None:
    """Raise each face box's ``v_lo`` to its face's floor (in place): a face box of ``x_i = v``
    has ``lo_i = hi_i = v``; one lying on two faces (an edge) takes the larger floor."""
    for f in floors:
        on = (faces.lo[:, f.axis] == f.value) & (faces.hi[:, f.axis] == f.value) & faces.face
        faces.v_lo[on] = np.maximum(faces.v_lo[on], f.bound.lower)


def guard_certificate(choice: Any, prob: Problem, eq9: bool, lo: np.ndarray, hi: np.ndarray) -> EulerMargin | None:
    """The certificate that the relative guard is inactive on the box minus the target (module
    docstring), or ``None`` where it is not tried: ``choice`` (``True``, ``False``, ``"auto"``: for
    an exact SOS energy past 2-D), on the Eq. 9 route (``eq9``) with the relative guard, the box
    holding the target. ``True`` where it cannot apply is an error."""
    trusted = declares_gram_bound(prob.energy)
    relative = eq9 and prob.guard is not None and prob.guard.mode == "relative"
    holds_target = bool(np.all(lo <= 0) and np.all(hi >= 0))
    if choice is True and not (trusted and relative and holds_target):
        raise InvalidInputError(
            "guard_sos=True needs an exact lyapcert SOS energy with a positive definite float64 Gram matrix, "
            "lyapcert's projected field on it with the relative guard (route eq9), and a box holding the target; "
            f"got energy {type(prob.energy).__name__}, route eq9 {eq9}, guard "
            f"{prob.guard.mode if prob.guard else None}, box holding the target {holds_target}"
        )
    if not (trusted and relative and holds_target) or choice is False or (choice == "auto" and lo.size < 3):
        return None
    assert prob.guard is not None
    poly = gram_polynomial(prob.energy.exponents, numpy_weights(prob.energy.Q))
    return euler_margin(poly, prob.guard.value, lo, hi)


def describe_guard(cert: EulerMargin) -> str:
    """The report's note on :func:`guard_certificate`'s result."""
    what = "proved" if cert.proved else "not proved"
    return (
        f"guard by a sum-of-squares certificate ({what}): x . gradV - kappa V >= {cert.margin:.4g} |x|_inf^2 on the "
        f"box, kappa = {float(cert.kappa):.6g} >= sqrt(gamma) (solver delta {cert.proposed:.4g}, exact residual "
        f"<= {cert.residual:.2g}, {cert.seconds:.2f} s)"
        + ("; so |gradV|^2 > gamma V^2 / |x|^2 and Vdot <= -rho < 0 on the box minus the target" if cert.proved else "")
    )


def inner_box_volume(
    energy: Any, c: float, lo: np.ndarray, hi: np.ndarray, steps: int = 8
) -> tuple[float, tuple[np.ndarray, np.ndarray] | None]:
    """A proved lower bound of the volume of ``{x in [lo, hi] : V(x) <= c}`` for an SOS energy:
    the volume of the largest box ``B_s = [-s w, s w] cap [lo, hi]`` found (``w_i = Q_ii^-1/2``,
    the axes of ``V``'s quadratic part; ``s`` by bisection, ``steps`` certificates) on which
    ``c - V >= 0`` is proved by :func:`~lyapcert.verify.core.putinar.putinar_lower_bound`, so
    ``B_s`` lies in the set. Returns ``(volume, B_s)``; ``(0, None)`` where none is proved."""
    poly = gram_polynomial(energy.exponents, numpy_weights(energy.Q))
    minus = {g: -v for g, v in poly.items()}
    zero = tuple([0] * lo.size)
    minus[zero] = minus.get(zero, Fraction(0)) + Fraction(float(c))
    Q = numpy_weights(energy.Q)
    w = 1.0 / np.sqrt(np.maximum(np.diag(Q)[: lo.size], 1e-300))
    s_lo, s_hi, best, box = 0.0, float(np.sqrt(c)), 0.0, None
    for _ in range(steps):
        s = 0.5 * (s_lo + s_hi)
        a, b = np.maximum(-s * w, lo), np.minimum(s * w, hi)
        if putinar_lower_bound(minus, a, b).lower >= 0:
            s_lo, best, box = s, float(np.prod(b - a)), (a, b)
        else:
            s_hi = s
    return best, box


def sos_routes(
    prob: Problem, opt: dict[str, Any], eq9: bool, inner: LevelBoxes, faces: LevelBoxes, timings: dict
) -> tuple[list[FaceFloor], EulerMargin | None]:
    """The sum-of-squares routes for an SOS energy (module docstring): the faces' floors, applied to
    the face boxes, and the guard's certificate, which proves condition 1 on every interior box."""
    t0 = time.perf_counter()
    lo, hi = inner.lo.min(axis=0), inner.hi.max(axis=0)
    floors = sos_face_floors(prob.energy, lo, hi) if use_face_sos(opt["face_sos"], prob.energy, prob.n) else []
    apply_floors(faces, floors)
    guard = guard_certificate(opt["guard_sos"], prob, eq9, lo, hi)
    if guard is not None and guard.proved:  # condition 1 on the box minus the target
        inner.pos[:], inner.dec[:], inner.route[:] = True, True, ROUTE_GUARD_SOS
    timings["sos"] = time.perf_counter() - t0
    return floors, guard

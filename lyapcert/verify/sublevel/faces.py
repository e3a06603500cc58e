"""Lower bounds of ``V`` on the faces of the box by sum-of-squares certificates (condition 2).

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

Only an exact SOS family with a positive definite float64 ``Q`` is trusted to be the polynomial
``m^T Q m`` its twin evaluates (:func:`~lyapcert.verify.globally.families.declares_gram_bound`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ...energies.base import numpy_weights
from ...errors import InvalidInputError
from ..core.putinar import PutinarBound, gram_polynomial, putinar_lower_bound
from ..globally.families import declares_gram_bound
from .boxes import LevelBoxes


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

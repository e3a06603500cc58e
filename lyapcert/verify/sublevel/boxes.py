"""The boxes of the sublevel-set search (:mod:`lyapcert.verify.sublevel.search`), in one structure.

A :class:`LevelBoxes` holds one row per box ``[lo, hi]``: its corners and depth, whether it is
part of the domain box's boundary (a *face* box: zero width along one axis), the last bounds
of ``V`` on it and which conditions are proved on all of it. The interior boxes tile the
domain box ``X``; the face boxes tile its boundary ``dX`` (:func:`initial_boxes`). As in
:class:`~lyapcert.verify.core.boxes.Boxes`, :meth:`LevelBoxes.bisect` cuts each box across its
widest side into two halves whose union is the box (a face is never cut across its zero
width), and the halves inherit what was known on the parent (bounds and proofs hold on every
part of a box).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..core.boxes import BoxRows


@dataclasses.dataclass
class LevelBoxes(BoxRows):
    """Boxes, one per row, with what the sublevel search knows on each.

    Attributes:
        lo, hi: ``(B, n)`` corners.
        depth: ``(B,)`` bisections from the initial grid's parent box.
        face: ``(B,)`` a box of the boundary ``dX`` (``lo == hi`` on one axis).
        v_lo, v_hi: ``(B,)`` proved bounds of ``V`` on the box (``-inf`` / ``inf``: none yet).
        pos, dec: ``(B,)`` ``V > 0`` / ``Vdot < 0`` proved on the whole box (interior boxes).
        route: ``(B,)`` int8 code of the bound that proved ``Vdot < 0`` (0: not proved).
    """

    face: np.ndarray
    v_lo: np.ndarray
    v_hi: np.ndarray
    pos: np.ndarray
    dec: np.ndarray
    route: np.ndarray

    @classmethod
    def new(cls, lo: np.ndarray, hi: np.ndarray, face: bool) -> LevelBoxes:
        """Boxes ``[lo, hi]`` (rows) at depth 0 with nothing known."""
        B = lo.shape[0]
        return cls(
            lo=np.array(lo, dtype=float),
            hi=np.array(hi, dtype=float),
            depth=np.zeros(B, dtype=np.int16),
            face=np.full(B, face),
            v_lo=np.full(B, -np.inf),
            v_hi=np.full(B, np.inf),
            pos=np.zeros(B, dtype=bool),
            dec=np.zeros(B, dtype=bool),
            route=np.zeros(B, dtype=np.int8),
        )

    def volumes(self) -> np.ndarray:
        """Box volumes (0 for face boxes)."""
        return np.prod(self.hi - self.lo, axis=1)


def initial_boxes(lo: np.ndarray, hi: np.ndarray, count: int) -> tuple[LevelBoxes, LevelBoxes]:
    """The domain box ``[lo, hi]`` cut into about ``count`` interior boxes, and its ``2 n``
    faces cut into about ``count / 2`` boxes in all (by bisecting the widest side, as the
    search does); a face ``x_i = lo_i`` or ``x_i = hi_i`` is a box with ``lo = hi`` on axis ``i``."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    n = lo.size
    inner = _split(LevelBoxes.new(lo[None, :], hi[None, :], face=False), count)
    f_lo, f_hi = [], []
    for i in range(n):
        for value in (lo[i], hi[i]):
            a, b = lo.copy(), hi.copy()
            a[i] = b[i] = value
            f_lo.append(a)
            f_hi.append(b)
    faces = LevelBoxes.new(np.array(f_lo), np.array(f_hi), face=True)
    if n > 1:
        faces = _split(faces, max(count // 2, 2 * n))
    return inner, faces


def _split(boxes: LevelBoxes, count: int) -> LevelBoxes:
    """``boxes`` bisected breadth-first while their number stays ``<= count``; depth 0 again."""
    while 2 * len(boxes) <= count:
        boxes = boxes.bisect()
    boxes.depth[:] = 0
    return boxes

"""The boxes of :func:`lyapcert.verify.certify`'s branch and bound, in one structure.

A :class:`Boxes` holds one row per axis-aligned box ``[lo, hi]`` of ``R^n``: its corners, its
depth and what is known on it (the conditions proved, by which bound, the last bounds seen).
Every operation keeps the rows of all fields aligned: ``take`` selects rows, ``bisect`` cuts
each box in two halves whose union is the box (so the leaves of the search always tile the
domain), ``concat`` joins sets; they are :class:`Rows`' and :class:`BoxRows`', shared with
the sublevel search's boxes and the global search's cells. :class:`BoxQueue` is
the first-in first-out queue of boxes waiting to be evaluated; :class:`Leaves` collects the
boxes decided for good, with their status.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np

from .branching import widest_axes
from .norms import box_far_norm, half_widths, midpoints


class Rows:
    """A batch of items, one row each, in the array fields of a dataclass subclass: what the
    searches' box sets (:class:`Boxes`, the sublevel search's ``LevelBoxes``, the global
    search's ``Cells``) share. Every operation keeps the rows of all fields aligned."""

    # what dataclasses.dataclass sets on every subclass (declared for the type checker)
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    def __len__(self) -> int:
        return getattr(self, dataclasses.fields(self)[0].name).shape[0]

    def take(self: R, rows: Any) -> R:
        """The items ``rows`` (a boolean mask, indices or a slice), every field alike."""
        return type(self)(**{f.name: getattr(self, f.name)[rows] for f in dataclasses.fields(self)})

    @classmethod
    def concat(cls: type[R], parts: Sequence[R]) -> R:
        """The rows of ``parts`` (at least one), in order."""
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(cls)})


@dataclasses.dataclass
class BoxRows(Rows):
    """Axis-aligned boxes ``[lo, hi]`` (``(B, n)`` corners) at a ``depth`` (``(B,)`` bisections),
    with whatever else a subclass knows on each box in its other fields."""

    lo: np.ndarray
    hi: np.ndarray
    depth: np.ndarray

    def widest_axes(self, scale: np.ndarray | None = None) -> np.ndarray:
        """Per box, the axis of its widest side (widths divided by ``scale`` when given)."""
        return widest_axes(self.lo, self.hi, scale)

    def bisect(self: B, axes: np.ndarray | None = None) -> B:
        """Box ``i`` cut at the midpoint of its side ``axes[i]`` (default: its widest side): the
        lower halves (rows ``i``), then the upper halves (rows ``B + i``), one level deeper.
        Both halves inherit every other field of the parent (what holds on a box holds on
        each part of it); their union is the parent."""
        axes = self.widest_axes() if axes is None else axes
        rows = np.arange(len(self))
        mid = midpoints(self.lo[rows, axes], self.hi[rows, axes])
        halves = type(self).concat([self, self])
        halves.hi[rows, axes] = mid
        halves.lo[len(self) + rows, axes] = mid
        halves.depth += 1
        return halves

    def centres(self) -> np.ndarray:
        return midpoints(self.lo, self.hi)


R = TypeVar("R", bound=Rows)
B = TypeVar("B", bound=BoxRows)


@dataclasses.dataclass
class Boxes(BoxRows):
    """Boxes ``[lo, hi]``, one per row, with what the branch and bound knows on each.

    Attributes:
        lo, hi: ``(B, n)`` corners, ``lo <= hi``.
        depth: ``(B,)`` int16: bisections from the domain.
        proved: ``(B, K)`` bool: condition ``k`` is proved on the whole box. Halves inherit
            their parent's row: what holds on a box holds on every part of it.
        routes: ``(B, K)`` int8: the code of the bound that proved condition ``k`` (0: none).
        v_lo, grad_sq_lo, vdot_hi: ``(B,)``: the last bounds seen on the box or, before it
            is evaluated, on its parent: ``V >= v_lo``, ``|gradV|^2 >= grad_sq_lo``,
            ``Vdot <= vdot_hi`` (NaN: not bounded yet).
    """

    proved: np.ndarray
    routes: np.ndarray
    v_lo: np.ndarray
    grad_sq_lo: np.ndarray
    vdot_hi: np.ndarray

    @classmethod
    def domain(cls, lo: np.ndarray, hi: np.ndarray, n_conditions: int) -> Boxes:
        """The single box ``[lo, hi]`` at depth 0, with nothing proved or bounded."""
        return cls(
            lo=np.asarray(lo, dtype=float)[None, :].copy(),
            hi=np.asarray(hi, dtype=float)[None, :].copy(),
            depth=np.zeros(1, dtype=np.int16),
            proved=np.zeros((1, n_conditions), dtype=bool),
            routes=np.zeros((1, n_conditions), dtype=np.int8),
            v_lo=np.full(1, np.nan),
            grad_sq_lo=np.full(1, np.nan),
            vdot_hi=np.full(1, np.nan),
        )

    @classmethod
    def grid(
        cls, lo: np.ndarray, hi: np.ndarray, count: int, n_conditions: int, scale: np.ndarray | None = None
    ) -> Boxes:
        """The box ``[lo, hi]`` bisected breadth-first, as the branch and bound would
        (:meth:`widest_axes` with ``scale``), into the largest power of two ``<= count`` boxes."""
        boxes = cls.domain(lo, hi, n_conditions)
        while 2 * len(boxes) <= count:
            boxes = boxes.bisect(boxes.widest_axes(scale))
        return boxes

    def volumes(self, relative_to: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Box volumes; with ``relative_to = (lo, hi)``, as fractions of that box's volume
        (computed side by side, so that it neither overflows nor underflows)."""
        w = half_widths(self.lo, self.hi)
        if relative_to is not None:
            w = w / half_widths(*relative_to)
        return np.prod(w if relative_to is not None else 2 * w, axis=1)

    def inside_ball(self, r: float) -> np.ndarray:
        """Boxes entirely inside the open ball ``|x| < r``: their farthest corner is closer than
        ``r``, by a scaled norm (:mod:`lyapcert.verify.core.norms`: no underflow below 1e-162) with a
        relative margin of 1e-9 against its rounding."""
        return box_far_norm(self.lo, self.hi) < r

    @classmethod
    def row_bytes(cls, n: int, n_conditions: int) -> int:
        """Bytes one box of ``R^n`` with ``n_conditions`` conditions holds in its arrays (corners
        ``2 x 8n``, depth 2, ``proved`` and ``routes`` one each per condition, three float64 bounds)."""
        return 16 * n + 2 + 2 * n_conditions + 24

    def contain_origin(self) -> np.ndarray:
        return np.all((self.lo <= 0) & (self.hi >= 0), axis=1)

    def mark_proved(self, k: int, rows: np.ndarray, ok: np.ndarray, route: Any) -> None:
        """Condition ``k`` is proved on the boxes ``rows[ok]`` by ``route`` (a code, or one per
        row); a box that already had it keeps the route it was proved by."""
        newly = ok & ~self.proved[rows, k]
        self.routes[rows[newly], k] = np.broadcast_to(route, ok.shape)[newly]
        self.proved[rows, k] |= ok


#: Bytes a search holds per box besides its :meth:`Boxes.row_bytes`: the second copy
#: :meth:`Leaves.collect` makes of every row, the leaf's status (1) and reason (a reference, 8)
#: and the report's per-leaf volume and masks (about 24).
HELD_OVERHEAD = 33


def held_bytes(rows: int, n: int, n_conditions: int) -> int:
    """What a search holding ``rows`` boxes of ``R^n`` (leaves and queue) takes by the time
    its report is assembled: each row's arrays twice (:meth:`Leaves.collect` concatenates
    them) plus :data:`HELD_OVERHEAD` bytes."""
    return rows * (2 * Boxes.row_bytes(n, n_conditions) + HELD_OVERHEAD)


class BoxQueue:
    """First in, first out: the boxes waiting to be evaluated, popped in batches."""

    def __init__(self) -> None:
        self._chunks: deque[Boxes] = deque()
        self.size = 0

    def push(self, boxes: Boxes) -> None:
        if len(boxes):
            self._chunks.append(boxes)
            self.size += len(boxes)

    def pop(self, m: int) -> Boxes:
        """The ``min(m, size)`` boxes that have waited longest (``size >= 1``)."""
        parts = []
        got = 0
        while self._chunks and got < m:
            chunk = self._chunks[0]
            take = min(m - got, len(chunk))
            parts.append(chunk.take(slice(0, take)))
            if take == len(chunk):
                self._chunks.popleft()
            else:
                self._chunks[0] = chunk.take(slice(take, None))
            got += take
        self.size -= got
        return Boxes.concat(parts)


class Leaves:
    """The boxes decided for good, each with a status code and (for undecided ones) a reason."""

    def __init__(self) -> None:
        self._parts: list[tuple[Boxes, int, str]] = []
        self.size = 0
        self.volume: dict[int, float] = {}  # status -> the leaves' volume (float64 products, for progress only)

    def add(self, boxes: Boxes, status: int, reason: str = "") -> None:
        if len(boxes):
            self._parts.append((boxes, status, reason))
            self.size += len(boxes)
            with np.errstate(over="ignore", invalid="ignore"):  # huge boxes: an infinite volume, progress only
                self.volume[status] = self.volume.get(status, 0.0) + float(np.prod(boxes.hi - boxes.lo, axis=1).sum())

    def collect(self) -> tuple[Boxes, np.ndarray, list[str]]:
        """``(boxes, status, reasons)``: every leaf in the order added (at least one)."""
        boxes = Boxes.concat([b for b, _, _ in self._parts])
        status = np.concatenate([np.full(len(b), s, dtype=np.int8) for b, s, _ in self._parts])
        reasons = [r for b, _, r in self._parts for _ in range(len(b))]
        return boxes, status, reasons


# ------------------------------------------------------------------ leaves stored as bisection paths
#: Most cuts along one axis a path code holds (a ``uint64``: a leading 1 bit, then one bit per cut).
MAX_PATH_DEPTH = 63


def path_codes(lo: np.ndarray, hi: np.ndarray, dom_lo: np.ndarray, dom_hi: np.ndarray) -> np.ndarray | None:
    """The leaves ``[lo, hi]`` (``(L, n)``) as their bisection paths from the domain ``[dom_lo,
    dom_hi]``, or ``None`` where some leaf is not a box the bisections make.

    Along each axis a leaf of the search is the domain's side cut ``d`` times at the midpoint
    (:meth:`BoxRows.bisect` cuts one side at :func:`~lyapcert.verify.core.norms.midpoints`, the
    others untouched), keeping the lower or the upper half each time: code ``2^d + k``, ``k``'s
    bits the halves kept (1: upper), first cut first, so ``k`` is the leaf's position among the
    ``2^d`` slices of the side. ``d`` and ``k`` are read off the widths in float64, then every
    leaf is replayed (:func:`boxes_from_paths`, the same float64 operations as the search) and
    compared with its corners bit for bit: a code is returned only when it gives back exactly
    these boxes. The codes take the smallest unsigned dtype that holds them (``uint8`` up to 7
    cuts per axis)."""
    L, n = lo.shape
    if L == 0:
        return np.zeros((0, n), dtype=np.uint8)
    dom_lo, dom_hi = np.asarray(dom_lo, dtype=float), np.asarray(dom_hi, dtype=float)
    with np.errstate(all="ignore"):
        w = half_widths(lo, hi)
        d = np.rint(np.log2(half_widths(dom_lo, dom_hi) / w))
        k = np.rint((0.5 * lo - 0.5 * dom_lo) / w)
    if not (np.all(np.isfinite(d) & np.isfinite(k)) and np.all((d >= 0) & (d <= MAX_PATH_DEPTH) & (k >= 0))):
        return None
    d, k = d.astype(np.uint64), k.astype(np.uint64)
    if np.any(k >> d):  # k < 2^d
        return None
    code = (np.uint64(1) << d) | k
    back_lo, back_hi = boxes_from_paths(code, dom_lo, dom_hi)
    if not (np.array_equal(back_lo, lo) and np.array_equal(back_hi, hi)):
        return None
    bits = int(code.max()).bit_length()
    dtype = next(t for t in (np.uint8, np.uint16, np.uint32, np.uint64) if bits <= 8 * np.dtype(t).itemsize)
    return code.astype(dtype)


def boxes_from_paths(code: np.ndarray, dom_lo: np.ndarray, dom_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The corners ``(lo, hi)`` of the leaves whose :func:`path_codes` are ``code``: each side of
    the domain cut at :func:`~lyapcert.verify.core.norms.midpoints` as the code says, axis by
    axis (the cuts along one axis do not depend on the others)."""
    code = np.asarray(code).astype(np.uint64)
    L, n = code.shape
    lo = np.empty((L, n))
    hi = np.empty((L, n))
    for j in range(n):
        c = code[:, j]
        depth = np.zeros(L, dtype=np.int64)
        for d in range(1, int(c.max(initial=1)).bit_length()):
            depth[(c >> np.uint64(d)) > 0] = d
        order = np.argsort(-depth, kind="stable")  # the deepest first: the cuts of step t are a prefix
        c, depth = c[order], depth[order]
        a = np.full(L, float(dom_lo[j]))
        b = np.full(L, float(dom_hi[j]))
        for t in range(int(depth.max(initial=0))):
            m = int(np.count_nonzero(depth > t))
            upper = ((c[:m] >> (depth[:m] - 1 - t).astype(np.uint64)) & np.uint64(1)).astype(bool)
            mid = midpoints(a[:m], b[:m])
            a[:m] = np.where(upper, mid, a[:m])
            b[:m] = np.where(upper, b[:m], mid)
        lo[order, j], hi[order, j] = a, b
    return lo, hi

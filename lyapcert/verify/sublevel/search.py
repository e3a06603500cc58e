"""The branch and bound of the sublevel-set certificates (:mod:`lyapcert.verify.sublevel.proof`).

The search works on the interior boxes of the domain box ``X`` and the face boxes of its
boundary ``dX`` (:mod:`lyapcert.verify.sublevel.boxes`) at once. A level ``c`` is proved once

* every interior box not inside the open ball ``B(r_min)`` is either *proved* (``V > 0`` and
  ``Vdot < 0`` on all of it, by the interval bounds of :class:`~lyapcert.verify.core.bounds.
  Bounders`) or *above* the level (its lower bound of ``V`` exceeds ``c``: it holds no point of
  ``{V <= c}``), and
* every face box is above the level (so ``V > c`` on ``dX``).

A point sampled in an open box (outside the ball) where a condition fails -- ``V <= 0`` or
``Vdot >= 0`` in float64 with the original model, or any point of ``dX`` -- refutes every
level ``c >= V(p)``: the point lies in ``{V <= c}``. ``c_hi`` is the smallest level so
refuted. Boxes are taken smallest lower bound of ``V`` first; ``c_lo``, the smallest lower
bound of ``V`` over the boxes still open, rises as they are refined, and every level below it
is proved. So one search finds the largest level (``target=None``: until ``c_lo`` is within
``rtol`` of ``c_hi``) -- a bisection on ``c`` that reuses the whole box tree, each box being
refined only while its lower bound of ``V`` is below the levels still in question -- or
decides one level (``target=c``: until ``c_lo > c``, proved, or ``c_hi <= c``, refuted).
Boxes are dropped as *above* once their lower bound of ``V`` reaches ``c_hi`` (or exceeds the
target). The budget (``max_boxes`` evaluations, ``time_limit`` seconds, ``max_depth``
bisections of a box) stops the search with what is proved so far: never more.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..core.bounds import Bounders
from ..core.eq9 import Eq9Decrease
from ..core.norms import box_far_norm, half_widths, outside_ball, uniform_in_boxes
from ..core.problem import Problem
from ..core.report_base import Record, numbers
from .boxes import LevelBoxes

#: Leaf statuses of the sublevel search.
LEVEL_STATUS = ("proved", "above", "ball", "open")
PROVED, ABOVE, BALL, OPEN = range(4)
#: Counterexamples kept (the lowest levels); all are counted.
KEEP_COUNTEREXAMPLES = 200


@dataclasses.dataclass(frozen=True)
class LevelSpec:
    """What the sublevel search works with: the problem (for float64 re-checks), the interval
    functions, the ball's radius, the level to decide (``None``: the largest), the relative
    gap at which the largest level is accepted, the floor (no level at or below it can be
    certified: the bound of ``V`` on the ball; the search stops once ``c_hi`` or the target is
    there), the budget and sampling options, and the route of ``Vdot < 0``: ``eq9`` for
    lyapcert's projected field (:mod:`lyapcert.verify.core.eq9`), ``None`` for the direct bound
    of ``Vdot``."""

    problem: Problem
    bounders: Bounders
    r_min: float
    target: float | None
    rtol: float
    floor: float
    max_boxes: int
    max_depth: int
    time_limit: float
    samples_per_box: int
    batch: int
    seed: int
    eq9: Eq9Decrease | None = None


@dataclasses.dataclass
class LevelCounterexample(Record):
    """A sampled point outside the ball where a condition fails, refuting every level ``c >=
    V``: ``condition`` is ``"positivity"`` (``V <= 0``) or ``"decrease"`` (``Vdot >= 0``); ``V``
    and ``Vdot`` are float64 values of the original model (``Vdot`` is ``None`` without a field)."""

    condition: str
    point: list[float] = numbers()
    V: float = numbers()
    Vdot: float | None = numbers()


@dataclasses.dataclass
class LevelResult:
    """The leaves (boxes and status codes into :data:`LEVEL_STATUS`; the boxes left open are
    among them), ``c_lo`` (every level below it is proved, as far as the search goes: the
    smallest lower bound of ``V`` on an open box, capped by the levels the dropped boxes were
    dropped for: ``c_hi``, or the target), ``open_min`` (the smallest lower bound of ``V`` on
    a box left open; ``inf`` if none),
    ``c_hi`` (the smallest refuted level, ``inf`` if none), ``boundary_min`` (the smallest ``V``
    sampled on ``dX``: an upper bound of its minimum there; ``boundary_point``: where;
    ``boundary_value``: ``V`` there, NaN for a NaN), the counterexamples (one per box, lowest
    levels first), counts and the stop reason (``None``, ``"boxes"``, ``"time"``, ``"depth"``)."""

    leaves: LevelBoxes
    status: np.ndarray
    c_lo: float
    open_min: float
    c_hi: float
    boundary_min: float
    boundary_point: list[float] | None
    boundary_value: float
    counterexamples: list[LevelCounterexample]
    n_counterexamples: int
    evaluated: int
    samples: int
    max_depth: int
    stop_reason: str | None


class LevelSearch:
    """One sublevel search (module docstring); :meth:`run` returns its :class:`LevelResult`.

    ``timings`` (seconds, added to): ``"intervals"``, ``"samples"``, ``"bookkeeping"``.
    """

    def __init__(self, spec: LevelSpec, timings: dict[str, float]) -> None:
        self.spec = spec
        self.timings = timings
        self.rng = np.random.default_rng(spec.seed)
        self.leaves: list[tuple[LevelBoxes, int]] = []
        self.cex: list[tuple[float, LevelCounterexample]] = []
        self.n_cex = 0
        self.c_hi = np.inf
        self.boundary_min = np.inf  # the smallest V sampled on dX, and where
        self.boundary_point: list[float] | None = None
        self.boundary_value = np.inf  # V there (NaN where the level is -inf)
        self.evaluated = self.samples = self.max_depth = 0

    # ------------------------------------------------------------------ the loop
    def run(self, pool: LevelBoxes, t_start: float) -> LevelResult:
        """Search from the boxes ``pool`` (interior and faces) until the level is decided or the
        budget is spent (the time limit counts from ``t_start``, a ``time.perf_counter()``)."""
        spec = self.spec
        stop_reason = None
        while len(pool):
            c_lo = float(pool.v_lo.min())
            if self._decided(c_lo):
                break
            if self.evaluated >= spec.max_boxes or time.perf_counter() - t_start >= spec.time_limit:
                stop_reason = "boxes" if self.evaluated >= spec.max_boxes else "time"
                break
            movable = (pool.depth < spec.max_depth) & (half_widths(pool.lo, pool.hi).max(axis=1) > 0)
            if not movable[pool.v_lo == c_lo].any():
                stop_reason = "depth"
                break
            pool = self._step(pool, movable)
        open_min = float(pool.v_lo.min()) if len(pool) else np.inf
        c_lo = min(open_min, self.c_hi, np.inf if spec.target is None else spec.target)  # what the pruned boxes allow
        self.leaves.append((pool, OPEN))
        leaves = LevelBoxes.concat([b for b, _ in self.leaves])
        status = np.concatenate([np.full(len(b), s, dtype=np.int8) for b, s in self.leaves])
        cex = [c for _, c in sorted(self.cex, key=lambda t: t[0])]
        return LevelResult(
            leaves,
            status,
            c_lo,
            open_min,
            float(self.c_hi),
            float(self.boundary_min),
            self.boundary_point,
            self.boundary_value,
            cex,
            self.n_cex,
            self.evaluated,
            self.samples,
            self.max_depth,
            stop_reason,
        )

    def _decided(self, c_lo: float) -> bool:
        """Whether the level is decided: the target proved (``c_lo > target``) or refuted
        (``c_hi <= target``), the largest level found to within ``rtol``, or no level above the
        floor left to prove."""
        t = self.spec.target
        if self.c_hi <= self.spec.floor or (t is not None and t <= self.spec.floor):
            return True
        if t is not None:
            return c_lo > t or self.c_hi <= t
        return bool(np.isfinite(self.c_hi) and c_lo >= self.c_hi - self.spec.rtol * abs(self.c_hi))

    def _level(self) -> float:
        """Boxes whose lower bound of ``V`` reaches this level are no longer in question."""
        return self.spec.target if self.spec.target is not None else self.c_hi

    def _above(self, boxes: LevelBoxes) -> np.ndarray:
        t = self.spec.target
        return boxes.v_lo > t if t is not None else boxes.v_lo >= self.c_hi

    def _step(self, pool: LevelBoxes, movable: np.ndarray) -> LevelBoxes:
        """Evaluate the ``batch`` movable boxes of ``pool`` with the smallest lower bound of
        ``V``; returns the new pool (the rest, the halves of what stays open)."""
        t0 = time.perf_counter()
        idx = np.flatnonzero(movable)
        size = max(1, min(self.spec.batch, self.spec.max_boxes - self.evaluated))
        if idx.size > size:
            idx = idx[np.argpartition(pool.v_lo[idx], size - 1)[:size]]
        take = np.zeros(len(pool), dtype=bool)
        take[idx] = True
        batch, rest = pool.take(take), pool.take(~take)
        self.evaluated += len(batch)
        self.max_depth = max(self.max_depth, int(batch.depth.max()))
        inside = ~batch.face & (box_far_norm(batch.lo, batch.hi) < self.spec.r_min)
        self._bound_energy(batch)
        self._add(batch.take(inside), BALL)
        batch = batch.take(~inside)
        above = self._above(batch)
        self._add(batch.take(above), ABOVE)
        batch = batch.take(~above)
        self._bound_decrease(batch)
        done = ~batch.face & batch.pos & batch.dec
        self._add(batch.take(done), PROVED)
        batch = batch.take(~done)
        self.timings["intervals"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        self._refute(batch)
        self.timings["samples"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        pool = LevelBoxes.concat([rest, batch.bisect()]) if len(batch) else rest
        above = self._above(pool)  # c_hi may have dropped
        if above.any():
            self._add(pool.take(above), ABOVE)
            pool = pool.take(~above)
        self.timings["bookkeeping"] += time.perf_counter() - t0
        return pool

    def _add(self, boxes: LevelBoxes, status: int) -> None:
        if len(boxes):
            self.leaves.append((boxes, status))

    # ------------------------------------------------------------------ bounds
    def _bound_energy(self, boxes: LevelBoxes) -> None:
        """Tighten ``v_lo``, ``v_hi`` (in place; a part keeps its parent's bounds where they are
        tighter) and mark ``V > 0`` where ``v_lo > 0``."""
        if not len(boxes):
            return
        v_lo, v_hi = self.spec.bounders.value_bounds(boxes.lo, boxes.hi)
        boxes.v_lo[:] = np.maximum(boxes.v_lo, v_lo)
        boxes.v_hi[:] = np.minimum(boxes.v_hi, v_hi)
        boxes.pos |= boxes.v_lo > 0

    def _bound_decrease(self, boxes: LevelBoxes) -> None:
        """Mark ``Vdot < 0`` (in place) on the interior boxes where it is proved: by Eq. 9 from the
        bounds of ``V`` and ``gradV`` (``spec.eq9``; they also tighten ``v_lo``, ``v_hi`` and ``V >
        0``), else by the bound of ``Vdot``."""
        rows = np.flatnonzero(~boxes.face & ~boxes.dec)
        if not rows.size:
            return
        if self.spec.eq9 is not None:
            e = self.spec.eq9.prove(self.spec.bounders, boxes.lo[rows], boxes.hi[rows], boxes.pos[rows])
            boxes.v_lo[rows] = np.maximum(boxes.v_lo[rows], e.v_lo)
            boxes.v_hi[rows] = np.minimum(boxes.v_hi[rows], e.v_hi)
            boxes.pos[rows] |= e.positive
            boxes.dec[rows[e.decrease]] = True
            boxes.route[rows[e.decrease]] = e.route[e.decrease]
            return
        d_hi, route = self.spec.bounders.vdot_upper(boxes.lo[rows], boxes.hi[rows])
        ok = d_hi < 0
        boxes.dec[rows[ok]] = True
        boxes.route[rows[ok]] = route[ok]

    # ------------------------------------------------------------------ samples
    def _refute(self, boxes: LevelBoxes) -> None:
        """Sample the open boxes: a failing interior point outside the ball, or any point of a
        face box, lowers ``c_hi`` to its ``V`` (``-inf`` where ``V`` is NaN). The lowest failing
        point of each interior box is kept as a counterexample if it lowered ``c_hi``."""
        m = self.spec.samples_per_box
        if not (len(boxes) and m > 0):
            return
        pts = [0.5 * boxes.lo + 0.5 * boxes.hi] + [uniform_in_boxes(self.rng, boxes.lo, boxes.hi) for _ in range(m - 1)]
        P = np.stack(pts, axis=1).reshape(-1, boxes.lo.shape[1])
        owner = np.repeat(np.arange(len(boxes)), m)
        face = boxes.face[owner]
        keep = face | outside_ball(P, self.spec.r_min)
        P, owner, face = P[keep], owner[keep], face[keep]
        if not P.shape[0]:
            return
        chk = self.spec.problem.recheck(P)
        self.samples += P.shape[0]
        V, Vdot = chk["V"], chk.get("Vdot")
        level = np.where(np.isnan(V), -np.inf, V)
        bad_pos = ~face & ~(V > 0) & ~boxes.pos[owner]
        bad_dec = (~face & ~boxes.dec[owner] & ~(Vdot < 0)) if Vdot is not None else np.zeros_like(bad_pos)
        if face.any():
            j = np.flatnonzero(face)[np.argmin(level[face])]
            if level[j] < self.boundary_min:
                self.boundary_min, self.boundary_point, self.boundary_value = (
                    float(level[j]),
                    P[j].tolist(),
                    float(V[j]),
                )
        bad = bad_pos | bad_dec
        if bad.any():
            order = np.flatnonzero(bad)[np.argsort(level[bad], kind="stable")]
            first = order[np.unique(owner[order], return_index=True)[1]]  # the lowest failing point per box
            self.n_cex += first.size
            for j in first[level[first] < self.c_hi][:KEEP_COUNTEREXAMPLES]:
                self.cex.append(
                    (
                        float(level[j]),
                        LevelCounterexample(
                            "positivity" if bad_pos[j] else "decrease",
                            P[j].tolist(),
                            float(V[j]),
                            None if Vdot is None else float(Vdot[j]),
                        ),
                    )
                )
            self.c_hi = min(self.c_hi, float(level[first].min()))
        self.c_hi = min(self.c_hi, self.boundary_min)
        if len(self.cex) > 2 * KEEP_COUNTEREXAMPLES:
            self.cex = sorted(self.cex, key=lambda t: t[0])[:KEEP_COUNTEREXAMPLES]

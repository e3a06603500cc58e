"""The branch and bound of :func:`lyapcert.verify.certify`: batches of boxes, evaluated in turn.

Each batch popped from the queue goes through four steps (the contract is in the module
docstring of :mod:`lyapcert.verify.certify`):

1. *exclude* the boxes entirely inside the open ball ``|x| < r_min``;
2. *prove*: bound ``V`` (and, on the Eq. 9 route, ``|gradV|^2``) or ``Vdot`` on the boxes
   whose conditions are still open; a box is proved once every condition is;
3. *sample* the open boxes: their centre and random points outside the ball are re-checked in
   float64 with the original model; a point where an unproved condition fails refutes its box;
4. *bisect* the rest across their widest side, unless ``max_depth`` is reached.

The search stops when the queue is empty or the budget (``max_boxes`` evaluations,
``time_limit`` seconds from the start of the run) is spent; what is left is undecided.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..core.bounds import ROUTE_EQ9, Bounders, guard_upper_bound
from ..core.boxes import Boxes, BoxQueue, Leaves
from ..core.norms import outside_ball, uniform_in_boxes
from ..core.problem import Guard, Problem
from .report import STATUS, BoxCounterexample

#: Leaf status codes, indices into :data:`~lyapcert.verify.boxproof.report.STATUS`.
PROVED, EXCLUDED, UNDECIDED, REFUTED = (STATUS.index(s) for s in ("proved", "excluded", "undecided", "refuted"))
#: Columns of :attr:`Boxes.proved`: positivity, then decrease (with a field).
POSITIVITY, DECREASE = 0, 1


@dataclasses.dataclass(frozen=True)
class SearchSpec:
    """What the branch and bound works with.

    Attributes:
        problem: the energy and field, for the float64 re-checks of samples.
        bounders: the interval functions.
        decrease: how ``Vdot < 0`` is proved: ``"eq9"``, ``"direct"``, or ``None`` without a field.
        guard: the field's :class:`~lyapcert.verify.core.problem.Guard` (Eq. 9 route), else ``None``.
        rho_quadratic: ``rho = rho_scale |x|^2`` (positive on boxes that exclude the origin)
            rather than ``rho_scale V`` (positive where ``V > 0`` is proved).
        r_min: radius of the excluded open ball.
        split_scale: the widths the sides are divided by before choosing the widest (``None``:
            absolute widths).
        max_boxes, max_depth, time_limit, samples_per_box, batch, seed: the options of certify.
    """

    problem: Problem
    bounders: Bounders
    decrease: str | None
    guard: Guard | None
    rho_quadratic: bool
    r_min: float
    split_scale: np.ndarray | None
    max_boxes: int
    max_depth: int
    time_limit: float
    samples_per_box: int
    batch: int
    seed: int


@dataclasses.dataclass
class SearchResult:
    """The leaves of the search (boxes, status codes, reasons), its counterexamples (one per
    refuted box, in the order found) and its counts; ``stop_reason``: ``"boxes"`` or
    ``"time"`` when the budget ran out, else ``None``."""

    leaves: Boxes
    status: np.ndarray
    reasons: list[str]
    counterexamples: list[BoxCounterexample]
    evaluated: int
    samples: int
    max_depth: int
    stop_reason: str | None


class BranchAndBound:
    """One search over the boxes of :class:`SearchSpec`; :meth:`run` returns its result.

    ``timings`` (seconds, added to): ``"intervals"``, ``"samples"``, ``"bookkeeping"``.
    """

    def __init__(self, spec: SearchSpec, timings: dict[str, float]) -> None:
        self.spec = spec
        self.timings = timings
        self.rng = np.random.default_rng(spec.seed)
        self.queue = BoxQueue()
        self.leaves = Leaves()
        self.counterexamples: list[BoxCounterexample] = []
        self.evaluated = self.samples = self.max_depth = 0

    def run(self, boxes: Boxes, t_start: float) -> SearchResult:
        """Search from ``boxes`` until every box is decided or the budget is spent (the time
        limit counts from ``t_start``, a ``time.perf_counter()`` value)."""
        spec = self.spec
        self.queue.push(boxes)
        stop_reason = None
        while self.queue.size:
            if self.evaluated >= spec.max_boxes:
                stop_reason = "boxes"
                break
            if time.perf_counter() - t_start >= spec.time_limit:
                stop_reason = "time"
                break
            batch = self.queue.pop(min(spec.batch, spec.max_boxes - self.evaluated))
            self.evaluated += len(batch)
            self.max_depth = max(self.max_depth, int(batch.depth.max()))
            self._step(batch)
        if self.queue.size:
            assert stop_reason is not None  # boxes are left only when a budget stopped the loop
            self.leaves.add(self.queue.pop(self.queue.size), UNDECIDED, stop_reason)
        leaves, status, reasons = self.leaves.collect()
        return SearchResult(
            leaves, status, reasons, self.counterexamples, self.evaluated, self.samples, self.max_depth, stop_reason
        )

    def _step(self, batch: Boxes) -> None:
        """Exclude, prove, sample, bisect one batch; its leaves are collected, the rest queued."""
        t0 = time.perf_counter()
        inside = batch.inside_ball(self.spec.r_min)
        self.leaves.add(batch.take(inside), EXCLUDED)
        batch = batch.take(~inside)
        if not len(batch):
            return
        self._prove(batch)
        self.timings["intervals"] += time.perf_counter() - t0
        done = batch.proved.all(axis=1)
        self.leaves.add(batch.take(done), PROVED)
        open_ = batch.take(~done)
        t0 = time.perf_counter()
        refuted = self._refute(open_)
        self.timings["samples"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        self.leaves.add(open_.take(refuted), REFUTED)
        rest = open_.take(~refuted)
        deep = rest.depth >= self.spec.max_depth
        self.leaves.add(rest.take(deep), UNDECIDED, "depth")
        rest = rest.take(~deep)
        if len(rest):
            self.queue.push(rest.bisect(rest.widest_axes(self.spec.split_scale)))
        self.timings["bookkeeping"] += time.perf_counter() - t0

    # ------------------------------------------------------------------ prove
    def _prove(self, boxes: Boxes) -> None:
        """Mark what the interval bounds prove on ``boxes`` (in place)."""
        decrease = self.spec.decrease
        need_energy = ~boxes.proved[:, POSITIVITY]
        if decrease == "eq9":
            need_energy |= ~boxes.proved[:, DECREASE]
        if np.any(need_energy):
            self._prove_from_energy(boxes, np.flatnonzero(need_energy))
        if decrease == "direct" and np.any(~boxes.proved[:, DECREASE]):
            self._prove_decrease_directly(boxes, np.flatnonzero(~boxes.proved[:, DECREASE]))

    def _prove_from_energy(self, boxes: Boxes, rows: np.ndarray) -> None:
        """``V > 0`` from the bounds of ``V``; on the Eq. 9 route also ``Vdot < 0``, from
        ``V > 0``, ``|gradV|^2 > guard`` and ``rho > 0`` on the box."""
        lo, hi = boxes.lo[rows], boxes.hi[rows]
        v_lo, v_route, g2_lo, g_ok, v_hi = self.spec.bounders.energy_bounds(lo, hi)
        boxes.mark_proved(POSITIVITY, rows, v_lo > 0, v_route)
        boxes.v_lo[rows] = v_lo
        if self.spec.decrease != "eq9":
            return
        positive = boxes.proved[rows, POSITIVITY]
        assert self.spec.guard is not None  # the eq9 route is taken only with the field's guard
        guard_hi = guard_upper_bound(self.spec.guard, lo, hi, v_hi)
        if self.spec.bounders.grad_norm is not None:
            self._add_structural_bound(boxes, rows, positive & ~(g_ok & (g2_lo > guard_hi)), g2_lo, g_ok)
        boxes.grad_sq_lo[rows] = g2_lo
        rho_positive = ~boxes.contain_origin()[rows] if self.spec.rho_quadratic else positive
        boxes.mark_proved(DECREASE, rows, positive & g_ok & (g2_lo > guard_hi) & rho_positive, ROUTE_EQ9)

    def _add_structural_bound(
        self, boxes: Boxes, rows: np.ndarray, short: np.ndarray, g2_lo: np.ndarray, g_ok: np.ndarray
    ) -> None:
        """Where ``short`` (aligned with ``rows``: ``V > 0`` proved, the gradient's enclosure
        short of the guard), raise ``g2_lo`` and ``g_ok`` (in place) to the energy's
        structural bound where it applies on the box."""
        if not np.any(short):
            return
        s2_lo, s_ok = self.spec.bounders.structural_grad_sq_lower(boxes.lo[rows[short]], boxes.hi[rows[short]])
        g2_lo[short] = np.where(s_ok, np.maximum(np.where(g_ok[short], g2_lo[short], 0.0), s2_lo), g2_lo[short])
        g_ok[short] |= s_ok

    def _prove_decrease_directly(self, boxes: Boxes, rows: np.ndarray) -> None:
        d_hi, d_route = self.spec.bounders.vdot_upper(boxes.lo[rows], boxes.hi[rows])
        boxes.vdot_hi[rows] = d_hi
        boxes.mark_proved(DECREASE, rows, d_hi < 0, d_route)

    # ------------------------------------------------------------------ sample
    def _refute(self, boxes: Boxes) -> np.ndarray:
        """Which of the open ``boxes`` hold a sampled point (outside the ball) where a
        condition not proved on the box fails; one counterexample is recorded per such box."""
        refuted = np.zeros(len(boxes), dtype=bool)
        if not (len(boxes) and self.spec.samples_per_box > 0):
            return refuted
        P, owner = self._sample_points(boxes)
        if not P.shape[0]:
            return refuted
        chk = self.spec.problem.recheck(P)
        self.samples += P.shape[0]
        V = chk["V"]
        bad_pos = ~(V > 0) & ~boxes.proved[owner, POSITIVITY]
        if self.spec.decrease is not None:
            Vdot = chk["Vdot"]
            bad_dec = ~(Vdot < 0) & ~boxes.proved[owner, DECREASE]
        else:
            Vdot, bad_dec = None, np.zeros_like(bad_pos)
        for j in np.flatnonzero(bad_pos | bad_dec):
            b = int(owner[j])
            if refuted[b]:
                continue
            refuted[b] = True
            self.counterexamples.append(
                BoxCounterexample(
                    condition="positivity" if bad_pos[j] else "decrease",
                    point=P[j].tolist(),
                    V=float(V[j]),
                    Vdot=None if Vdot is None else float(Vdot[j]),
                    box_lo=boxes.lo[b].tolist(),
                    box_hi=boxes.hi[b].tolist(),
                    depth=int(boxes.depth[b]),
                )
            )
        return refuted

    def _sample_points(self, boxes: Boxes) -> tuple[np.ndarray, np.ndarray]:
        """Each box's centre and ``samples_per_box - 1`` uniform random points of it, those
        outside the ball, and the row of the box each came from."""
        m = self.spec.samples_per_box
        pts = [boxes.centres()] + [uniform_in_boxes(self.rng, boxes.lo, boxes.hi) for _ in range(m - 1)]
        P = np.stack(pts, axis=1).reshape(-1, boxes.lo.shape[1])  # box-major: (B * m, n)
        owner = np.repeat(np.arange(len(boxes)), m)
        outside = outside_ball(P, self.spec.r_min)
        return P[outside], owner[outside]

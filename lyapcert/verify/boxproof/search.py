"""The branch and bound of :func:`lyapcert.verify.certify`: batches of boxes, evaluated in turn.

Each batch popped from the queue goes through four steps (the contract is in the module
docstring of :mod:`lyapcert.verify.certify`):

1. *exclude* the boxes entirely inside the open ball ``|x| < r_min``;
2. *prove*: bound ``V`` (and, on the Eq. 9 route, ``|gradV|^2``) or ``Vdot`` on the boxes
   whose conditions are still open; a box is proved once every condition is;
3. *sample* the open boxes: their centre and random points outside the ball are re-checked in
   float64 with the original model; a point where an unproved condition fails refutes its box
   (the random points are a function of the box and the seed, :func:`box_uniforms`, so a box's
   fate does not depend on the batch it is in);
4. *bisect* the rest across their widest side, unless ``max_depth`` is reached.

The search stops when the queue is empty or a budget is spent: ``time_limit`` seconds from the
start of the run (the rule), ``memory_limit`` megabytes of boxes held (the guard,
:func:`~lyapcert.verify.core.boxes.held_bytes`), or ``max_boxes`` evaluations when a count is
given (none by default); what is left is undecided, its reason the budget that stopped it.
"""

from __future__ import annotations

import dataclasses
import time
from collections import defaultdict

import numpy as np

from ..core.bounds import Bounders
from ..core.boxes import Boxes, BoxQueue, Leaves, held_bytes
from ..core.branching import bisection_axes
from ..core.eq9 import Eq9Decrease
from ..core.norms import half_widths, midpoints, outside_ball
from ..core.problem import Guard, Problem
from .options import MEMORY_LIMIT_MB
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
        split: the bisection rule (:data:`~lyapcert.verify.core.branching.SPLIT_RULES`).
        max_boxes, max_depth, time_limit, samples_per_box, batch, seed, memory_limit: the options
            of certify (``max_boxes`` ``None``: no count).
    """

    problem: Problem
    bounders: Bounders
    decrease: str | None
    guard: Guard | None
    rho_quadratic: bool
    r_min: float
    split_scale: np.ndarray | None
    max_boxes: int | None
    max_depth: int
    time_limit: float
    samples_per_box: int
    batch: int
    seed: int
    split: str = "widest"
    memory_limit: int = MEMORY_LIMIT_MB

    @property
    def n_conditions(self) -> int:
        return 1 if self.decrease is None else 2


@dataclasses.dataclass
class SearchResult:
    """The leaves of the search (boxes, status codes, reasons), its counterexamples (one per
    refuted box, in the order found) and its counts; ``stop_reason``: ``"boxes"``, ``"time"``
    or ``"memory"`` when that budget ran out, else ``None``."""

    leaves: Boxes
    status: np.ndarray
    reasons: list[str]
    counterexamples: list[BoxCounterexample]
    evaluated: int
    samples: int
    max_depth: int
    stop_reason: str | None
    trace: list[tuple[float, float]] = dataclasses.field(default_factory=list)


#: Most points :attr:`BranchAndBound.trace` keeps (every other one is dropped when it is full).
TRACE_POINTS = 512


@dataclasses.dataclass
class StepOutcome:
    """What one batch's step decided (:meth:`BranchAndBound.evaluate`): its leaves as
    ``(boxes, status, reason)`` parts in the order found, its bisected children (or ``None``),
    its counterexamples, how many points it re-checked and the seconds of each stage."""

    leaves: list[tuple[Boxes, int, str]]
    children: Boxes | None
    counterexamples: list[BoxCounterexample]
    samples: int
    timings: dict[str, float]


class _LeafLog(Leaves):
    """Leaves that keep their parts as added (the leaves of one batch, to send back)."""

    def __init__(self) -> None:
        super().__init__()
        self.parts: list[tuple[Boxes, int, str]] = []

    def add(self, boxes: Boxes, status: int, reason: str = "") -> None:
        if len(boxes):
            self.parts.append((boxes, status, reason))


def budget_note(stop_reason: str, opt: dict) -> str:
    """The report's line naming the budget that stopped the search, with every budget's value
    (``opt``: certify's options)."""
    which = {"boxes": "box count", "time": "time", "memory": "memory"}[stop_reason]
    count = "no box count" if opt["max_boxes"] is None else f"{opt['max_boxes']} boxes"
    return (
        f"the {which} budget ran out (budgets: {opt['time_limit']:g} s, {opt['memory_limit']} MB of boxes held, "
        f"{count})"
    )


class BranchAndBound:
    """One search over the boxes of :class:`SearchSpec`; :meth:`run` returns its result.

    ``timings`` (seconds, added to): ``"intervals"``, ``"samples"``, ``"bookkeeping"``.
    """

    def __init__(self, spec: SearchSpec, timings: dict[str, float]) -> None:
        self.spec = spec
        self.timings = timings
        self.queue = BoxQueue()
        self.leaves = Leaves()
        self.counterexamples: list[BoxCounterexample] = []
        self.trace: list[tuple[float, float]] = []  # (seconds from the start, volume of the proved leaves)
        self.evaluated = self.samples = self.max_depth = 0

    def run(self, boxes: Boxes, t_start: float) -> SearchResult:
        """Search from ``boxes`` until every box is decided or the budget is spent (the time
        limit counts from ``t_start``, a ``time.perf_counter()`` value)."""
        self.queue.push(boxes)
        stop_reason = None
        while self.queue.size:
            stop_reason = self.budget_spent(t_start)
            if stop_reason is not None:
                break
            batch = self.pop_batch()
            self._step(batch)
            self.record_progress(t_start)
        return self.finish(stop_reason)

    def record_progress(self, t_start: float) -> None:
        """Append ``(seconds since t_start, volume of the leaves proved so far)`` to :attr:`trace`
        (at most :data:`TRACE_POINTS`: when full, every other point is dropped, the last kept)."""
        self.trace.append((time.perf_counter() - t_start, self.leaves.volume.get(PROVED, 0.0)))
        if len(self.trace) > TRACE_POINTS:
            self.trace = self.trace[::2] if len(self.trace) % 2 else self.trace[::2] + self.trace[-1:]

    def budget_spent(self, t_start: float) -> str | None:
        """Why the search stops before its next batch (``"boxes"``, ``"time"``, ``"memory"``), or
        ``None``. Memory: the boxes held (leaves and queue) plus the two halves of every box of
        the next batch, at :func:`~lyapcert.verify.core.boxes.held_bytes` each, would pass
        ``memory_limit`` megabytes."""
        spec = self.spec
        if spec.max_boxes is not None and self.evaluated >= spec.max_boxes:
            return "boxes"
        if time.perf_counter() - t_start >= spec.time_limit:
            return "time"
        rows = self.leaves.size + self.queue.size + 2 * min(spec.batch, self.queue.size)
        if held_bytes(rows, spec.problem.n, spec.n_conditions) > spec.memory_limit * 2**20:
            return "memory"
        return None

    def pop_batch(self) -> Boxes:
        """The next batch off the queue (within the box budget), counted as evaluated."""
        batch = self.queue.pop(self.next_batch_size())
        self.evaluated += len(batch)
        self.max_depth = max(self.max_depth, int(batch.depth.max()))
        return batch

    def next_batch_size(self) -> int:
        """How many boxes the next batch takes when the queue holds that many."""
        if self.spec.max_boxes is None:
            return self.spec.batch
        return min(self.spec.batch, self.spec.max_boxes - self.evaluated)

    def finish(self, stop_reason: str | None) -> SearchResult:
        """The result: the leaves, and the boxes still queued left undecided for ``stop_reason``."""
        if self.queue.size:
            assert stop_reason is not None  # boxes are left only when a budget stopped the loop
            self.leaves.add(self.queue.pop(self.queue.size), UNDECIDED, stop_reason)
        leaves, status, reasons = self.leaves.collect()
        return SearchResult(
            leaves,
            status,
            reasons,
            self.counterexamples,
            self.evaluated,
            self.samples,
            self.max_depth,
            stop_reason,
            self.trace,
        )

    # ------------------------------------------------------------------ one batch elsewhere
    def evaluate(self, batch: Boxes) -> StepOutcome:
        """One batch's step on its own (on a Dask worker, :mod:`~lyapcert.verify.boxproof.distributed`):
        what :meth:`_step` would add to the leaves, the queue and the counts, returned instead.
        :meth:`absorb` of the outcome leaves this search as ``_step(batch)`` would have."""
        kept = self.leaves, self.queue, self.counterexamples, self.samples, self.timings
        log, queue = _LeafLog(), BoxQueue()
        self.leaves, self.queue, self.counterexamples, self.samples = log, queue, [], 0
        self.timings = defaultdict(float)
        try:
            self._step(batch)
            children = queue.pop(queue.size) if queue.size else None
            return StepOutcome(log.parts, children, self.counterexamples, self.samples, dict(self.timings))
        finally:
            self.leaves, self.queue, self.counterexamples, self.samples, self.timings = kept

    def absorb(self, outcome: StepOutcome) -> None:
        """Add a batch's outcome (:meth:`evaluate`) to this search, in the order ``_step`` adds it."""
        for boxes, status, reason in outcome.leaves:
            self.leaves.add(boxes, status, reason)
        if outcome.children is not None:
            self.queue.push(outcome.children)
        self.counterexamples.extend(outcome.counterexamples)
        self.samples += outcome.samples
        for key, seconds in outcome.timings.items():
            self.timings[key] = self.timings.get(key, 0.0) + seconds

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
            spec = self.spec
            axes = bisection_axes(spec.split, rest, spec.bounders, spec.decrease, spec.split_scale, self.timings)
            self.queue.push(rest.bisect(axes))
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
        ``V > 0``, ``|gradV|^2 > guard`` and ``rho > 0`` on the box (:mod:`lyapcert.verify.core.eq9`)."""
        lo, hi = boxes.lo[rows], boxes.hi[rows]
        if self.spec.decrease != "eq9":
            v_lo, v_route, _, _, _ = self.spec.bounders.energy_bounds(lo, hi)
            boxes.mark_proved(POSITIVITY, rows, v_lo > 0, v_route)
            boxes.v_lo[rows] = v_lo
            return
        assert self.spec.guard is not None  # the eq9 route is taken only with the field's guard
        eq9 = Eq9Decrease(self.spec.guard, self.spec.rho_quadratic)
        e = eq9.prove(self.spec.bounders, lo, hi, positive_before=boxes.proved[rows, POSITIVITY])
        boxes.mark_proved(POSITIVITY, rows, e.v_lo > 0, e.v_route)
        boxes.v_lo[rows] = e.v_lo
        boxes.grad_sq_lo[rows] = e.grad_sq_lo
        boxes.mark_proved(DECREASE, rows, e.decrease, e.route)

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
        """Each box's centre and ``samples_per_box - 1`` random points of it, those outside the
        ball, and the row of the box each came from. The random points are a function of the
        box alone (:func:`box_uniforms`: its corners, depth and the seed), not of the batch it
        is evaluated in, so that a box's fate is the same in any batch and on any worker."""
        m = self.spec.samples_per_box
        u = box_uniforms(boxes, self.spec.seed, m - 1)  # (B, m - 1, n) in [-1, 1)
        lo, hi = boxes.lo[:, None, :], boxes.hi[:, None, :]
        rand = np.clip(midpoints(lo, hi) + half_widths(lo, hi) * u, lo, hi)
        P = np.concatenate([boxes.centres()[:, None, :], rand], axis=1).reshape(-1, boxes.lo.shape[1])  # box-major
        owner = np.repeat(np.arange(len(boxes)), m)
        outside = outside_ball(P, self.spec.r_min)
        return P[outside], owner[outside]


# ------------------------------------------------------------------ per-box random numbers
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1, _MIX2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def _mix64(z: np.ndarray) -> np.ndarray:
    """SplitMix64's finaliser on a uint64 array (wrapping arithmetic): a bijection of the
    64-bit words whose output bits each depend on every input bit."""
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * _MIX1
        z = (z ^ (z >> np.uint64(27))) * _MIX2
        return z ^ (z >> np.uint64(31))


def box_keys(boxes: Boxes, seed: int) -> np.ndarray:
    """A 64-bit key per box, a hash of the seed, the box's corners (their float64 bits, ``-0.0``
    read as ``0.0``) and its depth: equal boxes get equal keys in any batch, run or process."""
    lo, hi = boxes.lo + 0.0, boxes.hi + 0.0  # + 0.0 turns -0.0 into 0.0: the same box, the same key
    words = np.concatenate([lo.view(np.uint64), hi.view(np.uint64), boxes.depth.astype(np.uint64)[:, None]], axis=1)
    h = np.full(len(boxes), _mix64(np.array([seed], dtype=np.uint64) ^ _GOLDEN)[0], dtype=np.uint64)
    with np.errstate(over="ignore"):
        for k in range(words.shape[1]):
            h = _mix64(h ^ _mix64(words[:, k] + np.uint64(k + 1) * _GOLDEN))
    return h


def box_uniforms(boxes: Boxes, seed: int, count: int) -> np.ndarray:
    """``(B, count, n)`` numbers in ``[-1, 1)`` (multiples of ``2^-52``), those of box ``i`` a
    function of :func:`box_keys` ``[i]`` alone: SplitMix64 in counter mode (the ``j``-th number
    of a box is the mixed ``key + (j + 1) * golden``, its top 53 bits scaled)."""
    n = boxes.lo.shape[1]
    keys = box_keys(boxes, seed)
    counters = (np.arange(count * n, dtype=np.uint64) + np.uint64(1)).reshape(1, count, n)
    with np.errstate(over="ignore"):
        bits = _mix64(keys[:, None, None] + counters * _GOLDEN)
    return (bits >> np.uint64(11)).astype(np.float64) * 2.0**-52 - 1.0

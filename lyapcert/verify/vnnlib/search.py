"""Input-split branch and bound over a VNN-LIB property's disjuncts, and the search for a
counterexample that runs beside it.

Every disjunct's box (rounded outward to float64: it contains the real box) is bisected until
on each piece some row of the disjunct is proved violated (:class:`~.bounds.RowBounds`:
``lower(g) > 0``, or ``>= 0`` for a strict row), which proves that no input of the piece is a
counterexample of that disjunct. A box is bisected along the axis on which the row closest to a
proof varies most to first order (its affine coefficient, in units of the half-width), or, where
the affine form says nothing, the widest side relative to the disjunct's box. A box that can no
longer be bisected (its float midpoint is one of its ends) or is ``max_depth`` bisections deep
stays open, and then the answer cannot be ``unsat``.

Counterexamples are searched first by projected sign-gradient descent on ``max_k g_k`` from
random starts, then at the centre of every box the branch and bound evaluates; each candidate
is handed to ``confirm`` (:mod:`.proof`), which alone decides whether it is one.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .bounds import RowBounds

#: What the search ended with.
UNSAT, SAT, UNKNOWN, TIMEOUT = "unsat", "sat", "unknown", "timeout"
#: Candidates handed to ``confirm`` per batch of boxes (the best first).
CONFIRMS_PER_BATCH = 8
#: Steps of the descent from each random start, and its first and last step (relative to the box).
DESCENT_STEPS, STEP_FIRST, STEP_LAST = 40, 0.25, 1e-4


@dataclasses.dataclass
class Outcome:
    """What one search ended with: ``status``, the counterexample ``(disjunct, x, y)`` for
    ``sat``, and what was done."""

    status: str
    witness: tuple[int, np.ndarray, np.ndarray] | None
    boxes: int
    open_boxes: int
    seconds: float
    reason: str


class Search:
    """One branch and bound over the disjuncts ``boxes`` (a list of ``(lo, hi)`` float arrays,
    outward rounded) whose rows are ``members[d]`` (indices into ``bounds``' rows); the time
    limit ``options["timeout"]`` counts from ``start`` (``time.monotonic()``; default: now)."""

    def __init__(
        self,
        bounds: RowBounds,
        boxes: list[tuple[np.ndarray, np.ndarray]],
        members: list[list[int]],
        confirm: Callable[[int, np.ndarray], tuple[np.ndarray, np.ndarray] | None],
        options: dict[str, Any],
        start: float | None = None,
    ) -> None:
        self.bounds, self.boxes, self.confirm, self.opt = bounds, boxes, confirm, options
        self.M = np.zeros((len(boxes), bounds.K), dtype=bool)
        for d, rows in enumerate(members):
            self.M[d, rows] = True
        self.rng = np.random.default_rng(options["seed"])
        self.evaluated = 0
        self.start = time.monotonic() if start is None else start
        self.deadline = self.start + float(options["timeout"])

    def run(self) -> Outcome:
        """The search's verdict (see the module docstring)."""
        for k in range(len(self.boxes)):
            found = self._descend(k)
            if found is not None:
                return self._outcome(SAT, 0, "", found)
            if time.monotonic() > self.deadline:
                return self._outcome(TIMEOUT, 0, "the time limit passed during the search for counterexamples")
        stack = [(lo[None], hi[None], np.array([d]), np.zeros(1, dtype=int)) for d, (lo, hi) in enumerate(self.boxes)]
        open_boxes, size = 0, len(stack)
        batch = int(self.opt["batch"])
        while stack:
            if time.monotonic() > self.deadline:
                return self._outcome(TIMEOUT, open_boxes, f"the time limit passed with {size} boxes to go")
            lo, hi, d, depth = _pop(stack, batch)
            size -= len(d)
            self.evaluated += len(d)
            L, ok, Z = self.bounds.lower(lo, hi)
            proved_rows = ok & ((L > 0) | (self.bounds.strict[:, None] & (L >= 0)))
            mine = self.M[d].T  # (K, B): the rows of each box's disjunct
            todo = ~(mine & proved_rows).any(axis=0)
            if not todo.any():
                continue
            lo, hi, d, depth = lo[todo], hi[todo], d[todo], depth[todo]
            found = self._try_centres(lo, hi, d)
            if found is not None:
                return self._outcome(SAT, open_boxes, "", found)
            score = np.where(mine[:, todo], np.where(ok[:, todo], L[:, todo], -np.inf), np.nan)
            children, stuck = self._split(lo, hi, d, depth, score, Z[:, :, todo])
            open_boxes += stuck
            if children is not None:
                stack.append(children)
                size += len(children[2])
            if size > int(self.opt["max_frontier"]):
                return self._outcome(UNKNOWN, open_boxes + size, f"the frontier outgrew max_frontier ({size} boxes)")
        if open_boxes:
            return self._outcome(
                UNKNOWN,
                open_boxes,
                f"{open_boxes} boxes could not be decided down to the float64 resolution or "
                "max_depth, and no counterexample was confirmed in them",
            )
        return self._outcome(UNSAT, 0, "every box of every disjunct has a row proved violated")

    def _outcome(self, status: str, open_boxes: int, reason: str, found: Any = None) -> Outcome:
        return Outcome(status, found, self.evaluated, open_boxes, time.monotonic() - self.start, reason)

    def _split(self, lo, hi, d, depth, score, Z):
        """The children of the open boxes, and how many could not be split."""
        B, n = lo.shape
        mid = lo + (hi - lo) / 2
        can = (mid > lo) & (mid < hi) & (depth < int(self.opt["max_depth"]))[:, None]
        best = np.nanargmax(np.where(np.isnan(score), -np.inf, score), axis=0) if score.size else np.zeros(B, int)
        weight = Z[best, :, np.arange(B)] if Z.size else np.zeros((B, n))  # (B, n)
        ref = np.array([self.boxes[k][1] - self.boxes[k][0] for k in d]).reshape(B, n)
        relative = (hi - lo) / np.where(ref > 0, ref, 1.0)
        weight = np.where(weight.max(axis=1, keepdims=True) > 0, weight, relative)
        axis = np.argmax(np.where(can, weight + 1e-300, -1.0), axis=1)
        splittable = can[np.arange(B), axis]
        stuck = int((~splittable).sum())
        if not splittable.any():
            return None, stuck
        rows = np.flatnonzero(splittable)
        lo, hi, d, depth, axis = lo[rows], hi[rows], d[rows], depth[rows], axis[rows]
        m = mid[rows, axis]
        left_hi, right_lo = hi.copy(), lo.copy()
        left_hi[np.arange(len(rows)), axis] = m
        right_lo[np.arange(len(rows)), axis] = m
        return (
            np.concatenate([right_lo, lo]),
            np.concatenate([hi, left_hi]),
            np.concatenate([d, d]),
            np.concatenate([depth + 1, depth + 1]),
        ), stuck

    def _violation(self, X: np.ndarray, d: np.ndarray) -> np.ndarray:
        """``max_k g_k`` over each point's disjunct's rows (float64; ``-inf`` without rows)."""
        G = self.bounds.values(X)  # (K, N)
        G = np.where(np.isnan(G), np.inf, G)
        return np.where(self.M[d].T, G, -np.inf).max(axis=0, initial=-np.inf)

    def _try_centres(self, lo: np.ndarray, hi: np.ndarray, d: np.ndarray) -> Any:
        C = lo + (hi - lo) / 2
        return self._confirm_best(C, d)

    def _confirm_best(self, X: np.ndarray, d: np.ndarray) -> Any:
        v = self._violation(X, d)
        for i in np.argsort(v)[:CONFIRMS_PER_BATCH]:
            if not v[i] <= 0:
                break
            got = self.confirm(int(d[i]), X[i])
            if got is not None:
                return int(d[i]), got[0], got[1]
        return None

    def _descend(self, d: int) -> Any:
        """Projected sign-gradient descent of ``max_k g_k`` on disjunct ``d``'s box."""
        n_starts = int(self.opt["attack_points"])
        lo, hi = self.boxes[d]
        X = np.vstack([lo + (hi - lo) / 2, self.rng.uniform(lo, hi, size=(max(n_starts - 1, 0), len(lo)))])
        dd = np.full(len(X), d)
        rows = np.flatnonzero(self.M[d])
        found = self._confirm_best(X, dd)
        if found is not None or not len(rows) or n_starts == 0:
            return found
        for step in np.geomspace(STEP_FIRST, STEP_LAST, DESCENT_STEPS):
            if time.monotonic() > self.deadline:
                return None
            G = self.bounds.values(X)[rows]  # (r, N)
            J = self.bounds.jacobians(X)[:, rows, :]  # (N, r, n)
            worst = np.argmax(np.where(np.isnan(G), -np.inf, G), axis=0)
            grad = J[np.arange(len(X)), worst, :]
            X = np.clip(X - step * (hi - lo) * np.sign(np.nan_to_num(grad)), lo, hi)
        return self._confirm_best(X, dd)


def _pop(stack: list, batch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Up to ``batch`` boxes from the top of the stack (the newest first: depth first)."""
    parts = []
    count = 0
    while stack and count < batch:
        lo, hi, d, depth = stack.pop()
        take = min(batch - count, len(d))
        if take < len(d):
            stack.append((lo[:-take], hi[:-take], d[:-take], depth[:-take]))
            lo, hi, d, depth = lo[-take:], hi[-take:], d[-take:], depth[-take:]
        parts.append((lo, hi, d, depth))
        count += take
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))  # type: ignore[return-value]

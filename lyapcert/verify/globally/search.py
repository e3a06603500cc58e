"""Branch and bound over ``R^n`` minus the target, in compactified coordinates.

Every ``x != 0`` is ``x = rho u`` with ``u`` on the surface of the cube ``[-1, 1]^n`` (one of
its ``2n`` faces ``u_i = +-1``) and ``rho = |x|_inf > 0``. A *cell* is a face, a box of the
face's other ``n - 1`` coordinates and an interval of ``s = log rho``; the cells of
``s`` in ``[log rho_0, log rho_inf]`` tile the annulus ``rho_0 <= |x|_inf <= rho_inf``, and
splitting in ``s`` treats every scale alike (a cell at ``rho ~ 1e5`` is as fine, relative to
its size, as one at ``rho ~ 1e-5``). Each cell is enclosed in the axis box
``[rho] x [u]`` (interval products) and handed to the interval bounds of
:class:`~lyapcert.verify.core.bounds.Bounders`; samples re-checked in float64 with the
model refute cells. The two ends, ``rho < rho_0`` and ``rho > rho_inf``, cannot be bounded by
intervals of a general function; they are left *open* and reported so, unless a family
proof (:mod:`lyapcert.verify.globally.families`) covers them.

Conditions, per cell: ``positivity`` (``V > 0``), ``guard`` (``|gradV|^2 |x|^2 > gamma V^2``:
the relative guard inactive) and, for a field that is not lyapcert's projected one,
``decrease`` (``Vdot < 0``).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from ..core.bounds import Bounders, guard_upper_bound
from ..core.boxes import Rows
from ..core.norms import row_norms
from ..core.problem import Guard, Problem
from ..interval.ops import i_mul


@dataclasses.dataclass
class Cells(Rows):
    """Cells of the compactified space: face axis and sign, face-coordinate boxes ``(B, n)``
    (the face axis fixed at the sign), ``s = log rho`` intervals and depths."""

    axis: np.ndarray
    sign: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    s_lo: np.ndarray
    s_hi: np.ndarray
    depth: np.ndarray

    @classmethod
    def initial(cls, n: int, rho0: float, rho_inf: float, s_cells: int) -> Cells:
        edges = np.linspace(np.log(rho0), np.log(rho_inf), s_cells + 1)
        rows = [(i, sg) for i in range(n) for sg in (-1.0, 1.0)]
        B = len(rows) * s_cells
        axis = np.repeat([r[0] for r in rows], s_cells)
        sign = np.repeat([r[1] for r in rows], s_cells)
        u_lo, u_hi = -np.ones((B, n)), np.ones((B, n))
        u_lo[np.arange(B), axis] = sign
        u_hi[np.arange(B), axis] = sign
        return cls(
            axis=axis,
            sign=sign,
            u_lo=u_lo,
            u_hi=u_hi,
            s_lo=np.tile(edges[:-1], len(rows)),
            s_hi=np.tile(edges[1:], len(rows)),
            depth=np.zeros(B, dtype=np.int16),
        )

    def x_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis boxes enclosing the cells: ``[exp(s)] x [u]`` per coordinate, rounded outward."""
        r_lo = np.nextafter(np.exp(self.s_lo), 0) * (1 - 1e-15)
        r_hi = np.nextafter(np.exp(self.s_hi), np.inf) * (1 + 1e-15)
        R_lo, R_hi = np.broadcast_to(r_lo[:, None], self.u_lo.shape), np.broadcast_to(r_hi[:, None], self.u_lo.shape)
        return i_mul(R_lo, R_hi, self.u_lo, self.u_hi)

    def sample(self, rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
        """``m`` random points per cell (uniform in ``u`` and in ``s``) and their owner rows."""
        owner = np.repeat(np.arange(len(self)), m)
        u = rng.uniform(self.u_lo[owner], self.u_hi[owner])
        rho = np.exp(rng.uniform(self.s_lo[owner], self.s_hi[owner]))
        return u * rho[:, None], owner

    def bisect(self) -> Cells:
        """Split each cell across ``s`` or its widest free face coordinate, whichever is wider
        (``s`` weighted by 1/2: a unit of ``log rho`` against a face of width 2)."""
        w = self.u_hi - self.u_lo
        k = np.argmax(w, axis=1)
        wu = w[np.arange(len(self)), k]
        along_s = 0.5 * (self.s_hi - self.s_lo) >= wu
        a, b = self.take(slice(None)), self.take(slice(None))
        mid_s = 0.5 * (self.s_lo + self.s_hi)
        a.s_hi = np.where(along_s, mid_s, a.s_hi)
        b.s_lo = np.where(along_s, mid_s, b.s_lo)
        rows = np.flatnonzero(~along_s)
        mid_u = 0.5 * (self.u_lo[rows, k[rows]] + self.u_hi[rows, k[rows]])
        a.u_hi = a.u_hi.copy()
        b.u_lo = b.u_lo.copy()
        a.u_hi[rows, k[rows]] = mid_u
        b.u_lo[rows, k[rows]] = mid_u
        out = Cells.concat([a, b])
        out.depth = out.depth + 1
        return out


@dataclasses.dataclass
class GlobalSearch:
    """The outcome: ``status`` per condition (``proved`` on every cell, ``refuted``, ``open``),
    counterexamples ``(condition, point)``, open cells ``(|x|_inf range, condition)`` and counts."""

    status: dict[str, str]
    counterexamples: list[dict[str, Any]]
    open_cells: list[dict[str, Any]]
    cells: int
    samples: int
    seconds: float
    rho0: float
    rho_inf: float


def search(
    prob: Problem,
    conditions: list[str],
    gamma: float,
    rho0: float,
    rho_inf: float,
    *,
    time_limit: float = 30.0,
    max_cells: int = 200_000,
    samples: int = 2,
    seed: int = 0,
    batch: int = 2048,
    max_depth: int = 40,
) -> GlobalSearch:
    """Branch and bound of ``conditions`` over the annulus ``rho0 <= |x|_inf <= rho_inf``."""
    t0 = time.perf_counter()
    bounders, _ = Bounders.build(
        prob, None, direct="decrease" in conditions, affine=False, mean_value=True, smooth=True
    )
    rng = np.random.default_rng(seed)
    queue = Cells.initial(prob.n, rho0, rho_inf, 16)
    unproved: set[str] = set()
    counter: list[dict[str, Any]] = []
    open_cells: list[dict[str, Any]] = []
    refuted: set[str] = set()
    evaluated = n_samples = 0
    while len(queue):
        if evaluated >= max_cells or time.perf_counter() - t0 > time_limit:
            open_cells += _describe(queue, "budget")
            unproved |= set(conditions)
            break
        cells, queue = queue.take(slice(0, batch)), queue.take(slice(batch, None))
        evaluated += len(cells)
        ok = _prove(bounders, cells, conditions, gamma)
        done = ok.all(axis=1)
        pts, owner = cells.sample(rng, samples)
        n_samples += pts.shape[0]
        bad = _refute(prob, pts, conditions, gamma)
        for k, c in enumerate(conditions):
            hit = np.flatnonzero(bad[:, k] & ~ok[owner, k])
            if hit.size:
                refuted.add(c)
                counter.append({"condition": c, "point": pts[hit[0]].tolist()})
        hit_rows = np.isin(np.arange(len(cells)), owner[bad.any(axis=1)])
        unproved |= {c for k, c in enumerate(conditions) if np.any(hit_rows & ~ok[:, k])}
        keep = ~done & ~hit_rows
        deep = keep & (cells.depth >= max_depth)
        open_cells += _describe(cells.take(deep), "depth")
        unproved |= {c for k, c in enumerate(conditions) if np.any(deep & ~ok[:, k])}
        rest = cells.take(keep & ~deep)
        if len(rest):
            queue = Cells.concat([queue, rest.bisect()])
    status = {c: "refuted" if c in refuted else ("open" if c in unproved else "proved") for c in conditions}
    return GlobalSearch(
        status, counter[:20], open_cells[:20], evaluated, n_samples, time.perf_counter() - t0, rho0, rho_inf
    )


def _prove(bounders: Bounders, cells: Cells, conditions: list[str], gamma: float) -> np.ndarray:
    lo, hi = cells.x_boxes()
    v_lo, _, g2_lo, g_ok, v_hi = bounders.energy_bounds(lo, hi)
    out = {"positivity": v_lo > 0}
    if "guard" in conditions:  # Guard checks gamma: a finite number in (0, 1]
        out["guard"] = g_ok & (g2_lo > guard_upper_bound(Guard("relative", gamma), lo, hi, v_hi))
    if "decrease" in conditions:
        d_hi, _ = bounders.vdot_upper(lo, hi)
        out["decrease"] = d_hi < 0
    return np.stack([out[c] for c in conditions], axis=1)


def _refute(prob: Problem, P: np.ndarray, conditions: list[str], gamma: float) -> np.ndarray:
    bad = violations(P, prob.recheck(P), gamma, conditions)
    return np.stack([bad[c] for c in conditions], axis=1)


def violations(P: np.ndarray, chk: dict[str, np.ndarray], gamma: float, conditions: list[str]) -> dict[str, np.ndarray]:
    """Per condition (``positivity``, ``guard``, ``decrease``), the rows of ``P`` where it fails
    for the float64 values ``chk`` (:meth:`Problem.recheck` at ``P``); NaN counts as failing."""
    V = chk["V"]
    with np.errstate(over="ignore", invalid="ignore"):
        out = {"positivity": ~(V > 0)}
        if "guard" in conditions:
            out["guard"] = ~(row_norms(chk["gradV"]) * row_norms(P) >= np.sqrt(gamma) * V)
        if "decrease" in conditions:
            out["decrease"] = ~(chk["Vdot"] < 0)
    return {c: out[c] for c in conditions}


def _describe(cells: Cells, reason: str) -> list[dict[str, Any]]:
    return [
        {
            "rho_inf_norm": [float(np.exp(cells.s_lo[i])), float(np.exp(cells.s_hi[i]))],
            "face": f"{'+' if cells.sign[i] > 0 else '-'}x{int(cells.axis[i]) + 1}",
            "u_lo": cells.u_lo[i].tolist(),
            "u_hi": cells.u_hi[i].tolist(),
            "reason": reason,
        }
        for i in range(min(len(cells), 20))
    ]

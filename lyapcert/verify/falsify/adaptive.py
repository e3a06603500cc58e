"""The audit's adaptive sampling and its coverage measurement (stages 1b and 1c of
:func:`~lyapcert.verify.audit`).

*Adaptive sampling.* After the first stage (a grid, or scrambled Sobol points from 6-D on,
:func:`~lyapcert.verify.falsify.points.grid_points`), ``adaptive_rounds`` rounds each add
``adaptive_points`` points where the box conditions (positivity, decrease, critical points,
the guard) are worst so far. A round shares its points equally among the conditions, and each
condition's share equally among its ``adaptive_centres`` worst points outside the ball (spread
out: no two closer than the round's half-width), among every point evaluated so far. Around
each centre ``c`` the points are scrambled Sobol points of the cube ``|u - c|_inf <= h`` cut to
the box, in the box's scaled units (the box onto ``[0, 1]^n``). The first round's ``h`` is
``N^(-1/n)``, the side of the cube each of the first stage's ``N`` points stands for, so that
the first round explores the cell of each centre and its neighbours' halves; each further round
halves it. The scores are those of the first stage, normalised by the scales measured there
(the concentrated points do not move the medians). The new points join the first stage's for
every later stage: the local searches start from the worst of all, and the re-check takes them
all. The rounds find what lies near the worst points so far (a small violation on a larger
near-violation, the usual shape of a failure of a learned certificate); a violation with no
trace of itself beyond its own radius is found only by a point falling inside it, which the
coverage numbers below put odds on.

*Coverage.* :func:`measure_coverage` reports, over every box point evaluated (first stage and
adaptive), the numbers of :func:`~lyapcert.verify.falsify.coverage.coverage` (a lower
estimate of the covering radius, the median nearest-point distance, the fraction of the box
within ``coverage_radius``, the per-axis projections), all in scaled units.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import conditions as C
from .coverage import coverage, grid_dispersion, scaled
from .points import sobol_in, spread_top
from .state import AuditState, all_finite

#: The conditions of the box outside the ball, which the adaptive rounds sample for.
BOX_CONDITIONS = ("positivity", "decrease", "critical_point", "guard")
#: The factor by which each adaptive round shrinks the cubes around the centres.
SHRINK = 0.6


def box_scores(st: AuditState, name: str) -> np.ndarray:
    """The score of box condition ``name`` at every point of the grid stage (NaN inside the
    ball and where a term is not finite)."""
    grid = st.grid_stage
    s = C.scores(name, grid.X, grid.terms, st.scales, st.prob.guard)
    s[~grid.outside | ~grid.finite] = np.nan
    return s


def _best(s: np.ndarray) -> float | None:
    return float(np.nanmax(s)) if np.isfinite(s).any() else None


def _round_points(st: AuditState, names: list[str], h: float, rnd: int) -> tuple[np.ndarray, dict[str, int]]:
    """The points of adaptive round ``rnd`` (model coordinates) and how many each condition placed."""
    opt, lo, hi = st.opt, st.lo, st.hi
    U = scaled(st.grid_stage.X, lo, hi)
    total = opt["adaptive_points"]
    new: list[np.ndarray] = []
    placed: dict[str, int] = {}
    for ci, name in enumerate(names):
        share = total // len(names) + (1 if ci < total % len(names) else 0)
        s = box_scores(st, name)
        st.adaptive_info["best_score"][name].append(_best(s))
        k = max(1, min(opt["adaptive_centres"], share))
        centres = U[spread_top(U, s, k, h)] if share else U[:0]
        placed[name] = 0
        for j, c in enumerate(centres):
            count = share // len(centres) + (1 if j < share % len(centres) else 0)
            a, b = np.maximum(c - h, 0.0), np.minimum(c + h, 1.0)
            P = sobol_in(a, b, count, [opt["seed"], rnd, ci, j])
            new.append(np.clip(lo + P * (hi - lo), lo, hi))
            placed[name] += count
    return (np.vstack(new) if new else np.zeros((0, lo.size))), placed


def adaptive_sampling(st: AuditState) -> None:
    """The adaptive rounds (module docstring); their points join ``st.grid``."""
    names = [c for c in BOX_CONDITIONS if c in st.results]
    rounds = st.opt["adaptive_rounds"] if names else 0
    grid = st.grid_stage
    h = float(grid.X.shape[0] ** (-1.0 / st.prob.n))
    info: dict[str, Any] = {"rounds": rounds, "points": 0, "half_widths": [], "best_score": {c: [] for c in names}}
    st.adaptive_info = info
    for rnd in range(rounds):
        P, placed = _round_points(st, names, h, rnd)
        terms, _ = st.prob.grid_terms(P, st.opt["grid_backend"])
        grid.X = np.vstack([grid.X, P])
        grid.terms = {k: np.concatenate([v, terms[k]]) for k, v in grid.terms.items()}
        grid.outside = np.concatenate([grid.outside, np.linalg.norm(P, axis=1) >= st.r_min])
        grid.finite = np.concatenate([grid.finite, all_finite(terms, st.prob.has_field)])
        for name, count in placed.items():
            st.results[name].adaptive_points += count
        info["points"] += int(P.shape[0])
        info["half_widths"].append(h)
        h *= SHRINK
    for name in names if rounds else ():
        info["best_score"][name].append(_best(box_scores(st, name)))


def measure_coverage(st: AuditState) -> None:
    """The coverage numbers of every box point evaluated (module docstring), into ``st.coverage``."""
    grid, opt = st.grid_stage, st.opt
    rng = np.random.default_rng([opt["seed"], 1])  # its own stream: the probes move no other sample
    cov = coverage(scaled(grid.X, st.lo, st.hi), opt["coverage_probes"], opt["coverage_radius"], rng)
    if cov.get("hole") is not None:  # the centre of the largest empty ball found, in the model's coordinates
        cov["hole"] = (st.lo + np.asarray(cov["hole"]) * (st.hi - st.lo)).tolist()
    cov["first_stage"] = int(st.grid_info["points"])
    cov["adaptive"] = int(st.adaptive_info.get("points", 0))
    if st.grid_info.get("sampling") == "grid":
        cov["grid_dispersion"] = grid_dispersion(st.grid_info["resolution"])  # of the grid alone, exact
    st.coverage = cov

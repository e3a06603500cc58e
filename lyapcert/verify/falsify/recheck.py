"""Stage 5 of :func:`~lyapcert.verify.audit`, the re-check: every candidate (the worst
violating grid points, the shell samples and every final IPOPT iterate) re-evaluated in float64
with the original model, its margin recorded, the counterexamples deduplicated (points closer
than ``dedup_rtol`` times the region's diameter are one) and counted."""

from __future__ import annotations

import numpy as np

from . import conditions as C
from .points import dedup, into_box_outside_ball, onto_shell
from .report import ConditionResult, Counterexample
from .state import AuditState

#: Most violating grid points re-checked per condition (all violating ones are counted).
GRID_RECHECK = 200


def recheck(st: AuditState) -> None:
    """Re-check every candidate with the original model, record margins and counterexamples,
    then keep the ``max_report`` worst of each condition (all are counted)."""
    for name, res in st.results.items():
        if name not in ("equilibrium", "finite"):
            _recheck_condition(st, name, res)
    for res in st.results.values():
        res.counterexamples.sort(key=lambda c: -c.score if np.isfinite(c.score) else -np.inf)
        res.n_counterexamples = len(res.counterexamples)
        res.counterexamples = res.counterexamples[: st.opt["max_report"]] if st.opt["max_report"] else []


def _worst_and_violating(name: str, s: np.ndarray, tol: C.Tolerances) -> np.ndarray:
    """Sorted indices of the best finite score and of the ``GRID_RECHECK`` worst violating ones."""
    ok = np.flatnonzero(np.isfinite(s))
    if not ok.size:
        return ok
    best = ok[np.argsort(-s[ok], kind="stable")]
    viol = best[C.violates(name, s[best], tol)][:GRID_RECHECK]
    return np.unique(np.concatenate([best[:1], viol]))


def _project(st: AuditState, name: str, P: np.ndarray) -> np.ndarray:
    """Put final iterates exactly into their region (IPOPT satisfies bounds to ~1e-8)."""
    if name == "growth":
        return onto_shell(P, st.far_radius, st.far_radius)
    if name == "local_positivity":
        return onto_shell(P, 0.01 * st.r_min, st.r_min)
    return into_box_outside_ball(P, st.lo, st.hi, st.r_min)


def _candidates(st: AuditState, name: str, res: ConditionResult) -> tuple[list[np.ndarray], list[str]]:
    """The points to re-check for ``name`` (grid or shell, then final iterates) and their sources."""
    cand: list[np.ndarray] = []
    src: list[str] = []
    if name in st.grid_scores:
        points, s, source = st.grid_stage.X, st.grid_scores[name], "grid"
    elif name in st.samples:
        (points, s), source = st.samples[name], "sphere"
        res.grid_points = int(points.shape[0])
        res.grid_violations = int(C.violates(name, s[np.isfinite(s)], st.tol).sum())
    else:
        points = None
    if points is not None:
        pick = _worst_and_violating(name, s, st.tol)
        if pick.size:
            cand.append(points[pick])
            src += [source] * pick.size
    run = st.finals[name]
    if run.points.size:
        cand.append(_project(st, name, run.points))
        src += ["local"] * run.points.shape[0]
    return cand, src


def _recheck_condition(st: AuditState, name: str, res: ConditionResult) -> None:
    """Solver outcomes, margin and the distinct re-checked counterexamples of ``name``."""
    run = st.finals[name]
    res.solver_successes, res.solver_failures, res.statuses = run.successes, run.failures, dict(run.statuses)
    cand, src = _candidates(st, name, res)
    if not cand:
        return
    P = np.vstack(cand)
    chk = st.prob.recheck(P)
    s = C.scores(name, P, chk, st.scales, st.prob.guard)
    if name == "growth":
        res.extra.update({"far_radius": st.far_radius, "Vmax_on_box": st.scales.Vmax})
    valid = np.isfinite(s)
    if valid.any():
        _record_margin(name, res, P, s, chk, valid)
    bad = np.flatnonzero(valid & C.violates(name, s, st.tol))
    if bad.size:
        scale = {"growth": 2 * st.far_radius, "local_positivity": 2 * st.r_min}.get(name, st.diameter)
        keep = [bad[j] for j in dedup(P[bad], s[bad], st.opt["dedup_rtol"] * scale)]
        vals = C.values(name, P, chk)
        res.counterexamples.extend(
            Counterexample(name, P[i].tolist(), float(vals[i]), float(s[i]), src[i]) for i in keep
        )


def _record_margin(
    name: str, res: ConditionResult, P: np.ndarray, s: np.ndarray, chk: dict[str, np.ndarray], valid: np.ndarray
) -> None:
    """The largest valid score, where it is, and the condition's extra numbers."""
    i = int(np.flatnonzero(valid)[np.argmax(s[valid])])
    res.margin, res.margin_point = float(s[i]), P[i].tolist()
    if name == "local_positivity":
        with np.errstate(divide="ignore", invalid="ignore"):
            c_all = chk["V"][valid] / np.einsum("ij,ij->i", P[valid], P[valid])
        res.extra["c"] = float(np.min(c_all))
    if name == "growth":
        res.extra["min_V_far"] = float(np.min(chk["V"][valid]))
    if name == "guard":
        g2 = np.einsum("ij,ij->i", chk["gradV"], chk["gradV"])[valid]
        res.extra["min_|gradV|^2"] = float(np.min(g2))

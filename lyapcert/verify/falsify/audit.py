"""``audit(energy, field, domain)``: search hard for counterexamples to a Lyapunov certificate.

The audit is a pipeline of stages over one :class:`~lyapcert.verify.falsify.state.AuditState`:

1. *grid* -- ``V``, ``gradV``, ``f`` and ``Vdot`` on a dense grid of the box (a point budget,
   default 1e5: 316^2 in 2-D, 46^3 in 3-D; from 6-D on, or where the grid would have fewer
   than 3 points per axis, as many scrambled Sobol points instead, see
   :func:`~lyapcert.verify.falsify.points.grid_points` for the numbers behind the rule); the
   normalising scales of :mod:`lyapcert.verify.falsify.conditions` are measured there;
   then *adaptive* -- ``adaptive_rounds`` rounds of ``adaptive_points`` Sobol points in
   shrinking cubes around the worst points so far of each box condition, and *coverage* --
   what all these points cover (:mod:`lyapcert.verify.falsify.adaptive`);
2. *exact* -- ``V(0) = 0``, ``f(0) = 0`` and finiteness on the grid;
3. *samples* -- the shell ``r_min/100 <= |x| <= r_min`` (local positivity) and the far shell
   of the growth condition, pushed out until ``V`` on it exceeds twice the box maximum;
4. *local* -- IPOPT from the ``top_k`` worst grid (or shell) points of each condition
   (spread out: no two within three grid spacings) plus ``random_starts`` random points,
   maximising the score under ``lo <= x <= hi`` and ``|x|^2 >= r_min^2``; under
   ``local_time_limit`` each search gets an equal share of the time left, its starts run
   worst first in pieces of :data:`LOCAL_CHUNK`, and those left when its share is spent are
   counted, not run;
5. *re-check* -- every candidate (the worst violating grid points and every final iterate)
   re-evaluated in float64 with the original model, deduplicated (points closer than
   ``dedup_rtol`` times the box diameter are one) and counted
   (:mod:`lyapcert.verify.falsify.recheck`);
6. *report* -- an :class:`~lyapcert.verify.AuditReport`.

This is falsification: a counterexample is a point where a condition fails; finding none is
not a proof.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import casadi as ca
import numpy as np

from ..core.local import LocalRun, LocalSearch, empty_run, ipopt_options, newton_polish
from ..core.problem import Problem
from ..core.report_base import binding
from . import conditions as C
from .adaptive import adaptive_sampling, box_scores, measure_coverage
from .options import check_options
from .points import MIN_GRID_PER_AXIS, SOBOL_FROM_DIM, directions, grid_points, random_in_box, spread_top
from .recheck import GRID_RECHECK, recheck
from .report import VERDICT_FOUND, VERDICT_NONE, AuditReport, ConditionResult, Counterexample, searched_text
from .state import AuditGrid, AuditState, all_finite, prepare


def audit(energy: Any, field: Any = None, domain: Any = None, **options: Any) -> AuditReport:
    """Search for counterexamples to ``V`` being a Lyapunov function of ``f`` on a box.

    Args:
        energy: a lyapcert :class:`~lyapcert.energies.Energy` (any subclass), an object with
            ``to_casadi(x)``, or a ``casadi.Function`` ``R^n -> R``. ``None`` (or a
            StableDynamics / FittedModel passed here with ``field=None``) takes the field's
            own energy.
        field: a :class:`~lyapcert.dynamics.StableDynamics`, a ``FittedModel``, any object
            with ``to_casadi(x)``, a ``casadi.Function`` ``R^n -> R^n``, or ``None`` (only the
            energy's conditions are searched).
        domain: the box ``(lo, hi)`` in the model's coordinates (target at 0), or
            Demonstrations (their bounding box, see :func:`domain_from_demos`). Required
            unless the field is a FittedModel, which carries its data.

    Options (keyword):
        budget (1e5): grid points; ``floor(budget^(1/n))`` per axis, or ``budget`` scrambled
            Sobol points (seeded with ``seed``) from 6-D on or when that is fewer than 3; the
            report's ``grid`` says which (``sampling``, ``resolution``).
        adaptive_rounds (8), adaptive_points (budget // 10), adaptive_centres (5): the
            adaptive rounds (0 rounds: off); the report's ``adaptive`` says what they did.
        coverage_probes (4000), coverage_radius (0.1): the coverage estimate (the report's
            ``coverage``, in the box scaled to the unit cube).
        local_time_limit (None): seconds of the local stage; starts not run are counted.
        r_min (0.01 x box diameter): radius of the ball around the target excluded from the
            positivity, decrease, critical-point and guard searches (checked by
            ``local_positivity`` instead); it must lie in ``[1e-12 R, R)`` with ``R`` the box's
            radius, its farthest point from the target (InvalidInputError otherwise).
        top_k (10), random_starts (20): IPOPT starts per condition; ``local=False`` (or both
            0) runs the grid stage only.
        max_iter (100): IPOPT iterations per start; ``ipopt_options``: more IPOPT options.
        local_mode ("loop" | "thread"), nlp_symbol ("auto" | "SX" | "MX"),
        grid_backend ("auto" | "torch" | "casadi"): how the stages run (see the modules).
        conditions: names to search (default every applicable one of
            :data:`~lyapcert.verify.CONDITIONS`).
        sphere_samples (2000), far_factor (10), far_factor_max (1e6), far_directions (2000):
            local positivity and growth checks (the far shell starts at far_factor x the
            farthest box corner and moves out by factors of 10, up to far_factor_max, until V
            on it exceeds twice the box maximum); seed (0): random starts and directions.
        max_report (10): counterexamples listed per condition (all are counted);
        dedup_rtol (1e-3), pos_rtol, dec_rtol (1e-9), crit_rtol (1e-6), zero_rtol (1e-9):
            tolerances, see :mod:`lyapcert.verify.falsify.conditions`.

    Returns:
        an :class:`~lyapcert.verify.AuditReport`.
    """
    t_start = time.perf_counter()
    st = prepare(energy, field, domain, check_options(options))
    st.timings["setup"] = time.perf_counter() - t_start
    _evaluate_grid(st)
    for stage, run in (
        ("adaptive", adaptive_sampling),
        ("coverage", measure_coverage),
        ("exact", _exact_checks),
        ("samples", _sample_shells),
        ("local", _local_searches),
        ("recheck", recheck),
    ):
        t0 = time.perf_counter()
        run(st)
        st.timings[stage] = time.perf_counter() - t0
    return _report(st, time.perf_counter() - t_start)


# =============================================================== stage 1: grid
def _evaluate_grid(st: AuditState) -> None:
    """The grid, its terms, the scales measured on it and (torch) the twin's deviation."""
    prob = st.prob
    t0 = time.perf_counter()
    X, cover = grid_points(st.lo, st.hi, st.opt["budget"], st.opt["seed"])
    terms, backend = prob.grid_terms(X, st.opt["grid_backend"])
    seconds = st.timings["grid"] = time.perf_counter() - t0
    outside = np.linalg.norm(X, axis=1) >= st.r_min
    finite = all_finite(terms, prob.has_field)
    st.grid = AuditGrid(X, terms, outside, finite, cover["spacing"], cover["start_distance"])
    st.sc = C.measure_scales(X[finite], {k: v[finite] for k, v in terms.items()}, outside[finite])
    st.grid_info = {
        "points": int(X.shape[0]),
        **{k: v for k, v in cover.items() if k != "start_distance"},
        "backend": backend,
        "seconds": seconds,
        "points_per_second": X.shape[0] / max(seconds, 1e-12),
        "outside_ball": int(outside.sum()),
    }
    if cover["sampling"] == "sobol":
        m = int(np.floor(st.opt["budget"] ** (1.0 / prob.n) + 1e-9))
        why = "only the box's corners" if m < MIN_GRID_PER_AXIS else f"a grid is poor from {SOBOL_FROM_DIM}-D on"
        st.notes.append(
            f"grid stage: {X.shape[0]} scrambled Sobol points (seed {st.opt['seed']}) instead of a regular "
            f"grid, which would have {m} point(s) per axis in {prob.n} dimensions ({why})"
        )
    if backend == "torch":
        twin_diff = _twin_difference(st)
        st.grid_info["twin_max_rel_diff"] = twin_diff
        if twin_diff > 1e-8:
            st.notes.append(
                f"the CasADi twin differs from the torch model by up to {twin_diff:.2g} (relative); "
                "IPOPT searches the twin, every reported point is re-checked with the torch model"
            )


def _twin_difference(st: AuditState) -> float:
    """Largest relative difference of ``V`` (and ``Vdot``) between the CasADi twin, which
    IPOPT searches, and the torch model, at up to 64 random grid points."""
    X, terms = st.grid_stage.X, st.grid_stage.terms
    idx = st.rng.choice(X.shape[0], size=min(64, X.shape[0]), replace=False)
    twin = st.prob.casadi_terms(X[idx], chunk=len(idx), mode="serial")
    diffs = []
    for k in ("V", "Vdot") if st.prob.has_field else ("V",):
        a, b = terms[k][idx], twin[k]
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.any():
            diffs.append(float(np.max(np.abs(a[ok] - b[ok]) / (np.abs(a[ok]) + np.median(np.abs(a[ok])) + 1e-300))))
    return max(diffs) if diffs else 0.0


# =============================================================== stage 2: exact checks
def _exact_checks(st: AuditState) -> None:
    """``|V(0)| <= zero_rtol Vtyp``, ``|f(0)| <= zero_rtol F`` and finiteness on the grid."""
    n, sc, res = st.prob.n, st.scales, st.results
    at0 = st.prob.recheck(np.zeros((1, n)))
    if "positivity" in res:
        V0 = float(at0["V"][0])
        res["positivity"].extra["V(0)"] = V0
        s0 = abs(V0) / sc.Vtyp if np.isfinite(V0) else np.inf
        if not s0 <= st.tol.zero_rtol:
            res["positivity"].counterexamples.append(Counterexample("positivity", [0.0] * n, V0, float(s0), "exact"))
    if "equilibrium" in res:
        f0 = float(np.linalg.norm(at0["f"][0]))
        s0 = f0 / sc.F if np.isfinite(f0) else np.inf
        res["equilibrium"].margin, res["equilibrium"].margin_point = float(s0), [0.0] * n
        res["equilibrium"].extra["|f(0)|"] = f0
        if not s0 <= st.tol.zero_rtol:
            res["equilibrium"].counterexamples.append(Counterexample("equilibrium", [0.0] * n, f0, float(s0), "exact"))
    if "finite" in res:
        _check_finite(st, res["finite"])


def _check_finite(st: AuditState, res: ConditionResult) -> None:
    """Count the grid points with a non-finite term; those still non-finite when re-checked
    (at most ``GRID_RECHECK``) are counterexamples."""
    X = st.grid_stage.X
    res.grid_points = int(X.shape[0])
    bad = np.flatnonzero(~st.grid_stage.finite)
    res.grid_violations = int(bad.size)
    res.margin = float(bad.size / X.shape[0])
    if bad.size:
        still = ~all_finite(st.prob.recheck(X[bad[:GRID_RECHECK]]), st.prob.has_field)
        for i in np.flatnonzero(still):
            res.counterexamples.append(Counterexample("finite", X[bad[i]].tolist(), float("nan"), 1.0, "grid"))


# =============================================================== stage 3: shells
def _sample_shells(st: AuditState) -> None:
    """Points on the spheres ``|x| = r_min, r_min/10, r_min/100`` (local positivity) and on
    the far shell (growth; scored in the local stage, once ``Vmax`` is final)."""
    opt, n = st.opt, st.prob.n
    if "local_positivity" in st.results:
        D = directions(n, max(opt["sphere_samples"], 2), st.rng)
        P = np.vstack([rho * D for rho in st.r_min * np.array([1.0, 0.1, 0.01])])
        t_s = st.prob.grid_terms(P, opt["grid_backend"])[0]
        st.samples["local_positivity"] = (P, C.scores("local_positivity", P, t_s, st.scales, st.prob.guard))
        with np.errstate(divide="ignore", invalid="ignore"):
            st.results["local_positivity"].extra["c_sampled"] = float(np.nanmin(t_s["V"] / np.einsum("ij,ij->i", P, P)))
    if "growth" in st.results:
        st.far_shell = _push_far_shell(st)


def _push_far_shell(st: AuditState) -> tuple[np.ndarray, np.ndarray]:
    """The far shell, from ``far_factor`` x the farthest corner out by factors of 10 (up to
    ``far_factor_max``) until ``min V`` on it exceeds ``2 Vmax``: a radially unbounded ``V``
    that grows slowly (``eps |x|^2`` with a small ``eps``) passes, a bounded ``V`` does not.
    Returns the shell's points and ``V`` there; sets ``st.far_radius``."""
    opt = st.opt
    D = directions(st.prob.n, max(opt["far_directions"], 2), st.rng)
    corner = st.far_radius / opt["far_factor"]
    while True:
        P = st.far_radius * D
        t_s = st.prob.grid_terms(P, opt["grid_backend"])[0]
        vmin = float(np.nanmin(t_s["V"])) if np.isfinite(t_s["V"]).any() else -np.inf
        if vmin > 2 * st.scales.Vmax or st.far_radius * 10 > opt["far_factor_max"] * corner * (1 + 1e-12):
            break
        st.far_radius *= 10
    st.results["growth"].extra["far_factor_used"] = st.far_radius / corner
    return P, t_s["V"]


# =============================================================== stage 4: local searches
def _local_searches(st: AuditState) -> None:
    """IPOPT from the worst points of each condition (see the module docstring)."""
    opt, prob, grid = st.opt, st.prob, st.grid_stage
    st.do_local = opt["local"] and (opt["top_k"] + opt["random_starts"]) > 0
    st.ipopts = ipopt_options(opt["max_iter"], opt["ipopt_options"])
    st.finals = {c: empty_run(prob.n) for c in st.results}
    rand = random_in_box(st.lo, st.hi, st.r_min, opt["random_starts"], st.rng)
    r2 = ca.dot(prob.x, prob.x)
    _score_grid(st)
    left = len(st.grid_scores) + ("local_positivity" in st.results) + ("growth" in st.results)
    if opt["local_time_limit"] is not None:
        st.local_end = time.perf_counter() + opt["local_time_limit"]
        st.ipopts["ipopt.max_wall_time"] = float(opt["local_time_limit"])  # no one solve outlasts the budget
    if st.do_local:
        for name, s in st.grid_scores.items():
            crowd = int(st.adaptive_info.get("points", 0))  # the adaptive points crowd the best ones
            starts = np.vstack([grid.X[spread_top(grid.X, s, opt["top_k"], grid.start_distance, crowd)], rand])
            st.results[name].starts = starts.shape[0]
            left = _share_time(st, left)
            if name == "decrease":
                _search_decrease(st, starts, r2)
            else:
                _search(st, name, _box_objective(st, name, r2), [(r2, st.r_min**2, np.inf)], starts, st.lo, st.hi)
        if "critical_point" in st.results and st.finals["critical_point"].points.size:
            _polish_critical_points(st)
        if "local_positivity" in st.results:
            left = _share_time(st, left)
            _search_small_shell(st, r2)
        if "growth" in st.results:
            left = _share_time(st, left)
            _sharpen_vmax(st)
    if "growth" in st.results:
        _search_far_shell(st, r2)


#: Starts per call of the solver when a local time limit is set: the clock is read between calls.
LOCAL_CHUNK = 4


def _share_time(st: AuditState, left: int) -> int:
    """Give the next of ``left`` local searches an equal share of the time left
    (``st.local_deadline``; what one leaves unused goes to the later ones); returns ``left - 1``."""
    now = time.perf_counter()
    st.local_deadline = now + max(st.local_end - now, 0.0) / max(left, 1)
    return left - 1


def _budgeted(st: AuditState, name: str, starts: np.ndarray) -> Iterator[np.ndarray]:
    """``starts`` in one piece, or, under ``local_time_limit``, in pieces of
    :data:`LOCAL_CHUNK` (worst starts first) while the search's deadline is ahead; the starts
    left are counted in the condition's ``extra["starts_not_run"]``."""
    if not np.isfinite(st.local_deadline):
        yield starts
        return
    for i in range(0, starts.shape[0], LOCAL_CHUNK):
        if time.perf_counter() >= st.local_deadline:
            extra = st.results[name].extra
            extra["starts_not_run"] = extra.get("starts_not_run", 0) + starts.shape[0] - i
            return
        yield starts[i : i + LOCAL_CHUNK]


def _score_grid(st: AuditState) -> None:
    """Scores of the box conditions on the grid (NaN inside the ball and where not finite)."""
    grid = st.grid_stage
    for name in ("positivity", "decrease", "critical_point", "guard"):
        if name in st.results:
            s = st.grid_scores[name] = box_scores(st, name)
            st.results[name].grid_points = int((grid.outside & grid.finite).sum())
            st.results[name].grid_violations = int(C.violates(name, s[grid.outside & grid.finite], st.tol).sum())


def _box_objective(st: AuditState, name: str, r2: Any) -> Any:
    """What IPOPT minimises for a box condition other than decrease: minus its score, up to
    a monotone change (squares, where the score has a norm)."""
    prob, sc = st.prob, st.scales
    if name == "positivity":
        return prob.V / (sc.kappa * r2)
    if name == "critical_point":
        return ca.dot(prob.gradV, prob.gradV) / (sc.kappa**2 * r2)
    if prob.field_guard().mode == "relative":  # guard: |gradV|^2 / G, up to the constant gamma
        return ca.dot(prob.gradV, prob.gradV) * r2 / (prob.V * prob.V + 1e-300)
    return ca.dot(prob.gradV, prob.gradV) / sc.G**2


def _search(
    st: AuditState,
    name: str,
    objective: Any,
    constraints: list[tuple[Any, float, float]],
    starts: np.ndarray,
    lbx: np.ndarray,
    ubx: np.ndarray,
    x: Any = None,
) -> None:
    """One NLP in ``x`` (default the problem's symbol) from ``starts``; its final iterates
    join the condition's."""
    if not starts.shape[0]:  # nothing to start from (e.g. every start on the other piece of Eq. 5)
        return
    t = time.perf_counter()
    search = LocalSearch(st.prob.x if x is None else x, objective, constraints, st.ipopts, f"audit_{name}")
    for chunk in _budgeted(st, name, starts):
        st.finals[name] = st.finals[name].merge(search.run(chunk, lbx, ubx, st.opt["local_mode"]))
    st.results[name].seconds += time.perf_counter() - t


def _search_decrease(st: AuditState, starts: np.ndarray, r2: Any) -> None:
    """Maximise ``Vdot / (nu |x|^2)``: for a StableDynamics field on the smooth piece of Eq. 5
    each start lies in (the pieces share their boundary), else ``Vdot`` itself."""
    prob, nu, r_min, lo, hi = st.prob, st.scales.nu, st.r_min, st.lo, st.hi
    symbol = "MX" if st.opt["nlp_symbol"] in ("auto", "MX") else "SX"
    pieces = prob.stable_dynamics_pieces(symbol)
    if pieces is None:
        _search(st, "decrease", -prob.vdot_expr() / (nu * r2), [(r2, r_min**2, np.inf)], starts, lo, hi)
        if prob.torch_field:
            st.notes.append(
                "decrease: the StableDynamics structure could not be rebuilt; "
                "searched Vdot directly (kinked at the projection switch)"
            )
        return
    xp = pieces["x"]
    r2p = ca.dot(xp, xp)
    ball = [(r2p, r_min**2, np.inf)]
    if not starts.shape[0]:
        return
    sw = ca.Function("switch", [xp], [pieces["switch"]])
    active = np.array(sw.map(starts.shape[0])(np.clip(starts, lo, hi).T), dtype=float).ravel() >= 0
    _search(
        st,
        "decrease",
        -pieces["inactive"] / (nu * r2p),
        ball + [(pieces["switch"], -np.inf, 0.0)],
        starts[~active],
        lo,
        hi,
        xp,
    )
    _search(
        st,
        "decrease",
        -pieces["active"] / (nu * r2p),
        ball + [(pieces["switch"], 0.0, np.inf)],
        starts[active],
        lo,
        hi,
        xp,
    )
    st.results["decrease"].extra["search"] = (
        f"the smooth piece of Eq. 5 each start lies in (projection active: {int(active.sum())}, "
        f"inactive: {int((~active).sum())} starts), {symbol} NLP"
    )


def _polish_critical_points(st: AuditState) -> None:
    """Newton steps on ``gradV = 0`` from the near-critical iterates, so that ``|gradV|``
    really reaches ~0; the polished points join the iterates."""
    prob, run = st.prob, st.finals["critical_point"]
    P = run.points
    tP = prob.casadi_terms(P, chunk=max(1, P.shape[0]), mode="serial")
    near = C.scores("critical_point", P, tP, st.scales, prob.guard) >= -1e-3
    if near.any():
        H, _ = ca.hessian(prob.V, prob.x)
        gh = ca.Function("gh", [prob.x], [prob.gradV, H])
        run.points = np.vstack([P, newton_polish(gh, P[near])])


def _search_small_shell(st: AuditState, r2: Any) -> None:
    """Minimise ``V / (kappa |x|^2)`` on the shell ``r_min/100 <= |x| <= r_min``."""
    opt, r_min, n = st.opt, st.r_min, st.prob.n
    P, s = st.samples["local_positivity"]
    k = opt["random_starts"]
    shell = directions(n, max(k, 2), st.rng)[:k] * st.rng.uniform(0.01 * r_min, r_min, size=(k, 1))
    starts = np.vstack([P[spread_top(P, s, opt["top_k"], 0.3 * r_min)], shell])
    st.results["local_positivity"].starts = starts.shape[0]
    inf = np.full(n, np.inf)
    _search(
        st,
        "local_positivity",
        st.prob.V / (st.scales.kappa * r2),
        [(r2, (0.01 * r_min) ** 2, r_min**2)],
        starts,
        -inf,
        inf,
    )


def _sharpen_vmax(st: AuditState) -> None:
    """Raise ``Vmax`` (the largest ``V`` on the box) by maximising ``V`` from the three
    highest grid points; the solves count to the growth condition."""
    grid, prob, lo, hi = st.grid_stage, st.prob, st.lo, st.hi
    top = np.argsort(-np.where(grid.finite, grid.terms["V"], -np.inf))[:3]
    t = time.perf_counter()
    s_max = LocalSearch(prob.x, -prob.V / max(abs(st.scales.Vmax), 1e-300), [], st.ipopts, "audit_growth_vmax")
    run_max = s_max.run(grid.X[top], lo, hi, st.opt["local_mode"])
    if run_max.points.size:
        vm = prob.recheck(np.clip(run_max.points, lo, hi))["V"]
        vm = vm[np.isfinite(vm)]
        if vm.size and vm.max() > st.scales.Vmax:
            st.scales.Vmax = float(vm.max())
    solves = LocalRun(np.zeros((0, prob.n)), run_max.successes, run_max.failures, run_max.statuses)
    st.finals["growth"] = st.finals["growth"].merge(solves)
    st.results["growth"].seconds += time.perf_counter() - t


def _search_far_shell(st: AuditState, r2: Any) -> None:
    """Score the far shell against the final ``Vmax`` and minimise ``V`` on it."""
    opt, n, R = st.opt, st.prob.n, st.far_radius
    assert st.far_shell is not None  # pushed out by the local-positivity stage, which runs before
    P, V = st.far_shell
    s = C.scores("growth", P, {"V": V}, st.scales, st.prob.guard)
    st.samples["growth"] = (P, s)
    if st.do_local:
        starts = np.vstack(
            [
                P[spread_top(P, s, opt["top_k"], 0.05 * R)],
                R * directions(n, max(opt["random_starts"], 1), st.rng)[: opt["random_starts"]],
            ]
        )
        st.results["growth"].starts = starts.shape[0]
        inf = np.full(n, np.inf)
        _search(st, "growth", st.prob.V / max(abs(st.scales.Vmax), 1e-300), [(r2, R**2, R**2)], starts, -inf, inf)


# =============================================================== stage 6: report
def _report(st: AuditState, seconds: float) -> AuditReport:
    """The report of the finished stages; ``seconds``: the audit's wall time."""
    opt, prob, results = st.opt, st.prob, st.results
    found = any(r.n_counterexamples for r in results.values())
    settings = {k: v for k, v in opt.items() if k != "ipopt_options"}
    settings["ipopt_options"] = dict(st.ipopts)
    settings["domain_rule"] = st.domain_rule
    sc = st.scales
    local = _local_info(st)
    return AuditReport(
        verdict=VERDICT_FOUND if found else VERDICT_NONE,
        conditions=list(results),
        results=results,
        dim=prob.n,
        lo=st.lo.tolist(),
        hi=st.hi.tolist(),
        r_min=st.r_min,
        r_min_rule=st.r_min_rule,
        far_radius=st.far_radius if "growth" in results else None,
        grid=st.grid_info,
        adaptive=st.adaptive_info,
        coverage=st.coverage,
        searched=searched_text(st.grid_stage.X.shape[0], prob.n, st.adaptive_info, st.coverage, local),
        local=local,
        scales={"kappa": sc.kappa, "nu": sc.nu, "G": sc.G, "F": sc.F, "Vtyp": sc.Vtyp, "Vmax": sc.Vmax},
        energy=prob.energy_description,
        field=prob.field_description,
        **binding(prob.energy, prob.field),
        seconds=seconds,
        timings=st.timings,
        settings=settings,
        notes=st.notes,
        model_terms=_terms_at(prob, opt["grid_backend"]),
    )


def _terms_at(prob: Problem, backend: str) -> Callable[[np.ndarray], dict[str, np.ndarray]]:
    """The audited model's terms at the rows of an array, for the report's figure."""
    return lambda P: prob.grid_terms(P, backend)[0]


def _local_info(st: AuditState) -> dict[str, Any]:
    """The local stage's settings and its solver outcomes summed over the conditions."""
    opt, results = st.opt, st.results.values()
    solves = sum(r.solver_successes + r.solver_failures for r in results)
    statuses: dict[str, int] = {}
    for r in results:
        for k, v in r.statuses.items():
            statuses[k] = statuses.get(k, 0) + v
    return {
        "enabled": bool(st.do_local),
        "top_k": opt["top_k"] if st.do_local else 0,
        "random_starts": opt["random_starts"] if st.do_local else 0,
        "max_iter": opt["max_iter"],
        "mode": opt["local_mode"],
        "nlp_symbol": opt["nlp_symbol"],
        "solves": solves,
        "successes": sum(r.solver_successes for r in results),
        "failures": sum(r.solver_failures for r in results),
        "statuses": statuses,
        "seconds": st.timings["local"],
        "solves_per_second": solves / max(st.timings["local"], 1e-12),
        "time_limit": opt["local_time_limit"],
        "starts_not_run": sum(int(r.extra.get("starts_not_run", 0)) for r in results),
    }

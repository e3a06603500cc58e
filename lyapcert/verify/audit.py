"""``audit(energy, field, domain)``: search hard for counterexamples to a Lyapunov certificate.

Stage 1 evaluates ``V``, ``gradV``, ``f`` and ``Vdot`` on a dense grid of the box (a point
budget, default 1e5: 316^2 in 2-D, 46^3 in 3-D) and ranks the points of every condition by
its normalised score (:mod:`lyapcert.verify.conditions`). Stage 2 starts IPOPT from the
``top_k`` worst grid points of each condition (spread out: no two within three grid
spacings) plus ``random_starts`` uniform random points, maximising the score under
``lo <= x <= hi`` and ``|x|^2 >= r_min^2``. Every candidate -- violating grid points and
every final iterate -- is then re-checked in float64 with the original model, deduplicated
(points closer than ``dedup_rtol`` times the box diameter are one) and reported.

This is falsification: a counterexample is a point where a condition fails; finding none is
not a proof.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..errors import InvalidInputError, UnknownNameError
from . import conditions as C
from .local import LocalRun, LocalSearch, empty_run, ipopt_options, newton_polish
from .domain import resolve_domain
from .problem import Problem
from .report import VERDICT_FOUND, VERDICT_NONE, AuditReport, ConditionResult, Counterexample

DEFAULTS: dict[str, Any] = {
    "budget": 100_000,
    "r_min": None,
    "top_k": 10,
    "random_starts": 20,
    "max_iter": 100,
    "seed": 0,
    "conditions": None,
    "grid_backend": "auto",
    "local_mode": "thread",
    "nlp_symbol": "auto",
    "sphere_samples": 2000,
    "far_factor": 10.0,
    "far_factor_max": 1e6,
    "far_directions": 2000,
    "max_report": 10,
    "dedup_rtol": 1e-3,
    "pos_rtol": 1e-9,
    "dec_rtol": 1e-9,
    "crit_rtol": 1e-6,
    "zero_rtol": 1e-9,
    "ipopt_options": None,
    "local": True,
}

#: Most violating grid points re-checked per condition (all violating ones are counted).
GRID_RECHECK = 200


def _grid(lo: np.ndarray, hi: np.ndarray, budget: int) -> tuple[np.ndarray, list[int], float]:
    n = lo.size
    m = max(2, int(np.floor(budget ** (1.0 / n) + 1e-9)))
    axes = [np.linspace(lo[i], hi[i], m) for i in range(n)]
    mesh = np.meshgrid(*axes, indexing="ij")
    X = np.stack([a.ravel() for a in mesh], axis=1)
    spacing = float(np.max((hi - lo) / (m - 1)))
    return X, [m] * n, spacing


def _directions(n: int, count: int, rng: np.random.Generator) -> np.ndarray:
    if n == 1:
        return np.array([[1.0], [-1.0]])
    if n == 2:
        t = (np.arange(count) + rng.uniform()) * 2 * np.pi / count
        return np.stack([np.cos(t), np.sin(t)], axis=1)
    d = rng.normal(size=(count, n))
    d = np.vstack([d / np.linalg.norm(d, axis=1, keepdims=True), np.eye(n), -np.eye(n)])
    return d


def _spread_top(X: np.ndarray, s: np.ndarray, k: int, min_dist: float) -> np.ndarray:
    """Indices of up to ``k`` highest-scoring rows, no two closer than ``min_dist``."""
    if k <= 0 or X.shape[0] == 0:
        return np.zeros(0, dtype=int)
    s = np.where(np.isfinite(s), s, -np.inf)
    order = np.argsort(-s, kind="stable")[: max(50 * k, 5000)]
    chosen: list[int] = []
    for i in order:
        if not np.isfinite(s[i]):
            break
        if all(np.linalg.norm(X[i] - X[j]) >= min_dist for j in chosen):
            chosen.append(int(i))
            if len(chosen) >= k:
                break
    return np.array(chosen, dtype=int)


def _random_in_box(lo, hi, r_min, count, rng) -> np.ndarray:
    pts = []
    tries = 0
    while len(pts) < count and tries < 100:
        P = rng.uniform(lo, hi, size=(max(count, 8), lo.size))
        pts.extend(P[np.linalg.norm(P, axis=1) >= r_min])
        tries += 1
    return np.array(pts[:count]).reshape(-1, lo.size)


def _dedup(points: np.ndarray, s: np.ndarray, tol: float) -> list[int]:
    order = np.argsort(-s, kind="stable")
    kept: list[int] = []
    for i in order:
        if all(np.linalg.norm(points[i] - points[j]) > tol for j in kept):
            kept.append(int(i))
    return kept


def _check_options(options: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(options) - set(DEFAULTS))
    if unknown:
        raise UnknownNameError(f"unknown audit option(s) {unknown}; valid options: {sorted(DEFAULTS)}")
    opt = {**DEFAULTS, **options}
    for key in ("budget", "top_k", "random_starts", "max_iter", "sphere_samples", "far_directions", "max_report"):
        v = opt[key]
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InvalidInputError(f"audit option {key} must be an integer >= 0, got {v!r}")
    if opt["budget"] < 4:
        raise InvalidInputError(f"audit option budget must be >= 4 grid points, got {opt['budget']}")
    if opt["max_iter"] < 1:
        raise InvalidInputError(f"audit option max_iter must be >= 1, got {opt['max_iter']}")
    for key in ("far_factor", "far_factor_max", "dedup_rtol", "pos_rtol", "dec_rtol", "crit_rtol", "zero_rtol"):
        v = opt[key]
        if not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
            raise InvalidInputError(f"audit option {key} must be a finite number >= 0, got {v!r}")
    if opt["far_factor"] <= 1:
        raise InvalidInputError(f"audit option far_factor must be > 1, got {opt['far_factor']}")
    if opt["far_factor_max"] < opt["far_factor"]:
        raise InvalidInputError(
            f"audit option far_factor_max must be >= far_factor ({opt['far_factor']}), got {opt['far_factor_max']}"
        )
    if opt["r_min"] is not None and not (isinstance(opt["r_min"], (int, float)) and opt["r_min"] > 0):
        raise InvalidInputError(f"audit option r_min must be a number > 0, got {opt['r_min']!r}")
    if opt["local_mode"] not in ("loop", "thread"):
        raise InvalidInputError(f"audit option local_mode must be 'loop' or 'thread', got {opt['local_mode']!r}")
    if opt["nlp_symbol"] not in ("auto", "SX", "MX"):
        raise InvalidInputError(f"audit option nlp_symbol must be 'auto', 'SX' or 'MX', got {opt['nlp_symbol']!r}")
    return opt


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
        budget (1e5): grid points; ``floor(budget^(1/n))`` per axis.
        r_min (0.01 x box diameter): radius of the ball around the target excluded from the
            positivity, decrease, critical-point and guard searches (checked by
            ``local_positivity`` instead).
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
            tolerances, see :mod:`lyapcert.verify.conditions`.

    Returns:
        an :class:`~lyapcert.verify.AuditReport`.
    """
    t_start = time.perf_counter()
    opt = _check_options(options)
    timings: dict[str, float] = {}
    notes: list[str] = []
    tol = C.Tolerances(opt["pos_rtol"], opt["dec_rtol"], opt["crit_rtol"], opt["zero_rtol"])
    rng = np.random.default_rng(opt["seed"])

    orig_energy, orig_field = energy, field
    prob = Problem(energy, field)
    n = prob.n
    lo, hi, domain_rule = resolve_domain(domain, n, orig_energy, orig_field)
    diameter = float(np.linalg.norm(hi - lo))
    if opt["r_min"] is None:
        r_min, r_rule = 0.01 * diameter, "default: 0.01 x box diameter"
    else:
        r_min, r_rule = float(opt["r_min"]), "given"
    if np.any(lo > 0) or np.any(hi < 0):
        notes.append("the box does not contain the target (origin); the audit still treats the origin as the target")
    if prob.torch_energy and str(prob.energy.dtype) != "torch.float64":
        notes.append(f"the energy's dtype is {prob.energy.dtype}: the grid and the re-checks run in that precision, not float64")
    if domain_rule != "given":
        notes.append(f"domain: {domain_rule}")
    far_radius = opt["far_factor"] * float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))  # farthest corner

    # --------------------------------------------------------------- conditions
    applicable = [c for c in C.CONDITIONS if (c not in C.NEEDS_FIELD or prob.has_field) and (c != "guard" or prob.guard is not None)]
    if opt["conditions"] is None:
        conds = applicable
    else:
        req = [opt["conditions"]] if isinstance(opt["conditions"], str) else list(opt["conditions"])
        for c in req:
            if c not in C.CONDITIONS:
                raise UnknownNameError(f"unknown condition {c!r}; expected some of {C.CONDITIONS}")
            if c not in applicable:
                why = "a field exposing .guard (StableDynamics)" if c == "guard" else "a field"
                raise InvalidInputError(f"condition {c!r} needs {why}")
        conds = [c for c in C.CONDITIONS if c in req]
    guard = prob.guard
    results = {c: ConditionResult(name=c, **C.describe(c, tol, r_min, opt["far_factor"], guard)) for c in conds}
    timings["setup"] = time.perf_counter() - t_start

    # --------------------------------------------------------------- stage 1: grid
    t0 = time.perf_counter()
    X, resolution, spacing = _grid(lo, hi, opt["budget"])
    terms, backend = prob.grid_terms(X, opt["grid_backend"])
    timings["grid"] = time.perf_counter() - t0
    r = np.linalg.norm(X, axis=1)
    outside = r >= r_min
    finite = np.isfinite(terms["V"]) & np.all(np.isfinite(terms["gradV"]), axis=1)
    if prob.has_field:
        finite &= np.all(np.isfinite(terms["f"]), axis=1) & np.isfinite(terms["Vdot"])
    sc = C.measure_scales(X[finite], {k: v[finite] for k, v in terms.items()}, outside[finite])
    vfin = terms["V"][finite]
    sc.Vmax = float(vfin.max()) if vfin.size else 1.0
    grid_info = {"points": int(X.shape[0]), "resolution": resolution, "spacing": spacing, "backend": backend,
                 "seconds": timings["grid"], "points_per_second": X.shape[0] / max(timings["grid"], 1e-12),
                 "outside_ball": int(outside.sum())}

    if backend == "torch":  # how far the CasADi twin (searched by IPOPT) is from the torch model
        idx = rng.choice(X.shape[0], size=min(64, X.shape[0]), replace=False)
        twin = prob.casadi_terms(X[idx], chunk=len(idx), mode="serial")
        diffs = []
        for k in ("V", "Vdot") if prob.has_field else ("V",):
            a, b = terms[k][idx], twin[k]
            ok = np.isfinite(a) & np.isfinite(b)
            if ok.any():
                diffs.append(float(np.max(np.abs(a[ok] - b[ok]) / (np.abs(a[ok]) + np.median(np.abs(a[ok])) + 1e-300))))
        twin_diff = max(diffs) if diffs else 0.0
        grid_info["twin_max_rel_diff"] = twin_diff
        if twin_diff > 1e-8:
            notes.append(f"the CasADi twin differs from the torch model by up to {twin_diff:.2g} (relative); IPOPT searches the twin, every reported point is re-checked with the torch model")

    # --------------------------------------------------------------- exact checks at 0
    t0 = time.perf_counter()
    zero = np.zeros((1, n))
    at0 = prob.recheck(zero)
    V0 = float(at0["V"][0])
    if "positivity" in results:
        res = results["positivity"]
        res.extra["V(0)"] = V0
        s0 = abs(V0) / sc.Vtyp if np.isfinite(V0) else np.inf
        if not s0 <= tol.zero_rtol:
            res.counterexamples.append(Counterexample("positivity", [0.0] * n, V0, float(s0), "exact"))
    if "equilibrium" in results:
        res = results["equilibrium"]
        f0 = float(np.linalg.norm(at0["f"][0]))
        s0 = f0 / sc.F if np.isfinite(f0) else np.inf
        res.margin, res.margin_point = float(s0), [0.0] * n
        res.extra["|f(0)|"] = f0
        if not s0 <= tol.zero_rtol:
            res.counterexamples.append(Counterexample("equilibrium", [0.0] * n, f0, float(s0), "exact"))
    if "finite" in results:
        res = results["finite"]
        res.grid_points = int(X.shape[0])
        bad = np.flatnonzero(~finite)
        res.grid_violations = int(bad.size)
        res.margin = float(bad.size / X.shape[0])
        if bad.size:
            chk = prob.recheck(X[bad[:GRID_RECHECK]])
            still = ~np.isfinite(chk["V"]) | ~np.all(np.isfinite(chk["gradV"]), axis=1)
            if prob.has_field:
                still |= ~np.all(np.isfinite(chk["f"]), axis=1) | ~np.isfinite(chk["Vdot"])
            for i in np.flatnonzero(still):
                res.counterexamples.append(Counterexample("finite", X[bad[i]].tolist(), float("nan"), 1.0, "grid"))
    timings["exact"] = time.perf_counter() - t0

    # --------------------------------------------------------------- sphere samples
    t0 = time.perf_counter()
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if "local_positivity" in results:
        D = _directions(n, max(opt["sphere_samples"], 2), rng)
        radii = r_min * np.array([1.0, 0.1, 0.01])
        P = np.vstack([rho * D for rho in radii])
        t_s = prob.grid_terms(P, opt["grid_backend"])[0]
        samples["local_positivity"] = (P, C.scores("local_positivity", P, t_s, sc, guard))
        with np.errstate(divide="ignore", invalid="ignore"):
            results["local_positivity"].extra["c_sampled"] = float(np.nanmin(t_s["V"] / np.einsum("ij,ij->i", P, P)))
    if "growth" in results:
        # The shell starts at far_factor x the farthest corner and is pushed out by factors of 10
        # (up to far_factor_max) until V on it clearly exceeds the box maximum: a radially
        # unbounded V that grows slowly (eps |x|^2 with a small eps) passes, a bounded V does not.
        D = _directions(n, max(opt["far_directions"], 2), rng)
        corner = far_radius / opt["far_factor"]
        while True:
            P = far_radius * D
            t_s = prob.grid_terms(P, opt["grid_backend"])[0]
            vmin = float(np.nanmin(t_s["V"])) if np.isfinite(t_s["V"]).any() else -np.inf
            if vmin > 2 * sc.Vmax or far_radius * 10 > opt["far_factor_max"] * corner * (1 + 1e-12):
                break
            far_radius *= 10
        results["growth"].extra["far_factor_used"] = far_radius / corner
        samples["growth"] = (P, t_s["V"])  # scored once Vmax is final
    timings["samples"] = time.perf_counter() - t0

    # --------------------------------------------------------------- stage 2: local
    t0 = time.perf_counter()
    do_local = opt["local"] and (opt["top_k"] + opt["random_starts"]) > 0
    ipopts = ipopt_options(opt["max_iter"], opt["ipopt_options"])
    finals: dict[str, LocalRun] = {c: empty_run(n) for c in conds}
    min_dist = 3 * spacing
    rand = _random_in_box(lo, hi, r_min, opt["random_starts"], rng)
    x = prob.x
    r2 = _ca().dot(x, x)
    ball = [(r2, r_min**2, np.inf)]
    inf = np.full(n, np.inf)

    def run(name, objective, constraints, starts, lbx, ubx, xsym=None):
        t = time.perf_counter()
        search = LocalSearch(xsym if xsym is not None else x, objective, constraints, ipopts, f"audit_{name}")
        out = search.run(starts, lbx, ubx, opt["local_mode"])
        finals[name] = finals[name].merge(out)
        results[name].seconds += time.perf_counter() - t

    grid_scores: dict[str, np.ndarray] = {}
    for name in ("positivity", "decrease", "critical_point", "guard"):
        if name in results:
            s = C.scores(name, X, terms, sc, guard)
            s[~outside | ~finite] = np.nan
            grid_scores[name] = s
            results[name].grid_points = int((outside & finite).sum())
            results[name].grid_violations = int(C.violates(name, s[outside & finite], tol).sum())

    ca = _ca()
    if do_local:
        kappa, nu = sc.kappa, sc.nu
        for name, s in grid_scores.items():
            starts = np.vstack([X[_spread_top(X, s, opt["top_k"], min_dist)], rand])
            results[name].starts = starts.shape[0]
            if name == "positivity":
                run(name, prob.V / (kappa * r2), ball, starts, lo, hi)
            elif name == "critical_point":
                run(name, ca.dot(prob.gradV, prob.gradV) / (kappa**2 * r2), ball, starts, lo, hi)
            elif name == "guard":
                run(name, ca.dot(prob.gradV, prob.gradV) / sc.G**2, ball, starts, lo, hi)
            elif name == "decrease":
                symbol = "MX" if opt["nlp_symbol"] in ("auto", "MX") else "SX"
                pieces = prob.stable_dynamics_pieces(symbol)
                if pieces is None:
                    run(name, -prob.Vdot / (nu * r2), ball, starts, lo, hi)
                    if prob.torch_field:
                        notes.append("decrease: the StableDynamics structure could not be rebuilt; searched Vdot directly (kinked at the projection switch)")
                else:
                    # each start searches the piece it lies in (the pieces share their boundary)
                    xp = pieces["x"]
                    r2p = ca.dot(xp, xp)
                    cons = [(r2p, r_min**2, np.inf)]
                    sw = ca.Function("switch", [xp], [pieces["switch"]])
                    active = np.array(sw.map(starts.shape[0])(np.clip(starts, lo, hi).T), dtype=float).ravel() >= 0
                    run(name, -pieces["inactive"] / (nu * r2p), cons + [(pieces["switch"], -np.inf, 0.0)], starts[~active], lo, hi, xp)
                    run(name, -pieces["active"] / (nu * r2p), cons + [(pieces["switch"], 0.0, np.inf)], starts[active], lo, hi, xp)
                    results[name].extra["search"] = (
                        f"the smooth piece of Eq. 5 each start lies in (projection active: {int(active.sum())}, "
                        f"inactive: {int((~active).sum())} starts), {symbol} NLP"
                    )
        if "critical_point" in results and finals["critical_point"].points.size:
            # Newton polish of near-critical iterates, so that |gradV| really reaches ~0
            P = finals["critical_point"].points
            tP = prob.casadi_terms(P, chunk=max(1, P.shape[0]), mode="serial")
            near = C.scores("critical_point", P, tP, sc, guard) >= -1e-3
            if near.any():
                H, _ = ca.hessian(prob.V, x)
                gh = ca.Function("gh", [x], [prob.gradV, H])
                pol = newton_polish(gh, P[near])
                finals["critical_point"].points = np.vstack([P, pol])
        if "local_positivity" in results:
            P, s = samples["local_positivity"]
            k = opt["random_starts"]
            shell = _directions(n, max(k, 2), rng)[:k] * rng.uniform(0.01 * r_min, r_min, size=(k, 1))
            starts = np.vstack([P[_spread_top(P, s, opt["top_k"], 0.3 * r_min)], shell])
            results["local_positivity"].starts = starts.shape[0]
            run("local_positivity", prob.V / (kappa * r2), [(r2, (0.01 * r_min) ** 2, r_min**2)], starts, -inf, inf)
        if "growth" in results:
            # sharpen Vmax (largest V on the box) from the highest grid points first
            top = np.argsort(-np.where(finite, terms["V"], -np.inf))[:3]
            t = time.perf_counter()
            s_max = LocalSearch(x, -prob.V / max(abs(sc.Vmax), 1e-300), [], ipopts, "audit_growth_vmax")
            run_max = s_max.run(X[top], lo, hi, opt["local_mode"])
            if run_max.points.size:
                vm = prob.recheck(np.clip(run_max.points, lo, hi))["V"]
                vm = vm[np.isfinite(vm)]
                if vm.size and vm.max() > sc.Vmax:
                    sc.Vmax = float(vm.max())
            finals["growth"] = finals["growth"].merge(LocalRun(np.zeros((0, n)), run_max.successes, run_max.failures, run_max.statuses))
            results["growth"].seconds += time.perf_counter() - t
    if "growth" in results:
        P, vs = samples["growth"]
        s = C.scores("growth", P, {"V": vs}, sc, guard)
        samples["growth"] = (P, s)
        if do_local:
            starts = np.vstack([P[_spread_top(P, s, opt["top_k"], 0.05 * far_radius)],
                                far_radius * _directions(n, max(opt["random_starts"], 1), rng)[: opt["random_starts"]]])
            results["growth"].starts = starts.shape[0]
            run("growth", prob.V / max(abs(sc.Vmax), 1e-300), [(r2, far_radius**2, far_radius**2)], starts, -inf, inf)
    timings["local"] = time.perf_counter() - t0

    # --------------------------------------------------------------- re-check
    t0 = time.perf_counter()
    for name in conds:
        if name in ("equilibrium", "finite"):
            continue
        res = results[name]
        run_ = finals[name]
        res.solver_successes, res.solver_failures, res.statuses = run_.successes, run_.failures, dict(run_.statuses)
        cand, src = [], []
        if name in grid_scores:
            s = grid_scores[name]
            ok = np.flatnonzero(np.isfinite(s))
            if ok.size:
                best = ok[np.argsort(-s[ok], kind="stable")]
                viol = best[C.violates(name, s[best], tol)][:GRID_RECHECK]
                pick = np.unique(np.concatenate([best[:1], viol]))
                cand.append(X[pick])
                src += ["grid"] * pick.size
        elif name in samples:
            P, s = samples[name]
            ok = np.flatnonzero(np.isfinite(s))
            if ok.size:
                best = ok[np.argsort(-s[ok], kind="stable")]
                viol = best[C.violates(name, s[best], tol)][:GRID_RECHECK]
                pick = np.unique(np.concatenate([best[:1], viol]))
                cand.append(P[pick])
                src += ["sphere"] * pick.size
            res.grid_points = int(P.shape[0])
            res.grid_violations = int(C.violates(name, s[ok], tol).sum())
        if run_.points.size:
            cand.append(_project(name, run_.points, lo, hi, r_min, far_radius))
            src += ["local"] * run_.points.shape[0]
        if not cand:
            continue
        P = np.vstack(cand)
        chk = prob.recheck(P)
        s = C.scores(name, P, chk, sc, guard)
        if name == "growth":
            res.extra.update({"far_radius": far_radius, "Vmax_on_box": sc.Vmax})
        valid = np.isfinite(s)
        if valid.any():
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
        bad = np.flatnonzero(valid & C.violates(name, s, tol))
        if bad.size:
            scale = {"growth": 2 * far_radius, "local_positivity": 2 * r_min}.get(name, diameter)
            keep = [bad[j] for j in _dedup(P[bad], s[bad], opt["dedup_rtol"] * scale)]
            vals = C.values(name, P, chk)
            res.counterexamples.extend(
                Counterexample(name, P[i].tolist(), float(vals[i]), float(s[i]), src[i]) for i in keep
            )
    for res in results.values():
        res.counterexamples.sort(key=lambda c: -c.score if np.isfinite(c.score) else -np.inf)
        res.n_counterexamples = len(res.counterexamples)
        res.counterexamples = res.counterexamples[: opt["max_report"]] if opt["max_report"] else []
    timings["recheck"] = time.perf_counter() - t0

    # --------------------------------------------------------------- report
    found = any(r.n_counterexamples for r in results.values())
    solves = sum(r.solver_successes + r.solver_failures for r in results.values())
    statuses: dict[str, int] = {}
    for r_ in results.values():
        for k, v in r_.statuses.items():
            statuses[k] = statuses.get(k, 0) + v
    local_info = {
        "enabled": bool(do_local), "top_k": opt["top_k"] if do_local else 0,
        "random_starts": opt["random_starts"] if do_local else 0, "max_iter": opt["max_iter"],
        "mode": opt["local_mode"], "nlp_symbol": opt["nlp_symbol"], "solves": solves,
        "successes": sum(r.solver_successes for r in results.values()),
        "failures": sum(r.solver_failures for r in results.values()), "statuses": statuses,
        "seconds": timings["local"], "solves_per_second": solves / max(timings["local"], 1e-12),
    }
    settings = {k: v for k, v in opt.items() if k != "ipopt_options"}
    settings["ipopt_options"] = {k: v for k, v in ipopts.items()}
    settings["domain_rule"] = domain_rule
    total = time.perf_counter() - t_start
    plot_backend = opt["grid_backend"]
    return AuditReport(
        verdict=VERDICT_FOUND if found else VERDICT_NONE,
        conditions=list(conds),
        results=results,
        dim=n,
        lo=lo.tolist(),
        hi=hi.tolist(),
        r_min=r_min,
        r_min_rule=r_rule,
        far_radius=far_radius if "growth" in results else None,
        grid=grid_info,
        local=local_info,
        scales={"kappa": sc.kappa, "nu": sc.nu, "G": sc.G, "F": sc.F, "Vtyp": sc.Vtyp, "Vmax": sc.Vmax},
        energy=prob.energy_description,
        field=prob.field_description,
        seconds=total,
        timings=timings,
        settings=settings,
        notes=notes,
        _plot_terms=lambda P: prob.grid_terms(P, plot_backend)[0],
    )


def _project(name: str, P: np.ndarray, lo, hi, r_min: float, far_radius: float) -> np.ndarray:
    """Put final iterates exactly into their region (IPOPT satisfies bounds to ~1e-8)."""
    P = np.array(P, dtype=float)
    r = np.linalg.norm(P, axis=1, keepdims=True)
    if name == "growth":
        return P * (far_radius / np.maximum(r, 1e-300))
    if name == "local_positivity":
        return P * (np.clip(r, 0.01 * r_min, r_min) / np.maximum(r, 1e-300))
    P = np.clip(P, lo, hi)
    r = np.linalg.norm(P, axis=1, keepdims=True)
    small = (r < r_min)[:, 0] & (r[:, 0] > 0)
    P[small] *= r_min / r[small]
    return np.clip(P, lo, hi)


def _ca():
    import casadi as ca

    return ca

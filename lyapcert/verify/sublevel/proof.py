"""Sublevel-set certificates: regions of attraction ``{V <= c}`` inside a box, and the largest ``c``.

``certify_sublevel(V, f, SublevelSet(c, within=X))`` proves, for
``S = {x in X : V(x) <= c}`` and the open ball ``B = B(r_min)`` around the target,

1. ``V > 0`` and ``Vdot = gradV . f < 0`` on ``S`` minus ``B``;
2. ``V > c`` on the boundary ``dX`` of the box (face by face, by interval bounds), so ``S`` lies
   inside the box and is compact; the proved lower bound of ``min V`` on ``dX`` is reported;
3. ``V < c`` on the closed ball (bounded on its cube ``[-r_min, r_min]^n``, or on a cover of its
   sphere for an energy declaring ``ball_max_on_sphere``: :func:`~lyapcert.verify.sublevel.area.
   ball_upper_bound`), so that ``S`` contains it.

Then ``S`` is forward invariant (a trajectory could only leave it through a point with ``V =
c``, which lies outside the ball and off ``dX``, where ``V`` strictly decreases), ``Vdot <=
-m < 0`` on the compact ``S`` minus ``B`` brings every trajectory from ``S`` into ``B`` in finite
time, and it stays in ``{x in S : V <= max_B V}`` afterwards: ``S`` is a region of attraction
of that small set (of the target once the target attracts it, e.g. by its linearisation).

:func:`largest_sublevel` finds the largest such ``c`` for a box, by one best-first branch and
bound (:mod:`lyapcert.verify.sublevel.search`) that is a bisection on ``c`` reusing the box
tree: boxes are refined smallest lower bound of ``V`` first, a box whose lower bound of ``V``
reaches the smallest refuted level is dropped, and the proved level rises until it is within
``rtol`` of the refuted one. Both report the volume (area in 2-D) of ``S``: proved lower and
upper bounds from the leaves, and an estimate (:mod:`lyapcert.verify.sublevel.area`).

**The global route** (``global_route=True``, the default; :mod:`lyapcert.verify.globally.implies`
says when a global certificate applies: lyapcert's projected field on the certified energy
itself, every obligation proved, the same weights, dimension and ``gamma``). A proved
:class:`~lyapcert.verify.GlobalCertificate` gives ``V(x) > 0`` (``positive_definite``) and
``Vdot <= -rho(x) < 0`` (``decrease``, Eq. 9) for every ``x != 0``, so condition 1 on ``S``
minus ``B`` (``r_min > 0``): the interior boxes start with it proved (route ``"global"``). It
gives nothing about the box: conditions 2 and 3 are proved by the search as always, which then
bounds ``V`` alone. The statement above follows unchanged; the certificate adds that the target
is globally asymptotically stable (its ``equilibrium`` obligation included), so every trajectory
from ``S`` converges to the target. The volume bounds come from the bounds of ``V`` on the
leaves, whatever proved condition 1. ``global_route=False``: the engine alone decides.

The bounds are those of :func:`~lyapcert.verify.certify`'s direct route (:class:`~lyapcert.
verify.certify_bounds.Bounders`: outward-rounded intervals over the SX graph built without
on-the-fly simplification, affine forms, and here by default the second-order form of ``V``
and ``Vdot``); failing points are re-checked in float64 with the original model, and the
model is compared with its CasADi twin at samples of the proved leaves afterwards
(:mod:`lyapcert.verify.core.binding`). A torch ``nn.Module`` ``V`` or ``f`` goes through
:func:`~lyapcert.verify.from_torch` first.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ...errors import InvalidInputError
from ...options import Choice, Flag, Integer, Option, Real, defaults, seed_option, validate
from ..core.binding import eq9_contradiction, nonfinite_tensors, twin_mismatch
from ..core.bounds import ROUTE_NAMES, Bounders
from ..core.domain import SublevelSet, resolve_domain
from ..core.eq9 import ROUTE_OPTION, TANGENT_OPTION, Eq9Decrease, structural_grad_bound
from ..core.equilibrium import STATEMENT as EQUILIBRIUM_STATEMENT
from ..core.equilibrium import equilibrium
from ..core.excluded_ball import checked_r_min
from ..core.norms import outside_ball, uniform_in_boxes
from ..core.preconditions import projected_field_check, recheck_conversions, smoothness_check
from ..core.problem import Problem
from ..core.report_base import binding
from ..globally.families import declares_convex, declares_gram_bound, exact_family
from ..globally.implies import GlobalRoute, global_route
from .area import ball_upper_bound, volume_bounds
from .boxes import LevelBoxes, initial_boxes
from .report import VERDICT_SUBLEVEL, SublevelReport
from .search import LEVEL_STATUS, PROVED, LevelResult, LevelSearch, LevelSpec
from .sos import ROUTE_GUARD_SOS, describe_guard, inner_box_volume, sos_routes, use_face_sos

#: The options of :func:`largest_sublevel` and :func:`certify_sublevel`, each declared once
#: (:mod:`lyapcert.options`; ``r_min``, a parameter of its own, is
#: :data:`~lyapcert.verify.core.excluded_ball.R_MIN`).
SUBLEVEL_OPTIONS: tuple[Option, ...] = (
    Integer(
        "max_boxes",
        2_000_000,
        minimum=1,
        help="box evaluations; the budget stops the search with the level proved so far",
    ),
    Integer("max_depth", 60, minimum=0, help="bisections of one box"),
    Real("time_limit", 120.0, above=0, help="wall-time budget in seconds"),
    Integer("samples_per_box", 3, minimum=0, help="points re-checked in an unproved box"),
    seed_option(),
    Integer("batch", 1024, minimum=1, help="boxes evaluated together"),
    ROUTE_OPTION,
    Choice(
        "affine",
        "auto",
        choices=(True, False, "auto"),
        help="propagate first-order affine forms besides the intervals (auto: unless the energy's structural "
        "bound is used)",
    ),
    Choice(
        "mean_value",
        "auto",
        choices=(True, False, "auto"),
        help="also use the mean-value form (auto: on the direct route, or without affine forms)",
    ),
    Choice(
        "second_order",
        "auto",
        choices=(True, False, "auto"),
        help="also use the second-order form of V and Vdot (auto: where its Hessian program is short)",
    ),
    TANGENT_OPTION,
    Choice(
        "face_sos",
        "auto",
        choices=(True, False, "auto"),
        help="bound V on each face of the box by a sum-of-squares certificate (auto: for an exact SOS energy past 2-D)",
    ),
    Choice(
        "guard_sos",
        "auto",
        choices=(True, False, "auto"),
        help="prove the relative guard of lyapcert's field inactive on the whole box by a sum-of-squares "
        "certificate (auto: for an exact SOS energy past 2-D)",
    ),
    Flag("smooth_softplus", True, help="bound V with its softplus terms written as log1p(exp(z))"),
    Integer("initial_boxes", 256, minimum=1, maximum=10**6, why="memory", help="the first grid of boxes"),
    Real(
        "rtol", 1e-3, above=0, help="stop once the proved level is within rtol (relative) of the smallest refuted one"
    ),
    Integer("volume_boxes", 40_000, minimum=0, help="the volume refinement's budget (boxes)"),
    Real(
        "volume_rtol",
        2e-3,
        above=0,
        help="the volume refinement's target (straddling volume over the proved lower bound)",
    ),
    Real("volume_time", 60.0, above=0, help="the volume refinement's wall-time budget in seconds"),
    Integer(
        "volume_parts",
        4_000_000,
        minimum=0,
        why="memory",
        maximum=10**8,
        help="parts into which the boxes still straddling the level are cut, in all, each decided by the "
        "centred form of V on its box (0: none)",
    ),
    Integer("max_report", 20, minimum=0, help="failing points listed"),
    Flag("keep_leaves", True, help="keep the leaf boxes in the report"),
    Flag(
        "global_route",
        True,
        help="for lyapcert's projected field on the certified energy, take V > 0 and Vdot < 0 from a proved "
        "certify_global (False: the engine alone decides)",
    ),
)
DEFAULTS: dict[str, Any] = defaults(SUBLEVEL_OPTIONS, normalise=False)
#: Points at which the model is compared with its twin after a search (proved leaves, then the box).
BINDING_SAMPLES = 4096
#: ``route_counts`` code of the interior leaves whose condition 1 the global certificate proved.
ROUTE_GLOBAL = 100


def certify_sublevel(
    energy: Any,
    field: Any,
    domain: SublevelSet,
    r_min: float | None = None,
    *,
    global_certificate: Any = None,
    **options: Any,
) -> SublevelReport:
    """Prove ``{x in X : V(x) <= c}`` a region of attraction (module docstring), ``domain =
    SublevelSet(c, within=X)``; :func:`~lyapcert.verify.certify` refuses such a domain.

    Args:
        energy: as for :func:`~lyapcert.verify.certify` (a ``casadi.Function``, an object
            with ``to_casadi`` and ``dim``, a lyapcert model).
        field: the same kinds of object as ``energy``; a field is required.
        domain: the level ``c`` and the box ``X`` (``lo``, ``hi`` in any accepted form).
        r_min: radius of the open ball left out (default 0.01 x the box diameter); the cube
            ``[-r_min, r_min]^n`` must lie inside the box.
        global_certificate: a proved :class:`~lyapcert.verify.GlobalCertificate` of the same
            weights to reuse on the global route (module docstring); default: made here.

    Options: see :data:`DEFAULTS` and :func:`largest_sublevel`.

    Returns:
        a :class:`~lyapcert.verify.SublevelReport` (``mode="level"``).
    """
    if not isinstance(domain, SublevelSet):
        raise InvalidInputError(
            f"certify_sublevel needs domain=SublevelSet(c, within=box); got {type(domain).__name__}"
        )
    c = domain.c
    if isinstance(c, bool) or not isinstance(c, (int, float, np.floating)) or not np.isfinite(c):
        raise InvalidInputError(f"SublevelSet needs a finite level c; got {c!r}")
    return _run(energy, field, domain.within, r_min, float(c), options, global_certificate)


def largest_sublevel(
    energy: Any,
    field: Any,
    domain: Any,
    r_min: float | None = None,
    *,
    global_certificate: Any = None,
    **options: Any,
) -> SublevelReport:
    """The largest level ``c`` with ``{x in X : V(x) <= c}`` proved a region of attraction
    (module docstring) for the box ``domain = X``, and its volume.

    Options (keyword):
        max_boxes (2000000), max_depth (60), time_limit (120 s), samples_per_box (3), seed (0),
            batch (1024), initial_boxes (256), smooth_softplus (True): as for certify; the
            budget stops the search with the level proved so far.
        affine (True), mean_value (True), second_order ("auto"): the bounds used (certify's
            options of the same names, here together: affine forms, the mean-value form with
            the affine enclosure of ``gradVdot``, and the second-order form of ``V`` and ``Vdot``
            where the others leave a box open; ``auto`` keeps a second-order form only where
            its Hessian program is short, e.g. a quadratic's, not a network's third derivatives).
        rtol (1e-3): stop once the proved level is within ``rtol`` (relative) of the smallest
            level refuted by a sampled point.
        volume_boxes (40000), volume_rtol (2e-3): the volume refinement's budget (boxes) and
            target (straddling volume over the proved lower bound).
        volume_parts (4000000): the boxes still straddling the level after the refinement are
            cut into at most this many equal parts in all (at most 16 per side), each decided
            by the centred form of ``V`` on its box
            (:func:`~lyapcert.verify.sublevel.area.centred_grid`; 0: none).
        max_report (20): failing points listed; keep_leaves (True): keep the leaf boxes.
        global_route (True): for lyapcert's projected field on the certified energy, a proved
            :func:`~lyapcert.verify.certify_global` (or ``global_certificate``, as for
            :func:`certify_sublevel`) discharges condition 1 (module docstring); the search then
            bounds ``V`` alone, on the faces and the ball. False: the engine alone decides.

    Returns:
        a :class:`~lyapcert.verify.SublevelReport` (``mode="largest"``): ``c`` the level proved
        (``c_refuted``: the smallest refuted one), the volume of ``{V <= c}``.
    """
    if isinstance(domain, SublevelSet):
        raise InvalidInputError(
            "largest_sublevel takes the box itself (domain=(lo, hi)); SublevelSet fixes c, "
            "which is what certify_sublevel(V, f, SublevelSet(c, within=box)) decides"
        )
    return _run(energy, field, domain, r_min, None, options, global_certificate)


# ------------------------------------------------------------------ the run
def _run(
    energy: Any, field: Any, box: Any, r_min: float | None, target: float | None, options: dict[str, Any], given: Any
) -> SublevelReport:
    t_start = time.perf_counter()
    timings = {"setup": 0.0, "intervals": 0.0, "samples": 0.0, "bookkeeping": 0.0}
    opt = _check_options(options)
    prob, lo, hi, r_min, r_rule = _resolve(energy, field, box, r_min)
    who = "largest_sublevel" if target is None else "certify_sublevel"
    notes = smoothness_check(prob, who) + recheck_conversions(prob, lo, hi, who)  # before any proof
    eq = equilibrium(prob, projected_field_check(prob)[0])  # the target in the set: an equilibrium?
    notes.append(
        f"equilibrium ({eq.status}): {EQUILIBRIUM_STATEMENT}; {eq.method}" + (f"; {eq.evidence}" if eq.evidence else "")
    )
    eq9, structural = _decrease_route(prob, opt)
    bounders, _ = Bounders.build(
        prob,
        structural,
        direct=eq9 is None,
        affine=opt["affine"],
        mean_value=opt["mean_value"],
        smooth=opt["smooth_softplus"],
        second_order=opt["second_order"],
        value=True,
        domain=(lo, hi),
        convex=opt["tangent"] and declares_convex(prob.energy),
        gram=opt["tangent"] and declares_gram_bound(prob.energy),
    )
    ball = ball_upper_bound(bounders, r_min, prob.n, prob.energy)
    timings["setup"] = time.perf_counter() - t_start
    spec = LevelSpec(
        problem=prob,
        bounders=bounders,
        r_min=r_min,
        target=target,
        rtol=opt["rtol"],
        floor=ball,
        max_boxes=opt["max_boxes"],
        max_depth=opt["max_depth"],
        time_limit=opt["time_limit"],
        samples_per_box=opt["samples_per_box"],
        batch=opt["batch"],
        seed=opt["seed"],
        eq9=eq9,
    )
    inner, faces = initial_boxes(lo, hi, opt["initial_boxes"])
    floors, guard = sos_routes(prob, opt, eq9 is not None, inner, faces, timings)
    route = global_route(prob, opt, given)
    if route.certificate is not None:  # condition 1 on all of R^n minus the target (module docstring)
        inner.pos[:], inner.dec[:], inner.route[:] = True, True, ROUTE_GLOBAL
    res = LevelSearch(spec, timings).run(LevelBoxes.concat([inner, faces]), t_start)
    c, verdict = _verdict(res, target, ball)
    t0 = time.perf_counter()
    mismatch = _bind(prob, res, lo, hi, opt["seed"], eq9=opt["route"] == "eq9", r_min=r_min)
    timings["binding"] = time.perf_counter() - t0
    if mismatch is not None:
        verdict = f"not certified: {mismatch.describe()}"
    elif eq.status == "refuted":
        verdict = (
            f"not certified: the target is not an equilibrium ({eq.evidence}), "
            f"so {{V <= c}} is no region of attraction of it"
        )
    volume = _volume(bounders, prob, res, c, opt, (lo, hi), timings) if verdict == VERDICT_SUBLEVEL else None
    rep = _report(prob, bounders, opt, (lo, hi, r_min, r_rule), target, c, verdict, ball, res, volume, t_start, timings)
    rep.notes[:0] = notes + [f"face {f.describe()} (a sum-of-squares certificate)" for f in floors]
    rep.notes += [describe_guard(guard)] if guard is not None else []
    if floors:
        rep.routes["boundary"] = (
            "interval bounds of V on the face boxes, each raised to its face's proved sum-of-squares bound "
            "(lyapcert.verify.core.putinar)"
        )
    _record_route(rep, route)
    if rep.certified:
        rep.statement += (
            " The target is an equilibrium (f(0) = 0, f continuous at 0): S is a region of attraction of it."
            if eq.status == "proved"
            else f" That the target is an equilibrium is open ({eq.evidence or eq.method}): "
            "S is proved a region of attraction of the small set above only."
        )
    return rep


def _volume(
    bounders: Bounders, prob: Problem, res: LevelResult, c: float, opt: dict[str, Any], box: tuple, timings: dict
) -> dict[str, float]:
    """The volume bounds of ``{V <= c}`` (:func:`~lyapcert.verify.sublevel.area.volume_bounds`) in the
    box ``(lo, hi)`` of X; for SOS on the faces' route also a proved inner box (:mod:`.sos`)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(opt["seed"] + 11)
    budgets = (opt["volume_boxes"], opt["volume_rtol"], rng, opt["volume_time"], opt["volume_parts"])
    volume = volume_bounds(bounders, prob, res.leaves, res.status, c, *budgets)
    if use_face_sos(opt["face_sos"], prob.energy, prob.n):
        inner, _ = inner_box_volume(prob.energy, c, box[0], box[1])
        volume["lower"] = max(volume["lower"], inner)
        volume["estimate"] = max(volume["estimate"], inner)
    volume["box"] = float(np.prod(box[1] - box[0]))
    timings["volume"] = time.perf_counter() - t0
    return volume


def _record_route(rep: SublevelReport, route: GlobalRoute) -> None:
    """The report says the route: ``global_route`` always; on the route, condition 1's text and
    what the global certificate adds to the statement (module docstring)."""
    rep.global_route = route.summary
    cert = route.certificate
    if cert is None:
        return
    rep.proof_route = "global"
    rep.routes["Vdot"] = (
        f"global: V > 0 and Vdot <= -rho < 0 on R^n minus the target (gamma = {cert.gamma:g}), by the global "
        f"certificate ({cert.verdict}; obligations sha256 {route.summary['obligations_sha256'][:12]}); the search "
        "bounded V alone, on the faces of X and the ball"
    )
    if rep.certified:
        rep.statement += (
            " By the global certificate the target is globally asymptotically stable: every trajectory, from S or "
            "anywhere else, converges to it."
        )


def _decrease_route(prob: Problem, opt: dict[str, Any]) -> tuple[Eq9Decrease | None, tuple[Any, ...] | None]:
    """The route of ``Vdot < 0`` (``opt["route"]``, resolved in place): Eq. 9 from the energy's
    bounds for lyapcert's projected field (:mod:`lyapcert.verify.core.eq9`, as certify does; no
    bound of the network), with the energy's structural bounds of ``|gradV|``; else ``None``
    (the direct bound of ``Vdot``). Also resolves ``affine`` and ``mean_value``."""
    eq9_ok, why = projected_field_check(prob)
    if opt["route"] == "eq9" and not eq9_ok:
        raise InvalidInputError(f"route='eq9' needs a lyapcert StableDynamics field on the certified energy: {why}")
    if opt["route"] == "auto":
        opt["route"] = "eq9" if eq9_ok else "direct"
    eq9 = structural = None
    if opt["route"] == "eq9":
        assert prob.guard is not None  # projected_field_check passes only with the field's guard
        eq9 = Eq9Decrease(prob.guard, prob.field.rho_mode == "quadratic")
        structural = structural_grad_bound(prob, prob.guard, trusted=exact_family(prob.energy) is not None)
    if opt["affine"] == "auto":
        opt["affine"] = structural is None
    if opt["mean_value"] == "auto":
        opt["mean_value"] = eq9 is None or not opt["affine"]
    return eq9, structural


def _check_options(options: dict[str, Any]) -> dict[str, Any]:
    """The options resolved by their declarations, :data:`SUBLEVEL_OPTIONS`."""
    return validate(SUBLEVEL_OPTIONS, options, "sublevel")


def _resolve(
    energy: Any, field: Any, box: Any, r_min: float | None
) -> tuple[Problem, np.ndarray, np.ndarray, float, str]:
    """The problem, the box, the ball's radius and its rule, checked."""
    if field is None:
        raise InvalidInputError(
            "a sublevel-set certificate needs a field f (it proves Vdot < 0 on the set); got field=None"
        )
    prob = Problem(energy, field)
    bad = nonfinite_tensors(prob.energy, prob.field)
    if bad:
        raise InvalidInputError(
            f"the model has non-finite weights ({', '.join(bad[:5])}); a certificate of it would "
            "be about numbers it does not compute"
        )
    lo, hi, _ = resolve_domain(box, prob.n, energy, field)
    r_min, r_rule = checked_r_min(r_min, lo, hi, ball_inside=True)
    return prob, lo, hi, r_min, r_rule


def _verdict(res: LevelResult, target: float | None, ball: float) -> tuple[float, str]:
    """The level and the verdict of a search."""
    if target is None:
        c = float(np.nextafter(min(res.c_lo, res.c_hi), -np.inf))
        if np.isfinite(c) and c > ball:
            return c, VERDICT_SUBLEVEL
        if res.c_hi == -np.inf:
            p = (
                res.boundary_point
                if np.isnan(res.boundary_value)
                else (res.counterexamples[0].point if res.counterexamples else None)
            )
            return float("nan"), f"not certified: V is NaN at x = {_pt(p)}, so no level can be certified"
        if res.c_hi > ball and res.stop_reason:
            return float("nan"), (
                f"undecided: the {res.stop_reason} budget ran out before a level above the bound of V "
                f"on the ball ({ball:.4g}) was proved (proved below {res.c_lo:.6g}, refuted from "
                f"{res.c_hi:.6g})"
            )
        return float("nan"), (
            f"not certified: no level above the bound of V on the ball ({ball:.4g}) was proved "
            f"(proved below {res.c_lo:.6g}, refuted from {res.c_hi:.6g})"
        )
    if res.c_hi <= target:
        if res.boundary_min <= target and res.boundary_min == res.c_hi:
            where = f"at x = {_pt(res.boundary_point)} on the boundary of the box"
            if np.isnan(res.boundary_value):
                return target, f"not certified: V is NaN {where}"
            return target, f"not certified: V = {res.boundary_value:.6g} <= c {where}: {{V <= c}} leaves it"
        cx = res.counterexamples[0]
        return target, (
            f"not certified: {cx.condition} fails at x = {_pt(cx.point)} in {{V <= c}} (V = {cx.V:.6g}"
            + ("" if cx.Vdot is None else f", Vdot = {cx.Vdot:.6g}")
            + ")"
        )
    if not ball < target:
        return target, (
            f"undecided: V on the ball |x| <= r_min is bounded by {ball:.4g} only, not below c; give a smaller r_min"
        )
    if res.open_min > target:
        return target, VERDICT_SUBLEVEL
    return target, (
        f"undecided: the {res.stop_reason or 'search'} budget ran out with levels below {res.c_lo:.6g} proved"
    )


def _pt(p: Any) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in (p or [])) + ")"


def _bind(
    prob: Problem, res: LevelResult, lo: np.ndarray, hi: np.ndarray, seed: int, eq9: bool = False, r_min: float = 0.0
) -> Any:
    """The model as called against its twin at samples of the proved leaves and of the box; on
    the Eq. 9 route also the float64 field against the proof at the proved leaves' samples
    (:func:`~lyapcert.verify.core.binding.eq9_contradiction`, as certify does)."""
    rng = np.random.default_rng(seed + 7)
    proved = np.flatnonzero(res.status == PROVED)
    if proved.size > BINDING_SAMPLES:
        proved = rng.choice(proved, BINDING_SAMPLES, replace=False)
    X = [uniform_in_boxes(rng, res.leaves.lo[proved], res.leaves.hi[proved])] if proved.size else []
    X.append(uniform_in_boxes(rng, lo, hi, size=(BINDING_SAMPLES // 4, lo.size)))
    mismatch = twin_mismatch(prob, np.concatenate(X))
    if mismatch is None and eq9 and proved.size:
        return eq9_contradiction(prob, X[0][outside_ball(X[0], r_min)])
    return mismatch


def _report(
    prob: Problem,
    bounders: Bounders,
    opt: dict[str, Any],
    where: tuple,
    target: float | None,
    c: float,
    verdict: str,
    ball: float,
    res: LevelResult,
    volume: dict[str, float] | None,
    t_start: float,
    timings: dict[str, float],
) -> SublevelReport:
    lo, hi, r_min, r_rule = where
    leaves, status = res.leaves, res.status
    face_lo = leaves.v_lo[leaves.face]
    boundary = {"lower": float(face_lo.min()) if face_lo.size else float("inf"), "sampled": res.boundary_min}
    counts = {name: int(((status == code) & ~leaves.face).sum()) for code, name in enumerate(LEVEL_STATUS)}
    proved = status == PROVED
    names = {**ROUTE_NAMES, ROUTE_GLOBAL: "global", ROUTE_GUARD_SOS: "guard_sos"}
    routes = {
        names.get(int(k), str(k)): int((leaves.route[proved] == k).sum()) for k in np.unique(leaves.route[proved])
    }
    notes = []
    if res.stop_reason:
        notes.append(
            f"the search stopped on its {res.stop_reason} budget ({opt['max_boxes']} boxes, "
            f"{opt['time_limit']:g} s, depth {opt['max_depth']})"
        )
    return SublevelReport(
        verdict=verdict,
        certified=verdict == VERDICT_SUBLEVEL,
        mode="largest" if target is None else "level",
        c=c,
        dim=prob.n,
        lo=lo.tolist(),
        hi=hi.tolist(),
        r_min=r_min,
        r_min_rule=r_rule,
        statement=_statement(verdict, c, boundary, ball, volume),
        routes=_routes(opt, bounders, prob),
        c_proved=res.c_lo,
        c_refuted=res.c_hi,
        boundary_min=boundary,
        ball_max=ball,
        volume=volume,
        boxes={
            "evaluated": res.evaluated,
            "leaves": int((~leaves.face).sum()),
            **counts,
            "max_depth": res.max_depth,
            "samples": res.samples,
        },
        route_counts=routes,
        counterexamples=res.counterexamples[: opt["max_report"]],
        n_counterexamples=res.n_counterexamples,
        energy=prob.energy_description,
        field=prob.field_description,
        **binding(prob.energy, prob.field),
        seconds=time.perf_counter() - t_start,
        timings={k: float(v) for k, v in timings.items()},
        settings={**opt, "target": target},
        notes=notes,
        leaves={
            "lo": leaves.lo,
            "hi": leaves.hi,
            "status": status,
            "face": leaves.face,
            "v_lo": leaves.v_lo,
            "v_hi": leaves.v_hi,
        }
        if opt["keep_leaves"]
        else None,
    )


def _routes(opt: dict[str, Any], bounders: Bounders, prob: Problem) -> dict[str, str]:
    aff = " with affine forms" if opt["affine"] else ""
    v_text = "interval enclosure of V" + aff + (" and its second-order form" if bounders.energy2 is not None else "")
    if opt["route"] == "eq9":
        assert prob.guard is not None  # the eq9 route is taken only with the field's guard
        return {
            "V": v_text,
            "Vdot": f"Eq. 9: V > 0 and |gradV|^2 > G ({prob.guard.describe()}) give Vdot <= -rho < 0, from the "
            "bounds of V and gradV alone"
            + (" (and the energy's structural bounds of |gradV|)" if bounders.grad_norm is not None else ""),
        }
    return {
        "V": v_text,
        "Vdot": "interval enclosure of Vdot = gradV . f"
        + aff
        + (" and its mean-value form" if opt["mean_value"] else "")
        + (" and its second-order form" if bounders.vdot2 is not None else ""),
    }


def _statement(verdict: str, c: float, boundary: dict[str, float], ball: float, volume: dict[str, float] | None) -> str:
    if verdict != VERDICT_SUBLEVEL:
        return "nothing is proved about the level c (see the verdict)"
    vol = (
        ""
        if volume is None
        else (
            f" S has volume {volume['estimate']:.6g} (estimate; proved within "
            f"[{volume['lower']:.6g}, {volume['upper']:.6g}])."
        )
    )
    return (
        f"S = {{x in X : V(x) <= {c:.6g}}} is compact and forward invariant: V > 0 and Vdot < 0 on S minus "
        f"B(r_min), V >= {boundary['lower']:.6g} > c on the boundary of X, V <= {ball:.4g} < c on B(r_min). Every "
        f"trajectory from S enters B(r_min) in finite time and then stays in {{x in S : V(x) <= {ball:.4g}}}." + vol
    )

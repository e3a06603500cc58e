"""``certify(energy, field, domain, r_min)``: prove a Lyapunov certificate box by box.

Branch and bound over the domain box ``D`` minus the open ball ``B(r_min)`` around the
target (the origin in model coordinates). Each box is

1. *excluded* when it lies entirely inside the ball;
2. otherwise *proved* for a condition when a sound interval bound of it holds on the whole box
   (:mod:`lyapcert.verify.interval`: the CasADi SX graph evaluated in interval arithmetic with
   outward rounding);
3. otherwise *sampled*: its centre and ``samples_per_box - 1`` uniform random points outside
   the ball are re-checked in float64 with the original model (``Problem.recheck``, as the
   falsifier re-checks its points); a point where a condition fails is a *counterexample*,
   and the box holding it is never proved;
4. otherwise bisected across its widest side, until it is proved, refuted, or the budget
   (``max_boxes`` evaluations, ``max_depth`` bisections, ``time_limit`` seconds) runs out.
   Undecided boxes are reported and never counted as proved.

The stages: :func:`certify` resolves its inputs and options, chooses the conditions and the
route of the decrease, builds the interval functions (:class:`~lyapcert.verify.core.bounds.
Bounders`), cuts the domain into an initial grid of :class:`~lyapcert.verify.core.boxes.Boxes` and
runs the branch and bound (:class:`~lyapcert.verify.boxproof.search.BranchAndBound`), then
assembles the :class:`~lyapcert.verify.CertificateReport` from the leaves.

**Conditions.** ``positivity``: ``V > 0``; ``decrease`` (with a field): ``Vdot = gradV . f < 0``.
Both on the boxes of ``D`` not inside the ball (a box that meets the ball is proved on all of
it). What the ball holds is not covered; the falsifier's ``local_positivity`` check samples it.

**Bounds of V and gradV.** One vectorised pass of :class:`~lyapcert.verify.IntervalFunction`
over a batch of boxes bounds ``V`` and ``gradV = casadi.gradient(V)``, by interval arithmetic
intersected with first-order affine forms (``affine=True``; the plain interval extension of
a REF graph is much wider at the box sizes that matter, because the same inputs reach the
output through many paths -- the dependency problem). Before differentiating, lyapcert's
stable softplus is rewritten as ``log1p(exp(z))`` (:func:`~lyapcert.verify.interval.
smooth_softplus`, the same function): CasADi's derivative of the stable form has two jumps
that cancel only in exact arithmetic, and leave the gradient's enclosure of a trained REF
model loose along whole curves.
Without affine forms, the mean-value (centred) form ``V(c) + gradV(X) . (X - c)`` is used
too (``mean_value``), on boxes where the evaluator proves ``V`` continuous and its gradient
defined there (no undecided comparison or ``if_else`` in ``V``'s graph), where it follows
from Lebourg's mean-value theorem (``V`` is Lipschitz and piecewise smooth through ``fmax``
and ``fabs``, and the interval of CasADi's gradient holds Clarke's gradient). The domain is
first cut into a grid of ``initial_boxes`` boxes, so that the first passes are not nearly empty.

**Decrease for lyapcert's projected fields, by Eq. 9.** For a
:class:`~lyapcert.dynamics.StableDynamics` field built on the certified energy, write
``a = o . gradV`` and ``rho > 0``. Where ``|gradV|^2 >= G`` (the field's guard,
``gamma V^2 / |x|^2`` or a constant; :mod:`lyapcert.dynamics`) the field of Eq. 5 is
``f = o - ReLU(a + rho) / |gradV|^2 gradV``, so

    Vdot = gradV . f = a - ReLU(a + rho) <= -rho < 0

exactly, in real arithmetic: ``Vdot = a <= -rho`` where the projection is inactive and
``Vdot = -rho`` (Eq. 9) where it is active. ``rho = rho_scale V`` is positive where ``V > 0``;
``rho = rho_scale |x|^2`` where the box excludes the origin. So proving ``V > 0`` and
``|gradV|^2 > G`` on a box (with ``G`` bounded above on the box from the upper bound of ``V``
and the box's distance to the target) -- both depend on the energy alone, whose graph is small and
whose intervals are much tighter than those of the full ``Vdot`` graph through the network
``o`` -- proves ``Vdot < 0`` on it (route ``"eq9"``). The identity is about the real-arithmetic
field; the float64 torch field computes it up to rounding (``Vdot = -rho`` becomes ``-rho +
O(1e-16 |a|)``). It needs ``V`` in C1 (``gradV`` continuous, so is the field): the energy's own
claim (``V.smoothness``, derived from its options) is read first, and a field built on an energy
that is only C0 (REF with ``activation="relu"``) is refused by either route
(:mod:`lyapcert.verify.core.preconditions`, which also re-checks a converted energy or field against
its source on the box before any proof).

**The guard test.** ``|gradV|^2`` is bounded below in two ways, and either suffices:

* by ``sum_i mig(gradV_i)^2`` (``mig``: the smallest ``|.|`` over the interval) from the
  enclosure of ``casadi.gradient(V)``, i.e. by the per-component sign test: sound because
  each ``gradV_i`` lies in its interval, so ``gradV_i^2 >= mig(gradV_i)^2``. The guard is tiny
  (1e-12), but this enclosure loosens much faster with the box width than that of ``V`` (the
  reverse-mode graph's affine remainders compound through the networks), so it can need far
  more boxes than ``V > 0`` alone;
* by the energy's own *structural* bound, for a lyapcert :class:`~lyapcert.energies.Energy`
  that declares one (``has_gradient_norm_bound``; option ``structural_grad_bound``):
  ``gradient_norm_lower_bound_casadi(x)`` returns ``(lb, cond)`` with ``|gradV| >= lb``
  wherever ``cond >= 0``, proved for the family. REF: ``lb = 2 lambda^2 |x| / prod_i (1 + 2
  |theta_i'| r_s,i)``, ``cond = lambda``, from Eq. 24 and Cauchy-Schwarz (see
  :meth:`~lyapcert.energies.ReshapedEnergy.gradient_norm_lower_bound_casadi`); families
  declared convex and positive definite (QF, WSAQF, ICNN): ``lb = V / |x|``, since convexity
  and ``V(0) = 0`` give ``gradV . x >= V`` (:meth:`~lyapcert.energies.Energy.
  gradient_norm_lower_bound_casadi`). A box counts only where the interval of ``cond`` is
  ``>= 0`` and that of ``lb`` is ``> 0`` on all of it. These intervals hold no reverse-mode
  graph and stay tight; with them the gradient's enclosure is not needed, and ``affine="auto"``
  turns the affine forms off.

* by the energy's *guard ratio*, for the relative guard ``G = gamma V^2 / |x|^2`` (the
  default): ``guard_ratio_lower_bound_casadi(x)`` returns ``(q, cond)`` with ``|gradV|^2 |x|^2
  >= q V^2`` wherever ``cond >= 0``, so a box where ``V > 0`` is proved, ``cond >= 0`` and
  ``q > gamma`` has ``|gradV|^2 > G`` (route ``guard_ratio``). The two sides of the guard test
  share ``V``, and the ratio cancels it: comparing ``lb^2`` with the upper bound of ``G`` uses
  the lower and the upper end of ``V``'s enclosure against each other, which fails wherever
  that enclosure is wide (on the 4-D REF default, boxes of a twentieth of the domain's side
  had ``V`` in ``[1e-7, 1.6e4]`` for a true ``[0.4, 113]``). Convex positive definite
  families: ``q = 1`` (from ``|gradV| |x| >= gradV . x >= V``); REF: ``q = 4 / D^2`` with ``D =
  prod_i (1 + 2 |theta_i'| r_s,i)``, the structural bound's denominator, and ``cond =
  lambda``; ``q`` holds no direction network, so its enclosure stays tight. Measured on the
  4-D REF default (``/tmp/d4/ref``, load 1.5): certified in 9.2 s after 530 boxes, against 34%
  of the volume proved in 31 s without it;
* by the directional derivative along ``gradV`` at the box's centre (option ``directional``,
  :mod:`~lyapcert.verify.core.directional`): ``|gradV| >= u . gradV / |u|``, the tangent pass
  enclosed on the box, tried where the bounds above fall short.

(``x . gradV > sqrt(guard) |x|`` would also do for radially increasing energies, but REF
increases along rays of ``f_R(x)``, not of ``x``.)

**Other fields** (a ``casadi.Function``, an object with ``to_casadi``, a StableDynamics on
another energy, or ``route="direct"``): ``Vdot < 0`` is proved from the enclosure of the
``Vdot`` graph (and, with ``mean_value``, its mean-value form through ``gradient(Vdot)``).

**The second-order form** (``second_order``): ``F(c) + gradF(c) . d + d^T [H] d / 2`` with the
Hessian ``[H]`` of ``F`` enclosed over the box (Taylor's theorem, where the evaluator proves
``F``, its gradient and its Hessian defined and continuous on the box), for ``V`` and, on the
direct route, ``Vdot``; the quadratic term is maximised coordinate by coordinate in the axes
of ``x`` and in the eigenbasis of the box's Hessian (the coordinates of ``F``'s local quadratic
form), with the rotation's rounding kept as an interval remainder
(:func:`~lyapcert.verify.core.second_order.second_order_upper`). An ill-conditioned quadratic
``V`` or ``Vdot`` is then bounded about as tightly as ``|x|^2``: fossil's ``hi_ord_4``
(``cond(P) = 1.8e5``) takes under a thousand boxes instead of millions.

**What is proved** is the statement for the function the CasADi twin computes in real
arithmetic, with the model's weights as the float64 numbers they are; the counterexamples are
float64 evaluations of the original model. The twin is bound to the model
(:mod:`lyapcert.verify.core.binding`): non-finite weights are refused; Eq. 9 is used only for a
field without instance overrides or hooks; the graphs are built without CasADi's on-the-fly
simplification (:func:`~lyapcert.verify.core.problem.faithful_sx`); and after the search the model
as called is compared with its twin at samples of the proved leaves and of the domain, a
mismatch being the verdict. On Eq. 9 the report also states the float64 margin the proof
leaves (:func:`~lyapcert.verify.core.binding.float64_margin`); Eq. 9 is not used for ``rho_scale <
1e-10``. Ball tests use scaled norms (:mod:`lyapcert.verify.core.norms`), exact down to 1e-300.
Assumptions of the interval evaluator (rounding, libm accuracy) are listed in
:mod:`lyapcert.verify.interval`.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import casadi as ca
import numpy as np

from ...errors import InvalidInputError
from ..core.binding import eq9_contradiction, float64_margin, twin_mismatch
from ..core.bounds import ROUTE_NAMES, Bounders
from ..core.boxes import Boxes
from ..core.critical import MAX_STARTS, CriticalPointProver, ProvedCriticalPoint, proved_critical_points
from ..core.domain import SublevelSet, resolve_domain
from ..core.equilibrium import STATEMENT as EQUILIBRIUM_STATEMENT
from ..core.equilibrium import equilibrium
from ..core.excluded_ball import checked_r_min
from ..core.norms import midpoints, outside_ball, uniform_in_boxes
from ..core.preconditions import (
    recheck_conversions,
    refuse_nonfinite_weights,
    smoothness_check,
)
from ..core.problem import Problem, faithful_sx
from ..core.report_base import binding
from ..globally.families import declares_convex, declares_gram_bound
from ..interval import IntervalFunction
from .distributed import DistributedBranchAndBound
from .options import check_options
from .plan import Plan, make_plan
from .report import STATUS, VERDICT_CERTIFIED, CertificateReport, OpenBox
from .route import global_route_report
from .search import EXCLUDED, PROVED, UNDECIDED, BranchAndBound, SearchResult, SearchSpec, budget_note

#: Points at which the model is held equal to its twin after a search: one in each proved leaf
#: (at most this many on the direct route, whose twin is the whole graph of f; on Eq. 9 only
#: V and gradV are the twin's, and every proved leaf up to BINDING_LEAVES_EQ9 is sampled), then
#: BINDING_SAMPLES / 4 over the domain.
BINDING_SAMPLES = 4096
BINDING_LEAVES_EQ9 = 200_000


def certify(
    energy: Any,
    field: Any = None,
    domain: Any = None,
    r_min: float | None = None,
    *,
    global_certificate: Any = None,
    client: Any = None,
    **options: Any,
) -> CertificateReport:
    """Prove ``V > 0`` and ``Vdot < 0`` on ``domain`` minus the ball ``|x| < r_min``.

    Args:
        energy: a lyapcert :class:`~lyapcert.energies.Energy`, an object with
            ``to_casadi(x)``, or a ``casadi.Function`` ``R^n -> R``; ``None`` (or a
            StableDynamics / FittedModel here with ``field=None``) takes the field's energy.
        field: a :class:`~lyapcert.dynamics.StableDynamics`, a FittedModel, an object with
            ``to_casadi(x)``, a ``casadi.Function`` ``R^n -> R^n``, or ``None`` (positivity only).
        domain: the box ``(lo, hi)`` in model coordinates, or Demonstrations (their bounding
            box with a 10% margin, as :func:`~lyapcert.verify.audit`). Required unless the field
            is a FittedModel, which carries its data.
        r_min: radius of the excluded open ball around the target (default 0.01 x the box
            diameter, as the audit).
        global_certificate: a :class:`~lyapcert.verify.GlobalCertificate` of the same weights to
            reuse on the global route (checked: hash, obligations, guard); default: made here.
        client: a ``dask.distributed.Client``: the boxes are evaluated on its workers, with the
            result of the run without it (:mod:`~lyapcert.verify.boxproof.distributed`).

    Options (keyword):
        time_limit (120 s): wall-time budget (checked between batches): the rule that stops a search.
        memory_limit (2048 MB): the boxes held (leaves and queue, :func:`~lyapcert.verify.core.boxes.
            held_bytes`) may take this much before the rest are left undecided: the guard.
        max_boxes (None): box evaluations before the remaining boxes are left undecided (None: no count).
        max_depth (60): bisections of one box before it is left undecided.
        samples_per_box (3): points re-checked in an unproved box (its centre plus random ones).
        seed (0): of the random samples; batch (1024): boxes evaluated together (one interval pass).
        route ("auto" | "eq9" | "direct"): how ``Vdot < 0`` is proved (module docstring);
            ``auto`` takes ``eq9`` for lyapcert's projected fields, ``direct`` otherwise.
        affine ("auto" | True | False): propagate first-order affine forms besides the intervals
            (:class:`~lyapcert.verify.IntervalFunction`): tighter bounds of ``V`` and ``gradV``, dearer per
            pass. ``auto``: on, unless the energy's structural bound of ``|gradV|`` is used (then unneeded).
        mean_value ("auto" = not affine): also use the centred form (module docstring).
        initial_boxes (256): the domain is first cut into a uniform grid of about this many
            boxes (one batch instead of ~log2(256) nearly empty ones).
        smooth_softplus (True): bound ``V`` rewritten by :func:`~lyapcert.verify.interval.smooth_softplus`
            (the same function, a smooth derivative); without it a REF gradient stays loose along curves.
        split ("widest" | "relative" | "smear"): bisect the widest side, in absolute units or relative
            to the domain's sides, or the side where the open condition's function varies most
            (:mod:`~lyapcert.verify.core.branching`).
        max_report (20): open boxes and counterexamples listed in the report (all are counted).
        keep_leaves (True): keep every leaf box in the report (for plots and JSON).
        second_order ("auto" | True | False): also use the second-order form (module docstring) on the
            boxes first-order bounds leave open; ``auto``: on for an ill-conditioned quadratic ``V`` or ``Vdot``
            (constant Hessian, magnitudes spanning > 100x; n <= 6), and for any quadratic V past 6-D.
        structural_grad_bound (True): on the Eq. 9 route, where the enclosure of ``gradV`` does not prove
            ``|gradV|^2 > guard``, also try the energy's own lower bound of ``|gradV|``
            (``gradient_norm_lower_bound_casadi``, e.g. REF's from Eq. 24) and its guard ratio.
        directional ("auto"): also the derivative along ``gradV`` at the centre (module docstring).
        tangent (True): tangent-plane lower bounds of a convex or SOS ``V`` (:mod:`~lyapcert.verify.core.tangent`).
        critical_points (True): prove zeros of ``gradV`` near open boxes (:mod:`~lyapcert.verify.core.critical`).
        global_route (True): for lyapcert's projected field on the certified energy, a proved
            :func:`~lyapcert.verify.certify_global` (or ``global_certificate``) certifies the box by route
            ``"global"``, with no box search (:mod:`~lyapcert.verify.boxproof.route`); False: the engine decides.

    Returns:
        a :class:`~lyapcert.verify.CertificateReport` (a ``SublevelSet`` domain is refused:
        :func:`~lyapcert.verify.certify_sublevel` proves a region of attraction).
    """
    t_start = time.perf_counter()
    timings = {"setup": 0.0, "intervals": 0.0, "samples": 0.0, "bookkeeping": 0.0}
    inputs = _resolve_inputs(energy, field, domain, r_min, options)
    plan = make_plan(inputs)
    if (proved_globally := global_route_report(inputs, global_certificate, t_start)) is not None:
        return proved_globally  # the global certificate implies the box statement (boxproof/route.py)
    bounders = _interval_functions(inputs, plan)
    timings["setup"] = time.perf_counter() - t_start
    result = _search(inputs, plan, bounders, client, t_start, timings)
    _bind(inputs, plan, result, timings)
    critical = _critical_points(inputs, result, timings)
    return _report(inputs, plan, result, t_start, timings, critical)


def _critical_points(inputs: _Inputs, res: SearchResult, timings: dict[str, float]) -> list[ProvedCriticalPoint]:
    """Where the search left boxes open and found no counterexample: zeros of ``gradV`` proved
    near the open boxes with the smallest lower bound of ``|gradV|^2`` (:mod:`~lyapcert.verify.
    core.critical`), kept where the field is finite on the zero's box (then ``Vdot = 0`` at the
    zero). Off with ``critical_points=False``."""
    prob = inputs.prob
    open_ = np.flatnonzero(res.status == UNDECIDED)
    if not (inputs.opt["critical_points"] and prob.has_field and open_.size and not res.counterexamples):
        return []
    t0 = time.perf_counter()
    leaves = res.leaves
    order = open_[np.argsort(leaves.grad_sq_lo[open_], kind="stable")][: 4 * MAX_STARTS]
    starts = midpoints(leaves.lo[order], leaves.hi[order])
    found = proved_critical_points(
        CriticalPointProver.build(prob.V, prob.x), starts, (inputs.lo, inputs.hi), inputs.r_min
    )
    if found:
        f_expr = prob.f
        assert f_expr is not None  # has_field
        with faithful_sx():
            f = IntervalFunction(ca.Function("crit_f", [prob.x], [f_expr]))
        found = [c for c in found if f(np.array(c.box_lo)[:, None], np.array(c.box_hi)[:, None]).defined[0].all()]
    timings["critical_points"] = time.perf_counter() - t0
    return found


def _search(
    inputs: _Inputs, plan: Plan, bounders: Bounders, client: Any, t_start: float, timings: dict[str, float]
) -> SearchResult:
    """The branch and bound, here or (``client``) with the same batches on the workers of a Dask
    cluster, with the same result (boxproof/distributed.py)."""
    spec, grid = _search_setup(inputs, plan, bounders)
    if client is None:
        return BranchAndBound(spec, timings).run(grid, t_start)
    return DistributedBranchAndBound(spec, timings, client, inputs.notes).run(grid, t_start)


def _bind(inputs: _Inputs, plan: Plan, res: SearchResult, timings: dict[str, float]) -> None:
    """Hold the model equal to its twin on samples of the proved leaves and of the domain;
    on Eq. 9 also measure the float64 margin. A mismatch becomes the verdict."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(inputs.opt["seed"] + 7)
    leaves = res.leaves
    proved = np.flatnonzero(res.status == PROVED)
    cap = BINDING_LEAVES_EQ9 if plan.route == "eq9" else BINDING_SAMPLES  # the direct route's twin is the whole f graph
    if proved.size > cap:
        proved = rng.choice(proved, cap, replace=False)
    pts = [uniform_in_boxes(rng, leaves.lo[proved], leaves.hi[proved])] if proved.size else []
    pts.append(uniform_in_boxes(rng, inputs.lo, inputs.hi, size=(BINDING_SAMPLES // 4, inputs.prob.n)))
    # and the box's farthest corner, outside the ball by the rule on r_min: never no point at all
    pts.append(np.where(np.abs(inputs.lo) > np.abs(inputs.hi), inputs.lo, inputs.hi)[None, :])
    X = np.concatenate(pts)
    X = X[outside_ball(X, inputs.r_min)]
    inputs.binding = twin_mismatch(inputs.prob, X, eq5=plan.route == "eq9")
    inputs.notes.append(
        f"binding: the model as called and its CasADi twin were compared at {X.shape[0]} points "
        f"({proved.size} in proved leaves){'' if inputs.binding is None else ': they differ'}"
    )
    if plan.route == "eq9" and inputs.binding is None:
        inputs.notes.append(float64_margin(inputs.prob, X))
        in_proved = pts[0][outside_ball(pts[0], inputs.r_min)] if proved.size else pts[0][:0]
        inputs.binding = eq9_contradiction(inputs.prob, in_proved)  # the float64 field must agree with the proof
    if inputs.prob.has_field and np.all(inputs.lo <= 0) and np.all(inputs.hi >= 0):  # the target is in the box
        eq = inputs.equilibrium = equilibrium(inputs.prob, plan.route == "eq9")
        inputs.notes.append(
            f"equilibrium ({eq.status}): {EQUILIBRIUM_STATEMENT}; {eq.method}"
            + (f"; {eq.evidence}" if eq.evidence else "")
        )
    timings["binding"] = time.perf_counter() - t0


# ------------------------------------------------------------------ 1. inputs and options
@dataclasses.dataclass
class _Inputs:
    """What certify was given, checked: the problem, the options, the box ``[lo, hi]`` and the
    ball's radius (with the rules they came from), and the notes for the report."""

    prob: Problem
    opt: dict[str, Any]
    lo: np.ndarray
    hi: np.ndarray
    domain_rule: str
    r_min: float
    r_rule: str
    notes: list[str]
    binding: Any = None
    equilibrium: Any = None
    global_route: dict[str, Any] = dataclasses.field(default_factory=dict)


def _resolve_inputs(energy: Any, field: Any, domain: Any, r_min: float | None, options: dict[str, Any]) -> _Inputs:
    if isinstance(domain, SublevelSet):
        raise InvalidInputError(
            "certify proves a box minus a ball and returns a CertificateReport; got a "
            f"SublevelSet domain (c={domain.c!r}): call certify_sublevel(V, f, "
            "SublevelSet(c, within=box)) for a region of attraction"
        )
    opt = check_options(options)
    prob = Problem(energy, field)
    refuse_nonfinite_weights(prob)
    lo, hi, domain_rule = resolve_domain(domain, prob.n, energy, field)
    r_min, r_rule = checked_r_min(r_min, lo, hi)  # a ball covering the box would "certify" the empty set
    notes: list[str] = []
    if domain_rule != "given":
        notes.append(f"domain: {domain_rule}")
    if np.any(lo > 0) or np.any(hi < 0):
        notes.append("the box does not contain the target (origin); the ball is still taken around the origin")
    if prob.torch_energy and str(prob.energy.dtype) != "torch.float64":
        notes.append(
            f"the energy's dtype is {prob.energy.dtype}: samples are re-checked in that precision; "
            "the proof is of the CasADi twin (float64 weights)"
        )
    notes += smoothness_check(prob, "certify") + recheck_conversions(prob, lo, hi, "certify")  # before any proof
    return _Inputs(prob, opt, lo, hi, domain_rule, r_min, r_rule, notes)


# ------------------------------------------------------------------ 3. interval functions, 4. the initial grid
def _interval_functions(inputs: _Inputs, plan: Plan) -> Bounders:
    prob, opt = inputs.prob, inputs.opt
    bounders, n_softplus = Bounders.build(
        prob,
        plan.structural,
        direct=prob.has_field and plan.route == "direct",
        affine=opt["affine"],
        mean_value=opt["mean_value"],
        smooth=opt["smooth_softplus"],
        second_order=opt["second_order"],
        domain=(inputs.lo, inputs.hi),
        directional=prob.has_field and plan.route == "eq9" and opt["directional"] is not False,
        convex=opt["tangent"] and declares_convex(prob.energy),
        gram=opt["tangent"] and declares_gram_bound(prob.energy),
    )
    if n_softplus:
        inputs.notes.append(
            f"bounds use V with its {n_softplus} softplus term(s) written as log1p(exp(z)) "
            "(the same function; its CasADi derivative is smooth)"
        )
    return bounders


def _search_setup(inputs: _Inputs, plan: Plan, bounders: Bounders) -> tuple[SearchSpec, Boxes]:
    """The branch and bound's settings and its first boxes: the domain cut into a grid."""
    opt = inputs.opt
    scale = inputs.hi - inputs.lo if opt["split"] == "relative" else None
    spec = SearchSpec(
        problem=inputs.prob,
        bounders=bounders,
        decrease=plan.route if inputs.prob.has_field else None,
        guard=plan.guard,
        rho_quadratic=plan.rho_quadratic,
        r_min=inputs.r_min,
        split_scale=scale,
        max_boxes=opt["max_boxes"],
        max_depth=opt["max_depth"],
        time_limit=opt["time_limit"],
        samples_per_box=opt["samples_per_box"],
        batch=opt["batch"],
        seed=opt["seed"],
        split=opt["split"],
        memory_limit=opt["memory_limit"],
    )
    grid = Boxes.grid(inputs.lo, inputs.hi, opt["initial_boxes"], len(plan.conditions), scale)
    return spec, grid


# ------------------------------------------------------------------ 5. the report
def _report(
    inputs: _Inputs,
    plan: Plan,
    res: SearchResult,
    t_start: float,
    timings: dict[str, float],
    critical: list[ProvedCriticalPoint] | None = None,
) -> CertificateReport:
    opt, lo, hi = inputs.opt, inputs.lo, inputs.hi
    vols = res.leaves.volumes(relative_to=(lo, hi))
    with np.errstate(over="ignore"):  # a box of 1e300 sides has no finite volume: no trace then
        domain_volume = float(np.prod(np.asarray(hi, float) - np.asarray(lo, float)))
    fractions = {name: float(vols[res.status == code].sum()) for code, name in enumerate(STATUS)}
    counts = {name: int((res.status == code).sum()) for code, name in enumerate(STATUS)}
    proved_fraction, route_counts = _proved_per_condition(res, plan.conditions, vols)
    open_idx = np.flatnonzero(res.status == UNDECIDED)
    if open_idx.size:  # largest first: they say most about what is missing
        open_idx = open_idx[np.argsort(-vols[open_idx], kind="stable")]
    open_boxes = [_open_box(res, i, plan) for i in open_idx[: opt["max_report"]]]
    verdict = _verdict(len(res.counterexamples), open_idx.size, fractions["undecided"])
    critical = critical or []
    if critical:
        more = f" ({len(critical)} such points)" if len(critical) > 1 else ""
        verdict = f"not certified: {critical[0].describe()}{more}"
    if inputs.binding is not None:
        verdict = f"not certified: {inputs.binding.describe()}"
    elif inputs.equilibrium is not None and inputs.equilibrium.status == "refuted":
        verdict = f"not certified: the target is not an equilibrium ({inputs.equilibrium.evidence})"
    notes = inputs.notes
    if res.stop_reason:
        notes.append(budget_note(res.stop_reason, opt))
    settings = dict(opt)
    settings.update(
        route_used=plan.route,
        domain_rule=inputs.domain_rule,
        guard=None if plan.guard is None else plan.guard.describe(),
        libm_ulps=8,
    )
    leaves = res.leaves
    return CertificateReport(
        verdict=verdict,
        certified=verdict == VERDICT_CERTIFIED,
        conditions=plan.conditions,
        routes=plan.routes,
        dim=inputs.prob.n,
        lo=lo.tolist(),
        hi=hi.tolist(),
        r_min=inputs.r_min,
        r_min_rule=inputs.r_rule,
        fractions=fractions,
        proved_fraction=proved_fraction,
        boxes={
            "evaluated": int(res.evaluated),
            "leaves": int(res.status.size),
            **counts,
            "max_depth": int(res.max_depth),
            "samples": int(res.samples),
        },
        route_counts=route_counts,
        open_boxes=open_boxes,
        n_open=int(open_idx.size),
        counterexamples=res.counterexamples[: opt["max_report"]],
        n_counterexamples=len(res.counterexamples),
        critical_points=critical,
        global_route=inputs.global_route,
        trace=[[t, v / domain_volume] for t, v in res.trace] if 0 < domain_volume < np.inf else [],
        energy=inputs.prob.energy_description,
        field=inputs.prob.field_description,
        **binding(inputs.prob.energy, inputs.prob.field),
        seconds=time.perf_counter() - t_start,
        timings={k: float(v) for k, v in timings.items()},
        settings=settings,
        notes=notes,
        leaves={"lo": leaves.lo, "hi": leaves.hi, "status": res.status, "depth": leaves.depth, "proved": leaves.proved}
        if opt["keep_leaves"]
        else None,
    )


def _proved_per_condition(res: SearchResult, conditions: list[str], vols: np.ndarray):
    """Per condition: the volume fraction of the leaves (outside the ball) where it was proved,
    and how many of them each route proved."""
    counted = res.status != EXCLUDED
    proved_fraction: dict[str, float] = {}
    route_counts: dict[str, dict[str, int]] = {}
    for k, c in enumerate(conditions):
        on = res.leaves.proved[:, k] & counted
        proved_fraction[c] = float(vols[on].sum())
        r = res.leaves.routes[:, k][on]
        route_counts[c] = {name: int((r == code).sum()) for code, name in ROUTE_NAMES.items() if (r == code).any()}
    return proved_fraction, route_counts


def _verdict(n_counterexamples: int, n_open: int, undecided_fraction: float) -> str:
    if n_counterexamples:
        return f"not certified: {n_counterexamples} counterexample{'s' if n_counterexamples != 1 else ''}"
    if n_open:
        return f"undecided: {n_open} box{'es' if n_open != 1 else ''} open (volume fraction {undecided_fraction:.3g})"
    return VERDICT_CERTIFIED


def _open_box(res: SearchResult, i: int, plan: Plan) -> OpenBox:
    """Leaf ``i`` as an open box: the conditions it failed and their last bounds."""
    b = res.leaves
    failed = [c for k, c in enumerate(plan.conditions) if not b.proved[i, k]]
    bounds: dict[str, float] = {}
    if "positivity" in failed or ("decrease" in failed and plan.route == "eq9"):
        if not np.isnan(b.v_lo[i]):
            bounds["V >="] = float(b.v_lo[i])
    if "decrease" in failed:
        if plan.route == "eq9" and not np.isnan(b.grad_sq_lo[i]):
            bounds["|gradV|^2 >="] = float(b.grad_sq_lo[i])
            if plan.guard is not None and plan.guard.mode == "absolute":  # not None on the eq9 route
                bounds["guard"] = float(plan.guard.value)
        elif plan.route == "direct" and not np.isnan(b.vdot_hi[i]):
            bounds["Vdot <="] = float(b.vdot_hi[i])
    return OpenBox(
        lo=b.lo[i].tolist(),
        hi=b.hi[i].tolist(),
        depth=int(b.depth[i]),
        failed=failed,
        bounds=bounds,
        reason=res.reasons[i],
    )

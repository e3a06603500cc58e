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

**Conditions.** ``positivity``: ``V > 0``; ``decrease`` (with a field): ``Vdot = gradV . f < 0``.
Both on the boxes of ``D`` not inside the ball (a box that meets the ball is proved on all of
it). What the ball holds is not covered; the falsifier's ``local_positivity`` check samples it.

**Bounds of V and gradV.** One vectorised pass of :class:`~lyapcert.verify.IntervalFunction`
over a batch of boxes bounds ``V`` and ``gradV = casadi.gradient(V)``, by interval arithmetic
intersected with first-order affine forms (``affine=True``; the plain interval extension of
a REF graph is 5-20x wider at the box sizes that matter, because the same inputs reach the
output through many paths -- the dependency problem). Before differentiating, lyapcert's
stable softplus is rewritten as ``log1p(exp(z))`` (:func:`~lyapcert.verify.interval.
smooth_softplus`, the same function): CasADi's derivative of the stable form has two jumps
that cancel only in exact arithmetic, and left the gradient of a trained REF model loose
along whole curves (a 200-epoch Snake model: 60k boxes still open after 30 s without the
rewrite; certified with it, in 8.7k leaves).
Without affine forms, the mean-value (centred) form ``V(c) + gradV(X) . (X - c)`` is used
too (``mean_value``), on boxes where the evaluator proves ``V`` continuous and its gradient
defined there (no undecided comparison or ``if_else`` in ``V``'s graph), where it follows
from Lebourg's mean-value theorem (``V`` is Lipschitz and piecewise smooth through ``fmax``
and ``fabs``, and the interval of CasADi's gradient holds Clarke's gradient). With affine
forms it proved no box more on the REF models measured. The domain is first cut into a grid
of ``initial_boxes`` boxes, so that the first passes are not nearly empty.

**Decrease for lyapcert's projected fields, by Eq. 9.** For a
:class:`~lyapcert.dynamics.StableDynamics` field built on the certified energy, write
``a = o . gradV`` and ``rho > 0``. Where ``|gradV|^2 >= guard`` the field of Eq. 5 is
``f = o - ReLU(a + rho) / |gradV|^2 gradV``, so

    Vdot = gradV . f = a - ReLU(a + rho) <= -rho < 0

exactly, in real arithmetic: ``Vdot = a <= -rho`` where the projection is inactive and
``Vdot = -rho`` (Eq. 9) where it is active. ``rho = rho_scale V`` is positive where ``V > 0``;
``rho = rho_scale |x|^2`` where the box excludes the origin. So proving ``V > 0`` and
``|gradV|^2 > guard`` on a box -- both depend on the energy alone, whose graph is small and
whose intervals are much tighter than those of the full ``Vdot`` graph through the network
``o`` -- proves ``Vdot < 0`` on it (route ``"eq9"``). The identity is about the real-arithmetic
field; the float64 torch field computes it up to rounding (``Vdot = -rho`` becomes ``-rho +
O(1e-16 |a|)``). For an energy that is not C1 it holds where the gradient exists (lyapcert's
families are all C1 away from the target).

**The guard test.** ``|gradV|^2`` is bounded below in two ways, and either suffices:

* by ``sum_i mig(gradV_i)^2`` (``mig``: the smallest ``|.|`` over the interval) from the
  enclosure of ``casadi.gradient(V)``, i.e. by the per-component sign test. The guard is tiny
  (1e-12), but this enclosure loosens much faster with the box width than that of ``V`` (the
  reverse-mode graph's affine remainders compound through the networks): on a 1000-epoch
  Snake REF model ``V > 0`` alone took 330 box evaluations and ``V > 0`` plus the guard 66,088
  this way, and a lifted 3-D Snake model stayed undecided after 2e6;
* by the energy's own *structural* bound where it has one (``structural_grad_bound``):
  ``gradient_norm_lower_bound_casadi(x)`` returns ``(lb, cond)`` with ``|gradV| >= lb``
  wherever ``cond >= 0``, proved for the family. REF: ``lb = 2 lambda^2 |x| / prod_i (1 + 2
  |theta_i'| r_s,i)``, ``cond = lambda``, from Eq. 24 and Cauchy-Schwarz (see
  :meth:`~lyapcert.energies.ReshapedEnergy.gradient_norm_lower_bound_casadi`); families
  declared convex and positive definite (QF, WSAQF, ICNN): ``lb = V / |x|``, since convexity
  and ``V(0) = 0`` give ``gradV . x >= V`` (:meth:`~lyapcert.energies.Energy.
  gradient_norm_lower_bound_casadi`). These intervals hold no reverse-mode graph and stay
  tight: the same 2-D REF model is certified in 286 boxes, its 3-D lift in 306, and ICNN
  models that stayed undecided after 30 s and 35k boxes in under 300 boxes.

(``x . gradV > sqrt(guard) |x|`` would also do for radially increasing energies, but REF
increases along rays of ``f_R(x)``, not of ``x``; a directional test along ``gradV(c)``
through the affine forms gained nothing measurable.)

**Other fields** (a ``casadi.Function``, an object with ``to_casadi``, a StableDynamics on
another energy, or ``route="direct"``): ``Vdot < 0`` is proved from the enclosure of the
``Vdot`` graph (and, with ``mean_value``, its mean-value form through ``gradient(Vdot)``).

**What is proved** is the statement for the function the CasADi twin computes in real
arithmetic, with the model's weights as the float64 numbers they are; the counterexamples are
float64 evaluations of the original model. Assumptions of the interval evaluator (rounding,
libm accuracy) are listed in :mod:`lyapcert.verify.interval`.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np

from ..errors import InvalidInputError, UnknownNameError
from .domain import resolve_domain
from .certificate_report import STATUS, VERDICT_CERTIFIED, BoxCounterexample, CertificateReport, OpenBox
from .interval import IntervalFunction, round_down_sum, i_add, i_dot, i_sq, i_sub, smooth_softplus
from .problem import Problem

DEFAULTS: dict[str, Any] = {
    "max_boxes": 200_000,
    "max_depth": 60,
    "time_limit": 120.0,
    "samples_per_box": 3,
    "seed": 0,
    "batch": 1024,
    "route": "auto",
    "mean_value": "auto",
    "affine": "auto",
    "initial_boxes": 256,
    "smooth_softplus": True,
    "split": "widest",
    "max_report": 20,
    "keep_leaves": True,
    "structural_grad_bound": True,
}

ROUTES = ("auto", "eq9", "direct")
SPLITS = ("widest", "relative")
_PROVED, _EXCLUDED, _UNDECIDED, _REFUTED = range(4)
# route codes per condition (stored per box; children inherit them)
_R_NONE, _R_NAIVE, _R_MV, _R_EQ9 = 0, 1, 2, 3
_ROUTE_NAMES = {_R_NAIVE: "enclosure", _R_MV: "mean_value", _R_EQ9: "eq9"}


def _ca():
    import casadi as ca

    return ca


def projected_field_check(prob: Problem) -> tuple[bool, str]:
    """Whether Eq. 9 applies: a StableDynamics on the certified energy, as lyapcert defines it.

    Returns ``(ok, reason)``; ``reason`` says why not.
    """
    if not prob.has_field:
        return False, "no field"
    if not prob.torch_field:
        return False, "the field is not a lyapcert StableDynamics"
    from ..dynamics import RHO_MODES, StableDynamics

    f = prob.field
    if f.energy is not prob.energy:
        return False, "the field projects onto a different energy than the one certified"
    for meth in ("forward", "terms", "terms_points", "to_casadi", "rho"):
        if getattr(type(f), meth) is not getattr(StableDynamics, meth):
            return False, f"{type(f).__name__} overrides StableDynamics.{meth}, so Eq. 5 may not be what it computes"
    if not (f.rho_scale > 0 and f.guard > 0 and f.rho_mode in RHO_MODES):
        return False, "rho_scale and guard must be > 0"
    return True, ""


def _check_options(opt: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(opt) - set(DEFAULTS))
    if unknown:
        raise UnknownNameError(f"unknown certify option(s) {unknown}; valid options: {sorted(DEFAULTS)}")
    o = {**DEFAULTS, **opt}
    for key in ("max_boxes", "max_depth", "samples_per_box", "batch", "max_report"):
        v = o[key]
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InvalidInputError(f"certify option {key} must be an integer >= 0, got {v!r}")
    if o["batch"] < 1 or o["max_boxes"] < 1:
        raise InvalidInputError("certify options batch and max_boxes must be >= 1")
    t = o["time_limit"]
    if not isinstance(t, (int, float)) or not t > 0:
        raise InvalidInputError(f"certify option time_limit must be a number of seconds > 0, got {t!r}")
    if o["route"] not in ROUTES:
        raise UnknownNameError(f"unknown certify route {o['route']!r}; expected one of {ROUTES}")
    for key in ("affine", "mean_value"):
        if o[key] not in (True, False, "auto"):
            raise InvalidInputError(f"certify option {key} must be True, False or 'auto', got {o[key]!r}")
    if not isinstance(o["initial_boxes"], (int, np.integer)) or o["initial_boxes"] < 1:
        raise InvalidInputError(f"certify option initial_boxes must be an integer >= 1, got {o['initial_boxes']!r}")
    if o["split"] not in SPLITS:
        raise UnknownNameError(f"unknown certify split {o['split']!r}; expected one of {SPLITS}")
    return o


class _Queue:
    """FIFO of boxes with what their ancestors proved and the last bounds seen."""

    def __init__(self, n: int, n_cond: int) -> None:
        self.n, self.k = n, n_cond
        self.chunks: deque = deque()
        self.size = 0

    def push(self, lo, hi, depth, proved, routes, bounds) -> None:
        if lo.shape[0]:
            self.chunks.append([lo, hi, depth, proved, routes, bounds])
            self.size += lo.shape[0]

    def pop(self, m: int):
        parts = []
        got = 0
        while self.chunks and got < m:
            ch = self.chunks[0]
            take = min(m - got, ch[0].shape[0])
            parts.append([a[:take] for a in ch])
            if take == ch[0].shape[0]:
                self.chunks.popleft()
            else:
                self.chunks[0] = [a[take:] for a in ch]
            got += take
        self.size -= got
        return [np.concatenate([p[i] for p in parts]) for i in range(6)]

    def drain(self):
        return self.pop(self.size) if self.size else None


def certify(energy: Any, field: Any = None, domain: Any = None, r_min: float | None = None, **options: Any) -> CertificateReport:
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

    Options (keyword):
        max_boxes (200000): box evaluations before the remaining boxes are left undecided.
        max_depth (60): bisections of one box before it is left undecided.
        time_limit (120 s): wall-time budget (checked between batches).
        samples_per_box (3): points re-checked in an unproved box (its centre plus random ones).
        seed (0): of the random samples.
        batch (1024): boxes evaluated together (one vectorised interval pass).
        route ("auto" | "eq9" | "direct"): how ``Vdot < 0`` is proved (module docstring);
            ``auto`` takes ``eq9`` for lyapcert's projected fields, ``direct`` otherwise.
        affine ("auto" | True | False): propagate first-order affine forms besides the
            intervals (:class:`~lyapcert.verify.IntervalFunction`): ~3x the cost of a plain
            interval pass for 5-20x tighter bounds of ``V`` and ``gradV`` on a REF model.
            ``auto``: on, unless the energy's structural bound of ``|gradV|`` is used (then
            the gradient's enclosure is not needed, and plain intervals are faster).
        mean_value ("auto" = not affine): also use the centred form (module docstring);
            with affine forms it proved no box more on the REF models measured.
        initial_boxes (256): the domain is first cut into a uniform grid of about this many
            boxes (one batch instead of ~log2(256) nearly empty ones).
        smooth_softplus (True): bound ``V`` rewritten by
            :func:`~lyapcert.verify.interval.smooth_softplus` (the same function, a smooth
            CasADi derivative); without it a REF model's gradient stays loose along curves.
        split ("widest" | "relative"): bisect the widest side, in absolute units or relative
            to the domain's sides.
        max_report (20): open boxes and counterexamples listed in the report (all are counted).
        keep_leaves (True): keep every leaf box in the report (for plots and JSON).
        structural_grad_bound (True): on the Eq. 9 route, where the enclosure of ``gradV``
            does not prove ``|gradV|^2 > guard``, also try the energy's own lower bound of
            ``|gradV|`` (``gradient_norm_lower_bound_casadi``, e.g. REF's from Eq. 24).

    Returns:
        a :class:`~lyapcert.verify.CertificateReport`.
    """
    t_start = time.perf_counter()
    opt = _check_options(options)
    timings = {"setup": 0.0, "intervals": 0.0, "samples": 0.0, "bookkeeping": 0.0}
    notes: list[str] = []
    rng = np.random.default_rng(opt["seed"])
    ca = _ca()

    prob = Problem(energy, field)
    n = prob.n
    lo, hi, domain_rule = resolve_domain(domain, n, energy, field)
    diameter = float(np.linalg.norm(hi - lo))
    if r_min is None:
        r_min, r_rule = 0.01 * diameter, "default: 0.01 x box diameter"
    else:
        if not (isinstance(r_min, (int, float, np.floating)) and r_min > 0 and np.isfinite(r_min)):
            raise InvalidInputError(f"r_min must be a number > 0, got {r_min!r}")
        r_min, r_rule = float(r_min), "given"
    if domain_rule != "given":
        notes.append(f"domain: {domain_rule}")
    if np.any(lo > 0) or np.any(hi < 0):
        notes.append("the box does not contain the target (origin); the ball is still taken around the origin")
    if prob.torch_energy and str(prob.energy.dtype) != "torch.float64":
        notes.append(f"the energy's dtype is {prob.energy.dtype}: samples are re-checked in that precision; the proof is of the CasADi twin (float64 weights)")

    # --------------------------------------------------------------- conditions and routes
    conditions = ["positivity"] + (["decrease"] if prob.has_field else [])
    eq9_ok, eq9_why = projected_field_check(prob)
    route = opt["route"]
    if route == "eq9" and not eq9_ok:
        raise InvalidInputError(f"route='eq9' needs a lyapcert StableDynamics field on the certified energy: {eq9_why}")
    if route == "auto":
        route = "eq9" if eq9_ok else "direct"
    structural = None  # (lb, cond) expressions of prob.x: |gradV| >= lb where cond >= 0
    if prob.has_field and route == "eq9" and opt["structural_grad_bound"] and prob.torch_energy:
        bound = getattr(prob.energy, "gradient_norm_lower_bound_casadi", None)
        structural = bound(prob.x) if bound is not None else None
    if opt["affine"] == "auto":
        # Affine forms tighten the enclosure of gradV, which the guard test needs -- unless the
        # energy bounds |gradV| itself; then plain intervals prove the same boxes, faster
        # (lifted Snake, 3-D: 1110 boxes in 2.9 s with affine forms, 306 in 0.7 s without).
        opt["affine"] = structural is None
    if opt["mean_value"] == "auto":
        opt["mean_value"] = not opt["affine"]
    routes = {"positivity": "V > 0 from the interval of V" + (" and its mean-value form" if opt["mean_value"] else "")}
    guard = prob.guard if eq9_ok else None
    rho_quadratic = bool(eq9_ok and prob.field.rho_mode == "quadratic")
    if prob.has_field:
        if route == "eq9":
            routes["decrease"] = (
                f"Eq. 9: V > 0 and |gradV|^2 > guard = {guard:g} give Vdot = a - ReLU(a + rho) <= -rho < 0 "
                f"(rho = {prob.field.rho_scale:g} {'|x|^2' if rho_quadratic else 'V'})"
            )
        else:
            routes["decrease"] = "Vdot < 0 from the interval of Vdot = gradV . f" + (" and its mean-value form" if opt["mean_value"] else "")
            if prob.has_field and prob.torch_field and not eq9_ok:
                notes.append(f"decrease: Eq. 9 does not apply ({eq9_why}); Vdot is bounded directly")

    x = prob.x
    V_expr, grad_expr = prob.V, prob.gradV
    if opt["smooth_softplus"]:
        Vs, n_sp = smooth_softplus(ca.Function("V", [x], [prob.V]))
        if n_sp:
            V_expr = Vs(x)
            grad_expr = ca.gradient(V_expr, x)
            notes.append(f"bounds use V with its {n_sp} softplus term(s) written as log1p(exp(z)) (the same function; its CasADi derivative is smooth)")
    EF = IntervalFunction(ca.Function("certify_V", [x], [V_expr, grad_expr]), affine=opt["affine"])
    GF = None
    if structural is not None:
        lb_expr, cond_expr = structural
        # Plain intervals: the bound is a product of sums (lambda, the rotation factors), and in
        # the affine evaluator a sum's interval is its affine form's range, which on the wide
        # boxes that matter here is much wider than the interval sum (lambda's lower bound
        # -194 against 1.2 on 0.1-wide boxes of a random 3-D REF).
        GF = IntervalFunction(ca.Function("certify_grad_lb", [x], [lb_expr, cond_expr]), affine=False)
        routes["decrease"] += (
            "; |gradV| is also bounded below by the energy's structural bound "
            f"({type(prob.energy).__name__}.gradient_norm_lower_bound_casadi)"
        )
    DF = None
    if prob.has_field and route == "direct":
        outs = [prob.Vdot] + ([ca.gradient(prob.Vdot, x)] if opt["mean_value"] else [])
        DF = IntervalFunction(ca.Function("certify_Vdot", [x], outs), affine=opt["affine"])
    timings["setup"] = time.perf_counter() - t_start

    # --------------------------------------------------------------- branch and bound
    k_pos, k_dec = 0, 1
    K = len(conditions)
    queue = _Queue(n, K)
    g_lo, g_hi, g_depth = _initial_grid(lo, hi, opt["initial_boxes"], opt["split"])
    m0 = g_lo.shape[0]
    queue.push(g_lo, g_hi, g_depth, np.zeros((m0, K), dtype=bool), np.zeros((m0, K), dtype=np.int8), np.full((m0, 3), np.nan))
    leaves: dict[str, list] = {"lo": [], "hi": [], "status": [], "depth": [], "proved": [], "routes": [], "bounds": [], "reason": []}
    cexs: list[BoxCounterexample] = []
    evaluated = samples_total = 0
    max_depth_seen = 0
    stop_reason = None
    dom_width = hi - lo

    def leaf(sel, status, blo, bhi, depth, proved, rts, bounds, reason=""):
        if not np.any(sel):
            return
        leaves["lo"].append(blo[sel])
        leaves["hi"].append(bhi[sel])
        leaves["status"].append(np.full(int(sel.sum()), status, dtype=np.int8))
        leaves["depth"].append(depth[sel])
        leaves["proved"].append(proved[sel])
        leaves["routes"].append(rts[sel])
        leaves["bounds"].append(bounds[sel])
        leaves["reason"].extend([reason] * int(sel.sum()))

    while queue.size:
        if evaluated >= opt["max_boxes"]:
            stop_reason = "boxes"
            break
        if time.perf_counter() - t_start >= opt["time_limit"]:
            stop_reason = "time"
            break
        blo, bhi, depth, proved, rts, bounds = queue.pop(min(opt["batch"], opt["max_boxes"] - evaluated))
        B = blo.shape[0]
        evaluated += B
        max_depth_seen = max(max_depth_seen, int(depth.max()))
        t0 = time.perf_counter()
        # ---- 1. inside the open ball: farthest corner closer than r_min (with a margin)
        far = np.sqrt(np.sum(np.maximum(blo * blo, bhi * bhi), axis=1))
        inside = far * (1.0 + 1e-9) < r_min
        leaf(inside, _EXCLUDED, blo, bhi, depth, proved, rts, bounds)
        keep = ~inside
        blo, bhi, depth, proved, rts, bounds = blo[keep], bhi[keep], depth[keep], proved[keep], rts[keep], bounds[keep]
        B = blo.shape[0]
        if B == 0:
            continue
        has_origin = np.all((blo <= 0) & (bhi >= 0), axis=1)
        # ---- 2. interval bounds
        need_E = ~proved[:, k_pos] | ((~proved[:, k_dec]) if (K > 1 and route == "eq9") else False)
        if np.any(need_E):
            idx = np.flatnonzero(need_E)
            v_lo, v_route, g2_lo, g_ok = _energy_bounds(EF, blo[idx], bhi[idx], opt["mean_value"])
            newly = (v_lo > 0) & ~proved[idx, k_pos]
            rts[idx[newly], k_pos] = v_route[newly]
            proved[idx, k_pos] |= v_lo > 0
            bounds[idx, 0] = v_lo
            if K > 1 and route == "eq9":
                bounds[idx, 1] = g2_lo
                if GF is not None:  # the structural bound, where the gradient's enclosure fell short
                    short = proved[idx, k_pos] & ~(g_ok & (g2_lo > guard))
                    if np.any(short):
                        s2_lo, s_ok = _structural_grad_sq_lower(GF, blo[idx[short]], bhi[idx[short]])
                        g2_lo[short] = np.where(s_ok, np.maximum(np.where(g_ok[short], g2_lo[short], 0.0), s2_lo), g2_lo[short])
                        g_ok[short] |= s_ok
                        bounds[idx, 1] = g2_lo
                rho_pos = ~has_origin[idx] if rho_quadratic else proved[idx, k_pos]
                dec = proved[idx, k_pos] & g_ok & (g2_lo > guard) & rho_pos
                newly = dec & ~proved[idx, k_dec]
                rts[idx[newly], k_dec] = _R_EQ9
                proved[idx, k_dec] |= dec
        if K > 1 and route == "direct" and np.any(~proved[:, k_dec]):
            idx = np.flatnonzero(~proved[:, k_dec])
            d_hi, d_route = _vdot_bounds(DF, blo[idx], bhi[idx], opt["mean_value"])
            bounds[idx, 2] = d_hi
            ok = d_hi < 0
            rts[idx[ok], k_dec] = d_route[ok]
            proved[idx, k_dec] |= ok
        timings["intervals"] += time.perf_counter() - t0
        done = proved.all(axis=1)
        leaf(done, _PROVED, blo, bhi, depth, proved, rts, bounds)
        open_ = ~done
        # ---- 3. samples in the open boxes
        t0 = time.perf_counter()
        refuted = np.zeros(B, dtype=bool)
        oi = np.flatnonzero(open_)
        if oi.size and opt["samples_per_box"] > 0:
            m = opt["samples_per_box"]
            c = 0.5 * (blo[oi] + bhi[oi])
            pts = [c] + [rng.uniform(blo[oi], bhi[oi]) for _ in range(m - 1)]
            P = np.stack(pts, axis=1)  # (o, m, n)
            owner = np.repeat(np.arange(oi.size), m)
            P = P.reshape(-1, n)
            outside = np.einsum("ij,ij->i", P, P) >= r_min * r_min
            P, owner = P[outside], owner[outside]
            if P.shape[0]:
                chk = prob.recheck(P)
                samples_total += P.shape[0]
                Vs = chk["V"]
                bad_pos = ~(Vs > 0) & ~proved[oi[owner], k_pos]
                if K > 1:
                    Vd = chk["Vdot"]
                    bad_dec = ~(Vd < 0) & ~proved[oi[owner], k_dec]
                else:
                    Vd, bad_dec = None, np.zeros_like(bad_pos)
                bad = bad_pos | bad_dec
                seen: set[int] = set()
                for j in np.flatnonzero(bad):
                    b = int(owner[j])
                    if b in seen:
                        continue
                    seen.add(b)
                    bi = oi[b]
                    refuted[bi] = True
                    cexs.append(BoxCounterexample(
                        condition="positivity" if bad_pos[j] else "decrease", point=P[j].tolist(), V=float(Vs[j]),
                        Vdot=None if Vd is None else float(Vd[j]), box_lo=blo[bi].tolist(), box_hi=bhi[bi].tolist(),
                        depth=int(depth[bi])))
        timings["samples"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        leaf(refuted, _REFUTED, blo, bhi, depth, proved, rts, bounds)
        split = open_ & ~refuted
        deep = split & (depth >= opt["max_depth"])
        leaf(deep, _UNDECIDED, blo, bhi, depth, proved, rts, bounds, "depth")
        split &= ~deep
        # ---- 4. bisect
        si = np.flatnonzero(split)
        if si.size:
            w = bhi[si] - blo[si]
            d = np.argmax(w / dom_width if opt["split"] == "relative" else w, axis=1)
            rows = np.arange(si.size)
            mid = 0.5 * (blo[si, d] + bhi[si, d])
            lo1, hi1 = blo[si].copy(), bhi[si].copy()
            hi1[rows, d] = mid
            lo2, hi2 = blo[si].copy(), bhi[si].copy()
            lo2[rows, d] = mid
            dep = depth[si] + 1
            queue.push(np.concatenate([lo1, lo2]), np.concatenate([hi1, hi2]), np.concatenate([dep, dep]),
                       np.concatenate([proved[si], proved[si]]), np.concatenate([rts[si], rts[si]]),
                       np.concatenate([bounds[si], bounds[si]]))
        timings["bookkeeping"] += time.perf_counter() - t0

    rest = queue.drain()
    if rest is not None:
        blo, bhi, depth, proved, rts, bounds = rest
        leaf(np.ones(blo.shape[0], dtype=bool), _UNDECIDED, blo, bhi, depth, proved, rts, bounds, stop_reason or "boxes")

    # --------------------------------------------------------------- report
    cat = {k: (np.concatenate(v) if k != "reason" and v else v) for k, v in leaves.items()}
    if not leaves["lo"]:  # pragma: no cover - the domain always yields a leaf
        cat = {"lo": np.zeros((0, n)), "hi": np.zeros((0, n)), "status": np.zeros(0, np.int8), "depth": np.zeros(0, np.int16),
               "proved": np.zeros((0, K), bool), "routes": np.zeros((0, K), np.int8), "bounds": np.zeros((0, 3)), "reason": []}
    vol_D = float(np.prod(dom_width))
    vols = np.prod(cat["hi"] - cat["lo"], axis=1) / vol_D
    status = cat["status"]
    fractions = {name: float(vols[status == code].sum()) for code, name in enumerate(STATUS)}
    proved_fraction = {c: float(vols[cat["proved"][:, k] & (status != _EXCLUDED)].sum()) for k, c in enumerate(conditions)}
    counts = {name: int((status == code).sum()) for code, name in enumerate(STATUS)}
    route_counts: dict[str, dict[str, int]] = {}
    for k, c in enumerate(conditions):
        r = cat["routes"][:, k][cat["proved"][:, k] & (status != _EXCLUDED)]
        route_counts[c] = {_ROUTE_NAMES[code]: int((r == code).sum()) for code in (_R_NAIVE, _R_MV, _R_EQ9) if (r == code).any()}
    open_idx = np.flatnonzero(status == _UNDECIDED)
    if open_idx.size:  # largest first: they say most about what is missing
        open_idx = open_idx[np.argsort(-vols[open_idx], kind="stable")]
    open_boxes = [_open_box(cat, i, conditions, route, guard) for i in open_idx[: opt["max_report"]]]
    n_cex = len(cexs)
    if n_cex:
        verdict = f"not certified: {n_cex} counterexample{'s' if n_cex != 1 else ''}"
    elif open_idx.size:
        verdict = f"undecided: {open_idx.size} box{'es' if open_idx.size != 1 else ''} open (volume fraction {fractions['undecided']:.3g})"
    else:
        verdict = VERDICT_CERTIFIED
    if stop_reason:
        notes.append(f"the {'box' if stop_reason == 'boxes' else 'time'} budget ran out ({opt['max_boxes']} boxes, {opt['time_limit']:g} s)")
    settings = {k: v for k, v in opt.items()}
    settings.update(route_used=route, domain_rule=domain_rule, guard=guard, libm_ulps=8)
    total = time.perf_counter() - t_start
    timings = {k: float(v) for k, v in timings.items()}
    return CertificateReport(
        verdict=verdict,
        certified=verdict == VERDICT_CERTIFIED,
        conditions=conditions,
        routes=routes,
        dim=n,
        lo=lo.tolist(),
        hi=hi.tolist(),
        r_min=r_min,
        r_min_rule=r_rule,
        fractions=fractions,
        proved_fraction=proved_fraction,
        boxes={"evaluated": int(evaluated), "leaves": int(status.size), **counts, "max_depth": int(max_depth_seen),
               "samples": int(samples_total)},
        route_counts=route_counts,
        open_boxes=open_boxes,
        n_open=int(open_idx.size),
        counterexamples=cexs[: opt["max_report"]],
        n_counterexamples=n_cex,
        energy=prob.energy_description,
        field=prob.field_description,
        seconds=total,
        timings=timings,
        settings=settings,
        notes=notes,
        leaves={k: cat[k] for k in ("lo", "hi", "status", "depth", "proved")} if opt["keep_leaves"] else None,
    )


def _initial_grid(lo: np.ndarray, hi: np.ndarray, count: int, split: str):
    """The domain bisected breadth-first (as the branch and bound would) into <= ``count`` boxes."""
    L, H = lo[None, :].copy(), hi[None, :].copy()
    depth = 0
    dom = hi - lo
    while 2 * L.shape[0] <= count:
        w = H - L
        d = np.argmax(w / dom if split == "relative" else w, axis=1)
        rows = np.arange(L.shape[0])
        mid = 0.5 * (L[rows, d] + H[rows, d])
        H1, L2 = H.copy(), L.copy()
        H1[rows, d] = mid
        L2[rows, d] = mid
        L, H = np.concatenate([L, L2]), np.concatenate([H1, H])
        depth += 1
    return L, H, np.full(L.shape[0], depth, dtype=np.int16)


# ------------------------------------------------------------------------------ bounds
def _with_centres(blo: np.ndarray, bhi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c = np.clip(0.5 * (blo + bhi), blo, bhi)
    return np.concatenate([blo, c]).T, np.concatenate([bhi, c]).T, c


def _mean_value(fc_lo, fc_hi, G_lo, G_hi, blo, bhi, c):
    """``f(c) + G . (X - c)`` as an interval; ``G``: ``(n, B)`` gradient bounds on the box."""
    dl, dh = i_sub(blo.T, bhi.T, c.T, c.T)
    sl, sh = i_dot(G_lo, G_hi, dl, dh)
    return i_add(fc_lo, fc_hi, sl, sh)


def _evaluate(F: IntervalFunction, blo, bhi, mean_value: bool):
    """One interval pass of ``F`` over the boxes ``(B, n)`` -- followed, with the mean-value
    form, by their centres as degenerate boxes (columns ``B:``); returns the result and the
    centres (``None`` without the mean-value form)."""
    if mean_value:
        Xl, Xh, c = _with_centres(blo, bhi)
    else:
        Xl, Xh, c = blo.T, bhi.T, None
    return F(Xl, Xh), c


def _energy_bounds(EF: IntervalFunction, blo, bhi, mean_value: bool):
    """Lower bounds of ``V`` and of ``|gradV|^2`` on the boxes, the route of ``V``'s, and
    whether ``gradV`` is defined on each box (one pass over the boxes, and their centres
    when the mean-value form is on)."""
    B = blo.shape[0]
    r, c = _evaluate(EF, blo, bhi, mean_value)
    v_lo = r.lo[0][0, :B]
    v_def = r.defined[0][0, :B]
    G_lo, G_hi = r.lo[1][:, :B], r.hi[1][:, :B]
    g_def = r.defined[1][:, :B].all(axis=0)
    route = np.full(B, _R_NAIVE, dtype=np.int8)
    if mean_value:
        mv_ok = v_def & r.continuous[0][0, :B] & g_def & r.defined[0][0, B:]
        ml, _ = _mean_value(r.lo[0][0, B:], r.hi[0][0, B:], G_lo, G_hi, blo, bhi, c)
        better = mv_ok & (ml > v_lo)
        v_lo = np.where(better, ml, v_lo)
        route[better] = _R_MV
    v_lo = np.where(v_def, v_lo, -np.inf)
    return v_lo, route, _grad_sq_lower(G_lo, G_hi), g_def


def _grad_sq_lower(G_lo, G_hi):
    """``|g|^2 >= sum_i mig(g_i)^2``, rounded down."""
    g2 = np.zeros(G_lo.shape[1])
    for i in range(G_lo.shape[0]):
        sq_lo, _ = i_sq(G_lo[i], G_hi[i])
        g2 = round_down_sum(g2 + sq_lo)
    return g2


def _structural_grad_sq_lower(GF: IntervalFunction, blo, bhi):
    """``|gradV|^2 >= lb^2`` from an energy's ``(lb, cond)`` (``|gradV| >= lb`` where
    ``cond >= 0``): the lower bound, rounded down, and where it applies on the whole box."""
    r = GF(blo.T, bhi.T)
    lb_lo, cond_lo = r.lo[0][0], r.lo[1][0]
    ok = r.defined[0][0] & r.defined[1][0] & (cond_lo >= 0) & (lb_lo > 0)
    sq_lo, _ = i_sq(np.where(ok, lb_lo, 0.0), np.where(ok, lb_lo, 0.0))
    return np.where(ok, sq_lo, 0.0), ok


def _vdot_bounds(DF: IntervalFunction, blo, bhi, mean_value: bool):
    """Upper bounds of ``Vdot`` on the boxes and their route."""
    B = blo.shape[0]
    r, c = _evaluate(DF, blo, bhi, mean_value)
    d_hi = r.hi[0][0, :B]
    d_def = r.defined[0][0, :B]
    route = np.full(B, _R_NAIVE, dtype=np.int8)
    if mean_value:
        g_def = r.defined[1][:, :B].all(axis=0)
        valid = d_def & r.continuous[0][0, :B] & g_def & r.defined[0][0, B:]
        _, mh = _mean_value(r.lo[0][0, B:], r.hi[0][0, B:], r.lo[1][:, :B], r.hi[1][:, :B], blo, bhi, c)
        better = valid & (mh < d_hi)
        d_hi = np.where(better, mh, d_hi)
        route[better] = _R_MV
    return np.where(d_def, d_hi, np.inf), route


def _open_box(cat: dict, i: int, conditions: list[str], route: str, guard: float | None) -> OpenBox:
    proved = cat["proved"][i]
    b = cat["bounds"][i]
    failed = [c for k, c in enumerate(conditions) if not proved[k]]
    bounds: dict[str, float] = {}
    if "positivity" in failed or ("decrease" in failed and route == "eq9"):
        if np.isfinite(b[0]) or not np.isnan(b[0]):
            bounds["V >="] = float(b[0])
    if "decrease" in failed:
        if route == "eq9" and not np.isnan(b[1]):
            bounds["|gradV|^2 >="] = float(b[1])
            bounds["guard"] = float(guard) if guard is not None else float("nan")
        elif route == "direct" and not np.isnan(b[2]):
            bounds["Vdot <="] = float(b[2])
    return OpenBox(lo=cat["lo"][i].tolist(), hi=cat["hi"][i].tolist(), depth=int(cat["depth"][i]), failed=failed,
                   bounds=bounds, reason=cat["reason"][i] or "depth")

"""The global route of :func:`~lyapcert.verify.certify`: a box verdict never weaker than the global proof.

For lyapcert's projected field on the certified energy, :func:`~lyapcert.verify.certify_global`
may prove more than the box engine: global asymptotic stability on all of ``R^n``. That proof
implies the box statement, so ``certify(..., global_route=True)`` (the default) tries it first.

**The implication.** Let ``f`` be a :class:`~lyapcert.dynamics.StableDynamics` projecting onto
the certified energy ``V`` itself (the same object: :func:`~lyapcert.verify.core.preconditions.
projected_field_check`), and let its :class:`~lyapcert.verify.GlobalCertificate` be proved, i.e.
every obligation proved (none open, none refuted; a certificate with a ``conversion``
obligation never is), about the same weights (its ``model_sha256`` is the model's), in the same
dimension, with the field's own relative guard (its ``gamma`` is the field's). Its obligations
say, for the function the CasADi twin computes in real arithmetic with the model's float64
weights (the same statement as the box proof's):

* ``positive_definite``: ``V(0) = 0 < V(x)`` for every ``x != 0``;
* ``decrease`` (Eq. 9 from ``positive_definite``, ``guard_inactive`` and ``guard``):
  ``Vdot = gradV . f <= -rho(x) < 0`` for every ``x != 0``, with the field's own guard
  ``gamma V^2 / |x|^2`` and ``rho`` (``rho_scale V`` or ``rho_scale |x|^2``);
* ``equilibrium``: ``f(0) = 0`` and ``f`` continuous at the target; ``smoothness``: ``V`` in
  C1 away from the target; ``binding``: the model as called equals its twin on samples
  ``|x|`` log-uniform in ``[rho0, rho_inf]``.

The box statement is "``V > 0`` and ``Vdot < 0`` on ``D`` minus the open ball ``B(r_min) =
{|x| < r_min}``". ``certify`` only accepts ``r_min > 0``
(:func:`~lyapcert.verify.core.excluded_ball.checked_r_min`), so every point of ``D \\ B(r_min)``
has ``|x| >= r_min > 0``, i.e. ``x != 0``: the two obligations above give both conditions at it.
Nothing about ``D`` is used, so every box ``D`` (containing the target or not) is covered.
The target's equilibrium, which the box engine checks when ``D`` holds the target, is the
certificate's ``equilibrium`` obligation. The verdict is then certify's
``"certified on D minus B(r_min)"``, the report's ``proof_route`` is ``"global"`` and
``global_route`` lists the certificate's obligations with the SHA-256 of their JSON. On top of
the global certificate's own binding samples (over ``R^n``), the model is held equal to its
twin at samples of ``D`` outside the ball, and the float64 field's ``Vdot + rho`` at them is
checked against its rounding bound (as on the Eq. 9 route: a mismatch is the verdict).

The box search is not run then (its leaves would add nothing to the statement, only cost);
``global_route=False`` runs the engine alone, which is what a benchmark of the engine needs.
When the global proof does not hold (not proved, another energy, another field, no field), the
engine decides as if the route did not exist and the report says why the route was not taken.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..core.binding import eq9_contradiction, float64_margin, twin_mismatch
from ..core.norms import outside_ball, uniform_in_boxes
from ..core.problem import Problem
from ..core.report_base import binding
from ..globally.implies import GlobalRoute, global_route
from .report import STATUS, VERDICT_CERTIFIED, CertificateReport

#: Points of ``D`` at which the model is held equal to its twin on the global route.
BINDING_SAMPLES = 1024


def domain_binding(prob: Problem, lo: np.ndarray, hi: np.ndarray, r_min: float, seed: int) -> tuple[Any, list[str]]:
    """On the global route: the model held equal to its twin at :data:`BINDING_SAMPLES` points
    of ``D`` (and its farthest corner) outside the ball, and the float64 field's ``Vdot + rho``
    checked there against its rounding bound. Returns ``(mismatch or None, notes)``."""
    rng = np.random.default_rng(seed + 7)
    X = np.concatenate(
        [
            uniform_in_boxes(rng, lo, hi, size=(BINDING_SAMPLES, prob.n)),
            np.where(np.abs(lo) > np.abs(hi), lo, hi)[None, :],
        ]
    )
    X = X[outside_ball(X, r_min)]
    bad: Any = twin_mismatch(prob, X, eq5=True)
    notes = [
        f"binding: the model as called and its CasADi twin were compared at {X.shape[0]} points of D"
        f"{'' if bad is None else ': they differ'}"
    ]
    if bad is None:
        notes.append(float64_margin(prob, X))
        bad = eq9_contradiction(prob, X)
    return bad, notes


def global_route_report(inputs: Any, given: Any, t_start: float) -> CertificateReport | None:
    """certify's global route: the report proved by it, or ``None`` when the engine decides
    (``inputs.global_route`` then says why the route was not taken); ``inputs``: what certify
    resolved (the problem, options, box, ball, their rules and the notes so far)."""
    route = global_route(inputs.prob, inputs.opt, given)
    inputs.global_route = route.summary
    return None if route.certificate is None else routed_report(inputs, route, t_start)


def routed_report(inputs: Any, route: GlobalRoute, t_start: float) -> CertificateReport:
    """The report of a box proved by the global route: one leaf, ``D`` itself, proved for every
    condition by route ``"global"``; ``inputs``: what certify resolved (the problem, options,
    box, ball, their rules and the notes so far)."""
    t0 = time.perf_counter()
    prob, opt, lo, hi, r_min = inputs.prob, inputs.opt, inputs.lo, inputs.hi, inputs.r_min
    bad, more = domain_binding(prob, lo, hi, r_min, opt["seed"])
    notes = [*inputs.notes, *more]
    cert = route.certificate
    assert cert is not None  # the route is taken only with a proved certificate
    verdict = VERDICT_CERTIFIED if bad is None else f"not certified: {bad.describe()}"
    conditions = ["positivity", "decrease"]
    how = f"the global certificate ({cert.verdict}; obligations sha256 {route.summary['obligations_sha256'][:12]})"
    routes = {
        "positivity": f"global: positive_definite, V(0) = 0 < V(x) for every x != 0, by {how}",
        "decrease": f"global: decrease, Vdot <= -rho < 0 for every x != 0 (Eq. 9, gamma = {cert.gamma:g}), by {how}",
    }
    leaves = {  # one leaf, D itself, proved for both conditions (a binding failure is the verdict, as in certify)
        "lo": np.asarray(lo, dtype=float)[None, :],
        "hi": np.asarray(hi, dtype=float)[None, :],
        "status": np.array([STATUS.index("proved")], dtype=np.int8),
        "depth": np.zeros(1, dtype=np.int16),
        "proved": np.ones((1, len(conditions)), dtype=bool),
    }
    settings = dict(opt)
    guard = None if prob.guard is None else prob.guard.describe()
    settings.update(route_used="global", domain_rule=inputs.domain_rule, guard=guard, libm_ulps=8)
    return CertificateReport(
        verdict=verdict,
        certified=verdict == VERDICT_CERTIFIED,
        conditions=conditions,
        routes=routes,
        dim=prob.n,
        lo=np.asarray(lo, dtype=float).tolist(),
        hi=np.asarray(hi, dtype=float).tolist(),
        r_min=r_min,
        r_min_rule=inputs.r_rule,
        fractions={name: float(name == "proved") for name in STATUS},
        proved_fraction=dict.fromkeys(conditions, 1.0),
        boxes={"evaluated": 0, "leaves": 1, **{k: int(k == "proved") for k in STATUS}, "max_depth": 0, "samples": 0},
        route_counts={c: {"global": 1} for c in conditions},
        open_boxes=[],
        n_open=0,
        counterexamples=[],
        n_counterexamples=0,
        proof_route="global",
        global_route=route.summary,
        energy=prob.energy_description,
        field=prob.field_description,
        **binding(prob.energy, prob.field),
        seconds=time.perf_counter() - t_start,
        timings={
            "global": 0.0 if route.summary["reused"] else float(cert.seconds),
            "binding": time.perf_counter() - t0,
        },
        settings=settings,
        notes=notes,
        leaves=leaves if opt["keep_leaves"] else None,
    )

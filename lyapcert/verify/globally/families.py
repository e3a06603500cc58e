"""Per-family proofs that the relative guard of Eq. 5 is never active, on all of ``R^n``.

:func:`~lyapcert.verify.certify_global` needs, besides ``V > 0`` and radial unboundedness,

    (G)   |gradV(x)| |x| >= c V(x)   for every x != 0,   c = sqrt(gamma),

for then ``|gradV|^2 >= gamma V^2 / |x|^2`` (the relative guard of :mod:`lyapcert.dynamics`)
and Eq. 9 gives ``Vdot <= -rho`` everywhere. For lyapcert's own families (the exact
registered classes, whose code the arguments below are about) (G) reduces to a statement
about a few scalar functions, each discharged here by a theorem or by a sound 1-D interval
branch and bound with an analytic tail. Each function returns a :class:`FamilyProof`.

* **Convex and positive definite** (QF, WSAQF, ICNN): convexity and ``V(0) = 0`` give
  ``gradV(x) . x >= V(x) - V(0) = V(x)``, so (G) holds for any ``c <= 1`` by Cauchy-Schwarz.
* **REF** (:class:`~lyapcert.energies.ReshapedEnergy`): ``|gradV| |x| >= 2 V / P(x)`` with
  ``P = prod_i (1 + 2 |theta_i'(r_s,i)| r_s,i)`` (the structural bound of
  :meth:`~lyapcert.energies.ReshapedEnergy.gradient_norm_lower_bound_casadi`, valid where
  ``lambda >= 0``, i.e. everywhere for this family). Each factor is at most
  ``1 + 2 H_i`` with ``H_i = sup_{rho >= 0} rho |theta_i'(rho)|``, a property of the 1-D
  rotation network alone, so (G) holds when ``prod_i (1 + 2 H_i) <= 2 / c``. ``H_i`` is bounded
  by interval branch and bound on ``[0, R]`` and, for ``tanh`` networks, beyond ``R`` by
  ``sech^2(z) <= 4 exp(-2 |z|)`` on the first layer (``rho exp(-2 a rho)`` decreases for
  ``rho >= 1 / (2a)``): ``rho |theta'(rho)| <= sum_j c_j 4 R exp(-2 (a_j R - |b_j|))``, with
  ``a_j = |W1_j|``, ``b_j`` the first-layer bias and ``c_j = a_j (|W_L| ... |W_2|)_j``.
* **NEUM**: along the ray ``x = t d``, ``t dV/dt = sum_i w_i (1+e) a_i sech^2(a_i + b_i) +
  2 alpha t^2`` with ``a_i = t^(1+e) k_i / s`` and ``k_i = A_0i + A_1i . d`` in
  ``[A_0i - |A_1i|, A_0i + |A_1i|]``; since ``|gradV| |x| >= t dV/dt``, (G) follows from
  ``F(t) = sum_i w_i psi_i(a_i) + (2 - c) alpha t^2 >= 0`` with ``psi_i(a) = (1+e) a
  sech^2(a + b_i) - c (tanh(a + b_i) - tanh b_i)``, for every ``t > 0`` and every ``k_i`` in its
  interval. Near the target each ``psi_i >= a ((1+e) sech^2(a + b_i) - c M_i(a)) >= 0`` for
  ``a <= a_i*`` (``M_i(a)``: the largest ``sech^2`` on ``[b_i, b_i + a]``; ``tanh(a+b) - tanh b``
  is its integral), far out ``psi_i >= -c (1 - tanh b_i)`` is beaten by ``alpha t^2``, and
  between the two an interval branch and bound on ``t`` bounds ``F`` below.

The float64 computations of the scalar bounds keep a relative margin of ``1e-9`` on the safe
side, far above their rounding.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from typing import Any

import casadi as ca
import numpy as np
import torch

from ...energies.base import Energy, at_least, check_declarations
from ...energies.icnn import ICNNEnergy
from ...energies.neum import NEUMEnergy
from ...energies.qf import QuadraticEnergy
from ...energies.ref import ReshapedEnergy
from ...energies.sos import SOSEnergy
from ...energies.wsaqf import WSAQFEnergy
from ...nets import MLP
from ..core.problem import faithful_sx
from ..interval import IntervalFunction

#: Relative safety margin of the float64 scalar bounds.
MARGIN = 1e-9
CONVEX_FAMILIES = (QuadraticEnergy, WSAQFEnergy, ICNNEnergy)
#: Families whose positive definiteness and radial unboundedness hold by construction, with
#: the property tests that check them (parametrised over every family).
BY_CONSTRUCTION = (QuadraticEnergy, WSAQFEnergy, ICNNEnergy, ReshapedEnergy, NEUMEnergy, SOSEnergy)
PROPERTY_TESTS = "tests/energies/test_families.py (declared properties, every family, hypothesis over random weights)"


@dataclasses.dataclass
class FamilyProof:
    """The outcome of a family's proof of (G): ``status`` is ``"proved"`` or ``"open"``;
    ``method`` says how, ``evidence`` the numbers (bounds, cells), ``ratio_lower_bound`` the
    proved ``inf |gradV| |x| / V`` bound (``None`` when open)."""

    status: str
    method: str
    evidence: str
    ratio_lower_bound: float | None = None


def exact_family(energy: Any) -> type[Energy] | None:
    """The registered lyapcert family ``energy`` is exactly an instance of, or ``None``.

    The arguments "by construction" are about a family's code and its validated options, so
    ``energy`` must be an instance of the class itself (not a subclass), with no method
    replaced on the instance, and with options that still equal its recorded, validated
    configuration (an ``alpha`` set to 0 after construction would void NEUM's radial
    unboundedness)."""
    cls = type(energy)
    if cls not in BY_CONSTRUCTION:
        return None
    if any(callable(v) and not isinstance(v, torch.nn.Module) for v in vars(energy).values()):
        return None
    if any(hasattr(cls, k) for k in vars(energy)):  # an instance value shadowing the class's (REF's beta map)
        return None
    config = energy.config
    for name, value in config.items():
        if getattr(energy, name, None) != (tuple(value) if isinstance(value, list) else value):
            return None
    try:
        cls(energy.dim, **config)
    except Exception:  # the recorded options no longer pass the family's own validation
        return None
    return cls


def declares_convex(energy: Any) -> bool:
    """Whether ``energy`` is an exact lyapcert family (:func:`exact_family`) that declares itself
    convex and at least C1 (``properties``; QF, WSAQF, ICNN) and whose float64 weights keep
    what it declares (``float64_construction_issues``: QF's and WSAQF's matrices positive
    definite as stored). Then the twin's ``V`` -- the same formula with the same float64 weights,
    in real arithmetic -- is convex on ``R^n`` and its graph's gradient is its gradient, which
    is what the tangent-plane bound of certify and the sublevel search rests on
    (:meth:`~lyapcert.verify.core.bounds.Bounders.energy_bounds`). A subclass, a patched
    instance or a user's energy is not taken on its word."""
    cls = exact_family(energy)
    if cls is None:
        return False
    return bool(
        cls.properties.convex and at_least(energy.smoothness, "C1") and not energy.float64_construction_issues()
    )


def declares_gram_bound(energy: Any) -> bool:
    """Whether ``energy`` is an exact SOS energy (:func:`exact_family`) whose float64 Gram
    matrix is positive definite with a rounding margin (``float64_construction_issues``), so
    that :meth:`~lyapcert.energies.sos.SOSEnergy.gram_lower_bound_casadi` bounds its twin's
    ``V`` below everywhere."""
    return exact_family(energy) is SOSEnergy and not energy.float64_construction_issues()


def prove_guard_inactive(energy: Any, c: float, time_limit: float = 10.0) -> FamilyProof | None:
    """(G) with ``c = sqrt(gamma)`` by the argument the family declares (``global_argument``),
    or ``None`` if it declares none (the general search) or is not an exact lyapcert family.

    The declaration is not taken on its word: the argument must be one this module proves
    (:data:`ARGUMENTS`), made for the family's own class (:data:`DECLARED_FOR`) and, before
    any proof, (G) is evaluated on :data:`CHECK_POINTS` points over many scales; a violation
    leaves the obligation open, naming the point."""
    cls = exact_family(energy)
    argument = getattr(cls, "global_argument", None) if cls is not None else None
    if cls is None or argument is None:
        return None
    try:
        check_declarations(cls)  # the declaration again, as the class stands now
    except TypeError as exc:
        return FamilyProof("open", f"the declared global argument {argument!r}", str(exc))
    if argument not in ARGUMENTS or cls not in DECLARED_FOR.get(argument, (cls,)):
        return FamilyProof(
            "open",
            f"the declared global argument {argument!r}",
            f"{cls.__name__} is not a family that argument is proved for here",
        )
    issues = energy.float64_construction_issues()
    if issues:
        return FamilyProof("open", "the family's argument needs what its float64 weights lose", "; ".join(issues))
    proof = ARGUMENTS[argument](energy, c, time_limit)
    bad = _sampled_violation(energy, c) if proof.status == "proved" else None
    if bad is not None:
        return FamilyProof("open", proof.method, f"the declared argument fails on the object: {bad}")
    return proof


#: Points at which (G) is evaluated before a family's proof is accepted.
CHECK_POINTS = 512


def _sampled_violation(energy: Any, c: float) -> str | None:
    """A point where ``|gradV| |x| < c V`` (by more than rounding), or ``None``: :data:`CHECK_POINTS`
    random directions at radii ``1e-3 ... 1e3``, fixed seed, float64."""
    rng = np.random.default_rng(0)
    d = rng.standard_normal((CHECK_POINTS, energy.dim))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    x = torch.tensor(d * np.logspace(-3, 3, CHECK_POINTS)[:, None], dtype=torch.float64, requires_grad=True)
    twin = copy.deepcopy(energy).to(torch.float64)
    V = twin(x).reshape(-1)
    (g,) = torch.autograd.grad(V.sum(), x)
    lhs = (g.norm(dim=1) * x.detach().norm(dim=1)).numpy()
    rhs = c * V.detach().numpy()
    worse = np.flatnonzero(lhs < rhs * (1 - 1e-6) - 1e-300)
    if not worse.size:
        return None
    i = int(worse[0])
    return f"|gradV| |x| = {lhs[i]:.6g} < c V = {rhs[i]:.6g} at x = {np.round(x.detach().numpy()[i], 6).tolist()}"


def _convex_proof(energy: Any, c: float, time_limit: float) -> FamilyProof:
    if c <= 1:
        return FamilyProof(
            "proved",
            "by construction: convex and V(0) = 0 give gradV . x >= V (Cauchy-Schwarz)",
            f"c = sqrt(gamma) = {c:g} <= 1",
            1.0,
        )
    return FamilyProof("open", "convexity gives only |gradV| |x| >= V", f"c = {c:g} > 1")


# ------------------------------------------------------------------ REF
def _ref_proof(energy: ReshapedEnergy, c: float, time_limit: float) -> FamilyProof:
    t0 = time.perf_counter()
    method = (
        "REF's bound |gradV| |x| >= 2 V / prod_i(1 + 2|theta_i'| r_s,i) (lambda > 0 by construction), "
        "each rotation network bounded by 1-D interval branch and bound plus a tanh tail"
    )
    why = [_tail_refusal(net) for net in energy.rotation_nets]
    if any(why):
        return FamilyProof("open", method, "; ".join(w for w in why if w))
    n_rot = len(energy.rotation_nets)
    target = ((2.0 / c) ** (1.0 / n_rot) - 1.0) / 2.0  # sup rho |theta'| each net may reach
    H, cells = [], 0
    for net in energy.rotation_nets:
        h, k = sup_rho_dtheta(net, target, t0 + time_limit)
        H.append(h)
        cells += k
    P = math.prod(1.0 + 2.0 * h for h in H) * (1 + MARGIN)
    ratio = 2.0 / P
    evidence = (
        f"sup rho |theta_i'(rho)| <= {', '.join(f'{h:.4g}' for h in H)} ({cells} intervals); "
        f"|gradV| |x| / V >= 2 / prod(1 + 2 H_i) = {ratio:.4g} vs c = {c:g}"
    )
    return FamilyProof("proved" if ratio >= c else "open", method, evidence, ratio if ratio >= c else None)


def sup_rho_dtheta(net: Any, target: float, deadline: float, max_cells: int = 200_000) -> tuple[float, int]:
    """An upper bound of ``sup_{rho >= 0} rho |theta'(rho)|`` for a one-input MLP ``theta``,
    refined until it is below ``target`` (or the budget runs out); ``(bound, intervals)``.
    ``inf`` if the network's activation is not ``tanh`` (no tail bound)."""
    tail, R = _tanh_tail(net)
    if not math.isfinite(tail):
        return math.inf, 0
    with faithful_sx():
        u = ca.SX.sym("rho")
        theta = net.casadi(u)
        F = IntervalFunction(ca.Function("rho_dtheta", [u], [u * ca.fabs(ca.jacobian(theta, u))]))
    edges = np.linspace(0.0, R, 1025)
    lo, hi = edges[:-1], edges[1:]
    settled, cells = tail, 0
    while lo.size:
        r = F(lo[None, :], hi[None, :])
        cells += lo.size
        up = np.where(r.defined[0][0], r.hi[0][0], np.inf)
        done = up <= target
        settled = max(settled, float(up[done].max(initial=0.0)))
        lo, hi, up = lo[~done], hi[~done], up[~done]
        if not lo.size or cells >= max_cells or time.perf_counter() > deadline:
            return max(settled, float(up.max(initial=0.0))), cells
        mid = 0.5 * lo + 0.5 * hi
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
    return settled, cells


def _tail_refusal(net: Any) -> str | None:
    """Why the tail bound does not cover the rotation network ``net``, or ``None``.

    The bound is about what an :class:`~lyapcert.nets.MLP` computes: ``theta' = W_L D_{L-1}
    W_{L-1} ... D_1 W_1`` with ``D_k = diag(tanh'(z_k))``, ``|D_k| <= 1`` and ``D_1 <= 4
    exp(-2 |z_1|)``: it needs at least one ``tanh`` hidden layer. Without one (``rotation_hidden
    = ()``) ``theta`` is affine in ``r_s``, ``rho |theta'(rho)|`` grows without bound and the
    guard is active far out; any other module (a subclass, a replaced forward) is not covered."""
    if type(net) is not MLP or {"forward", "casadi", "forward_with_derivative"} & set(vars(net)):
        return f"the rotation network is a {type(net).__name__}, not lyapcert's MLP: no tail bound"
    if net.activation != "tanh":
        return f"the rotation network's activation is {net.activation!r}: the tail bound needs tanh"
    if len(net.layers) < 2:
        return (
            "the rotation network has no hidden layer (rotation_hidden = ()): theta is affine in r_s, so "
            "sup rho |theta'(rho)| is infinite and no family bound holds"
        )
    return None


def _tanh_tail(net: Any) -> tuple[float, float]:
    """``(bound of rho |theta'(rho)| on [R, inf), R)`` for a ``tanh`` MLP (module docstring)."""
    if _tail_refusal(net) is not None:
        return math.inf, math.nan
    Ws = [layer.weight.detach().to(torch.float64).abs().numpy() for layer in net.layers]
    a = Ws[0][:, 0]
    b = np.abs(net.layers[0].bias.detach().to(torch.float64).numpy())
    path = Ws[-1]
    for W in reversed(Ws[1:-1]):
        path = path @ W
    cj = a * path[0]
    live = a > 0
    if not live.any():
        return 0.0, 1.0
    R = float(np.max((b[live] + 20.0) / a[live]))
    R = max(R, float(np.max(1.0 / (2 * a[live]))))
    tail = float(np.sum(cj[live] * 4 * R * np.exp(-2 * (a[live] * R - b[live])))) * (1 + MARGIN)
    return tail, R


# ------------------------------------------------------------------ NEUM
def _neum_proof(energy: NEUMEnergy, c: float, time_limit: float) -> FamilyProof:
    with torch.no_grad():
        w = energy.w.to(torch.float64).numpy()
        A0 = energy.A0.to(torch.float64).numpy()
        a1 = torch.linalg.norm(energy.A1, dim=1).to(torch.float64).numpy()
        b = energy.b.detach().to(torch.float64).numpy()
    e, alpha, s = float(energy.e), float(energy.alpha), float(energy.scale)
    kmin, kmax = (A0 - a1) * (1 - MARGIN), (A0 + a1) * (1 + MARGIN)
    method = (
        "NEUM along rays: t dV/dt >= c V from F(t) = sum w_i psi_i(a_i) + (2 - c) alpha t^2 >= 0 "
        "(safe ranges near the target, alpha t^2 far out, interval branch and bound between)"
    )
    if not np.all(kmin > 0):
        return FamilyProof("open", method, "some A_0i <= |A_1i| in float64")
    a_star = np.array([_safe_range(bi, e, c) for bi in b])
    t0 = float(np.min((a_star * s / kmax) ** (1 / (1 + e))))
    T = math.sqrt(c * float(np.sum(w * (1 - np.tanh(b)))) / ((2 - c) * alpha)) * (1 + MARGIN)
    evidence = f"F >= 0 for t <= {t0:.4g} (safe ranges) and t >= {T:.4g} (alpha t^2)"
    if t0 >= T:
        return FamilyProof("proved", method, evidence, c)
    ok, cells = _neum_middle(w, kmin, kmax, b, e, alpha, s, c, t0, T, time.perf_counter() + time_limit)
    evidence += (
        f"; between them F > 0 on {cells} t-intervals" if ok else f"; open between them after {cells} t-intervals"
    )
    return FamilyProof("proved" if ok else "open", method, evidence, c if ok else None)


def _sech2(z: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """``sech^2(z)``; where ``cosh`` overflows, 0 (a lower bound) or ``floor`` (for upper bounds)."""
    with np.errstate(over="ignore"):
        return np.maximum(1.0 / np.cosh(z) ** 2, floor)


def _safe_range(b: float, e: float, c: float, step: float = 1e-3, a_max: float = 60.0) -> float:
    """The largest grid point ``a*`` with ``(1+e) min sech^2(. + b) >= c M(a) (1 + margin)`` on every
    grid cell of ``[0, a*]``, so that ``psi(a) >= 0`` there (module docstring)."""
    grid = np.arange(0.0, a_max + step, step)
    lo_z, hi_z = grid[:-1] + b, grid[1:] + b
    smin = np.minimum(_sech2(lo_z), _sech2(hi_z)) * (1 - MARGIN)
    zmid = np.where((b <= 0) & (hi_z >= 0), 0.0, np.where(np.abs(b) < np.abs(hi_z), b, hi_z))
    M = _sech2(zmid, floor=5e-324) * (1 + MARGIN)
    good = (1 + e) * smin >= c * M
    bad = np.flatnonzero(~good)
    return float(grid[bad[0]]) if bad.size else float(grid[-1])


def _neum_middle(w, kmin, kmax, b, e, alpha, s, c, t0, T, deadline, max_cells=500_000) -> tuple[bool, int]:
    """Interval branch and bound of ``F`` on ``[t0, T]`` in log ``t``; whether ``F > 0`` was proved."""
    edges = np.geomspace(t0, T, 257)
    lo, hi = edges[:-1], edges[1:]
    cells = 0
    while lo.size:
        cells += lo.size
        al = (lo[:, None] ** (1 + e)) * kmin / s * (1 - MARGIN)
        ah = (hi[:, None] ** (1 + e)) * kmax / s * (1 + MARGIN)
        smin = np.minimum(_sech2(al + b), _sech2(ah + b))
        rise = np.tanh(ah + b) - np.tanh(b)
        psi = (1 + e) * al * smin * (1 - MARGIN) - c * rise * (1 + MARGIN)
        F = (w * psi).sum(axis=1) + (2 - c) * alpha * lo * lo * (1 - MARGIN)
        scale = (w * ((1 + e) * ah + c)).sum(axis=1) + 2 * alpha * hi * hi
        open_ = F <= MARGIN * scale
        lo, hi = lo[open_], hi[open_]
        if not lo.size:
            return True, cells
        if cells >= max_cells or time.perf_counter() > deadline:
            return False, cells
        mid = np.sqrt(lo * hi)
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
    return True, cells


#: The proofs of (G), keyed by the name a family declares as its ``global_argument``.
ARGUMENTS = {"convex": _convex_proof, "ref_rotation": _ref_proof, "neum_rays": _neum_proof}
#: The classes an argument that reads a family's own weights is about (REF's rotation networks,
#: NEUM's A, b, w): a declaration by any other class is refused. ``"convex"`` reads nothing but
#: the declared (and checked) convexity, so any exact family may declare it.
DECLARED_FOR = {"ref_rotation": (ReshapedEnergy,), "neum_rays": (NEUMEnergy,)}

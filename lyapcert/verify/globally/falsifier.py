"""The falsifier's global view: counterexamples near the target and far out, in log-radius.

:func:`falsify_global` searches ``R^n`` minus the target for points where

* ``positive_definite`` fails: ``V <= 0``;
* ``guard_inactive`` fails: ``|gradV| |x| < sqrt(gamma) V`` (the relative guard of Eq. 5 is
  active, so Eq. 9 no longer bounds ``Vdot``);
* ``decrease`` fails: ``Vdot >= 0``.

It samples ``x = exp(s) u`` with ``s`` uniform over ``[log r_lo, log r_hi]`` (default
``1e-12 .. 1e12``: every scale alike) and ``u`` uniform on the sphere, scores each point
scale-free (``V / |x|^2``, ``|gradV|^2 |x|^2 / V^2``, ``Vdot / V``), and refines the worst with
IPOPT in the coordinates ``(s, u)`` with ``|u| = 1`` (:class:`~lyapcert.verify.core.local.
LocalSearch`; the decrease only for fields that are not lyapcert's projected ones, whose
decrease follows from the two others).

Where the guard is active is often a thin set that neither samples nor IPOPT meet: for a REF
whose angle grows without bound (``rotation_hidden = ()``) it is a spiral of angular width
``~ sqrt(gamma) / |x|^2``. There ``|gradV|`` is small, so the radial derivative ``x . gradV``
vanishes: :func:`circle_roots` walks circles in random planes through the target at radii
growing geometrically from ``r_lo`` to ``r_hi`` and on to :data:`FAR_RADIUS` (as far as ``V``
stays finite), finds the sign changes of ``x . gradV`` around each, and bisects them to
float64 resolution; every obligation is checked at the roots too. Every reported point is re-checked in float64 with
the original model (:meth:`~lyapcert.verify.core.problem.Problem.recheck`). It is a search: what
it does not find is not thereby absent.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from ..core.local import LocalSearch, ipopt_options
from ..core.norms import row_norms
from ..core.problem import Problem, faithful_sx
from ..core.report_base import Record, numbers, record
from .search import violations


@record
class GlobalFalsification(Record):
    """What :func:`falsify_global` searched and found, per obligation: the counterexamples
    (points, at most ``keep``), how many there were, and the worst score seen."""

    searched: str
    counterexamples: dict[str, list[list[float]]] = dataclasses.field(default_factory=dict)
    counts: dict[str, int] = dataclasses.field(default_factory=dict)
    worst: dict[str, float] = numbers(default_factory=dict)

    def describe(self, name: str) -> str | None:
        """The evidence line of obligation ``name`` if it was falsified, else ``None``."""
        if not self.counts.get(name):
            return None
        x = np.array(self.counterexamples[name][0])
        return (
            f"falsified at {self.counts[name]} float64 point(s) ({self.searched}), e.g. x = "
            f"{np.array2string(x, precision=6)} (|x| = {np.linalg.norm(x):.3g})"
        )


def falsify_global(
    prob: Problem,
    gamma: float,
    projected: bool,
    *,
    samples: int = 20_000,
    r_lo: float = 1e-12,
    r_hi: float = 1e12,
    top_k: int = 4,
    max_iter: int = 60,
    seed: int = 0,
    keep: int = 5,
) -> GlobalFalsification:
    """Search for the counterexamples of the module docstring; ``gamma = 0`` skips the guard."""
    X = log_radius_points(np.random.default_rng(seed), prob.n, samples, r_lo, r_hi)
    names = (
        ["positive_definite"]
        + (["guard_inactive"] if projected and gamma > 0 else [])
        + (["decrease"] if prob.has_field else [])
    )
    roots = circle_roots(prob, np.random.default_rng(seed + 1), r_lo, r_hi)
    X = np.vstack([X, roots])
    chk = prob.recheck(X)
    scores = _scores(X, chk)
    starts_by = {name: X[np.argsort(scores[name])[:top_k]] for name in names}
    refined = _refine(prob, names, starts_by, gamma, projected, r_lo, r_hi, max_iter)
    P = np.vstack([X, refined]) if refined.size else X
    if refined.size:
        more = prob.recheck(refined)
        chk = {k: np.concatenate([chk[k], more[k]]) for k in chk}
    bad = _violations(P, chk, gamma, names)
    out = GlobalFalsification(
        searched=f"{samples} samples, |x| log-uniform in [{r_lo:g}, {r_hi:g}], "
        f"{roots.shape[0]} roots of x . gradV on circles out to |x| = {FAR_RADIUS:g}, "
        f"then IPOPT from the {top_k} worst per condition"
    )
    for name in names:
        hit = np.flatnonzero(bad[name])
        out.counts[name] = int(hit.size)
        out.counterexamples[name] = P[hit[:keep]].tolist()
        out.worst[name] = float(np.nanmin(scores[name])) if scores[name].size else float("nan")
    return out


def log_radius_points(rng: np.random.Generator, n: int, m: int, r_lo: float, r_hi: float) -> np.ndarray:
    """``m`` points ``exp(s) u``: ``u`` uniform on the unit sphere, ``s`` uniform in ``[log r_lo, log r_hi]``."""
    u = rng.normal(size=(m, n))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u * np.exp(rng.uniform(math.log(r_lo), math.log(r_hi), size=m))[:, None]


#: How far out :func:`circle_roots` looks (where ``V`` is still finite).
FAR_RADIUS = 1e100


def circle_roots(
    prob: Problem,
    rng: np.random.Generator,
    r_lo: float,
    r_hi: float,
    planes: int = 4,
    angles: int = 256,
    max_roots: int = 512,
    steps: int = 52,
) -> np.ndarray:
    """Points where ``x . gradV`` changes sign on circles ``|x| = r`` in ``planes`` random 2-D
    planes, ``r`` geometric (6 per decade) from ``r_lo`` to ``r_hi`` then 2 per decade to
    :data:`FAR_RADIUS`, bracketed on ``angles`` angles and bisected ``steps`` times (both ends
    of each final bracket are returned; at most ``max_roots`` brackets, those whose ends come
    closest to an active guard)."""
    n = prob.n
    radii = np.concatenate(
        [
            np.geomspace(r_lo, r_hi, max(2, int(6 * math.log10(r_hi / r_lo)))),
            np.geomspace(r_hi, FAR_RADIUS, max(2, int(2 * math.log10(FAR_RADIUS / r_hi))))[1:],
        ]
    )
    bases = [np.linalg.qr(rng.normal(size=(n, 2)))[0] for _ in range(planes)]
    plane = np.repeat(np.arange(planes), radii.size * angles)
    r = np.tile(np.repeat(radii, angles), planes)
    a = np.tile(np.linspace(0.0, 2 * math.pi, angles, endpoint=False), planes * radii.size)

    def at(p: np.ndarray, r: np.ndarray, a: np.ndarray) -> np.ndarray:
        U = np.stack(bases)[p]  # (m, n, 2)
        return r[:, None] * (np.cos(a)[:, None] * U[:, :, 0] + np.sin(a)[:, None] * U[:, :, 1])

    def radial(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``x . gradV`` (NaN where not finite) and the guard score ``|gradV|^2 |x|^2 / V^2``."""
        with np.errstate(all="ignore"):
            chk = prob.recheck(X)
            s = np.einsum("ij,ij->i", X, chk["gradV"])
            score = np.einsum("ij,ij->i", chk["gradV"], chk["gradV"]) * np.einsum("ij,ij->i", X, X) / chk["V"] ** 2
        return np.where(np.isfinite(s) & np.isfinite(chk["V"]), s, np.nan), np.nan_to_num(score, nan=np.inf)

    s, score = (v.reshape(planes * radii.size, angles) for v in radial(at(plane, r, a)))
    row, col = np.nonzero(np.sign(s) * np.sign(np.roll(s, -1, axis=1)) < 0)
    if row.size > max_roots:  # the brackets whose ends come closest to an active guard
        worst = np.minimum(score[row, col], np.roll(score, -1, axis=1)[row, col])
        keep = np.argsort(worst, kind="stable")[:max_roots]
        row, col = row[keep], col[keep]
    p, rr = plane.reshape(-1, angles)[row, 0], r.reshape(-1, angles)[row, 0]
    lo, hi, s_lo = a.reshape(-1, angles)[row, col], a.reshape(-1, angles)[row, col] + 2 * math.pi / angles, s[row, col]
    for _ in range(steps if row.size else 0):
        mid = 0.5 * (lo + hi)
        s_mid = radial(at(p, rr, mid))[0]
        same = np.sign(s_mid) == np.sign(s_lo)
        lo, s_lo, hi = np.where(same, mid, lo), np.where(same, s_mid, s_lo), np.where(same, hi, mid)
    return np.vstack([at(p, rr, lo), at(p, rr, hi)]) if row.size else np.zeros((0, n))


def _scores(X: np.ndarray, chk: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Scale-free scores, lower is worse: ``V / |x|^2``, ``log(|gradV|^2 |x|^2 / V^2)``, ``-Vdot / V``."""
    r2 = np.einsum("ij,ij->i", X, X)
    V, g2 = chk["V"], np.einsum("ij,ij->i", chk["gradV"], chk["gradV"])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = {"positive_definite": V / r2, "guard_inactive": np.log(g2 * r2) - 2 * np.log(np.abs(V))}
        if "Vdot" in chk:
            out["decrease"] = -chk["Vdot"] / np.abs(V)
    return {k: np.where(np.isnan(v), np.inf, v) for k, v in out.items()}


#: The falsifier's obligations and the search conditions they are checked by.
CONDITION_OF = {"positive_definite": "positivity", "guard_inactive": "guard", "decrease": "decrease"}


def _violations(P: np.ndarray, chk: dict[str, np.ndarray], gamma: float, names: list[str]) -> dict[str, np.ndarray]:
    """The points where each obligation fails, among those where its values are finite (a
    non-finite value is the binding check's business, not a counterexample)."""
    bad = violations(P, chk, gamma, [CONDITION_OF[n] for n in names])
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(chk["V"]) & np.isfinite(row_norms(chk["gradV"]) * row_norms(P))
    finite_dec = finite & np.isfinite(chk["Vdot"]) if "Vdot" in chk else finite
    return {n: bad[CONDITION_OF[n]] & (finite_dec if n == "decrease" else finite) for n in names}


def _refine(
    prob: Problem,
    names: list[str],
    starts_by: dict[str, np.ndarray],
    gamma: float,
    projected: bool,
    r_lo: float,
    r_hi: float,
    max_iter: int,
) -> np.ndarray:
    """IPOPT in ``(s, u)``, ``x = exp(s) u``, ``|u|^2 = 1``, from the given starts; the final points."""
    n = prob.n
    with faithful_sx():
        z = ca.SX.sym("z", n + 1)
        x = ca.exp(z[0]) * z[1:]
        V, g = ca.substitute([prob.V, prob.gradV], [prob.x], [x])
        r2 = ca.exp(2 * z[0])
        objectives = {"positive_definite": V / r2, "guard_inactive": ca.dot(g, g) * r2 / (V * V + 1e-300)}
        if prob.Vdot is not None and not projected:  # Vdot is None exactly without a field (has_field)
            objectives["decrease"] = -ca.substitute(prob.Vdot, prob.x, x) / (ca.fabs(V) + 1e-300)
    lbx = np.concatenate([[math.log(r_lo)], -np.ones(n) * 1.5])
    ubx = np.concatenate([[math.log(r_hi)], np.ones(n) * 1.5])
    found = []
    for name in names:
        if name not in objectives:
            continue
        P = starts_by[name]
        r = np.linalg.norm(P, axis=1)
        Z = np.column_stack([np.log(r), P / r[:, None]])
        search = LocalSearch(
            z, objectives[name], [(ca.dot(z[1:], z[1:]), 1.0, 1.0)], ipopt_options(max_iter), f"global_{name}"
        )
        out = search.run(Z, lbx, ubx, mode="loop")
        if out.points.size:
            found.append(out.points[:, 1:] * np.exp(out.points[:, :1]))
    return np.vstack(found) if found else np.zeros((0, n))

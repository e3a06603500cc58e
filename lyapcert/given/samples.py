"""The training samples of a given system: uniform in the box, then concentrated at the
boundary of the region the simulation found (:func:`training_samples`).

The region's boundary is where a certificate's level set has to be placed precisely: a
uniform sample puts few points there. After the uniform sample's cost-to-go is known, every
point of it inside the region (``J < j_clip``) whose nearest point outside (``J >= j_clip``) is
closer than ``h`` (twice the uniform spacing ``(vol / N)^(1/n)``), and every such outside point,
is a seed; the boundary sample is Gaussian jitter (standard deviation ``h / 2``) around seeds
drawn at random, kept in the box. A system whose region covers the whole box has no seeds:
the boundary sample is then uniform too.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from .problem import GivenProblem
from .targets import cost_to_go, cost_to_go_gradient


def simulate(prob: GivenProblem, X: np.ndarray, opt: dict[str, Any]) -> np.ndarray:
    """The cost-to-go of each row of ``X`` with the options ``dt``, ``horizon``, ``j_clip``."""
    blow = 3.0 * float(np.linalg.norm(np.maximum(np.abs(prob.lo), np.abs(prob.hi))))
    return cost_to_go(
        prob.field_np, X, prob.jacobian, dt=opt["dt"], horizon=opt["horizon"], blow=blow, j_max=2 * opt["j_clip"]
    )


def training_samples(
    prob: GivenProblem, opt: dict[str, Any], rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(X, F, J, J_faces)``: ``samples`` uniform points and ``boundary_samples`` near the
    region's boundary (module docstring), the field at them and their cost-to-go (the face
    samples' taken as outside), and the simulated cost-to-go of the face samples (for
    :func:`~lyapcert.given.fit.shaping_band`; empty without face samples)."""
    lo, hi, n = prob.lo, prob.hi, prob.dim
    U = rng.uniform(lo, hi, (opt["samples"], n))
    JU = simulate(prob, U, opt)
    inside = JU < opt["j_clip"]
    m = opt["boundary_samples"]
    if m == 0:
        X, J = U, JU
    else:
        h = 2.0 * (float(np.prod(hi - lo)) / max(len(U), 1)) ** (1.0 / n)
        seeds = _seeds(U, inside, h)
        if len(seeds) == 0:
            B = rng.uniform(lo, hi, (m, n))
        else:
            B = np.clip(seeds[rng.integers(0, len(seeds), m)] + rng.normal(0.0, h / 2, (m, n)), lo, hi)
        X, J = np.concatenate([U, B]), np.concatenate([JU, simulate(prob, B, opt)])
    J_faces = np.zeros(0)
    if opt["face_samples"]:
        Fc = on_faces(prob, opt["face_samples"], rng)
        J_faces = simulate(prob, Fc, opt)
        X, J = np.concatenate([X, Fc]), np.concatenate([J, np.full(len(Fc), 2.0 * opt["j_clip"])])
    k = opt["near_samples"]
    if k:
        N = near_target(prob, k, near_radius(prob), rng)
        X, J = np.concatenate([X, N]), np.concatenate([J, simulate(prob, N, opt)])
    return X, prob.field_np(X), J, J_faces


def target_directions(
    prob: GivenProblem, opt: dict[str, Any], X: np.ndarray, J: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(D, graded)``: the unit direction of ``gradJ`` at the samples with ``j_inner / 4 <= J <
    j_clip`` where its central difference can be trusted
    (:func:`~lyapcert.given.targets.cost_to_go_gradient`, step ``1e-5`` times the box's largest
    half-side), zero elsewhere, and those rows. Any monotone target ``phi(J)`` has the same
    direction; the shaping stage turns ``gradV`` towards it (the level sets of ``V`` parallel to
    those of ``J``, across which the flow goes inwards: ``gradJ . f = -|x|^2``)."""
    sel = np.flatnonzero(np.isfinite(J) & (J >= 0.25 * opt["j_inner"]) & (J < opt["j_clip"]))
    D, graded = np.zeros_like(X), np.zeros(len(X), dtype=bool)
    if sel.size == 0:
        return D, graded
    h = 1e-5 * half_side(prob)
    G, ok = cost_to_go_gradient(lambda Z: simulate(prob, Z, opt), X[sel], J[sel], h)
    size = np.linalg.norm(G, axis=1)
    ok &= size > 0
    D[sel[ok]] = G[ok] / size[ok, None]
    graded[sel[ok]] = True
    return D, graded


def on_faces(prob: GivenProblem, k: int, rng: np.random.Generator) -> np.ndarray:
    """``k`` points uniform on the boundary of the box (a face drawn with probability by its
    area). The certified set ``{V <= c}`` must end inside the box, so ``V`` must exceed the
    level on the faces: these points are taken as outside (``J = 2 j_clip``, not simulated).
    Without them the two-machine network's level was set by the faces (``min V`` on them 2.26
    while ``Vdot < 0`` held up to ``V = 3.04``)."""
    lo, hi, n = prob.lo, prob.hi, prob.dim
    side = hi - lo
    area = np.array([np.prod(np.delete(side, i)) for i in range(n)])
    axis = rng.choice(n, size=k, p=area / area.sum())
    P = rng.uniform(lo, hi, (k, n))
    P[np.arange(k), axis] = np.where(rng.uniform(size=k) < 0.5, lo[axis], hi[axis])
    return P


def near_radius(prob: GivenProblem) -> float:
    """The radius of the ball around the target sampled densely: 5% of the box's largest half-side
    (five times the default excluded ball's order of magnitude, where the proof starts)."""
    return 0.05 * half_side(prob)


def half_side(prob: GivenProblem) -> float:
    """The box's largest half-side about the target, ``max_i max(|lo_i|, |hi_i|)``: the length
    scale of the near ball and of the finite-difference step."""
    return float(np.max(np.maximum(np.abs(prob.lo), np.abs(prob.hi))))


def near_target(prob: GivenProblem, k: int, radius: float, rng: np.random.Generator) -> np.ndarray:
    """``k`` points uniform in the ball of ``radius`` around the target, kept in the box: where
    the decrease is ``O(|x|^2)`` and a uniform sample of the box has almost no point."""
    n = prob.dim
    d = rng.normal(size=(k, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = radius * rng.uniform(0.0, 1.0, (k, 1)) ** (1.0 / n)
    return np.clip(d * r, prob.lo, prob.hi)


def _seeds(U: np.ndarray, inside: np.ndarray, h: float) -> np.ndarray:
    """The points of ``U`` within ``h`` of a point on the other side of ``J = j_clip``."""
    if inside.all() or not inside.any():
        return U[:0]
    out = []
    for a, b in ((inside, ~inside), (~inside, inside)):
        d, _ = cKDTree(U[b]).query(U[a], k=1, distance_upper_bound=h)
        out.append(U[a][np.isfinite(d)])
    return np.concatenate(out)

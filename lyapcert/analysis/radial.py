"""Radial contradictions: demonstrations that no radially increasing energy can fit.

A *radial contradiction* (the paper's "energy non-radially increasing trajectory", Figs. 2-3)
is a pair of times ``t1 < t2`` whose points lie on the same ray from the target (the origin),
the later one farther out: ``|xi(t2)| > |xi(t1)|``. An energy that increases along every ray
(QF, WSAQF, ICNN, NEUM) gives the later point *more* energy, so it cannot decrease along that
trajectory. REF can, because its rays are bent by the rotation ``f_R``.

* In 2-D the search is exact along each ray examined: the trajectory's polar angle is
  unwrapped (a trajectory may wind around the target several times), and the crossings of
  the ray at angle ``alpha`` are the times where the unwrapped angle equals ``alpha + 2 pi k``,
  with the radius interpolated linearly between samples. The rays examined are ``n_rays``
  evenly spaced ones (which give the share of rays affected) plus the ray through every
  sample (which makes the worst ratio exact up to the linear interpolation).
* In n-D, pairs of samples whose directions differ by at most ``angle_tol`` count as on the
  same ray.

A pair counts only if ``|xi(t2)| > (1 + rel_tol) |xi(t1)|``, so that sampling noise does not,
and only samples farther than ``min_radius`` (relative to the trajectory's largest radius)
from the target take part, since the direction is meaningless at the target itself.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from ..errors import DimensionError, InvalidInputError


@dataclasses.dataclass(frozen=True)
class WitnessPair:
    """Two times on one ray, the later point farther out (``r2 > r1``)."""

    t1: float
    t2: float
    point1: np.ndarray
    point2: np.ndarray

    @property
    def ratio(self) -> float:
        return float(np.linalg.norm(self.point2) / np.linalg.norm(self.point1))


@dataclasses.dataclass(frozen=True)
class RadialContradictions:
    """What :func:`radial_contradictions` found in one trajectory.

    Attributes:
        witnesses: one witness pair per affected ray examined (the worst on that ray), worst first.
        worst_ratio: the largest ``|xi(t2)| / |xi(t1)|`` found (1.0 if none).
        share_of_rays: 2-D: share of the ``n_rays`` evenly spaced rays with a contradiction;
            n-D: share of samples that are the inner point of some witness pair.
        rel_tol, angle_tol, min_radius: the settings used.
    """

    witnesses: tuple[WitnessPair, ...]
    worst_ratio: float
    share_of_rays: float
    rel_tol: float
    angle_tol: float | None
    min_radius: float

    @property
    def found(self) -> bool:
        return len(self.witnesses) > 0


def _check_trajectory(trajectory: Any) -> np.ndarray:
    x = np.asarray(trajectory, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] < 2 or x.shape[0] < 2:
        raise DimensionError(f"expected a trajectory of shape (T >= 2, n >= 2), got {x.shape}")
    if not np.isfinite(x).all():
        raise InvalidInputError("trajectory contains NaN or inf")
    return x


def radial_contradictions(
    trajectory: np.ndarray,
    times: np.ndarray | None = None,
    *,
    rel_tol: float = 1e-2,
    n_rays: int = 720,
    angle_tol: float = np.deg2rad(1.0),
    min_radius: float = 0.02,
) -> RadialContradictions:
    """Find the radial-contradiction witness pairs of one trajectory (target at the origin).

    Args:
        trajectory: ``(T, n)`` positions relative to the target, in time order.
        times: ``(T,)`` time stamps (default ``0, 1, ...``).
        rel_tol: a pair counts if ``r2 > (1 + rel_tol) r1``.
        n_rays: 2-D only: evenly spaced rays examined (besides the rays through the samples).
        angle_tol: n-D only (n >= 3): largest angle between two directions on "one ray".
        min_radius: samples with ``|x| <= min_radius * max |x|`` are ignored.
    """
    x = _check_trajectory(trajectory)
    t = np.arange(len(x), dtype=float) if times is None else np.asarray(times, dtype=float)
    if t.shape != (len(x),):
        raise DimensionError(f"times must have shape ({len(x)},), got {t.shape}")
    r = np.linalg.norm(x, axis=1)
    keep = r > min_radius * r.max()
    if x.shape[1] == 2:
        witnesses, share = _planar(x, t, r, keep, rel_tol, n_rays)
        tol_used = None
    else:
        witnesses, share = _nd(x, t, r, keep, rel_tol, angle_tol)
        tol_used = angle_tol
    witnesses = sorted(witnesses, key=lambda w: -w.ratio)
    worst = witnesses[0].ratio if witnesses else 1.0
    return RadialContradictions(tuple(witnesses), worst, share, rel_tol, tol_used, min_radius)


def _planar(x, t, r, keep, rel_tol, n_rays):
    """2-D: the worst witness pair on each ray examined, and the share of the even rays affected."""
    phi = np.unwrap(np.arctan2(x[:, 1], x[:, 0]))
    rays = np.concatenate(
        [np.linspace(-np.pi, np.pi, n_rays, endpoint=False), np.mod(phi[keep] + np.pi, 2 * np.pi) - np.pi]
    )
    # Segments between consecutive kept samples.
    idx = np.flatnonzero(keep[:-1] & keep[1:])
    p0, p1 = phi[idx], phi[idx + 1]
    lo, hi = np.minimum(p0, p1), np.maximum(p0, p1)
    witnesses = []
    affected_even = 0
    for j, alpha in enumerate(rays):
        # levels alpha + 2 pi k inside the trajectory's angle range
        k_lo = np.ceil((phi.min() - alpha) / (2 * np.pi))
        k_hi = np.floor((phi.max() - alpha) / (2 * np.pi))
        crossings = []
        for k in np.arange(k_lo, k_hi + 1):
            level = alpha + 2 * np.pi * k
            hit = (lo <= level) & (level <= hi) & (p1 != p0)
            for s_idx in idx[hit]:
                a, b = phi[s_idx], phi[s_idx + 1]
                s = (level - a) / (b - a)
                crossings.append((t[s_idx] + s * (t[s_idx + 1] - t[s_idx]), x[s_idx] + s * (x[s_idx + 1] - x[s_idx])))
        if len(crossings) < 2:
            continue
        crossings.sort(key=lambda c: c[0])
        radii = np.array([np.linalg.norm(c[1]) for c in crossings])
        running_min_idx = np.zeros(len(radii), dtype=int)
        for k in range(1, len(radii)):
            prev = running_min_idx[k - 1]
            running_min_idx[k] = k if radii[k] < radii[prev] else prev
        ratios = radii[1:] / radii[running_min_idx[:-1]]
        best = int(np.argmax(ratios))
        if ratios[best] > 1 + rel_tol:
            inner, outer = crossings[running_min_idx[best]], crossings[best + 1]
            witnesses.append(WitnessPair(float(inner[0]), float(outer[0]), inner[1], outer[1]))
            if j < n_rays:
                affected_even += 1
    return witnesses, affected_even / n_rays


def _nd(x, t, r, keep, rel_tol, angle_tol):
    """n-D: for each kept sample, the pair with the farthest later sample within ``angle_tol`` of
    its ray (if one is farther out), and the share of kept samples that are such inner points."""
    ids = np.flatnonzero(keep)
    d = x[ids] / r[ids, None]
    cos_tol = np.cos(angle_tol)
    witnesses = []
    inner_hit = np.zeros(len(ids), dtype=bool)
    for a in range(len(ids)):
        later = np.arange(a + 1, len(ids))
        if later.size == 0:
            break
        same_ray = d[later] @ d[a] >= cos_tol
        farther = r[ids[later]] > (1 + rel_tol) * r[ids[a]]
        hits = later[same_ray & farther]
        if hits.size:
            inner_hit[a] = True
            b = hits[np.argmax(r[ids[hits]])]
            witnesses.append(WitnessPair(float(t[ids[a]]), float(t[ids[b]]), x[ids[a]], x[ids[b]]))
    return witnesses, float(inner_hit.mean()) if len(ids) else 0.0


@dataclasses.dataclass(frozen=True)
class DemoContradictions:
    """Radial contradictions of a demonstration set, one result per demo."""

    name: str
    results: tuple[RadialContradictions, ...]

    @property
    def affected(self) -> list[bool]:
        return [r.found for r in self.results]

    @property
    def n_affected(self) -> int:
        return int(sum(self.affected))

    @property
    def worst_ratio(self) -> float:
        return max(r.worst_ratio for r in self.results)


def demo_contradictions(demos, **options) -> DemoContradictions:
    """:func:`radial_contradictions` for every demonstration of a :class:`Demonstrations`."""
    results = tuple(radial_contradictions(p - demos.target, t, **options) for p, t in zip(demos.positions, demos.times))
    return DemoContradictions(demos.name, results)


def resolves(energy, witnesses: Sequence[WitnessPair], scale: float = 1.0) -> np.ndarray:
    """For each witness pair, whether ``energy`` decreases from ``t1`` to ``t2``: ``V(p2) < V(p1)``.

    Points are divided by ``scale`` first (pass the data scale when the energy was trained in
    scaled coordinates and the witnesses are in data units).
    """
    if not witnesses:
        return np.zeros(0, dtype=bool)
    p1 = torch.as_tensor(np.stack([w.point1 for w in witnesses]) / scale, dtype=energy.dtype)
    p2 = torch.as_tensor(np.stack([w.point2 for w in witnesses]) / scale, dtype=energy.dtype)
    with torch.no_grad():
        return (energy(p2) < energy(p1)).numpy()


def is_radially_increasing(
    energy, radius: float, *, n_rays: int = 256, n_steps: int = 200, seed: int = 0
) -> tuple[bool, float]:
    """Whether ``t -> V(t d)`` increases on ``(0, radius]`` along ``n_rays`` rays.

    Returns ``(increasing, share_of_rays_with_a_decrease)``. Rays are evenly spaced in 2-D and
    random (seeded) otherwise.
    """
    n = energy.dim
    if n == 2:
        ang = np.linspace(0, 2 * np.pi, n_rays, endpoint=False)
        d = np.stack([np.cos(ang), np.sin(ang)], 1)
    else:
        d = np.random.default_rng(seed).normal(size=(n_rays, n))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
    ts = np.linspace(radius / n_steps, radius, n_steps)
    pts = torch.as_tensor(ts[:, None, None] * d[None], dtype=energy.dtype)
    with torch.no_grad():
        v = energy(pts).numpy()
    bad = (np.diff(v, axis=0) <= 0).any(axis=0)
    return (not bad.any()), float(bad.mean())

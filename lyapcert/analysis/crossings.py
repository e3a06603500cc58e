"""Where a 2-D demonstration crosses itself: the obstruction that no energy can fit.

If a trajectory passes the same point ``c`` at times ``t1 < t2``, an energy that decreases
strictly along it would need ``V(c) = V(xi(t1)) > V(xi(t2)) = V(c)``. So **no** continuous
``V`` of any family decreases along a self-crossing demonstration, and no autonomous field
``xi_dot = f(xi)`` reproduces it (its flow would pass ``c`` twice with different futures).
This is stronger than a radial contradiction (:mod:`.radial`), which rules out only the
radially increasing energies: a set that crosses itself cannot tell energy families apart.

Crossings of *different* demonstrations are reported too: they constrain the field (one
velocity per point), not the energy.

:func:`self_crossings` works on one polyline; :func:`demo_crossings` on a
:class:`~lyapcert.data.Demonstrations`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import DimensionError


@dataclasses.dataclass(frozen=True)
class Crossing:
    """Segment ``i`` of demonstration ``demo_a`` meets segment ``j`` of ``demo_b`` at
    ``point``, at distance ``radius`` from the target (data units)."""

    demo_a: int
    i: int
    demo_b: int
    j: int
    point: tuple[float, float]
    radius: float


def _planar(path: Any, what: str) -> np.ndarray:
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise DimensionError(f"{what} must be a 2-D polyline of shape (T >= 2, 2), got {p.shape}")
    return p


def segment_intersections(p: np.ndarray, q: np.ndarray, same: bool) -> list[tuple[int, int, np.ndarray]]:
    """``(i, j, point)`` for every segment ``p[i] p[i+1]`` that meets ``q[j] q[j+1]``.

    With ``same`` (``q is p``), only ``j >= i + 2`` is tested: adjacent segments share an end.
    Segments parallel to within a relative cross product of ``1e-9`` are skipped (collinear
    overlaps are not reported): a path that runs straight into its target would otherwise
    "cross" itself in rounding error.
    """
    p, q = _planar(p, "p"), _planar(q, "q")
    d_p, d_q = np.diff(p, axis=0), np.diff(q, axis=0)
    hits = []
    for i in range(len(d_p)):
        j = np.arange(i + 2 if same else 0, len(d_q))
        if len(j) == 0:
            continue
        w = q[j] - p[i]
        den = d_p[i, 0] * d_q[j, 1] - d_p[i, 1] * d_q[j, 0]
        ok = np.abs(den) > 1e-9 * np.linalg.norm(d_p[i]) * np.linalg.norm(d_q[j], axis=1)
        den = np.where(ok, den, 1.0)
        t = (w[:, 0] * d_q[j, 1] - w[:, 1] * d_q[j, 0]) / den
        u = (w[:, 0] * d_p[i, 1] - w[:, 1] * d_p[i, 0]) / den
        for k in np.nonzero(ok & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1))[0]:
            hits.append((i, int(j[k]), p[i] + t[k] * d_p[i]))
    return hits


def self_crossings(path: Any, target: Any = None, demo: int = 0) -> list[Crossing]:
    """Every point where the polyline ``path`` crosses itself (non-adjacent segments)."""
    p = _planar(path, "path")
    c = np.zeros(2) if target is None else np.asarray(target, dtype=float)
    return [
        Crossing(demo, i, demo, j, (float(x[0]), float(x[1])), float(np.linalg.norm(x - c)))
        for i, j, x in segment_intersections(p, p, same=True)
    ]


@dataclasses.dataclass(frozen=True)
class DemoCrossings:
    """The crossings of a set of 2-D demonstrations.

    ``self_crossing``: per demonstration, its self-crossings (no energy decreases along a
    demonstration that has one); ``between``: crossings of two different demonstrations.
    """

    self_crossing: tuple[tuple[Crossing, ...], ...]
    between: tuple[Crossing, ...]

    @property
    def demos_with_self_crossing(self) -> list[int]:
        return [k for k, c in enumerate(self.self_crossing) if c]

    def summary(self) -> str:
        bad = self.demos_with_self_crossing
        if not bad:
            head = "no demonstration crosses itself"
        else:
            radii = [c.radius for k in bad for c in self.self_crossing[k]]
            head = (
                f"{len(bad)}/{len(self.self_crossing)} demonstrations cross themselves (at radius "
                f"{min(radii):.3g}-{max(radii):.3g}): no energy of any family decreases along them"
            )
        return f"{head}; {len(self.between)} crossing(s) between different demonstrations"


def demo_crossings(demos: Any) -> DemoCrossings:
    """:class:`DemoCrossings` of ``demos`` (a 2-D :class:`~lyapcert.data.Demonstrations`)."""
    if demos.dim != 2:
        raise DimensionError(f"crossings are computed for 2-D demonstrations, got dimension {demos.dim}")
    paths = [np.asarray(p, dtype=float) for p in demos.positions]
    own = tuple(tuple(self_crossings(p, demos.target, demo=k)) for k, p in enumerate(paths))
    between = []
    for a in range(len(paths)):
        for b in range(a + 1, len(paths)):
            for i, j, x in segment_intersections(paths[a], paths[b], same=False):
                between.append(
                    Crossing(
                        a,
                        i,
                        b,
                        j,
                        (float(x[0]), float(x[1])),
                        float(np.linalg.norm(x - np.asarray(demos.target, dtype=float))),
                    )
                )
    return DemoCrossings(own, tuple(between))

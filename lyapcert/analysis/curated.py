"""Curated, deterministic trajectory sets with ground-truth labels.

For comparing how expressive the energy families are. Every set is a
:class:`~lyapcert.data.Demonstrations` in data units with the target at the origin; synthetic
sets come with a label, ``contains_radial_contradictions``, that holds by construction (and
that ``tests/analysis/test_curated.py`` holds the diagnostic to):

* ``loop_out`` (2-D, contradictions): each demo leaves the ray at its start angle, turns once
  around the target while its radius grows by a factor 1.6-2, then spirals in -- the same
  ray is crossed again farther out (the situation of the paper's Fig. 2). Each demo also
  **crosses itself** (its inward spiral cuts its outward one at radius 10.7-11.5), so no
  energy of any family decreases along it (:mod:`lyapcert.analysis.crossings`): the set
  cannot tell families apart, and is kept as that negative control (``SELF_CROSSING``).
* ``spiral_out`` (2-D, contradictions, no self-crossing): each demo winds 1.2 turns outwards
  while its radius doubles, turns back through the channel between its own windings and
  drops in -- the radial contradiction of ``loop_out`` without the crossing.
* ``hook`` (2-D, contradictions): an S-bend that passes a ray close in and later far out.
* ``lines`` (2-D, none): straight lines to the target.
* ``inward_spirals`` (2-D, none): spirals whose radius decreases strictly while they wind.
* ``lifted_lasa`` (3-D): a LASA shape lifted onto the surface ``z = 0.3 s (x^2 + y^2) / R``.
* ``scan`` (3-D): a raster, scanning-like path (a zig-zag over a patch that narrows towards
  the target), as in the paper's ultrasound use.

:func:`hardest6` gives the six hardest LASA shapes of the paper's Table II.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..data import LASA_HARDEST6, Demonstrations, from_arrays, load_lasa
from ..errors import UnknownNameError

T = 300  # samples a synthetic demo
DT = 0.02


def _demos(paths: list[np.ndarray], name: str, units: str | None = None) -> Demonstrations:
    paths = [np.asarray(p, dtype=float) for p in paths]
    return from_arrays(paths, dt=DT, target=np.zeros(paths[0].shape[1]), name=name, units=units)


def _ease(s: np.ndarray) -> np.ndarray:
    """Smooth time warp 0 -> 1 with zero speed at the end (demos slow down at the target)."""
    return 1 - (1 - s) ** 2


def loop_out(n_demos: int = 5) -> Demonstrations:
    paths = []
    for k in range(n_demos):
        a0, grow = 0.3 * k, 1.6 + 0.1 * k
        s = _ease(np.linspace(0, 1, T))
        phi = a0 + 2.6 * np.pi * s
        r = np.where(s < 0.8, 10.0 * (1 + (grow - 1) * s / 0.8), 10.0 * grow * (1 - s) / 0.2)
        paths.append(np.stack([r * np.cos(phi), r * np.sin(phi)], 1))
    return _demos(paths, "loop_out")


def spiral_out(n_demos: int = 5) -> Demonstrations:
    """Outwards for 1.2 turns (``phi = a0 + 2.4 pi s / 0.8``, radius 10 -> 20), then back by
    0.7 turns while the radius is still above the first winding's, then in to the target.

    The rays of angle ``a0 .. a0 + 0.4 pi`` are crossed at radius 10-11.7 and again at 18.3-20
    (the contradictions); the return leg finishes turning back (a smoothstep over the first
    half of its time) before its radius falls to the first winding's, so it never cuts the
    outward spiral (tested).
    """
    paths = []
    turn, back = 2.4 * np.pi, 0.3 * np.pi
    for k in range(n_demos):
        a0 = 0.3 * k
        s = _ease(np.linspace(0, 1, T))
        u = np.clip((s - 0.8) / 0.2, 0.0, 1.0)
        v = np.clip(u / 0.5, 0.0, 1.0)
        v = v * v * (3 - 2 * v)
        phi = np.where(s < 0.8, a0 + turn * s / 0.8, a0 + turn - (turn - 2 * np.pi + back) * v)
        r = np.where(s < 0.8, 10.0 * (1 + s / 0.8), 20.0 * (1 - u))
        paths.append(np.stack([r * np.cos(phi), r * np.sin(phi)], 1))
    return _demos(paths, "spiral_out")


def hook(n_demos: int = 5) -> Demonstrations:
    paths = []
    for k in range(n_demos):
        s = _ease(np.linspace(0, 1, T))
        # start at radius 8 on the ray of angle 0, swing out through angle ~pi/2 and back across
        # the same ray at radius ~20, then come in along the negative y axis
        phi = (np.pi / 2) * np.sin(np.pi * s) - (np.pi / 2) * s**2 + 0.05 * k
        r = np.where(s < 0.5, 8.0 + 24.0 * s, np.where(s < 0.75, 20.0, 20.0 * (1 - s) / 0.25))
        paths.append(np.stack([r * np.cos(phi), r * np.sin(phi)], 1))
    return _demos(paths, "hook")


def lines(n_demos: int = 6) -> Demonstrations:
    s = _ease(np.linspace(0, 1, T))[:, None]
    starts = [20.0 * np.array([np.cos(a), np.sin(a)]) for a in np.linspace(0.2, 1.4, n_demos)]
    return _demos([(1 - s) * p for p in starts], "lines")


def inward_spirals(n_demos: int = 5) -> Demonstrations:
    paths = []
    for k in range(n_demos):
        s = _ease(np.linspace(0, 1, T))
        phi = 0.4 * k + 3 * np.pi * s
        r = 20.0 * (1 - s)
        paths.append(np.stack([r * np.cos(phi), r * np.sin(phi)], 1))
    return _demos(paths, "inward_spirals")


def lifted_lasa(shape: str = "Snake") -> Demonstrations:
    base = load_lasa(shape, downsample=1)
    R = base.scale
    thinned = [np.concatenate([p[::5], p[-1:]]) for p in base.positions]  # 1:5, keeping the end
    paths = [np.column_stack([p, 0.3 * (p**2).sum(1) / R]) for p in thinned]
    return _demos(paths, f"lifted_{shape}", units=base.units)


def scan(n_demos: int = 3) -> Demonstrations:
    paths = []
    for k in range(n_demos):
        s = np.linspace(0, 1, 4 * T)
        width = 30.0 * (1 - s)
        x = width * np.sin(6 * np.pi * s) + 0.5 * k * (1 - s)
        y = 40.0 * (1 - s)
        z = 5.0 * (1 - s) * np.cos(2 * np.pi * s)
        paths.append(np.stack([x, y, z], 1))
    return _demos(paths, "scan")


#: name -> (builder, contains_radial_contradictions or None when not labelled)
SETS: dict[str, tuple[Callable[[], Demonstrations], bool | None]] = {
    "loop_out": (loop_out, True),
    "spiral_out": (spiral_out, True),
    "hook": (hook, True),
    "lines": (lines, False),
    "inward_spirals": (inward_spirals, False),
    "lifted_lasa": (lifted_lasa, None),
    "scan": (scan, None),
}


#: sets whose demonstrations cross themselves by construction (no energy decreases along them)
SELF_CROSSING: frozenset[str] = frozenset({"loop_out"})


def curated(name: str) -> Demonstrations:
    """The curated set ``name`` (one of :data:`SETS`)."""
    try:
        return SETS[name][0]()
    except KeyError:
        raise UnknownNameError(f"unknown curated set {name!r}; expected one of {sorted(SETS)}") from None


def label(name: str) -> bool | None:
    """Whether set ``name`` contains radial contradictions by construction (None: not labelled)."""
    if name not in SETS:
        raise UnknownNameError(f"unknown curated set {name!r}; expected one of {sorted(SETS)}")
    return SETS[name][1]


def hardest6(downsample: int = 5) -> list[Demonstrations]:
    """The six hardest LASA shapes of the paper's Table II."""
    return [load_lasa(n, downsample=downsample) for n in LASA_HARDEST6]

"""The :class:`Demonstrations` container: validated, read-only demos in data units.

A set of ``L`` demos of an ``n``-dimensional state with the common ``target`` and ``scale`` of
the scaled coordinates ``x_s = (x - target) / scale``, ``v_s = v / scale`` (see
:mod:`lyapcert.data` for the conventions).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import DataError, DimensionError, InvalidInputError
from .boxes import pad_box
from .validation import (
    as_float,
    check_positions,
    check_scale,
    check_target,
    check_times,
    check_units,
    check_velocities,
    demo_list,
    is_finite_real,
    printable,
    readonly,
)


@dataclass(frozen=True, eq=False, repr=False)
class Demonstrations:
    """Demonstrated trajectories converging to a common target, in data units.

    Attributes:
        positions: one ``(T_i, n)`` array per demo.
        velocities: one ``(T_i, n)`` array per demo (time derivatives of the positions).
        times: one ``(T_i,)`` strictly increasing array per demo.
        target: ``(n,)`` common end point; the origin of the scaled coordinates.
        scale: positive length used by the scaled coordinates (``x_s = (x - target) / scale``).
        name: label used in reports and plots; characters that are not printable (ESC, CR,
            ...) are stored as their escapes (``\\x1b``), so a file's name cannot drive a terminal.
        units: the length unit of the positions (``"mm"`` for LASA), used in axis labels;
            velocities are in ``units`` per time unit of ``times``. None when unknown (the
            figures then label their axes without a unit).

    The arrays are stored as read-only float64 copies, validated on construction. The
    container does *not* check that demos end at the target (a downsampled copy may have
    dropped the last sample); :func:`~lyapcert.data.from_arrays` does, on the data it is given.
    """

    positions: tuple[np.ndarray, ...]
    velocities: tuple[np.ndarray, ...]
    times: tuple[np.ndarray, ...]
    target: np.ndarray
    scale: float
    name: str = field(default="demonstrations")
    units: str | None = field(default=None)

    def __post_init__(self) -> None:
        pos_in = demo_list(self.positions, "positions", 2)
        vel_in = demo_list(self.velocities, "velocities", 2)
        tim_in = demo_list(self.times, "times", 1)
        L = len(pos_in)
        for what, lst in (("velocities", vel_in), ("times", tim_in)):
            if len(lst) != L:
                raise DataError(f"{what} must hold one entry per demo ({L}); got {len(lst)}")
        pos, vel, tim = [], [], []
        n = None
        for k in range(L):
            p = check_positions(pos_in[k], k, n)
            n = p.shape[1]
            pos.append(readonly(p))
            vel.append(readonly(check_velocities(vel_in[k], k, p.shape)))
            tim.append(readonly(check_times(tim_in[k], k, p.shape[0])))
        if not isinstance(self.name, str):
            raise InvalidInputError(f"name must be a str; got {type(self.name).__name__}")
        object.__setattr__(self, "name", printable(self.name))  # a file's name reaches terminals and reports
        object.__setattr__(self, "positions", tuple(pos))
        object.__setattr__(self, "velocities", tuple(vel))
        object.__setattr__(self, "times", tuple(tim))
        object.__setattr__(self, "target", readonly(check_target(self.target, pos[0].shape[1])))  # demo_list: >= 1 demo
        object.__setattr__(self, "scale", check_scale(self.scale))
        object.__setattr__(self, "units", check_units(self.units))

    def __repr__(self) -> str:
        return (
            f"Demonstrations(name={self.name!r}, n_demos={self.n_demos}, dim={self.dim}, "
            f"n_samples={self.n_samples}, scale={self.scale:.6g}" + (f", units={self.units!r})" if self.units else ")")
        )

    # -- sizes ----------------------------------------------------------------------------

    @property
    def dim(self) -> int:
        """State dimension ``n``."""
        return int(self.positions[0].shape[1])

    @property
    def n_demos(self) -> int:
        """Number of demos ``L``."""
        return len(self.positions)

    @property
    def lengths(self) -> tuple[int, ...]:
        """Number of samples ``T_i`` of each demo."""
        return tuple(int(p.shape[0]) for p in self.positions)

    @property
    def n_samples(self) -> int:
        """Total number of samples over all demos."""
        return sum(self.lengths)

    @property
    def durations(self) -> np.ndarray:
        """``(L,)`` duration ``t_end - t_0`` of each demo, in data time units."""
        return np.array([t[-1] - t[0] for t in self.times], dtype=np.float64)

    # -- coordinates ----------------------------------------------------------------------

    def _points(self, x: Any, what: str) -> np.ndarray:
        arr = as_float(x, what)
        if arr.ndim < 1 or arr.shape[-1] != self.dim:
            raise DimensionError(f"{what} must have shape (..., {self.dim}); got {arr.shape}")
        return arr

    def to_scaled(self, x: Any) -> np.ndarray:
        """Positions ``(..., n)`` in data units -> scaled: ``(x - target) / scale``."""
        return (self._points(x, "x") - self.target) / self.scale

    def from_scaled(self, x_s: Any) -> np.ndarray:
        """Scaled positions ``(..., n)`` -> data units: ``target + scale * x_s``."""
        return self._points(x_s, "x_s") * self.scale + self.target

    def velocity_to_scaled(self, v: Any) -> np.ndarray:
        """Velocities ``(..., n)`` in data units -> scaled: ``v / scale``."""
        return self._points(v, "v") / self.scale

    def velocity_from_scaled(self, v_s: Any) -> np.ndarray:
        """Scaled velocities ``(..., n)`` -> data units: ``scale * v_s``."""
        return self._points(v_s, "v_s") * self.scale

    # -- views ------------------------------------------------------------------------------

    def stacked(self, scaled: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """All samples concatenated over demos: ``(X, Xdot)``, each float64 ``(N, n)``."""
        X = np.concatenate(self.positions, axis=0)
        V = np.concatenate(self.velocities, axis=0)
        if scaled:
            return self.to_scaled(X), self.velocity_to_scaled(V)
        return X, V

    def starts(self, scaled: bool = True) -> np.ndarray:
        """``(L, n)`` initial position of each demo."""
        S = np.stack([p[0] for p in self.positions])
        return self.to_scaled(S) if scaled else S

    def bounding_box(self, scaled: bool = True, margin: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box ``(lo, hi)`` holding every position and the target.

        Each side is pushed out by ``margin`` times the box width along that axis, as
        :func:`~lyapcert.data.pad_box` does (a flat axis still gets a small margin).
        """
        if not (is_finite_real(margin) and margin >= 0):
            raise InvalidInputError(f"margin must be a finite number >= 0; got {margin!r}")
        X, _ = self.stacked(scaled=scaled)
        tgt = np.zeros(self.dim) if scaled else self.target
        P = np.vstack([X, tgt[None, :]])
        return pad_box(P.min(axis=0), P.max(axis=0), margin, 1.0 if scaled else self.scale)

    # -- new containers -------------------------------------------------------------------

    def _replace(self, pos, vel, tim) -> Demonstrations:
        return Demonstrations(pos, vel, tim, self.target, self.scale, self.name, self.units)

    def downsample(self, step: int) -> Demonstrations:
        """A new container keeping every ``step``-th sample (``[::step]``) of each demo.

        Target and scale are kept, so scaled coordinates are unchanged.
        """
        if isinstance(step, bool) or not isinstance(step, numbers.Integral) or step < 1:
            raise InvalidInputError(f"step must be an integer >= 1; got {step!r}")
        step = int(step)
        shortest = min(self.lengths)
        if -(-shortest // step) < 2:
            raise InvalidInputError(
                f"downsample(step={step}) would leave fewer than 2 samples in a demo of "
                f"{shortest} samples; use step <= {max(shortest - 1, 1)}"
            )
        return self._replace(
            [p[::step] for p in self.positions],
            [v[::step] for v in self.velocities],
            [t[::step] for t in self.times],
        )

    def subset(self, indices: int | Sequence[int]) -> Demonstrations:
        """A new container with the demos ``indices`` (in that order; negatives allowed)."""
        # int spelled out for the type checker (it is an Integral already), which does not see int as one
        idx = [indices] if isinstance(indices, (int, numbers.Integral)) else list(indices)
        if not idx:
            raise InvalidInputError("subset needs at least one demo index; got none")
        L = self.n_demos
        for i in idx:
            if isinstance(i, bool) or not isinstance(i, numbers.Integral):
                raise InvalidInputError(f"demo indices must be integers; got {i!r}")
            if not -L <= i < L:
                raise InvalidInputError(f"demo index {i} out of range for {L} demos")
        return self._replace(
            [self.positions[i] for i in idx],
            [self.velocities[i] for i in idx],
            [self.times[i] for i in idx],
        )

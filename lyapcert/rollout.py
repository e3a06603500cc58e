"""Fixed-step RK4 rollouts of a vector field from many starts at once.

Each rollout integrates ``x' = f(x)`` with the classical fourth-order Runge-Kutta scheme and
step ``dt`` until it comes within ``tol`` of the target (the origin of the field's
coordinates) or the horizon ``t_max`` is reached; a rollout that stopped early is frozen at
its last state while the others go on. A rollout *converged* when it ended within ``tol``;
its ``time_to_target`` is the time it took (NaN when it did not converge).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import torch

from .errors import DimensionError, InvalidInputError

Field = Callable[[torch.Tensor], torch.Tensor]


@dataclasses.dataclass(frozen=True)
class Rollouts:
    """The result of :func:`rollout`.

    Attributes:
        paths: one ``(T_i, n)`` array a start, from the start to where it stopped.
        times: the matching ``(T_i,)`` time stamps.
        converged: ``(L,)`` booleans: ended within ``tol`` of the target.
        final_distance: ``(L,)`` distance of the last state to the target.
        dt, t_max, tol: the settings used.
    """

    paths: tuple[np.ndarray, ...]
    times: tuple[np.ndarray, ...]
    converged: np.ndarray
    final_distance: np.ndarray
    dt: float
    t_max: float
    tol: float

    @property
    def all_converged(self) -> bool:
        return bool(self.converged.all())

    @property
    def time_to_target(self) -> np.ndarray:
        """``(L,)`` time each rollout took to come within ``tol`` (NaN where it did not)."""
        return np.array([t[-1] if ok else np.nan for t, ok in zip(self.times, self.converged)], dtype=float)

    def map(self, fn: Callable[[np.ndarray], np.ndarray]) -> Rollouts:
        """The same rollouts with every path passed through ``fn`` (e.g. back to data units)."""
        return dataclasses.replace(self, paths=tuple(fn(p) for p in self.paths))


def rollout(
    field: Field,
    starts: np.ndarray | torch.Tensor,
    *,
    dt: float = 0.01,
    t_max: float = 20.0,
    tol: float = 1e-2,
    dtype: torch.dtype = torch.float64,
) -> Rollouts:
    """Integrate ``field`` from every row of ``starts`` with RK4.

    Args:
        field: maps a ``(B, n)`` tensor to the ``(B, n)`` velocities (e.g. a
            :class:`lyapcert.dynamics.StableDynamics`).
        starts: ``(L, n)`` initial states, in the field's coordinates (target at 0).
        dt: step size; t_max: horizon; tol: distance to the target that ends a rollout.
    """
    x0 = torch.as_tensor(np.asarray(starts, dtype=np.float64), dtype=dtype)
    if x0.ndim != 2:
        raise DimensionError(f"starts must have shape (L, n), got {tuple(x0.shape)}")
    if not (dt > 0 and t_max > 0 and tol > 0):
        raise InvalidInputError(f"dt, t_max and tol must be > 0, got dt={dt}, t_max={t_max}, tol={tol}")
    n_steps = int(np.ceil(t_max / dt))
    x = x0.clone()
    active = x.norm(dim=1) > tol
    history = [x.clone()]
    stop_step = torch.where(
        active, torch.full_like(active, n_steps, dtype=torch.long), torch.zeros_like(active, dtype=torch.long)
    )
    with torch.no_grad():
        for step in range(1, n_steps + 1):
            if not bool(active.any()):
                break
            xa = x[active]
            k1 = field(xa)
            k2 = field(xa + 0.5 * dt * k1)
            k3 = field(xa + 0.5 * dt * k2)
            k4 = field(xa + dt * k3)
            xn = xa + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            if not bool(torch.isfinite(xn).all()):
                raise InvalidInputError(f"rollout produced a non-finite state at t = {step * dt:.4g}")
            x = x.clone()
            x[active] = xn
            history.append(x.clone())
            done = active.clone()
            done[active] = xn.norm(dim=1) <= tol
            stop_step[done] = step
            active = active & ~done
    traj = torch.stack(history).numpy()  # (S, L, n)
    paths, times = [], []
    for i in range(x0.shape[0]):
        last = min(int(stop_step[i]), len(history) - 1)
        paths.append(traj[: last + 1, i].copy())
        times.append(np.arange(last + 1) * dt)
    final = np.array([np.linalg.norm(p[-1]) for p in paths])
    return Rollouts(tuple(paths), tuple(times), final <= tol, final, float(dt), float(t_max), float(tol))

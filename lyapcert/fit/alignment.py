"""Energy-first fitting: learn ``V`` alone from the demonstrations, then ``o`` against it.

This is the two-step route of CLF-DM and NEUM. Step 1 maximises the alignment of the
energy's descent direction with the demonstrated velocity,

    minimise  mean_i tanh(beta cos(gradV(x_i), xdot_i)),      beta = 10 by default,

(the NEUM objective; the optimum is -1, every sample moving straight downhill), over samples
with ``xdot_i != 0``. The value reached, plus one, is the paper's ``E2`` (Eq. 26 with the
cosine). Step 2 trains ``o`` with ``V`` frozen (:func:`lyapcert.fit.joint.fit_joint` with
``train_energy=False``).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import torch

from ._perf import training_loop
from ..energies import Energy
from ..errors import DimensionError, InvalidInputError, TrainingDivergedError
from ..progress import Progress
from .adam import make_adam


@dataclasses.dataclass
class EnergyFitResult:
    """Objective per iteration (``mean tanh(beta cos)``), final ``E2 = 1 + objective``, time."""

    objective_history: list[float]
    seconds: float
    beta: float
    excluded: int

    @property
    def e2(self) -> float:
        return 1.0 + self.objective_history[-1]


def alignment_objective(
    energy: Energy, x: torch.Tensor, v: torch.Tensor, beta: float, create_graph: bool = True
) -> torch.Tensor:
    """``mean tanh(beta cos(gradV, v))`` over the rows of ``x``, ``v`` (all ``v != 0``)."""
    _, g = energy.value_and_grad_points(x, create_graph=create_graph, method="auto")
    cos = (g * v).sum(-1) / (g.norm(dim=-1).clamp_min(1e-300) * v.norm(dim=-1))
    return torch.tanh(beta * cos).mean()


def fit_energy_alignment(
    energy: Energy,
    positions: np.ndarray | torch.Tensor,
    velocities: np.ndarray | torch.Tensor,
    *,
    iterations: int = 500,
    lr: float | None = None,
    beta: float = 10.0,
    optimizer: str = "lbfgs",
    progress: bool = True,
) -> EnergyFitResult:
    """Fit ``energy`` in place so that ``-gradV`` points along the demonstrated velocities.

    Full batch. ``optimizer="lbfgs"`` (default): PyTorch's L-BFGS with a strong-Wolfe line
    search, ``iterations`` iterations (``lr`` = initial step, default 1); ``"adam"``: Adam
    (``lr`` default 0.02). Samples with a zero velocity carry no direction and are excluded
    (their count is returned). Raises :class:`TrainingDivergedError` on a non-finite objective.
    """
    if optimizer not in ("lbfgs", "adam"):
        raise InvalidInputError(f"optimizer must be 'lbfgs' or 'adam', got {optimizer!r}")
    x = torch.as_tensor(np.asarray(positions), dtype=energy.dtype)
    v = torch.as_tensor(np.asarray(velocities), dtype=energy.dtype)
    if x.shape != v.shape or x.ndim != 2 or x.shape[1] != energy.dim:
        raise DimensionError(
            f"positions and velocities must both have shape (N, {energy.dim}), got {tuple(x.shape)} and {tuple(v.shape)}"
        )
    energy.as_points(x)
    energy.as_points(v)
    moving = v.norm(dim=-1) > 0
    if int(moving.sum()) == 0:
        raise InvalidInputError("every demonstrated velocity is zero: there is no direction to align with")
    x, v = x[moving], v[moving]
    params = list(energy.parameters())
    history: list[float] = []
    start = time.perf_counter()
    bar = Progress(iterations, label="fit V", enabled=progress)

    def evaluate() -> torch.Tensor:
        objective = alignment_objective(energy, x, v, beta)
        value = float(objective.detach())
        if not math.isfinite(value):
            raise TrainingDivergedError(f"alignment objective became {value} after {len(history)} evaluations")
        return objective

    with training_loop():
        try:
            if optimizer == "adam":
                adam = make_adam(params, 0.02 if lr is None else lr)
                for _ in range(iterations):
                    adam.zero_grad(set_to_none=True)
                    objective = evaluate()
                    objective.backward()
                    adam.step()
                    history.append(float(objective.detach()))
                    bar.update(1, postfix=f"E2 {1 + history[-1]:.4f}")
            else:
                lbfgs = torch.optim.LBFGS(
                    params, lr=1.0 if lr is None else lr, max_iter=iterations, max_eval=int(1.25 * iterations) + 10,
                    history_size=50, tolerance_grad=1e-12, tolerance_change=1e-14, line_search_fn="strong_wolfe",
                )

                def closure() -> torch.Tensor:
                    lbfgs.zero_grad(set_to_none=True)
                    objective = alignment_objective(energy, x, v, beta)
                    if not bool(torch.isfinite(objective)):
                        # A line-search trial step too long for the network (exp overflow, ...):
                        # report the worst possible value, 1, so that the search backs off.
                        for p in params:
                            p.grad = torch.zeros_like(p)
                        rejected[0] += 1
                        return torch.ones((), dtype=energy.dtype)
                    objective.backward()
                    history.append(float(objective.detach()))
                    bar.update(1, postfix=f"E2 {1 + min(history):.4f}")
                    return objective

                rejected = [0]
                lbfgs.step(closure)
        finally:
            bar.close()
    with torch.no_grad():
        final = float(alignment_objective(energy, x, v, beta, create_graph=False))
    if not math.isfinite(final):
        raise TrainingDivergedError(f"the fitted energy gives a non-finite alignment objective ({final})")
    history.append(final)
    return EnergyFitResult(history, time.perf_counter() - start, beta, int((~moving).sum()))

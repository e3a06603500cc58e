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
from collections.abc import Callable

import numpy as np
import torch

from ..energies import Energy
from ..errors import InvalidInputError, TrainingDivergedError
from ..progress import Progress
from ._perf import training_loop
from .adam import make_adam
from .samples import training_samples


@dataclasses.dataclass
class EnergyFitResult:
    """What an energy-first fit returns.

    ``objective_history`` holds ``mean tanh(beta cos)`` at every Adam step or L-BFGS
    evaluation, then at the fitted energy; ``e2 = 1 + `` that last value. ``excluded`` counts
    the samples dropped for a zero velocity; ``seconds`` is the wall time.
    """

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


def _moving_samples(
    energy: Energy, positions: np.ndarray | torch.Tensor, velocities: np.ndarray | torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, int]:
    """The samples with ``xdot_i != 0`` (the others carry no direction) and how many were dropped."""
    x, v = training_samples(positions, velocities, energy.dim, energy.dtype)
    moving = v.norm(dim=-1) > 0
    if int(moving.sum()) == 0:
        raise InvalidInputError("every demonstrated velocity is zero: there is no direction to align with")
    return x[moving], v[moving], int((~moving).sum())


def _adam_steps(
    objective: Callable[[], torch.Tensor], params: list[torch.nn.Parameter], iterations: int, lr: float, bar: Progress
) -> list[float]:
    """``iterations`` Adam steps on ``objective``; its value before each step."""
    adam = make_adam(params, lr)
    history: list[float] = []
    for _ in range(iterations):
        adam.zero_grad(set_to_none=True)
        value = objective()
        current = float(value.detach())
        if not math.isfinite(current):
            raise TrainingDivergedError(f"alignment objective became {current} after {len(history)} evaluations")
        value.backward()
        adam.step()
        history.append(current)
        bar.update(1, postfix=f"E2 {1 + history[-1]:.4f}")
    return history


def _lbfgs_steps(
    objective: Callable[[], torch.Tensor], params: list[torch.nn.Parameter], iterations: int, lr: float, bar: Progress
) -> list[float]:
    """L-BFGS with a strong-Wolfe line search on ``objective``; the finite values it evaluated.

    A line-search trial step too long for the network (exp overflow, ...) gives a non-finite
    objective: it is reported as the worst possible value, 1, with a zero gradient, so that
    the search backs off.
    """
    lbfgs = torch.optim.LBFGS(
        params,
        lr=lr,
        max_iter=iterations,
        max_eval=int(1.25 * iterations) + 10,
        history_size=50,
        tolerance_grad=1e-12,
        tolerance_change=1e-14,
        line_search_fn="strong_wolfe",
    )
    history: list[float] = []

    def closure() -> torch.Tensor:
        lbfgs.zero_grad(set_to_none=True)
        value = objective()
        if not bool(torch.isfinite(value)):
            for p in params:
                p.grad = torch.zeros_like(p)
            return torch.ones((), dtype=value.dtype)
        value.backward()
        history.append(float(value.detach()))
        bar.update(1, postfix=f"E2 {1 + min(history):.4f}")
        return value

    lbfgs.step(closure)
    return history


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
    x, v, excluded = _moving_samples(energy, positions, velocities)
    params = list(energy.parameters())
    start = time.perf_counter()

    def objective() -> torch.Tensor:
        return alignment_objective(energy, x, v, beta)

    with training_loop(), Progress(iterations, label="fit V", enabled=progress) as bar:
        if optimizer == "adam":
            history = _adam_steps(objective, params, iterations, 0.02 if lr is None else lr, bar)
        else:
            history = _lbfgs_steps(objective, params, iterations, 1.0 if lr is None else lr, bar)
    with torch.no_grad():
        final = float(alignment_objective(energy, x, v, beta, create_graph=False))
    if not math.isfinite(final):
        raise TrainingDivergedError(f"the fitted energy gives a non-finite alignment objective ({final})")
    history.append(final)
    return EnergyFitResult(history, time.perf_counter() - start, beta, excluded)

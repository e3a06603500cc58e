"""Single-step joint training of ``V`` and ``o`` (paper Eq. 2, Section IV-A).

The loss is the mean squared error between the projected field and the demonstrated
velocities, ``mean |f(xi) - xi_dot|^2`` over samples and coordinates (PyTorch's ``MSELoss``,
as in the paper; Eq. 2 writes the sum, which differs by a constant factor). ``f`` depends on
``gradV``, which is obtained by autograd with ``create_graph=True``, so the loss gradient with
respect to the energy's weights is exact (the paper used numerical derivatives).
Defaults are those of Section IV-A: Adam, learning rate 0.01, 1000 full-batch epochs.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np
import torch

from ..dynamics import StableDynamics
from ..errors import TrainingDivergedError
from ..progress import Progress
from ._perf import training_loop
from .adam import make_adam
from .samples import training_samples


@dataclasses.dataclass
class FitResult:
    """What a training run returns: the loss per epoch (or evaluation), the wall time and,
    for :func:`~lyapcert.fit.converge.fit_converged`, the record of its stages."""

    loss_history: list[float]
    seconds: float
    convergence: dict | None = None

    @property
    def final_loss(self) -> float:
        """The loss of the last epoch (or evaluation)."""
        return self.loss_history[-1]

    @property
    def best_loss(self) -> float:
        """The loss of the parameters the run returned: the best iterate for the converged
        trainer, the last one for the plain Adam loop."""
        if self.convergence is not None and "best_loss" in self.convergence:
            return float(self.convergence["best_loss"])
        return self.final_loss


def fit_joint(
    model: StableDynamics,
    positions: np.ndarray | torch.Tensor,
    velocities: np.ndarray | torch.Tensor,
    *,
    epochs: int = 1000,
    lr: float = 0.01,
    progress: bool = True,
    callback: Callable[[int, float], None] | None = None,
    train_energy: bool = True,
) -> FitResult:
    """Train ``model`` (energy and ``o`` together) on samples ``(positions, velocities)``.

    Args:
        model: the stable field; trained in place.
        positions: array of shape ``(N, n)`` in the training coordinates (the target at the
            origin, see :meth:`lyapcert.data.Demonstrations.stacked`).
        velocities: array of shape ``(N, n)``, the velocities at ``positions``, in the same
            coordinates.
        epochs: full-batch Adam epochs.
        lr: Adam's learning rate.
        progress: show a progress line on stderr.
        callback: called as ``callback(epoch, loss)`` after every epoch.
        train_energy: if False, ``V`` is frozen and only ``o`` is trained (the second step of
            the two-step route, after :func:`lyapcert.fit.alignment.fit_energy_alignment`).

    Raises:
        DimensionError, InvalidInputError: the samples are not finite ``(N, n)`` arrays of
            the model's dimension.
        TrainingDivergedError: the loss became NaN or inf (the model is left as it was at
            the failing epoch; nothing silently continues).
    """
    x, v = training_samples(positions, velocities, model.dim, model.dtype)
    params = list(model.parameters()) if train_energy else list(model.net.parameters())
    optimiser = make_adam(params, lr)
    history: list[float] = []
    start = time.perf_counter()
    with training_loop(), Progress(epochs, label="fit", enabled=progress) as bar:
        for epoch in range(epochs):
            optimiser.zero_grad(set_to_none=True)
            f = model.terms_points(x, create_graph=train_energy, with_vdot=False, track_nominal=True)["f"]
            loss = torch.mean((f - v) ** 2)
            value = float(loss.detach())
            if not math.isfinite(value):
                raise TrainingDivergedError(
                    f"training loss became {value} at epoch {epoch} (last finite loss "
                    f"{history[-1] if history else 'none'}); try a smaller lr (got {lr}) or check the data scale"
                )
            loss.backward()
            optimiser.step()
            history.append(value)
            if callback is not None:
                callback(epoch, value)
            bar.update(1, postfix=f"loss {value:.4g}")
    return FitResult(history, time.perf_counter() - start)

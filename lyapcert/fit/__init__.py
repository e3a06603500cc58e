"""Fitting a stable field to demonstrations.

* :mod:`.pipeline` -- :func:`fit_model`: build, fit, reproduce, measure, save;
  :data:`FIT_METHODS`, the ways ``V`` can be learned;
* :mod:`.joint` -- single-step training of ``V`` and ``o`` together (Eq. 2), the paper's Adam loop;
* :mod:`.converge` -- the default schedule that converges (Adam, nominal term, best iterate,
  plateau stop, L-BFGS polish, restarts);
* :mod:`.alignment` -- energy-first fitting of ``V`` by the gradient-alignment objective (Eq. 26);
* :mod:`.convex` -- SDP fitting of Gram-form energies (cvxpy + Clarabel);
* :mod:`.samples` -- the demonstrated samples as checked tensors;
* :mod:`.adam` -- Adam through PyTorch's fused CPU kernel;
* :mod:`._perf` -- process settings for tight training loops (malloc, denormals, gc).
"""

from .alignment import EnergyFitResult, fit_energy_alignment
from .converge import TrainSettings, fit_converged
from .convex import ConvexFitError, ConvexFitResult, fit_convex
from .joint import FitResult, fit_joint
from .pipeline import (
    FIT_METHODS,
    TRAINERS,
    FittedModel,
    RolloutSettings,
    build_model,
    check_fit_method,
    fit_model,
    load_run,
)

__all__ = [
    "ConvexFitError",
    "ConvexFitResult",
    "EnergyFitResult",
    "FIT_METHODS",
    "FitResult",
    "FittedModel",
    "RolloutSettings",
    "TRAINERS",
    "TrainSettings",
    "build_model",
    "check_fit_method",
    "fit_converged",
    "fit_convex",
    "fit_energy_alignment",
    "fit_joint",
    "fit_model",
    "load_run",
]

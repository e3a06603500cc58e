"""lyapcert: Lyapunov certificates of stable dynamical systems learned from demonstrations.

The public API, re-exported here:

* energies: ``lyapcert.energies.make(name, dim, **options)``, ``lyapcert.energies.names()``;
* the projected stable field of Eq. 5: :class:`StableDynamics`, :func:`load_model`;
* data: :func:`load_lasa`, :func:`from_arrays`, :func:`load_npz`, :func:`load_csv`,
  :class:`Demonstrations`;
* training and evaluation: :func:`fit_joint`, :func:`fit_model`, :func:`rollout`.
"""

from . import analysis, energies, fit, verify
from .data import Demonstrations, from_arrays, load_csv, load_lasa, load_npz
from .dynamics import StableDynamics, load_model
from .fit import FitResult, FittedModel, build_model, fit_joint, fit_model
from .rollout import Rollouts, rollout

__version__ = "0.1.0"

__all__ = [
    "Demonstrations",
    "FitResult",
    "FittedModel",
    "Rollouts",
    "StableDynamics",
    "build_model",
    "analysis",
    "energies",
    "fit",
    "verify",
    "fit_joint",
    "fit_model",
    "from_arrays",
    "load_csv",
    "load_lasa",
    "load_model",
    "load_npz",
    "rollout",
]

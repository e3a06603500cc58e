"""lyapcert: Lyapunov certificates of stable dynamical systems learned from demonstrations.

The public API, re-exported here:

* data (:mod:`lyapcert.data`): :class:`Demonstrations`, :func:`from_arrays`,
  :func:`load_lasa`, :func:`load_npz`, :func:`load_csv`;
* the projected stable field of Eq. 5 (:mod:`lyapcert.dynamics`): :class:`StableDynamics`,
  :func:`load_model`;
* fitting (:mod:`lyapcert.fit`): :func:`fit_model` (build, fit, reproduce, measure; returns a
  :class:`FittedModel`), :func:`build_model`, :func:`fit_joint` (Eq. 2; returns a
  :class:`FitResult`);
* reproduction (:mod:`lyapcert.rollout`): :func:`rollout`, returning :class:`Rollouts`;
* the subpackages :mod:`~lyapcert.data`, :mod:`~lyapcert.energies` (``make(name, dim,
  **options)``, ``names()``), :mod:`~lyapcert.fit`, :mod:`~lyapcert.analysis` and
  :mod:`~lyapcert.verify`.
"""

from . import analysis, data, energies, fit, verify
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
    "data",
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

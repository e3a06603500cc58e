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
* run directories (:mod:`lyapcert.run`): :class:`Run` (save, load, its metadata
  :class:`RunInfo`, demonstrations, default audit box and reports);
* certificates of a given system (:mod:`lyapcert.given`): :func:`fit_certificate` (fit a
  Lyapunov function of a given field and prove its largest sublevel set);
* datasets by name or path (:mod:`lyapcert.datasets`): :func:`load_dataset` (a LASA shape, a
  curated set, a ``.npz`` / ``.csv`` file);
* the subpackages :mod:`~lyapcert.data`, :mod:`~lyapcert.energies` (``make(name, dim,
  **options)``, ``names()``), :mod:`~lyapcert.fit`, :mod:`~lyapcert.analysis` and
  :mod:`~lyapcert.verify`.

The names are loaded on first use (PEP 562's module ``__getattr__``), so ``import lyapcert``
itself imports neither torch nor CasADi. This lets the ``lyapcert`` command answer Ctrl-C
during its start-up (which imports both) with one line instead of a traceback.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # what the lazy loader below provides, for type checkers and docs tools
    from . import analysis, data, energies, fit, verify
    from .data import Demonstrations, from_arrays, load_csv, load_lasa, load_npz
    from .datasets import load_dataset
    from .dynamics import StableDynamics, load_model
    from .fit import FitResult, FittedModel, build_model, fit_joint, fit_model
    from .given.fit import fit_certificate
    from .rollout import Rollouts, rollout
    from .run import Run, RunInfo

__version__ = "0.1.0"

#: The subpackages re-exported as attributes.
_SUBPACKAGES = ("analysis", "data", "energies", "fit", "verify")
#: Public name -> the module (relative to this package) that defines it.
_NAMES = {
    "Demonstrations": ".data",
    "from_arrays": ".data",
    "load_csv": ".data",
    "load_lasa": ".data",
    "load_npz": ".data",
    "StableDynamics": ".dynamics",
    "load_model": ".dynamics",
    "FitResult": ".fit",
    "FittedModel": ".fit",
    "build_model": ".fit",
    "fit_joint": ".fit",
    "fit_model": ".fit",
    "Rollouts": ".rollout",
    "rollout": ".rollout",
    "Run": ".run",
    "RunInfo": ".run",
    "load_dataset": ".datasets",
    "fit_certificate": ".given.fit",
}

__all__ = [
    "Demonstrations",
    "FitResult",
    "FittedModel",
    "Rollouts",
    "Run",
    "RunInfo",
    "StableDynamics",
    "analysis",
    "build_model",
    "data",
    "energies",
    "fit",
    "fit_certificate",
    "fit_joint",
    "fit_model",
    "from_arrays",
    "load_csv",
    "load_dataset",
    "load_lasa",
    "load_model",
    "load_npz",
    "rollout",
    "verify",
]


def __getattr__(name: str) -> Any:
    """Import a public name (or subpackage) of lyapcert on first access and keep it."""
    if name in _SUBPACKAGES:
        value = importlib.import_module(f".{name}", __name__)
    elif name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name], __name__), name)
    else:
        raise AttributeError(f"module 'lyapcert' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*__all__, "__version__"})


class _Package(types.ModuleType):
    """This package's module type: importing the submodule ``lyapcert.rollout`` does not
    replace the function ``lyapcert.rollout``.

    Python's import system sets a submodule as an attribute of its package when it is first
    imported. With eager imports the package then re-bound the function over it; loaded
    lazily, the function would lose to the module for good (``lyapcert.rollout(...)`` then
    fails with "'module' object is not callable"). A public name of :data:`_NAMES` is therefore
    never overwritten by a module: it is left to :func:`__getattr__`.
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _NAMES and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package

"""The registry of energy families: ``make(name, dim, **options)`` and ``names()``.

A family registers itself with the :func:`register` decorator in its own module; the shared
test suite parametrises over :func:`names`, so a family is tested everywhere the moment it
is registered. Options, their defaults and their validation come from the family's declared
``option_spec`` (:mod:`lyapcert.energies.option_spec`).
"""

from __future__ import annotations

import difflib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import torch

from ..errors import DimensionError, InvalidInputError, ModelFileError, UnknownNameError
from ..torch_files import read_weights_only, state_dict_diff
from .base import Energy, check_declarations, check_file_dict
from .option_spec import defaults

_FAMILIES: dict[str, type[Energy]] = {}
E = TypeVar("E", bound=type[Energy])


def register(name: str) -> Callable[[E], E]:
    """Class decorator registering an :class:`Energy` subclass under ``name``."""

    def decorate(cls: E) -> E:
        if name in _FAMILIES and _FAMILIES[name] is not cls:
            raise ValueError(f"energy family {name!r} is already registered to {_FAMILIES[name].__name__}")
        check_declarations(cls)
        cls.family = name
        _FAMILIES[name] = cls
        return cls

    return decorate


def names() -> tuple[str, ...]:
    """The registered family names, in registration order."""
    return tuple(_FAMILIES)


def family(name: str) -> type[Energy]:
    """The class registered under ``name``; an unknown name lists the valid ones."""
    try:
        return _FAMILIES[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), _FAMILIES, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise UnknownNameError(
            f"unknown energy family {name!r}; registered families are {sorted(_FAMILIES)}.{hint}"
        ) from None


def options(name: str) -> dict[str, Any]:
    """The keyword options of family ``name`` with their defaults, as ``config`` records them
    (``make(name, dim, **options(name)).config == options(name)``)."""
    return defaults(family(name).option_spec)


def make(name: str, dim: int, **kwargs: Any) -> Energy:
    """Build energy family ``name`` in dimension ``dim`` with keyword ``options`` (and ``dtype``).

    Example:
        >>> V = make("ref", 2, hidden=(10, 10), terms=5)
    """
    return family(name)(dim, **kwargs)


def from_file_dict(obj: dict[str, Any], path: str | Path = "<dict>") -> Energy:
    """Rebuild an energy from the dict written by :meth:`Energy.to_file_dict`.

    Raises :class:`ModelFileError` if the file does not fit the family as it is now: an option
    it does not declare, an option value it does not accept, or weights of other shapes.
    """
    obj = check_file_dict(obj, path)
    name = obj["family"]
    if name not in _FAMILIES:
        raise ModelFileError(
            f"{path} is not a consistent lyapcert energy file: its family {name!r} is not a "
            f"registered family {sorted(_FAMILIES)}"
        )
    cls = family(name)
    config = json.loads(obj["config_json"])
    unknown = sorted(set(config) - set(defaults(cls.option_spec)))
    if unknown:
        raise ModelFileError(
            f"{path} is inconsistent with energy family {name!r}: its config sets option(s) {unknown}, which "
            f"{name!r} does not declare (its options are {sorted(defaults(cls.option_spec))}); the family was "
            "changed after the file was written"
        )
    dtype: Any = getattr(torch, str(obj["dtype"]), None)  # not a dtype: the constructor refuses it
    try:
        energy = cls(obj["dim"], dtype=dtype, **config)
    except (DimensionError, InvalidInputError) as exc:
        raise ModelFileError(f"{path} is inconsistent with energy family {name!r}: {exc}") from exc
    diff = state_dict_diff(energy.state_dict(), obj["state_dict"])
    if diff:
        raise ModelFileError(f"weights in {path} do not fit energy {name!r} with its saved options {config}: {diff}")
    energy.load_state_dict(obj["state_dict"])
    return energy


def load_energy(path: str | Path) -> Energy:
    """Load an energy saved with :meth:`Energy.save` (``torch.load(..., weights_only=True)``).

    Raises:
        ModelFileError: no such file; a file that is not a lyapcert energy (empty, truncated,
            random bytes, another torch file); or one whose entries, options or weights do not
            fit its family. The one-line message says what was found, and never suggests
            ``weights_only=False``.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"no energy file at {path}" + (" (it is a directory)" if path.is_dir() else ""))
    obj = read_weights_only(path, "energy")
    try:
        return from_file_dict(obj, path)
    except (TypeError, ValueError, RuntimeError) as exc:  # options or weights the family refuses
        if isinstance(exc, ModelFileError):
            raise
        raise ModelFileError(f"{path} is not a consistent lyapcert energy file: {' '.join(str(exc).split())}") from None

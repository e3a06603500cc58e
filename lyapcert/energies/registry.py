"""The registry of energy families: ``make(name, dim, **options)`` and ``names()``.

A family registers itself with the :func:`register` decorator in its own module; the shared
test suite parametrises over :func:`names`, so a family is tested everywhere the moment it
is registered.
"""

from __future__ import annotations

import difflib
import inspect
from pathlib import Path
from typing import Any, Callable, TypeVar

import torch

from ..errors import ModelFileError, UnknownNameError
from .base import Energy, check_file_dict

_FAMILIES: dict[str, type[Energy]] = {}
E = TypeVar("E", bound=type[Energy])


def register(name: str) -> Callable[[E], E]:
    """Class decorator registering an :class:`Energy` subclass under ``name``."""

    def decorate(cls: E) -> E:
        if name in _FAMILIES and _FAMILIES[name] is not cls:
            raise ValueError(f"energy family {name!r} is already registered to {_FAMILIES[name].__name__}")
        if not hasattr(cls, "properties"):
            raise TypeError(f"{cls.__name__} must declare class-level `properties`")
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
    """The keyword options of family ``name`` with their defaults."""
    sig = inspect.signature(family(name).__init__)
    return {
        p.name: p.default
        for p in sig.parameters.values()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    }


def make(name: str, dim: int, **kwargs: Any) -> Energy:
    """Build energy family ``name`` in dimension ``dim`` with keyword ``options``.

    Example:
        >>> V = make("ref", 2, hidden=(10, 10), terms=5)
    """
    cls = family(name)
    valid = options(name)
    unknown = sorted(set(kwargs) - set(valid) - {"dtype"})
    if unknown:
        raise UnknownNameError(
            f"energy {name!r} has no option(s) {unknown}; valid options are {sorted(valid)} (and dtype)"
        )
    return cls(dim, **kwargs)


def from_file_dict(obj: dict[str, Any], path: str | Path = "<dict>") -> Energy:
    """Rebuild an energy from the dict written by :meth:`Energy.to_file_dict`."""
    import json

    obj = check_file_dict(obj, path)
    dtype = getattr(torch, obj["dtype"])
    energy = make(obj["family"], obj["dim"], dtype=dtype, **json.loads(obj["config_json"]))
    try:
        energy.load_state_dict(obj["state_dict"])
    except RuntimeError as exc:
        raise ModelFileError(f"weights in {path} do not fit energy {obj['family']!r}: {exc}") from exc
    return energy


def load_energy(path: str | Path) -> Energy:
    """Load an energy saved with :meth:`Energy.save` (``torch.load(..., weights_only=True)``)."""
    path = Path(path)
    if not path.exists():
        raise ModelFileError(f"no energy file at {path}")
    obj = torch.load(path, weights_only=True, map_location="cpu")
    return from_file_dict(obj, path)

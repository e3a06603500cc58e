"""The declared options of an energy family: one declaration, four uses.

A family lists its keyword options once, as ``option_spec`` (a tuple of the classes below).
That declaration is the only source of

* the defaults, :func:`lyapcert.energies.options`;
* validation, done by the :class:`~lyapcert.energies.Energy` base class before the family
  builds anything: a value of the wrong type or out of range raises
  :class:`~lyapcert.errors.InvalidInputError` naming the family, the option, what it expects
  and the value received; an unknown name raises :class:`~lyapcert.errors.UnknownNameError`
  listing the valid ones;
* the recorded ``config`` (plain JSON values: ``int``, ``float``, ``str``, lists of ``int``),
  which the model files and ``summary.json`` store;
* rebuilding from a file, :func:`lyapcert.energies.from_file_dict`.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import InvalidInputError, UnknownNameError


def _is_integer(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _is_real(value: Any) -> bool:
    return _is_integer(value) or isinstance(value, (float, np.floating))


@dataclasses.dataclass(frozen=True)
class Option(ABC):
    """One keyword option: its name, its default and what it accepts."""

    name: str
    default: Any

    def __post_init__(self) -> None:
        if not self.accepts(self.default):
            raise TypeError(f"the default of option {self.name!r} is not {self.expects}: {self.default!r}")

    @property
    @abstractmethod
    def expects(self) -> str:
        """What the option accepts, as the error message says it (``"an integer >= 1"``)."""

    @abstractmethod
    def accepts(self, value: Any) -> bool:
        """Whether ``value`` is acceptable."""

    @abstractmethod
    def normalise(self, value: Any) -> Any:
        """An acceptable ``value`` as the JSON value recorded in ``config``."""


@dataclasses.dataclass(frozen=True)
class Integer(Option):
    """An integer ``>= minimum`` (a ``bool`` or a float such as ``2.0`` is not an integer)."""

    minimum: int = 1

    @property
    def expects(self) -> str:
        return f"an integer >= {self.minimum}"

    def accepts(self, value: Any) -> bool:
        return _is_integer(value) and value >= self.minimum

    def normalise(self, value: Any) -> int:
        return int(value)


@dataclasses.dataclass(frozen=True)
class Real(Option):
    """A finite number, optionally bounded: ``above`` / ``at_least`` from below, ``below`` /
    ``at_most`` from above (strict and non-strict bounds)."""

    above: float | None = None
    at_least: float | None = None
    below: float | None = None
    at_most: float | None = None

    @property
    def expects(self) -> str:
        low = ("(", ">", self.above) if self.above is not None else ("[", ">=", self.at_least)
        high = (")", "<", self.below) if self.below is not None else ("]", "<=", self.at_most)
        if low[2] is not None and high[2] is not None:
            return f"a number in {low[0]}{low[2]:g}, {high[2]:g}{high[0]}"
        bound = low if low[2] is not None else high if high[2] is not None else None
        return "a finite number" + (f" {bound[1]} {bound[2]:g}" if bound else "")

    def accepts(self, value: Any) -> bool:
        if not (_is_real(value) and math.isfinite(value)):
            return False
        return (
            (self.above is None or value > self.above)
            and (self.at_least is None or value >= self.at_least)
            and (self.below is None or value < self.below)
            and (self.at_most is None or value <= self.at_most)
        )

    def normalise(self, value: Any) -> float:
        return float(value)


@dataclasses.dataclass(frozen=True)
class Widths(Option):
    """Hidden-layer widths: a list or tuple of integers ``>= 1``, empty unless ``non_empty``."""

    non_empty: bool = False

    @property
    def expects(self) -> str:
        return f"a {'non-empty ' if self.non_empty else ''}list of integers >= 1 (layer widths)"

    def accepts(self, value: Any) -> bool:
        if not isinstance(value, (list, tuple)) or (self.non_empty and not value):
            return False
        return all(_is_integer(w) and w >= 1 for w in value)

    def normalise(self, value: Any) -> list[int]:
        return [int(w) for w in value]


@dataclasses.dataclass(frozen=True)
class Choice(Option):
    """One of a fixed set of strings."""

    choices: tuple[str, ...] = ()

    @property
    def expects(self) -> str:
        return "one of " + ", ".join(repr(c) for c in self.choices)

    def accepts(self, value: Any) -> bool:
        return isinstance(value, str) and value in self.choices

    def normalise(self, value: Any) -> str:
        return str(value)


def defaults(spec: Sequence[Option]) -> dict[str, Any]:
    """The default ``config`` of a family: ``{name: default}`` in declaration order."""
    return {opt.name: opt.normalise(opt.default) for opt in spec}


def resolve(spec: Sequence[Option], family: str, given: Mapping[str, Any]) -> dict[str, Any]:
    """The ``config`` for the keyword options ``given`` to ``family``: every declared option,
    in declaration order, given or defaulted, normalised to its JSON value.

    Raises:
        UnknownNameError: ``given`` names an option that ``spec`` does not declare.
        InvalidInputError: a value is not what its option accepts.
    """
    unknown = sorted(set(given) - {opt.name for opt in spec})
    if unknown:
        valid = sorted(opt.name for opt in spec)
        raise UnknownNameError(f"energy {family!r} has no option(s) {unknown}; valid options are {valid} (and dtype)")
    config = {}
    for opt in spec:
        value = given.get(opt.name, opt.default)
        if not opt.accepts(value):
            raise InvalidInputError(f"option {opt.name!r} of {family!r} expects {opt.expects}, got {value!r}")
        config[opt.name] = opt.normalise(value)
    return config

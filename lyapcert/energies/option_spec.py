"""The declared options of an energy family: one declaration, four uses.

A family lists its keyword options once, as ``option_spec`` (a tuple of the classes below).
That declaration is the only source of

* the defaults, :func:`lyapcert.energies.options`;
* validation, done by the :class:`~lyapcert.energies.Energy` base class before the family
  builds anything: a value of the wrong type or out of range raises
  :class:`~lyapcert.errors.InvalidInputError` naming the family, the option, what it expects
  and the value received; an unknown name raises :class:`~lyapcert.errors.UnknownNameError`
  listing the valid ones;
* the upper bound of every option that sizes memory (a degree, a number of terms or units,
  layer widths): the option declares what it allocates (:class:`Size`, float64 entries as a
  function of the dimension and the options), and a value whose allocation exceeds
  :data:`MAX_ENTRIES` is refused before anything is built, naming the largest value the
  dimension allows and why (SOS ``degree=1000`` in 2-D asked for 5 * 10^5 monomials and a
  Gram matrix of 2.5 * 10^11 entries: it hung instead of failing);
* the recorded ``config`` (plain JSON values: ``int``, ``float``, ``str``, lists of ``int``),
  which the model files and ``summary.json`` store;
* rebuilding from a file, :func:`lyapcert.energies.from_file_dict`.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import InvalidInputError, UnknownNameError


def _is_integer(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _is_real(value: Any) -> bool:
    return _is_integer(value) or isinstance(value, (float, np.floating))


#: The most float64 entries one sizing option may allocate (80 MB; training holds about four
#: times that: the weights, their gradients and Adam's two moments).
MAX_ENTRIES = 10**7
#: The most hidden layers a :class:`Widths` option accepts (each layer is a step of every
#: forward pass, of autograd's tape and of the interval compiler's expression).
MAX_LAYERS = 64


@dataclasses.dataclass(frozen=True)
class Size:
    """What a sizing option allocates: ``entries(dim, config)`` float64 numbers (weights,
    buffers, matrices built from them), for ``config`` the family's resolved options; ``what``
    says which, as the error message gives it. ``entries`` must increase with the option."""

    entries: Callable[[int, Mapping[str, Any]], int]
    what: str


def _size_issue(opt: "Option", size: "Size | None", family: str, dim: int, config: Mapping[str, Any]) -> str | None:
    """The one-line refusal of ``config[opt.name]`` when its allocation exceeds :data:`MAX_ENTRIES`."""
    if size is None:
        return None
    value = config[opt.name]
    entries = size.entries(dim, config)
    if entries <= MAX_ENTRIES:
        return None
    why = f"{size.what}: {entries:.3g} float64 entries, above the {MAX_ENTRIES:.0e} (80 MB) one option may allocate"
    if not isinstance(value, int):
        return (f"option {opt.name!r} of {family!r} in {dim}-D is too large ({why}), got {value!r}; use fewer or "
                f"narrower layers")
    lo, hi = getattr(opt, "minimum", 1), value  # entries(lo) may fit, entries(hi) does not
    if size.entries(dim, {**config, opt.name: lo}) > MAX_ENTRIES:
        return f"option {opt.name!r} of {family!r} in {dim}-D: no value fits ({why} at {opt.name}={lo}), got {value!r}"
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if size.entries(dim, {**config, opt.name: mid}) <= MAX_ENTRIES else (lo, mid)
    return f"option {opt.name!r} of {family!r} in {dim}-D is at most {lo} ({why}), got {value!r}"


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

    def size_issue(self, family: str, dim: int, config: Mapping[str, Any]) -> str | None:
        """Why this option's value in ``config`` allocates too much in ``dim`` dimensions
        (None: it fits, or the option sizes nothing)."""
        return _size_issue(self, getattr(self, "size", None), family, dim, config)


@dataclasses.dataclass(frozen=True)
class Integer(Option):
    """An integer ``>= minimum`` (a ``bool`` or a float such as ``2.0`` is not an integer);
    ``size``: what it allocates, which bounds it from above (see :class:`Size`)."""

    minimum: int = 1
    size: Size | None = None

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
    """Hidden-layer widths: a list or tuple of at most :data:`MAX_LAYERS` integers ``>= 1``,
    empty unless ``non_empty``; ``size``: what the layers allocate (see :class:`Size`)."""

    non_empty: bool = False
    size: Size | None = None

    @property
    def expects(self) -> str:
        return f"a {'non-empty ' if self.non_empty else ''}list of integers >= 1 (layer widths, at most {MAX_LAYERS} layers)"

    def accepts(self, value: Any) -> bool:
        if not isinstance(value, (list, tuple)) or (self.non_empty and not value) or len(value) > MAX_LAYERS:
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


def resolve(spec: Sequence[Option], family: str, given: Mapping[str, Any], dim: int | None = None) -> dict[str, Any]:
    """The ``config`` for the keyword options ``given`` to ``family``: every declared option,
    in declaration order, given or defaulted, normalised to its JSON value; with ``dim``,
    every sizing option's allocation in ``dim`` dimensions checked against :data:`MAX_ENTRIES`.

    Raises:
        UnknownNameError: ``given`` names an option that ``spec`` does not declare.
        InvalidInputError: a value is not what its option accepts, or allocates too much.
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
    # the options given first: of two that size the same tensors (REF's hidden and terms), the one set is named
    for opt in sorted(spec, key=lambda o: o.name not in given) if dim is not None else ():
        issue = opt.size_issue(family, dim, config)
        if issue:
            raise InvalidInputError(issue)
    return config

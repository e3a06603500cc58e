"""Declared options: every keyword option of a public function (or of an energy family) is
declared once, here in one vocabulary, and validated, documented and exposed from that one
declaration.

An option is one of the classes below (:class:`Integer`, :class:`Real`, :class:`Flag`,
:class:`Choice`, :class:`Widths`, :class:`Strings`, :class:`Text`, :class:`Settings`), with its
``name``, its ``default``, what it accepts (bounds, open or closed; the choices; ``optional``:
``None`` accepted too) and a one-line ``help``; an option that sizes memory also declares what it
allocates (:class:`Size`) or a ``maximum``. A function lists its options as a tuple of them
(``AUDIT_OPTIONS``, ``CERTIFY_OPTIONS``, ... and each energy family's ``option_spec``) and
calls :func:`validate` on what it was given. That declaration is the only source of

* the defaults (:func:`defaults`; the defaults a report records in its ``settings``);
* the checks: ``validate`` refuses, in one line naming the option, what it expects and what it
  got, a value of the wrong type (a ``bool`` is never a number, ``2.0`` is not an integer), out
  of range, or not finite (NaN and infinities are refused unless the option declares
  ``finite=False``), with :class:`~lyapcert.errors.InvalidInputError`; an unknown name (or a
  misspelled choice) with :class:`~lyapcert.errors.UnknownNameError`, listing the valid names;
* the command line's flags, help and defaults (:mod:`lyapcert.cli.declared`);
* the documentation's option tables (``docs/hooks/option_tables.py``).

Rules between options (``far_factor_max >= far_factor``) and rules against the problem (``r_min``
less than the box's radius, :mod:`lyapcert.verify.core.excluded_ball`) stay with the function,
after ``validate``.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .errors import InvalidInputError, UnknownNameError

#: The most float64 entries one sizing option may allocate (80 MB; training holds about four
#: times that: the weights, their gradients and Adam's two moments).
MAX_ENTRIES = 10**7
#: The most hidden layers a :class:`Widths` option accepts (each layer is a step of every
#: forward pass, of autograd's tape and of the interval compiler's expression).
MAX_LAYERS = 64
#: How many characters of a refused value an error message shows.
SHOWN = 40


def is_integer(value: Any) -> bool:
    """An ``int`` or numpy integer, not a ``bool``."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_real(value: Any) -> bool:
    """An integer (not a ``bool``) or a Python / numpy float."""
    return is_integer(value) or isinstance(value, (float, np.floating))


def as_float(value: Any) -> float | None:
    """A real ``value`` as a float (None: not a real number, or an integer beyond float64)."""
    if not is_real(value):
        return None
    try:
        return float(value)
    except OverflowError:
        return None


def shown(value: Any) -> str:
    """``repr(value)``, cut to :data:`SHOWN` characters."""
    text = repr(value)
    return text if len(text) <= SHOWN else text[: SHOWN - 3] + "..."


@dataclasses.dataclass(frozen=True)
class Size:
    """What a sizing option allocates: ``entries(dim, config)`` float64 numbers (weights,
    buffers, matrices built from them), for ``config`` the resolved options; ``what`` says
    which, as the error message gives it. ``entries`` must increase with the option."""

    entries: Callable[[int, Mapping[str, Any]], int]
    what: str


def _size_issue(opt: Option, size: Size | None, owner: str, dim: int, config: Mapping[str, Any]) -> str | None:
    """The one-line refusal of ``config[opt.name]`` when its allocation exceeds :data:`MAX_ENTRIES`."""
    if size is None:
        return None
    value = config[opt.name]
    entries = size.entries(dim, config)
    if entries <= MAX_ENTRIES:
        return None
    why = f"{size.what}: {entries:.3g} float64 entries, above the {MAX_ENTRIES:.0e} (80 MB) one option may allocate"
    if not isinstance(value, int):
        return (
            f"option {opt.name!r} of {owner} in {dim}-D is too large ({why}), got {value!r}; use fewer or "
            f"narrower layers"
        )
    lo, hi = getattr(opt, "minimum", 1), value  # entries(lo) may fit, entries(hi) does not
    if size.entries(dim, {**config, opt.name: lo}) > MAX_ENTRIES:
        return f"option {opt.name!r} of {owner} in {dim}-D: no value fits ({why} at {opt.name}={lo}), got {value!r}"
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if size.entries(dim, {**config, opt.name: mid}) <= MAX_ENTRIES else (lo, mid)
    return f"option {opt.name!r} of {owner} in {dim}-D is at most {lo} ({why}), got {value!r}"


@dataclasses.dataclass(frozen=True)
class Option(ABC):
    """One keyword option: its name, its default, a one-line help and what it accepts
    (``optional``: ``None`` as well, which the option's help says the meaning of)."""

    name: str
    default: Any
    help: str = dataclasses.field(default="", kw_only=True)
    optional: bool = dataclasses.field(default=False, kw_only=True)
    #: The refusal's words when they are shared with a check outside the declarations (``r_min``:
    #: the same line from every verifier), else ``option NAME of OWNER expects ...``.
    refused: str = dataclasses.field(default="", kw_only=True)

    #: The option's type, as the documentation's tables name it.
    kind = "value"

    def __post_init__(self) -> None:
        if not self.accepts(self.default):
            raise TypeError(f"the default of option {self.name!r} is not {self.expects}: {self.default!r}")

    @property
    def expects(self) -> str:
        """What the option accepts, as the error message says it (``"an integer >= 1"``)."""
        return self.describe() + (" or None" if self.optional else "")

    @abstractmethod
    def describe(self) -> str:
        """What the option accepts besides ``None``."""

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` is acceptable."""
        return (self.optional and value is None) or self.admits(value)

    @abstractmethod
    def admits(self, value: Any) -> bool:
        """Whether ``value`` (not ``None``) is acceptable."""

    def normalise(self, value: Any) -> Any:
        """An acceptable ``value`` as the JSON value an energy records in its ``config``."""
        return value

    def misspelled(self, value: Any) -> bool:
        """Whether refusing ``value`` is an unknown name (:class:`UnknownNameError`)."""
        return False

    def size_issue(self, owner: str, dim: int, config: Mapping[str, Any]) -> str | None:
        """Why this option's value in ``config`` allocates too much in ``dim`` dimensions
        (None: it fits, or the option sizes nothing)."""
        return _size_issue(self, getattr(self, "size", None), owner, dim, config)


@dataclasses.dataclass(frozen=True)
class Integer(Option):
    """An integer in ``[minimum, maximum]`` (a ``bool`` or a float such as ``2.0`` is not an
    integer); ``size``: what it allocates, which bounds it from above (see :class:`Size`);
    ``why``: what ``maximum`` protects (memory, time), as the command line says it."""

    minimum: int = 1
    maximum: int | None = None
    size: Size | None = None
    why: str = ""

    kind = "int"

    def describe(self) -> str:
        if self.maximum is not None:
            return f"an integer in [{self.minimum}, {self.maximum}]"
        return f"an integer >= {self.minimum}"

    def admits(self, value: Any) -> bool:
        return is_integer(value) and value >= self.minimum and (self.maximum is None or value <= self.maximum)

    def normalise(self, value: Any) -> Any:
        return None if value is None else int(value)


#: Largest seed of a random generator (numpy's and torch's take any value up to 2^32 - 1).
MAX_SEED = 2**32 - 1
#: What :data:`MAX_SEED` protects, as the messages say it.
SEED_RANGE = "the random generators' seed range"


def seed_option(help: str = "of the random samples") -> Integer:
    """The ``seed`` option of a verification function: an integer in ``[0, MAX_SEED]``,
    default 0 (declared once here for every function that takes one)."""
    return Integer("seed", 0, minimum=0, maximum=MAX_SEED, why=SEED_RANGE, help=help)


@dataclasses.dataclass(frozen=True)
class Real(Option):
    """A number, optionally bounded: ``above`` / ``at_least`` from below, ``below`` /
    ``at_most`` from above (strict and non-strict bounds); finite unless ``finite=False``
    (NaN is never accepted)."""

    above: float | None = None
    at_least: float | None = None
    below: float | None = None
    at_most: float | None = None
    finite: bool = True

    kind = "float"

    def describe(self) -> str:
        what = "a finite number" if self.finite else "a number (inf allowed)"
        low = ("(", ">", self.above) if self.above is not None else ("[", ">=", self.at_least)
        high = (")", "<", self.below) if self.below is not None else ("]", "<=", self.at_most)
        if low[2] is not None and high[2] is not None:
            return f"a {'' if self.finite else 'non-NaN '}number in {low[0]}{low[2]:g}, {high[2]:g}{high[0]}"
        bound = low if low[2] is not None else high if high[2] is not None else None
        return what + (f" {bound[1]} {bound[2]:g}" if bound else "")

    def admits(self, value: Any) -> bool:
        v = as_float(value)
        if v is None or math.isnan(v) or (self.finite and not math.isfinite(v)):
            return False
        return (
            (self.above is None or v > self.above)
            and (self.at_least is None or v >= self.at_least)
            and (self.below is None or v < self.below)
            and (self.at_most is None or v <= self.at_most)
        )

    def normalise(self, value: Any) -> Any:
        return None if value is None else float(value)


@dataclasses.dataclass(frozen=True)
class Flag(Option):
    """``True`` or ``False`` (a ``bool`` or numpy bool; ``1`` is not a flag)."""

    kind = "bool"

    def describe(self) -> str:
        return "True or False"

    def admits(self, value: Any) -> bool:
        return isinstance(value, (bool, np.bool_))

    def normalise(self, value: Any) -> Any:
        return None if value is None else bool(value)


@dataclasses.dataclass(frozen=True)
class Choice(Option):
    """One of a fixed set of values: strings, or ``True`` / ``False`` and strings such as
    ``"auto"`` (a bool choice matches only a bool: ``1`` is not ``True``); ``names``: the
    choices are names, and a string that is none of them is an unknown name
    (:class:`~lyapcert.errors.UnknownNameError`, as for a misspelled route)."""

    choices: tuple[Any, ...] = ()
    names: bool = False

    kind = "choice"

    def describe(self) -> str:
        return "one of " + ", ".join(repr(c) for c in self.choices)

    def admits(self, value: Any) -> bool:
        if isinstance(value, (bool, np.bool_)):
            return any(isinstance(c, bool) and c == bool(value) for c in self.choices)
        return isinstance(value, str) and any(isinstance(c, str) and c == value for c in self.choices)

    def misspelled(self, value: Any) -> bool:
        return self.names and isinstance(value, str)


@dataclasses.dataclass(frozen=True)
class Widths(Option):
    """Hidden-layer widths: a list or tuple of at most :data:`MAX_LAYERS` integers ``>= 1``,
    empty unless ``non_empty``; ``size``: what the layers allocate (see :class:`Size`)."""

    non_empty: bool = False
    size: Size | None = None

    kind = "sequence"

    def describe(self) -> str:
        return (
            f"a {'non-empty ' if self.non_empty else ''}list of integers >= 1 "
            f"(layer widths, at most {MAX_LAYERS} layers)"
        )

    def admits(self, value: Any) -> bool:
        if not isinstance(value, (list, tuple)) or (self.non_empty and not value) or len(value) > MAX_LAYERS:
            return False
        return all(is_integer(w) and w >= 1 for w in value)

    def normalise(self, value: Any) -> Any:
        return None if value is None else [int(w) for w in value]


@dataclasses.dataclass(frozen=True)
class Strings(Option):
    """A list or tuple of strings (``single``: one string is accepted too, as a list of one)."""

    single: bool = False

    kind = "sequence"

    def describe(self) -> str:
        return "a list of strings" + (" or one string" if self.single else "")

    def admits(self, value: Any) -> bool:
        if isinstance(value, str):
            return self.single
        return isinstance(value, (list, tuple)) and all(isinstance(s, str) for s in value)


@dataclasses.dataclass(frozen=True)
class Text(Option):
    """A string (what more it must be, e.g. a C identifier, its function checks)."""

    kind = "str"

    def describe(self) -> str:
        return "a string"

    def admits(self, value: Any) -> bool:
        return isinstance(value, str)


@dataclasses.dataclass(frozen=True)
class Settings(Option):
    """A dict of settings passed on to another library (string keys; the values are its own)."""

    kind = "mapping"

    def describe(self) -> str:
        return "a dict with string keys"

    def admits(self, value: Any) -> bool:
        return isinstance(value, Mapping) and all(isinstance(k, str) for k in value)


def by_name(declarations: Sequence[Option]) -> dict[str, Option]:
    """``{name: option}`` in declaration order."""
    return {opt.name: opt for opt in declarations}


def defaults(declarations: Sequence[Option], normalise: bool = True) -> dict[str, Any]:
    """``{name: default}`` in declaration order (``normalise``: as recorded JSON values)."""
    return {opt.name: opt.normalise(opt.default) if normalise else opt.default for opt in declarations}


def refusal(opt: Option, value: Any, owner: str) -> Exception:
    """The one-line error refusing ``value`` for ``opt`` of ``owner``."""
    error = UnknownNameError if opt.misspelled(value) else InvalidInputError
    if opt.refused:
        return error(f"{opt.refused}, got {shown(value)}")
    return error(f"option {opt.name!r} of {owner} expects {opt.expects}, got {shown(value)}")


def validate(
    declarations: Sequence[Option],
    given: Mapping[str, Any],
    owner: str,
    *,
    normalise: bool = False,
    dim: int | None = None,
) -> dict[str, Any]:
    """The resolved options: every declared option, in declaration order, as given or its
    default (``normalise``: as its JSON value; otherwise the value as given, which a report
    records); with ``dim``, every sizing option's allocation in ``dim`` dimensions checked
    against :data:`MAX_ENTRIES`. ``owner`` names the function (``"certify"``) in the errors.

    Raises:
        UnknownNameError: ``given`` names an option that is not declared (the valid names are
            listed), or a misspelled choice.
        InvalidInputError: a value is not what its option accepts, or allocates too much.
    """
    unknown = sorted(set(given) - {opt.name for opt in declarations})
    if unknown:
        valid = sorted(opt.name for opt in declarations)
        raise UnknownNameError(f"unknown {owner} option(s) {unknown}; valid options: {valid}")
    config = {}
    for opt in declarations:
        value = given.get(opt.name, opt.default)
        if not opt.accepts(value):
            raise refusal(opt, value, owner)
        config[opt.name] = opt.normalise(value) if normalise else value
    if dim is not None:
        # the options given first: of two that size the same tensors (REF's hidden and terms), the one set is named
        for opt in sorted(declarations, key=lambda o: o.name not in given):
            issue = opt.size_issue(owner, dim, config)
            if issue:
                raise InvalidInputError(issue)
    return config

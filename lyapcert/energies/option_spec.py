"""The declared options of an energy family: one declaration, four uses.

The vocabulary (:class:`Integer`, :class:`Real`, :class:`Choice`, :class:`Widths`, :class:`Size`) is
:mod:`lyapcert.options`, the one mechanism every public function with options validates through;
this module re-exports it and adds the energies' :func:`resolve`.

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

from collections.abc import Mapping, Sequence
from typing import Any

from ..errors import UnknownNameError

# re-exported: the families declare their options with them
from ..options import (  # noqa: F401
    MAX_ENTRIES,
    MAX_LAYERS,
    Choice,
    Flag,
    Integer,
    Option,
    Real,
    Size,
    Widths,
    defaults,
    validate,
)


def resolve(spec: Sequence[Option], family: str, given: Mapping[str, Any], dim: int | None = None) -> dict[str, Any]:
    """The ``config`` for the keyword options ``given`` to ``family``: every declared option,
    in declaration order, given or defaulted, normalised to its JSON value; with ``dim``,
    every sizing option's allocation in ``dim`` dimensions checked against :data:`MAX_ENTRIES`
    (:func:`lyapcert.options.validate`).

    Raises:
        UnknownNameError: ``given`` names an option that ``spec`` does not declare.
        InvalidInputError: a value is not what its option accepts, or allocates too much.
    """
    unknown = sorted(set(given) - {opt.name for opt in spec})
    if unknown:
        valid = sorted(opt.name for opt in spec)
        raise UnknownNameError(f"energy {family!r} has no option(s) {unknown}; valid options are {valid} (and dtype)")
    return validate(spec, given, repr(family), normalise=True, dim=dim)

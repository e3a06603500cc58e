"""Command-line flags built from declared options (:mod:`lyapcert.options`): the flag's type
(its bounds), default and help come from the function's declaration, so that the defaults of
``lyapcert audit`` and ``lyapcert export`` are written once, where the function declares them."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from ..options import Flag, Integer, Option, Real, Text
from .common import MAX_COUNT, count, nonnegative, positive


def parser_type(opt: Option) -> Callable[[str], Any]:
    """The argparse type of ``opt``'s flag: an integer in its declared bounds, a number > 0 or
    >= 0, or a string."""
    if isinstance(opt, Integer):
        return count(opt.minimum, MAX_COUNT if opt.maximum is None else opt.maximum, opt.why)
    if isinstance(opt, Real) and opt.above == 0 and opt.at_least is None and opt.below is None and opt.at_most is None:
        return positive
    if isinstance(opt, Real) and opt.at_least == 0 and opt.above is None and opt.below is None and opt.at_most is None:
        return nonnegative
    if isinstance(opt, Text):
        return str
    raise TypeError(f"option {opt.name!r} ({type(opt).__name__}) has no command-line type; give type=")


def declared_maximum(opt: Option) -> int:
    """The ``maximum`` of the integer option ``opt``; TypeError if it declares none."""
    if not isinstance(opt, Integer) or opt.maximum is None:
        raise TypeError(f"option {opt.name!r} ({type(opt).__name__}) declares no integer maximum")
    return opt.maximum


def add_declared(p: argparse.ArgumentParser, flag: str, opt: Option, **overrides: Any) -> argparse.Action:
    """``p.add_argument(flag, ...)`` with ``opt``'s type, default and help (``overrides``: what the
    command line says otherwise, e.g. the help of ``--certify-time``, which bounds several proofs).

    A :class:`~lyapcert.options.Flag` is a switch with no value: ``--no-NAME`` turns a flag
    declared ``True`` off (``store_false`` into ``NAME``), any other spelling turns a flag
    declared ``False`` on; the other pairings are refused (TypeError), as a switch that could
    only set the default would do nothing."""
    kwargs: dict[str, Any] = {"default": opt.default, "help": opt.help}
    kwargs.update(overrides)
    if isinstance(opt, Flag):
        off = flag.startswith("--no-")
        if off != bool(opt.default):
            raise TypeError(f"flag {flag} of option {opt.name!r} (default {opt.default!r}) would only set the default")
        return p.add_argument(flag, dest=opt.name, action="store_false" if off else "store_true", **kwargs)
    if "type" not in kwargs:
        kwargs["type"] = parser_type(opt)
    return p.add_argument(flag, **kwargs)

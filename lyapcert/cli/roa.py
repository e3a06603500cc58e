"""``lyapcert roa SYSTEM | --field FILE --box ...``: a certified region of attraction of a given system.

Fits a Lyapunov function of the given field (a system of :mod:`lyapcert.given.systems` by
name, or a ``casadi.Function`` saved with ``Function.save`` and its box) with
:func:`lyapcert.fit_certificate`, proves its largest sublevel set
(:func:`~lyapcert.verify.largest_sublevel`) and writes the folder ``--out`` (``energy.pt``,
``field.casadi``, ``sublevel.json``, ``fit.json``: :class:`~lyapcert.given.result.GivenFit`).
Every option of ``fit_certificate`` is a flag (its declaration gives the type, default and
help); ``--time-limit`` and ``--max-boxes`` bound the proof. Exit status 1: no sublevel set
was certified (the folder is written all the same, with the verdict).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..errors import InvalidInputError
from ..given.fit import FIT_OPTIONS, fit_certificate
from ..options import Choice, Settings, Widths, by_name
from ..verify.sublevel.proof import SUBLEVEL_OPTIONS
from .common import box_bounds, check_out_dir, key_value, widths
from .declared import add_declared

HELP = "fit a Lyapunov function of a given system and certify its largest sublevel set (a region of attraction)"
DESCRIPTION = (
    "Fit a certificate (a registered energy family or a plain tanh network) to a given field x' = f(x) on the "
    "simulated cost-to-go, then prove its largest sublevel set in the box by interval branch and bound; writes the "
    "energy, the field, the report (bound to both) and a summary into --out."
)
#: The proof's options given as flags of their own.
PROOF_FLAGS = ("time_limit", "max_boxes")


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("system", nargs="?", default=None, metavar="SYSTEM", help="a system name (lyapcert.given.systems)")
    p.add_argument("--field", type=Path, default=None, help="a casadi.Function file (Function.save) instead of SYSTEM")
    p.add_argument(
        "--box", type=box_bounds, default=None, help="lo1,...,lon,hi1,...,hin (default: the system's own domain)"
    )
    p.add_argument("--out", type=Path, required=True, help="the folder to write (replaced if it holds a fit)")
    for opt in FIT_OPTIONS:
        flag = "--" + opt.name.replace("_", "-")
        if isinstance(opt, Choice):
            add_declared(p, flag, opt, type=str, choices=list(opt.choices))
        elif isinstance(opt, Widths):
            add_declared(p, flag, opt, type=widths, default=",".join(map(str, opt.default)))
        elif isinstance(opt, Settings) and opt.name == "energy_options":
            p.add_argument(
                "--energy-option", dest="energy_options", type=key_value, action="append", default=[],
                metavar="KEY=VALUE", help="an option of the energy family (repeat; VALUE in JSON)",
            )  # fmt: skip
        elif not isinstance(opt, Settings):
            add_declared(p, flag, opt)
    proof = by_name(SUBLEVEL_OPTIONS)
    for name in PROOF_FLAGS:
        add_declared(p, "--" + name.replace("_", "-"), proof[name], help=f"the proof's {proof[name].help}")


def run(args: argparse.Namespace) -> int:
    """Handler of ``lyapcert roa``; returns the exit status."""
    check_out_dir(args.out)
    field: Any = _field(args)
    domain = None
    if args.box is not None:
        half = len(args.box) // 2
        domain = (args.box[:half], args.box[half:])
    options = {o.name: getattr(args, o.name) for o in FIT_OPTIONS if not isinstance(o, Settings)}
    options["hidden"] = widths(args.hidden) if isinstance(args.hidden, str) else args.hidden
    options["energy_options"] = dict(args.energy_options)
    options["proof"] = {name: getattr(args, name) for name in PROOF_FLAGS}
    result = fit_certificate(field, domain, **options)
    result.save(args.out, overwrite=True)
    rep = result.report
    print(f"system {result.system}, energy {options['energy']}: {rep.verdict}")
    if rep.certified and rep.volume is not None:
        v = rep.volume
        print(f"level c = {rep.c:.6g}; area {v['estimate']:.6g}, proved within [{v['lower']:.6g}, {v['upper']:.6g}]")
    print("seconds: " + ", ".join(f"{k} {s:.1f}" for k, s in result.timings.items()))
    print(f"wrote {args.out}")
    return 0 if rep.certified else 1


def _field(args: argparse.Namespace) -> Any:
    if (args.system is None) == (args.field is None):
        raise InvalidInputError("lyapcert roa needs exactly one of SYSTEM and --field FILE; got " + (
            "both" if args.system is not None else "neither"))  # fmt: skip
    if args.system is not None:
        return args.system
    if args.box is None:
        raise InvalidInputError("lyapcert roa --field FILE needs its box: --box lo1,...,lon,hi1,...,hin")
    import casadi as ca

    try:
        return ca.Function.load(str(args.field))
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "unreadable"
        raise InvalidInputError(
            f"--field {args.field} is not a casadi.Function file (Function.save): {first}"
        ) from None

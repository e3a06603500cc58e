"""``lyapcert verify-onnx MODEL.onnx PROPERTY.vnnlib [--timeout S]``: a VNN-LIB property, as VNN-COMP asks it.

Reads the network (:func:`~lyapcert.verify.from_onnx`, checked against ONNX Runtime on the
property's box) and the property (:mod:`lyapcert.verify.vnnlib.parse`), runs
:func:`~lyapcert.verify.vnnlib.proof.verify_onnx` and prints the result as VNN-COMP writes it:
``unsat``, ``sat`` followed by the counterexample ``((X_0 v) ... (Y_0 v) ...)``, ``unknown`` or
``timeout``; ``--result FILE`` also writes that text to FILE (atomically). One line on stderr
says how long it took, how many boxes were bounded and why. Exit status: 0 unsat, 1 sat, 3
unknown, 4 timeout, 2 an error in the files (one line on stderr).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..atomic import write_text
from ..options import by_name
from ..verify.vnnlib.proof import VERIFY_ONNX_OPTIONS, verify_onnx
from .declared import add_declared

#: The exit status of each answer.
EXIT = {"unsat": 0, "sat": 1, "unknown": 3, "timeout": 4}
OPTIONS = by_name(VERIFY_ONNX_OPTIONS)

HELP = "prove or refute a VNN-LIB property of an ONNX network (prints unsat / sat with a counterexample / ...)"
DESCRIPTION = (
    "Prove (unsat) or refute (sat, with a counterexample checked by ONNX Runtime, CasADi and an outward-rounded "
    "enclosure) a VNN-LIB property of an ONNX network by input-split branch and bound with sound interval, "
    "affine and mean-value bounds; unsat is a proof for the real-arithmetic function of the float64 weights. "
    "Prints VNN-COMP's result: unsat, sat and the X_i / Y_j values, unknown (exit 3) or timeout (exit 4)."
)


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", type=Path, metavar="MODEL.onnx", help="the network: one input (batch, n), one output")
    p.add_argument("property", type=Path, metavar="PROPERTY.vnnlib", help="the VNN-LIB 1.0 property (the unsafe set)")
    add_declared(p, "--timeout", OPTIONS["timeout"], metavar="S")
    p.add_argument("--result", type=Path, default=None, metavar="FILE", help="also write the result to FILE")
    for name in ("batch", "max_depth", "max_frontier", "attack_points", "seed"):
        add_declared(p, "--" + name.replace("_", "-"), OPTIONS[name])


def run(args: argparse.Namespace) -> int:
    """Handler of ``lyapcert verify-onnx``; returns the exit status (:data:`EXIT`)."""
    result = verify_onnx(
        args.model,
        args.property,
        timeout=args.timeout,
        batch=args.batch,
        max_depth=args.max_depth,
        max_frontier=args.max_frontier,
        attack_points=args.attack_points,
        seed=args.seed,
    )
    text = result.to_vnncomp()
    if args.result is not None:
        write_text(args.result, text)
    print(text, end="")
    print(
        f"{result.status} in {result.seconds:.1f} s, {result.boxes} boxes bounded, {result.open_boxes} open: "
        f"{result.reason}",
        file=sys.stderr,
    )
    return EXIT[result.status]

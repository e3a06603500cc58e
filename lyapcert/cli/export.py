"""``lyapcert export RUN_DIR --format c|onnx|casadi``: the learned field outside Python.

Loads the run ``RUN_DIR`` (:meth:`lyapcert.Run.load`) and writes, into ``--out`` (default ``RUN_DIR/export``):

* ``--format c``: ``NAME.c`` and ``NAME.h`` (CasADi's code generator; the entry point
  ``int NAME_eval(const double *x, double *f, double *V, double *gradV, double *Vdot)``) and
  ``NAME_metadata.json``;
* ``--format onnx``: ``NAME.onnx`` (float64; the metadata in its ``metadata_props``), which needs
  ``pip install "lyapcert[export]"``;
* ``--format casadi``: ``NAME.casadi`` (``casadi.Function.save``) and ``NAME.casadi.json``.

Every artefact takes and returns the data's own units (``f = scale * f_s((x - target) / scale)``,
``gradV = gradV_s / scale``; ``V`` and ``Vdot`` unchanged) and carries the model's metadata:
energy family, dimension, target, scale, valid input range, the sha256 of the weights and the
verdicts of ``lyapcert audit RUN [--certify [--global]]`` where they exist
(:mod:`lyapcert.export.metadata`).

Then, unless ``--no-check``, the artefact is evaluated on points in and around the data and
compared with the torch model (:mod:`lyapcert.export.check`; the C file is compiled with the
system C compiler for that, with ``--cflags``). The files are written and checked in a temporary
folder and moved into ``--out`` only when the check passed (or was not run): a failed build, a
failed check or an error leaves nothing behind. Each verdict in the metadata is bound to the
model by its hash (a report about other weights is marked stale, never "certified"). Exit
status: 0 when the check passed (or was not run), 1 when the artefact differs from the model
beyond its tolerance (nothing written), 2 on an error.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from ..errors import InvalidInputError
from ..export.exporter import EXPORT_OPTIONS, export_run
from ..export.metadata import summary_lines
from ..options import by_name
from ..run import Run
from .common import check_out_dir
from .declared import add_declared, declared_maximum

#: Most ``--check-points`` at parse time, and the memory the check's arrays may take: per point
#: the state, the artefact's and the model's ``f`` and ``gradV`` and their differences (about
#: ``6n + 4`` float64) and the field network's two widest activations.
MAX_CHECK_POINTS, CHECK_BYTES = declared_maximum(by_name(EXPORT_OPTIONS)["check_points"]), 2**30
#: The declared options of :func:`lyapcert.export.export_model`, which build the flags.
EXPORT = by_name(EXPORT_OPTIONS)


def check_points_fit(points: int, model) -> None:
    """InvalidInputError unless ``points`` check points of ``model`` fit in :data:`CHECK_BYTES`."""
    per_point = (6 * model.dim + 4 + 2 * max(model.config["hidden"], default=0)) * 8
    if points * per_point > CHECK_BYTES:
        raise InvalidInputError(
            f"--check-points {points} in {model.dim} dimensions needs about {points * per_point / 2**30:.1f} GiB for "
            f"the check's arrays ({per_point} bytes a point: the states, f and gradV of the artefact and of the model, "
            f"the field network's activations); give at most --check-points {CHECK_BYTES // per_point}"
        )


HELP = "write the learned field, V, gradV and Vdot as C source, ONNX or a CasADi file, checked against the model"
DESCRIPTION = (
    "Export a saved model in the data's units: C (CasADi's code generator), ONNX (torch.onnx, float64) or a "
    "serialised CasADi Function, each carrying the model's metadata (energy, dimension, target, scale, "
    "valid input, weights sha256, audit and certify verdicts), then check it against the torch model."
)


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "run_dir", type=Path, metavar="RUN_DIR", help="directory holding model.pt (as written by lyapcert fit)"
    )
    add_declared(p, "--format", EXPORT["format"], dest="export_format", metavar="FORMAT", type=str)
    p.add_argument("--out", type=Path, default=None, help="where to write the files (default RUN_DIR/export)")
    add_declared(p, "--name", EXPORT["name"])
    p.add_argument("--no-check", action="store_true", help="do not evaluate the artefact against the model")
    add_declared(p, "--check-points", EXPORT["check_points"])
    add_declared(
        p,
        "--cflags",
        EXPORT["cflags"],
        default=" ".join(EXPORT["cflags"].default),
        metavar="FLAGS",
        type=str,
        help="C compiler flags of the check (--format c); write --cflags=-O3 for flags that start with a dash",
    )


def run(args: argparse.Namespace) -> int:
    """Handler of ``lyapcert export``; returns the exit status."""
    if args.out is not None:
        check_out_dir(args.out)
    if not args.no_check:
        check_points_fit(args.check_points, Run.load(args.run_dir).model)  # before any work (the run loads in ms)
    result = export_run(
        args.run_dir,
        args.export_format,
        args.out,
        name=args.name,
        check=not args.no_check,
        check_points=args.check_points,
        cflags=shlex.split(args.cflags),
    )
    for line in summary_lines(result.metadata):
        print(line)
    for kind, path in result.paths.items():
        print(f"wrote {kind}: {path}")
    if result.check is None:
        print(result.note or "not checked (--no-check)")
        return 0
    c = result.check
    errors = ", ".join(f"{k} {v:.2e}" for k, v in c["max_relative_error"].items())
    verdict = "passed" if c["passed"] else "FAILED"
    print(
        f"check {verdict}: largest error against the torch model on {c['points']} points in and around the data, "
        f"relative to each quantity's scale (Vdot: its summands'): {errors} (tolerance {c['tolerance']:g})"
    )
    if not c["passed"]:
        print("nothing was written: the files of a failed check are removed (--no-check writes them unchecked)")
    return 0 if c["passed"] else 1

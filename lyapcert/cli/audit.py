"""``lyapcert audit RUN_DIR``: falsification audit of a saved model.

Loads the run ``RUN_DIR`` (:meth:`lyapcert.Run.load`: a run whose files disagree is refused,
naming the file), takes the audit box (:meth:`lyapcert.Run.default_domain`) from

1. ``--box lo1,...,lon,hi1,...,hin`` if given (model coordinates: scaled, target at 0; with
   ``--data-units`` in the data's units, converted with the run's ``scale`` and ``target``);
2. else the LASA shape named in the run's ``info["data"]``: the bounding box of its
   demonstrations (``--margin``, default 0.1) in data units, converted with the run's own
   ``scale`` and ``target``;
3. else the extent of the demonstrations saved in the run's info (``"data_box"``, model
   coordinates; every ``lyapcert fit`` run saves it), padded by ``--margin`` as in 2;
4. else a box saved in the run's info (``"domain"``, ``"bounding_box"`` or ``"box"``: ``{"lo": [...],
   "hi": [...]}`` or ``[lo, hi]``, model coordinates);
5. else it stops and asks for ``--box``.

Prints the text report and writes ``audit.json`` and (2-D) ``audit.png`` into ``RUN_DIR``
(or ``--out``; ``--figure-format pdf,svg`` for vector files). The figures are drawn in the
data's units with the demonstrations (:func:`demos_for_run`: the run's
``demonstrations.npz``, else the LASA shape or curated set the run names); for a run without
them, in the model's training coordinates. Exit status: 0 when no counterexample was found,
1 when some were, 2 on an error.

``--certify`` then runs the interval branch-and-bound proof (:func:`lyapcert.verify.certify`)
on the same box minus a ball of radius ``--certify-r-min`` (a fraction of the box diameter,
default 0.01), prints its report and writes ``certificate.json`` (and, in 2-D,
``certificate.png``); its counterexamples also make the exit status 1. ``--dask ADDRESS``
evaluates its boxes on the workers of that Dask scheduler (:mod:`lyapcert.verify.boxproof.distributed`:
the same verdict as without it). ``--certify --global``
then proves global asymptotic stability on all of ``R^n`` (:func:`lyapcert.verify.certify_global`),
prints the obligations and writes ``global_certificate.json``; a refuted obligation makes the
exit status 1. For lyapcert's projected field, ``--certify`` first tries that global proof
(with ``--global``, the one made there) as a route: a proved global certificate certifies the
box without a search (:mod:`lyapcert.verify.boxproof.route`), and one line says which route
proved what; ``--no-global-route`` leaves the box to the engine alone.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import check_writable
from ..data import Demonstrations
from ..errors import InvalidInputError
from ..options import by_name
from ..run import Run, RunInfo
from ..run.folder import demonstrations_of, domain_from_info, read_demonstrations, run_folder
from ..verify import audit, certify, certify_global
from ..verify.boxproof.distributed import connect
from ..verify.boxproof.options import CERTIFY_OPTIONS
from ..verify.core.norms import scaled_diameter
from ..verify.falsify.options import AUDIT_OPTIONS
from .common import (
    HelpFormatter,
    add_figure_format,
    box_bounds,
    check_out_dir,
    figure_formats,
    join_number_lists,
    nonnegative,
    positive,
    run_command,
    use_file_backend,
)
from .declared import add_declared, declared_maximum

#: The declared options ``lyapcert audit`` exposes: the audit's, and certify's for ``--certify-*``.
AUDIT, CERTIFY = by_name(AUDIT_OPTIONS), by_name(CERTIFY_OPTIONS)
#: Most grid points ``--budget`` takes (declared by the audit), and the memory the grid's terms may
#: take (``V``, ``gradV``, ``f``, ``Vdot`` and the points: about ``budget x (3n + 2) x 8`` bytes).
MAX_BUDGET, GRID_BYTES = declared_maximum(AUDIT["budget"]), 2 * 2**30
#: Most IPOPT starts per condition (``--top-k``, ``--random-starts``) and iterations per start.
MAX_STARTS, MAX_ITER = declared_maximum(AUDIT["top_k"]), declared_maximum(AUDIT["max_iter"])

HELP = "search for counterexamples to a saved model's Lyapunov certificate (falsification, not a proof)"
DESCRIPTION = (
    "Grid search plus IPOPT local searches for points where V is not positive, does not "
    "decrease along the field, has a spurious critical point, or where Eq. 5's guard is active; every "
    "counterexample is re-checked in float64 with the saved model. Finding none is not a proof."
)


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "run_dir", type=Path, metavar="RUN_DIR", help="directory holding model.pt (as written by lyapcert fit)"
    )
    p.add_argument(
        "--box",
        type=box_bounds,
        default=None,
        metavar="LO1,...,HI1,...",
        help="audit box: n lower bounds then n upper bounds (model coordinates unless --data-units), "
        "e.g. --box=-1,-1,1,1 (--box -1,-1,1,1 works too)",
    )
    p.add_argument(
        "--data-units",
        action="store_true",
        help="--box is in the data's units (converted with the run's scale and target)",
    )
    p.add_argument(
        "--margin",
        type=nonnegative,
        default=0.1,
        help="margin of the demonstrations' bounding box (fraction of its width)",
    )
    for flag, name in (
        ("--budget", "budget"),
        ("--top-k", "top_k"),
        ("--random-starts", "random_starts"),
        ("--max-iter", "max_iter"),
        ("--r-min", "r_min"),
        ("--seed", "seed"),
    ):
        add_declared(p, flag, AUDIT[name])  # type, default and help: the audit's declarations
    p.add_argument("--out", type=Path, default=None, help="where to write audit.json / audit.png (default RUN_DIR)")
    p.add_argument("--no-figure", action="store_true", help="do not write audit.png (nor certificate.png)")
    add_figure_format(p, "the audit and certificate figures")
    p.add_argument(
        "--certify",
        action="store_true",
        help="after the search, try to prove the certificate by interval branch and bound (lyapcert.verify.certify)",
    )
    p.add_argument(
        "--global",
        dest="global_proof",
        action="store_true",
        help="with --certify, also prove global asymptotic stability on all of R^n (lyapcert.verify.certify_global)",
    )
    p.add_argument(
        "--certify-r-min",
        type=positive,
        default=0.01,
        metavar="FRACTION",
        help="radius of the ball excluded by --certify, as a fraction of the box diameter",
    )
    add_declared(
        p, "--certify-max-boxes", CERTIFY["max_boxes"], help="box evaluations allowed to --certify (default: no count)"
    )
    add_declared(p, "--certify-time", CERTIFY["time_limit"], metavar="SECONDS", help="time allowed to --certify")
    add_declared(
        p, "--certify-memory", CERTIFY["memory_limit"], metavar="MB", help="megabytes of boxes --certify may hold"
    )
    add_declared(
        p,
        "--no-global-route",
        CERTIFY["global_route"],
        help="with --certify, the box engine alone decides (by default a proved global certificate of "
        "lyapcert's projected field certifies the box: lyapcert.verify.boxproof.route)",
    )
    p.add_argument(
        "--dask",
        default=None,
        metavar="ADDRESS",
        help="with --certify, evaluate the boxes on the workers of a Dask scheduler, e.g. tcp://host:8786 "
        "(the verdict of the run without it)",
    )


def run_frame(info: dict[str, Any], dim: int, source: str = "the run") -> tuple[float, np.ndarray]:
    """``(scale, target)`` of a saved run: how its model coordinates map to the data's units
    (``x = target + scale * x_s``), read strictly by :class:`lyapcert.RunInfo`. A run without
    them (a model saved from Python without ``extra``) is in its own coordinates: scale 1,
    target 0. ``source`` (the model file) names the run in the error.

    Raises:
        InvalidInputError: (a :class:`~lyapcert.run.RunFileError`) a ``scale`` that is not
            one finite number > 0, or a ``target`` that is not ``dim`` finite numbers (a run
            edited by hand, or another model's).
    """
    frame = RunInfo.from_dict({k: info[k] for k in ("scale", "target") if k in info}, dim, source)
    return frame.scale, frame.target_array


def domain_for_run(
    info: dict[str, Any],
    dim: int,
    box: Sequence[float] | None = None,
    data_units: bool = False,
    margin: float = 0.1,
    source: str = "the run",
) -> tuple[np.ndarray, np.ndarray, str]:
    """The audit box of a run's metadata ``info`` (see the module docstring for the order of
    the sources): :meth:`lyapcert.Run.default_domain`, the metadata read by :class:`lyapcert.RunInfo`."""
    return domain_from_info(RunInfo.from_dict(info, dim, source), box, data_units, margin)


def demos_for_run(run_dir: Path, info: dict[str, Any], dim: int) -> Demonstrations | None:
    """The demonstrations a saved run was trained on, for its figures
    (:meth:`lyapcert.Run.demonstrations`): the run's ``demonstrations.npz`` (every
    ``lyapcert fit`` run writes it), else the LASA shape or the curated set named in
    ``info["data"]``; None when there is neither. The run's own ``scale`` and ``target`` are
    kept, so the figures map its coordinates exactly."""
    folder = run_folder(run_dir)
    meta = RunInfo.from_dict(info, dim, str(folder / "model.pt"))
    return demonstrations_of(meta, read_demonstrations(folder / "demonstrations.npz", dim))


def _check_sizes(args: argparse.Namespace, lo: np.ndarray, hi: np.ndarray, dim: int) -> None:
    """Before any search: the grid fits in memory, and ``--r-min`` / ``--certify-r-min`` leave
    some of the box outside the excluded ball (a ball covering the box leaves nothing to search)."""
    grid_bytes = args.budget * (3 * dim + 2) * 8
    if grid_bytes > GRID_BYTES:
        raise InvalidInputError(
            f"--budget {args.budget} in {dim} dimensions needs about {grid_bytes / 2**30:.1f} GiB for "
            f"the grid's terms; give at most --budget {GRID_BYTES // ((3 * dim + 2) * 8)}"
        )
    radius = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))
    r_cert = scaled_diameter(lo, hi, args.certify_r_min) if args.certify else None
    for option, r in (("--r-min", args.r_min), ("--certify-r-min", r_cert)):
        if r is not None and r >= radius:
            given = f"{r:.4g}" if option == "--r-min" else f"{args.certify_r_min:g} x box diameter = {r:.4g}"
            raise InvalidInputError(
                f"{option} {given} is not less than the box's radius {radius:.4g} (its farthest point from the "
                f"target): the excluded ball would cover the whole box and leave nothing to search; "
                f"give a smaller {option}"
            )


def _box_certificate(args: argparse.Namespace, model: Any, lo: np.ndarray, hi: np.ndarray, glob: Any = None) -> Any:
    """``--certify``: :func:`lyapcert.verify.certify` on the box, on the Dask scheduler ``--dask`` if given."""
    r_min = scaled_diameter(lo, hi, args.certify_r_min)
    client = connect(args.dask) if args.dask else None
    try:
        return certify(
            model.energy,
            model,
            domain=(lo, hi),
            r_min=r_min,
            max_boxes=args.certify_max_boxes,
            time_limit=args.certify_time,
            memory_limit=args.certify_memory,
            client=client,
            global_route=args.global_route,
            global_certificate=glob if args.global_route else None,
        )
    finally:
        if client is not None:
            client.close()


def run(args: argparse.Namespace) -> int:
    """Handler of ``lyapcert audit``; returns the exit status."""
    use_file_backend(args)
    formats = figure_formats(args)
    if args.global_proof and not args.certify:
        raise InvalidInputError("--global needs --certify (lyapcert audit RUN --certify --global)")
    if args.dask and not args.certify:
        raise InvalidInputError(
            "--dask distributes the box proof and needs --certify (lyapcert audit RUN --certify --dask ADDR)"
        )
    if args.data_units and args.box is None:
        raise InvalidInputError(
            "--data-units says what units --box is in, and no --box was given "
            "(lyapcert audit RUN --box=LO1,...,HI1,... --data-units)"
        )
    if args.out is not None:
        check_out_dir(args.out)
    saved = Run.load(args.run_dir)
    model = saved.model
    assert saved.folder is not None  # Run.load sets it (a Run from_model has none)
    out: Path = args.out if args.out is not None else saved.folder
    check_writable(out)
    lo, hi, rule = saved.default_domain(args.box, args.data_units, args.margin)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
        raise InvalidInputError(
            f"the audit box needs finite lo < hi on every axis; got lo = {np.asarray(lo).tolist()}, "
            f"hi = {np.asarray(hi).tolist()} ({rule})"
        )
    _check_sizes(args, np.asarray(lo, float), np.asarray(hi, float), model.dim)
    print(f"audit box: {rule}")
    report = audit(
        model.energy,
        model,
        domain=(lo, hi),
        budget=args.budget,
        top_k=args.top_k,
        random_starts=args.random_starts,
        max_iter=args.max_iter,
        r_min=args.r_min,
        seed=args.seed,
    )
    report.notes.append(f"domain: {rule}")
    print(report.to_text())
    drawn = not args.no_figure and model.dim == 2
    demos = saved.demonstrations() if drawn else None
    if drawn:
        print(
            f"figures: in the data's units with the demonstrations of {demos.name!r}"
            if demos is not None
            else "figures: in the model's training coordinates (the run holds no demonstrations)"
        )
    figure: dict[str, Any] = {"figure": not args.no_figure, "figure_formats": formats, "demos": demos}
    paths = report.save(out, **figure)
    for kind, path in paths.items():
        print(f"wrote {kind}: {path}")
    found = report.found
    glob = certify_global(model, time_limit=args.certify_time) if args.global_proof else None  # reused by certify
    if args.certify:
        cert = _box_certificate(args, model, np.asarray(lo, float), np.asarray(hi, float), glob)
        cert.notes.append(f"domain: {rule}; r_min = {args.certify_r_min:g} x box diameter")
        print()
        print(cert.to_text())
        for kind, path in cert.save(out, **figure).items():
            print(f"wrote certificate {kind}: {path}")
        print(f"certify: {cert.verdict}; {cert.route_line()}")
        found = found or cert.n_counterexamples > 0
    if glob is not None:
        print()
        print(glob.to_text())
        for kind, path in glob.save(out, figure=False).items():
            print(f"wrote global certificate {kind}: {path}")
        found = found or any(o.status == "refuted" for o in glob.obligations)
    return 1 if found else 0


def main_audit(argv: Sequence[str] | None = None) -> int:
    """``lyapcert audit`` as a function: ``main_audit(["runs/snake"])`` is ``lyapcert audit runs/snake``."""
    parser = argparse.ArgumentParser(prog="lyapcert audit", description=DESCRIPTION, formatter_class=HelpFormatter)
    configure(parser)
    return run_command("audit", run, parser.parse_args(join_number_lists(sys.argv[1:] if argv is None else argv)))

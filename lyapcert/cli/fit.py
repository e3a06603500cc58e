"""``lyapcert fit``: train a stable field on demonstrations, save it and report how it reproduces them.

Trains on a LASA shape (``--shape``) or on your own demonstrations (``--data file.npz|file.csv``)
with :func:`lyapcert.fit.fit_model`, saves the model, prints V_rmse and whether every
demonstration's rollout converged, and writes the figure (``field.png``,
:func:`lyapcert.plotting.field_figure`: in 2-D the energy's level sets and the field's
streamlines, in 3-D the paths beside the energy on the planes through the target; in the
data's units; ``--figure-format pdf,svg`` for vector files). The run is written as one unit
(:mod:`lyapcert.run.directory`); an ``--out`` that already holds a run is refused before training
unless ``--force``, which replaces it and removes its reports and exports. Exit status 0 when
every rollout converged, 1 otherwise, 2 on an error.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from ..energies import family, names
from ..errors import InvalidInputError
from ..fit import FIT_METHODS, TrainSettings, build_model, check_fit_method, fit_model
from ..run.directory import check_run_target
from .common import (
    MAX_EPOCHS,
    MAX_ITERATIONS,
    MAX_RESTARTS,
    MAX_THREADS,
    add_data_source,
    add_figure_format,
    check_out_dir,
    count,
    figure_formats,
    key_value,
    load_demos,
    positive,
    readable,
    seed,
    use_file_backend,
    widths,
)

HELP = "train a stable field on demonstrations and save it"
DESCRIPTION = (
    "Train energy V and network o jointly (paper Eq. 2) on LASA or your own data; "
    "save the model, print V_rmse and rollout convergence, and write the figure."
)


def _fit_methods_help() -> str:
    convex = ", ".join(n for n in names() if "convex" in family(n).fit_methods)
    return (
        "joint: V and o together (Eq. 2); energy-first: V by gradient alignment, then o; "
        f"convex: V by an SDP ({convex}), then o"
    )


def configure(p: argparse.ArgumentParser) -> None:
    add_data_source(p, default_shape="Snake")
    p.add_argument("--energy", default="ref", choices=names(), help="energy family")
    p.add_argument("--fit", default="joint", choices=FIT_METHODS, help=_fit_methods_help())
    p.add_argument(
        "--energy-iterations",
        type=count(1, MAX_ITERATIONS, "time"),
        default=500,
        help="iterations of the energy-first step",
    )
    p.add_argument(
        "--energy-option",
        action="append",
        type=key_value,
        default=[],
        metavar="KEY=VALUE",
        help="an energy option (repeatable), VALUE in JSON, e.g. --energy-option terms=5",
    )
    p.add_argument("--hidden", type=widths, default=[200, 200], help="hidden widths of o, comma-separated")
    p.add_argument("--activation", default="tanh", help="hidden activation of o")
    p.add_argument("--rho", default="energy", choices=["energy", "quadratic"], help="rho = s*V or rho = s*|x|^2")
    p.add_argument("--rho-scale", type=positive, default=0.1, help="the factor s of rho")
    p.add_argument(
        "--guard-mode",
        default="relative",
        choices=["relative", "absolute"],
        help="Eq. 5's guard: relative (gamma V^2/|x|^2, provable globally) or absolute (the constant 1e-12 of "
        "earlier releases)",
    )
    p.add_argument("--gamma", type=positive, default=1e-8, help="the factor of the relative guard, in (0, 1]")
    p.add_argument(
        "--trainer",
        default="converged",
        choices=["converged", "adam"],
        help="converged (default): Adam with a nominal term against Eq. 5's dead gradient, a corrective tube of "
        "samples around the demonstrations, the best iterate and an L-BFGS polish (lyapcert.fit.converge); "
        "adam: the paper's loop of constant-rate Adam on Eq. 2's loss, last iterate",
    )
    p.add_argument(
        "--epochs",
        type=count(1, MAX_EPOCHS, "time"),
        default=None,
        help="full-batch Adam epochs (default 600 with the converged trainer, 1000 with adam)",
    )
    p.add_argument(
        "--polish-iterations",
        type=count(0, MAX_ITERATIONS, "time"),
        default=150,
        help="L-BFGS iterations after Adam (converged trainer)",
    )
    p.add_argument(
        "--restarts",
        type=count(1, MAX_RESTARTS),
        default=1,
        help="short Adam starts, the best by training loss continued (converged trainer)",
    )
    p.add_argument("--lr", type=positive, default=0.01, help="Adam learning rate")
    p.add_argument("--seed", type=seed, default=0, help="random seed (weights are initialised from it)")
    p.add_argument(
        "--threads", type=count(1, MAX_THREADS), default=None, help="torch CPU threads (default: torch's choice)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs/lyapcert"),
        help="output directory (refused if it holds a run, unless --force)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the run in --out: its model, and its reports and exports (audit.json, certificate.json, "
        "export/, ...), are removed",
    )
    p.add_argument("--no-figure", action="store_true", help="do not write the field figure (field.png)")
    add_figure_format(p, "the field figure (field.png, field.pdf, field.svg)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _field_options(args: argparse.Namespace) -> dict:
    return {
        "hidden": args.hidden,
        "activation": args.activation,
        "rho": args.rho,
        "rho_scale": args.rho_scale,
        "guard_mode": args.guard_mode,
        "gamma": args.gamma,
    }


def _validated(args: argparse.Namespace):
    """Every option, the data and the output location checked before any work: ``(demos,
    train settings)``; a mistake raises a LyapcertError (one line, exit 2) with nothing trained or written."""
    check_fit_method(args.energy, args.fit)
    args.figure_formats = figure_formats(args)
    settings = TrainSettings(polish_iterations=args.polish_iterations, restarts=args.restarts).check()
    if not 0 < args.gamma <= 1:
        raise InvalidInputError(f"--gamma must be in (0, 1], got {args.gamma}")
    check_out_dir(args.out)
    check_run_target(args.out, args.force, option="--force")  # before training, not after
    demos = load_demos(args)
    # the energy and field options, checked by building the model once (milliseconds)
    build_model(demos.dim, args.energy, energy_options=dict(args.energy_option), field_options=_field_options(args))
    return demos, settings


def run(args: argparse.Namespace) -> int:
    use_file_backend(args)
    demos, settings = _validated(args)
    if args.threads:
        torch.set_num_threads(args.threads)
    print(
        f"data: {demos.name}: {demos.n_demos} demonstrations, {demos.n_samples} samples, dim {demos.dim}, "
        f"scale {demos.scale:.4g}"
    )
    fitted = fit_model(
        demos,
        args.energy,
        fit=args.fit,
        energy_iterations=args.energy_iterations,
        energy_options=dict(args.energy_option),
        field_options=_field_options(args),
        epochs=args.epochs,
        trainer=args.trainer,
        train_settings=settings,
        lr=args.lr,
        seed=args.seed,
        progress=not args.quiet,
    )
    paths = fitted.save(args.out, figure=not args.no_figure, figure_formats=args.figure_formats, overwrite=args.force)
    if "energy_fit_seconds" in fitted.info:
        print(f"energy {args.energy}: fitted by {args.fit} in {fitted.info['energy_fit_seconds']:.1f} s")
    fit = fitted.fit
    assert fit is not None  # fit_model trains: only load_run's FittedModel has no FitResult
    conv = fit.convergence
    stages = (
        f"{conv['adam']['epochs']} Adam epochs + {conv['polish']['iterations']} L-BFGS iterations"
        if conv
        else f"{fitted.info['epochs']} Adam epochs"
    )
    print(
        f"energy {args.energy} ({args.fit}, {fitted.info['trainer']}): {stages} in {fit.seconds:.1f} s, "
        f"loss {fit.best_loss:.4g} (kept) / {fit.final_loss:.4g} (last)"
    )
    print(f"V_rmse = {readable(fitted.v_rmse)} (data units per second)")
    ratios = fitted.reach_time_ratio
    for i, (ok, dist) in enumerate(zip(fitted.rollouts.converged, fitted.rollouts.final_distance * demos.scale)):
        when = f", in {ratios[i]:.2f}x the demonstration's time" if ok else ""
        print(f"  demo {i}: rollout {'converged' if ok else 'DID NOT converge'} (final distance {dist:.3g}{when})")
    print(f"all rollouts converged: {fitted.rollouts.all_converged}")
    for kind, path in paths.items():
        print(f"wrote {kind}: {path}")
    return 0 if fitted.rollouts.all_converged else 1

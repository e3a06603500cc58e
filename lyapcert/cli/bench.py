"""``lyapcert bench``: a sweep over (energy, shape, seed) cells, resumable and parallel.

::

    lyapcert bench --energies ref,neum,wsaqf,qf,sos,icnn --shapes hardest6 --seeds 3 --out results/hardest6

Runs :func:`lyapcert.bench.sweep.run_sweep` inline, on ``--workers`` local processes or on a
Dask scheduler (``--dask ADDRESS``) and prints where it wrote the tables. Exit status 0 when
every cell is ok or skipped, 1 when some cell failed (its error is in ``summary.md``), 2 when
the options are not acceptable, another run holds ``--out`` (``--wait`` waits for it), the
options differ from those of the sweep already in ``--out`` (``--new-sweep`` moves that one
aside) or a file in ``--out/cells`` is invalid and none of this run's cells; 130 on Ctrl-C
(the finished cells are kept: the same command resumes).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..bench.cells import SweepSettings
from ..bench.shapes import shape_groups
from ..bench.sweep import run_sweep
from ..errors import InvalidInputError, LyapcertError
from ..fit import FIT_METHODS
from .common import check_out_dir, count, positive, seeds, widths, workers

HELP = "sweep energies x shapes x seeds: train, measure, audit; resumable, parallel"
DESCRIPTION = (
    "Train and evaluate every (energy, shape, seed) cell, write one JSON file per cell as it "
    "finishes (a rerun skips finished cells), the tidy tables cells.csv/cells.json and summary.md "
    f"(Tables II and III of the paper). Shape groups: {', '.join(shape_groups())}."
)


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--energies", default="ref,neum,wsaqf,qf,sos,icnn", help="comma-separated energy families")
    p.add_argument(
        "--shapes",
        default="hardest6",
        help=f"comma-separated shape names (LASA, curated, stacked4/6/8 or stacked:A+B) and/or groups "
        f"({', '.join(shape_groups())})",
    )
    p.add_argument("--seeds", type=seeds, default=3, help="number of seeds (0..N-1) or a comma-separated list")
    p.add_argument("--out", type=Path, default=Path("results/bench"), help="output directory")
    _add_training_options(p)
    p.add_argument(
        "--audit-budget", type=count(1), default=None, help="audit grid points (default 20000; 400 with --small)"
    )
    p.add_argument("--no-audit", action="store_true", help="skip the falsification audit")
    p.add_argument(
        "--certify",
        nargs="?",
        const="box",
        default=None,
        choices=("box", "global"),
        help="also try to prove each model: 'box' (the default) runs lyapcert.verify.certify on the audit box "
        "minus a 1%% ball; 'global' also runs lyapcert.verify.certify_global (all of R^n)",
    )
    p.add_argument(
        "--certify-time-limit", type=positive, default=None, help="seconds per cell for --certify (default 30)"
    )
    p.add_argument(
        "--small", action="store_true", help="CI-sized settings (30 epochs, o = [32, 32], downsample 20, tiny audit)"
    )
    _add_running_options(p)


def _add_training_options(p: argparse.ArgumentParser) -> None:
    """How each cell's model is trained: the fit method, the trainer and its budgets, the data and o."""
    p.add_argument("--fit", default="joint", choices=FIT_METHODS, help="fit method")
    p.add_argument(
        "--epochs",
        type=count(1),
        default=None,
        help="Adam epochs (default: the trainer's, 600 converged / 1000 adam; 30 with --small)",
    )
    p.add_argument(
        "--trainer",
        default="converged",
        choices=["converged", "adam"],
        help="converged (default): Adam + nominal term + best iterate + L-BFGS polish; adam: the paper's loop",
    )
    p.add_argument(
        "--polish-iterations",
        type=count(0),
        default=None,
        help="L-BFGS iterations of the converged trainer (default 150; 10 with --small)",
    )
    p.add_argument(
        "--restarts", type=count(1), default=1, help="short Adam starts, the best by training loss continued"
    )
    p.add_argument("--lr", type=positive, default=0.01, help="Adam learning rate")
    p.add_argument(
        "--energy-iterations",
        type=count(1),
        default=None,
        help="iterations of the energy-first step (default 500; 30 with --small)",
    )
    p.add_argument(
        "--downsample", type=count(1), default=None, help="keep every k-th LASA sample (default 5; 20 with --small)"
    )
    p.add_argument(
        "--hidden", type=widths, default=None, help="hidden widths of o (default 200,200; 32,32 with --small)"
    )


def _add_running_options(p: argparse.ArgumentParser) -> None:
    """Where and how the sweep runs: workers or Dask, resuming, waiting, progress."""
    p.add_argument(
        "--workers",
        type=workers,
        default=1,
        help="local worker processes (1: inline; at most 4 x the CPUs, os.cpu_count())",
    )
    p.add_argument(
        "--dask", default=None, metavar="ADDRESS", help="run the cells on a Dask scheduler, e.g. tcp://host:8786"
    )
    p.add_argument("--retry-errors", action="store_true", help="rerun cells whose recorded status is error")
    p.add_argument(
        "--new-sweep",
        action="store_true",
        help="start a new sweep in --out even when one is there: move its cells, tables and sweep.json to "
        "--out/superseded/<UTC time>/ first (default: resume it, and refuse options that differ from its own)",
    )
    p.add_argument(
        "--wait",
        action="store_true",
        help="if another run holds --out, wait for it to finish (default: refuse at once)",
    )
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress (default: a line redrawn in place on a terminal, else a plain line per 10 s or 10%%)",
    )


def settings_from_args(args: argparse.Namespace) -> SweepSettings:
    """The cells' settings: :meth:`SweepSettings.small` or the defaults, then every option given.

    Raises:
        InvalidInputError: ``--certify-time-limit`` is not positive.
    """
    if args.certify_time_limit is not None and not args.certify_time_limit > 0:
        raise InvalidInputError(f"--certify-time-limit must be > 0 seconds, got {args.certify_time_limit}")
    given = {
        "epochs": args.epochs,
        "polish_iterations": args.polish_iterations,
        "energy_iterations": args.energy_iterations,
        "downsample": args.downsample,
        "hidden": args.hidden,
        "audit_budget": args.audit_budget,
        "certify_time_limit": None if args.certify_time_limit is None else float(args.certify_time_limit),
    }
    base = SweepSettings.small() if args.small else SweepSettings()
    return dataclasses.replace(
        base,
        fit=args.fit,
        lr=args.lr,
        audit=not args.no_audit,
        certify=args.certify is not None,
        certify_global=args.certify == "global",
        trainer=args.trainer,
        restarts=int(args.restarts),
        **{k: v for k, v in given.items() if v is not None},
    )


def run(args: argparse.Namespace) -> int:
    """Handler of ``lyapcert bench``; ``args.command_line`` is recorded in ``sweep.json``."""
    check_out_dir(args.out)
    settings = settings_from_args(args)
    client = executor = None
    with _sigterm_as_interrupt():
        try:
            if args.dask:
                try:
                    from distributed import Client
                except ImportError:
                    raise LyapcertError('--dask needs dask.distributed: pip install "dask[distributed]"') from None
                try:
                    client = Client(args.dask)
                except OSError as exc:
                    raise InvalidInputError(f"--dask {args.dask}: cannot reach the scheduler ({exc})") from None
                executor = client.get_executor()
            rows = run_sweep(
                args.energies,
                args.shapes,
                args.seeds,
                args.out,
                executor=executor,
                settings=settings,
                workers=args.workers,
                retry_errors=args.retry_errors,
                progress=not args.quiet,
                command=args.command_line,
                wait=args.wait,
                new_sweep=args.new_sweep,
            )
        finally:
            if client is not None:
                client.close()
    n_err = sum(r["status"] == "error" for r in rows)
    print(
        f"{len(rows)} cells ({n_err} errors); wrote {args.out / 'cells.csv'}, {args.out / 'cells.json'}, "
        f"{args.out / 'summary.md'}"
    )
    return 1 if n_err else 0


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill PID``, a batch system's time limit) stopped the sweep: handled as Ctrl-C."""


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """In the block, SIGTERM raises :class:`Terminated` (a ``KeyboardInterrupt``) in the main
    thread, so that a sweep stopped by ``kill`` stops its workers, records its run as
    interrupted and exits 130 like Ctrl-C, instead of dying with the run never recorded as ended."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminate(signum: int, frame: Any) -> None:
        raise Terminated("terminated by SIGTERM")

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)

"""Benchmark of ``lyapcert.verify.certify``: time to prove a trained REF + DS model.

    python benchmarks/bench_certify.py               # Snake (2-D) and lifted Snake (3-D), 1000 epochs
    python benchmarks/bench_certify.py --quick       # 200 epochs, 2-D only, shorter budgets
    python benchmarks/bench_certify.py --epochs 500 --no-3d

Each model is the default of ``lyapcert fit`` (REF energy, DS ``o`` of 2 x 200 tanh, ``rho =
0.1 V``, the relative guard), trained with :func:`lyapcert.fit_model` (its default trainer,
with ``--epochs`` Adam epochs; LASA at 1:5). The certificate is proved on the model's LASA domain (the demonstrations'
bounding box with a 10% margin, in model coordinates) minus the ball of radius 1% of the box
diameter, by the Eq. 9 route (``V > 0`` and ``|gradV|^2 > G``, the guard bounded on each box).

Rows: the default (REF's structural lower bound of ``|gradV|`` for the guard, with plain
intervals: ``affine="auto"``), the same with affine forms (``affine=True``), then without the
structural bound (``structural_grad_bound=False``), with affine forms and with plain intervals
plus the mean-value form, to show what each buys. Without the structural bound the 3-D model
runs to its budget, so those rows are on the 2-D model only unless ``--compare-3d`` is given.
Each row reports wall
time, box evaluations, leaves, the deepest bisection, the proved volume fraction and the
verdict. The issue's target is <= 60 s for the 2-D REF model (anchor: dReal via LyZNet needs
about 970 s for a 2 x 30 tanh network on Van der Pol). This machine has 2 shared cores: the
load average is printed, and timings can be inflated by other jobs.
"""

from __future__ import annotations

import argparse
import os
import time

import torch

from lyapcert.analysis.curated import lifted_lasa
from lyapcert.data import load_lasa
from lyapcert.fit.pipeline import fit_model
from lyapcert.verify import certify, domain_from_demos


def train(demos, epochs: int):
    t = time.perf_counter()
    run = fit_model(demos, "ref", epochs=epochs, progress=False)
    return run, time.perf_counter() - t


def row(name, rep):
    b = rep.boxes
    return (
        f"| {name} | {rep.seconds:.1f} | {b['evaluated']} | {b['leaves']} | {b['max_depth']} | "
        f"{rep.proved_fraction.get('decrease', rep.proved_fraction['positivity']):.6f} | "
        f"{rep.fractions['excluded']:.2e} | {rep.verdict} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--epochs", type=int, default=None, help="training epochs (default 1000, --quick 200)")
    ap.add_argument("--quick", action="store_true", help="200 epochs, 2-D only, shorter budgets")
    ap.add_argument("--no-3d", action="store_true", help="skip the 3-D model")
    ap.add_argument(
        "--time-limit", type=float, default=None, help="certify time budget per row (default 120 s, 3-D 600 s)"
    )
    ap.add_argument("--threads", type=int, default=1, help="torch threads (training and re-checks)")
    ap.add_argument("--compare-3d", action="store_true", help="also run the 3-D model without the structural bound")
    args = ap.parse_args()
    epochs = args.epochs if args.epochs is not None else (200 if args.quick else 1000)
    torch.set_num_threads(args.threads)
    print(f"load average at start: {', '.join(f'{v:.2f}' for v in os.getloadavg())} (2 cores)")

    cases = [("Snake (2-D)", load_lasa("Snake"))]
    if not (args.quick or args.no_3d):
        cases.append(("lifted Snake (3-D)", lifted_lasa("Snake")))
    print()
    print("| model | certify s | boxes evaluated | leaves | depth | proved fraction | in ball | verdict |")
    print("|---|---|---|---|---|---|---|---|")
    details = []
    for label, demos in cases:
        run, t_fit = train(demos, epochs)
        dom = domain_from_demos(run.demos)
        three = demos.dim == 3
        limit = args.time_limit or (600.0 if three else (60.0 if args.quick else 120.0))
        variants = [
            ("default: structural bound, plain intervals", {}),
            ("structural bound, affine forms", {"affine": True}),
        ]
        if not three or args.compare_3d:
            variants += [
                ("no structural bound, affine forms", {"structural_grad_bound": False}),
                (
                    "no structural bound, plain intervals + mean value",
                    {"structural_grad_bound": False, "affine": False},
                ),
            ]
        for vname, opts in variants:
            rep = certify(run.model.energy, run.model, domain=dom, time_limit=limit, max_boxes=2_000_000, **opts)
            print(row(f"{label}, {epochs} ep, {vname}", rep), flush=True)
            details.append((label, vname, t_fit, rep))
    print()
    for label, vname, t_fit, rep in details:
        t = ", ".join(f"{k} {v:.1f} s" for k, v in rep.timings.items())
        print(
            f"{label} / {vname}: trained in {t_fit:.0f} s; certify {t}; "
            f"route counts {rep.route_counts}; open boxes {rep.n_open}, counterexamples {rep.n_counterexamples}"
        )
    print(f"load average at end: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()

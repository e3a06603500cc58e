"""Benchmark: energy-only (alignment) fitting of every family on LASA Snake and Leaf_1.

    python benchmarks/bench_energy_fit.py                     # all families, 500 iterations
    python benchmarks/bench_energy_fit.py --energies neum,ref --iterations 800

Reference (the issue): a public NEUM implementation (scipy trust-constr, a Python loop over
samples; 7 demos, 1:5 downsampling, 10 hidden units, beta = 10) reaches E2 = 0.0175 on Snake
in 93 s for 500 iterations and E2 = 0.0975 on Leaf_1 in 95 s. Here every family is fitted by
full-batch L-BFGS (strong Wolfe line search; ``--optimizer adam`` for Adam) on the same
objective, ``mean tanh(10 cos(gradV, xdot))``; E2 is one plus its final value. Each cell runs
in a fresh process and reports wall time (model build excluded, data loading excluded).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import torch

from lyapcert.data import load_lasa
from lyapcert.energies import make, names
from lyapcert.fit.alignment import fit_energy_alignment

REFERENCE = {"Snake": (0.0175, 93.0), "Leaf_1": (0.0975, 95.0)}


def worker(energy: str, shape: str, iterations: int, lr: float | None, seed: int, optimizer: str) -> None:
    X, V = load_lasa(shape, downsample=5).stacked()
    torch.manual_seed(seed)
    options = {"units": 10} if energy == "neum" else {}
    E = make(energy, 2, **options)
    res = fit_energy_alignment(E, X, V, iterations=iterations, lr=lr, optimizer=optimizer, progress=False)
    print(json.dumps({"e2": res.e2, "seconds": res.seconds}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    default = ",".join(n for n in names() if n != "ref_paper")
    parser.add_argument("--energies", default=default)
    parser.add_argument("--shapes", default="Snake,Leaf_1")
    parser.add_argument("--iterations", type=int, default=500)
    parser.add_argument(
        "--lr", type=float, default=None, help="initial step (L-BFGS, default 1) or Adam lr (default 0.02)"
    )
    parser.add_argument("--optimizer", default="lbfgs", choices=["lbfgs", "adam"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--worker", nargs=2, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker[0], args.worker[1], args.iterations, args.lr, args.seed, args.optimizer)
        return
    print(f"energy-only fit, {args.iterations} {args.optimizer} iterations, beta 10, float64, seed {args.seed}\n")
    print("| energy | " + " | ".join(f"{s} E2 | {s} s" for s in args.shapes.split(",")) + " |")
    print("|---|" + "---|---|" * len(args.shapes.split(",")))
    ref_row = " | ".join(
        f"{REFERENCE[s][0]} | {REFERENCE[s][1]:.0f}" if s in REFERENCE else "- | -" for s in args.shapes.split(",")
    )
    print(f"| public NEUM code (reference) | {ref_row} |")
    for energy in args.energies.split(","):
        cells = []
        for shape in args.shapes.split(","):
            cmd = [
                sys.executable,
                __file__,
                "--worker",
                energy,
                shape,
                "--iterations",
                str(args.iterations),
                "--seed",
                str(args.seed),
                "--optimizer",
                args.optimizer,
            ] + (["--lr", str(args.lr)] if args.lr else [])
            out = json.loads(
                subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1]
            )
            cells.append(f"{out['e2']:.4f} | {out['seconds']:.1f}")
        print(f"| {energy} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()

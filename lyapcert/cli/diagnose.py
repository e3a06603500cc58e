"""``lyapcert diagnose``: radial contradictions and alignment of demonstrations with ``V = x^T x``.

A radial contradiction is a pair of times on one ray from the target where the later point is
farther out (``r2 > (1 + rel_tol) r1``); no radially increasing energy can decrease along such
a demonstration. ``E1 = 1 + mean cos(gradV, xdot)`` and ``E2 = 1 + mean tanh(10 cos(gradV, xdot))``
over the samples (:mod:`lyapcert.analysis.alignment`) with ``V = x^T x``; 0 is perfect alignment.
In 2-D it also reports self-crossings (:mod:`lyapcert.analysis.crossings`), along which no
energy at all decreases.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

from ..analysis import demo_contradictions, demo_crossings, energy_alignment
from ..energies import family, names
from ..plotting import plot_alignment_map, plot_radial_contradiction, save_figure
from .common import add_data_source, check_out_dir, load_demos, nonnegative

HELP = "radial-contradiction and alignment summary of demonstrations"
DESCRIPTION = ("Find radial contradictions (pairs of times on one ray from the target, the later "
               "point farther out) and the alignment of V = x^T x with the demonstrations; write the figures.")


def configure(p: argparse.ArgumentParser) -> None:
    add_data_source(p, default_shape="Leaf_1")
    p.add_argument("--rel-tol", type=nonnegative, default=1e-2, help="a pair counts if r2 > (1 + rel_tol) r1")
    p.add_argument("--out", type=Path, default=Path("runs/diagnose"), help="output directory for figures")


def run(args: argparse.Namespace) -> int:
    matplotlib.use("Agg")
    check_out_dir(args.out)
    demos = load_demos(args)
    found = demo_contradictions(demos, rel_tol=args.rel_tol)
    print(f"{demos.name}: {demos.n_demos} demonstrations, dim {demos.dim}")
    print(f"radial contradictions: {found.n_affected}/{demos.n_demos} demonstrations, worst ratio {found.worst_ratio:.3f}")
    for i, r in enumerate(found.results):
        detail = f"worst ratio {r.worst_ratio:.3f}, {len(r.witnesses)} rays affected" if r.found else "none"
        print(f"  demo {i}: {detail}")
    X, Xdot = demos.stacked(scaled=True)
    al = energy_alignment(None, X, Xdot)
    print(f"alignment with V = x^T x: E1 = {al.e1:.4f}, E2 = {al.e2:.4f}, violating share {al.violating_share:.3f} "
          f"({al.n_excluded} samples with zero velocity excluded)")
    if found.n_affected:
        radial = ", ".join(n.upper() for n in names() if family(n).properties.radially_increasing)
        print(f"no radially increasing energy ({radial}) can decrease along the affected demonstrations")
    if demos.dim == 2:
        print(f"crossings: {demo_crossings(demos).summary()}")
    args.out.mkdir(parents=True, exist_ok=True)
    if demos.dim == 2:
        print(f"wrote {save_figure(plot_radial_contradiction(demos), args.out / 'radial_contradiction.png')}")
    print(f"wrote {save_figure(plot_alignment_map(demos), args.out / 'alignment_map.png')}")
    return 0

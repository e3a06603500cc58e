"""``lyapcert diagnose``: radial contradictions and alignment of demonstrations with ``V = x^T x``.

A radial contradiction is a pair of times on one ray from the target where the later point is
farther out (``r2 > (1 + rel_tol) r1``); no radially increasing energy can decrease along such
a demonstration. ``E1 = 1 + mean cos(gradV, xdot)`` and ``E2 = 1 + mean tanh(10 cos(gradV, xdot))``
over the samples (:mod:`lyapcert.analysis.alignment`) with ``V = x^T x``; 0 is perfect alignment.
In 2-D it also reports self-crossings (:mod:`lyapcert.analysis.crossings`), along which no
energy at all decreases.

Writes ``radial_contradiction.png`` (2-D) and ``alignment_map.png`` into ``--out``
(:func:`lyapcert.plotting.radial_contradiction_figure`, :func:`~lyapcert.plotting.alignment_figure`;
in the data's units), or each format of ``--figure-format`` (``png,pdf``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..analysis import demo_contradictions, demo_crossings, energy_alignment
from ..energies import family, names
from ..plotting import alignment_figure, radial_contradiction_figure, save_figure
from .common import (
    add_data_source,
    add_figure_format,
    check_out_dir,
    figure_formats,
    load_demos,
    nonnegative,
    use_file_backend,
)

HELP = "radial-contradiction and alignment summary of demonstrations"
DESCRIPTION = (
    "Find radial contradictions (pairs of times on one ray from the target, the later "
    "point farther out) and the alignment of V = x^T x with the demonstrations; write the figures."
)


def configure(p: argparse.ArgumentParser) -> None:
    add_data_source(p, default_shape="Leaf_1")
    p.add_argument("--rel-tol", type=nonnegative, default=1e-2, help="a pair counts if r2 > (1 + rel_tol) r1")
    p.add_argument("--out", type=Path, default=Path("runs/diagnose"), help="output directory for figures")
    add_figure_format(p, "the figures")


def run(args: argparse.Namespace) -> int:
    use_file_backend(args)
    formats = figure_formats(args)
    check_out_dir(args.out)
    demos = load_demos(args)
    found = demo_contradictions(demos, rel_tol=args.rel_tol)
    print(f"{demos.name}: {demos.n_demos} demonstrations, dim {demos.dim}")
    print(
        f"radial contradictions: {found.n_affected}/{demos.n_demos} demonstrations, worst ratio {found.worst_ratio:.3f}"
    )
    for i, r in enumerate(found.results):
        detail = f"worst ratio {r.worst_ratio:.3f}, {len(r.witnesses)} rays affected" if r.found else "none"
        print(f"  demo {i}: {detail}")
    X, Xdot = demos.stacked(scaled=True)
    al = energy_alignment(None, X, Xdot)
    print(
        f"alignment with V = x^T x: E1 = {al.e1:.4f}, E2 = {al.e2:.4f}, violating share {al.violating_share:.3f} "
        f"({al.n_excluded} samples with zero velocity excluded)"
    )
    if found.n_affected:
        radial = ", ".join(n.upper() for n in names() if family(n).properties.radially_increasing)
        print(f"no radially increasing energy ({radial}) can decrease along the affected demonstrations")
    if demos.dim == 2:
        print(f"crossings: {demo_crossings(demos).summary()}")
    args.out.mkdir(parents=True, exist_ok=True)
    written = (
        save_figure(radial_contradiction_figure(demos), args.out / "radial_contradiction.png", formats)
        if demos.dim == 2
        else []
    )
    written += save_figure(alignment_figure(demos), args.out / "alignment_map.png", formats)
    for path in written:
        print(f"wrote {path}")
    return 0

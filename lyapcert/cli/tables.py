"""``lyapcert tables {paper,table-one} RESULTS_DIR [RESULTS_DIR ...]``: the paper's tables from
``lyapcert bench`` output directories, as Markdown on stdout.

* ``paper`` -- Tables II and III of the cells beside the paper's, and the mean SEA of every
  family over the shapes they all have (:func:`lyapcert.bench.tables.paper_tables_markdown`);
* ``table-one`` -- Table I measured from the cells beside the paper's, with the evidence
  (:func:`lyapcert.bench.tables.table_one_markdown`);
* ``expressiveness`` -- per shape with radial contradictions, family and fit method, the share
  of witness pairs resolved and E1 (:func:`lyapcert.bench.expressiveness.expressiveness_markdown`);
* ``compare A B`` -- two sweeps of the same cells side by side, with Welch's ``t`` per cell
  (:func:`lyapcert.bench.compare.compare_markdown`): did a change move the results beyond
  seed noise?

The rows of all the directories are pooled, in the order given, each experiment counted once
(:func:`lyapcert.bench.store.load_result_dirs`): a cell found in several directories (the same
energy, shape, seed, fit, epochs and training settings, with the same metrics) is merged, keeping
the verification columns of whichever copy has them; one line on stderr says how many and from
where. The same cell with other metrics is refused, unless ``--allow-duplicate-cells first``.
"""

from __future__ import annotations

import argparse
import sys

from ..bench.compare import compare_markdown
from ..bench.expressiveness import expressiveness_markdown
from ..bench.store import ALLOW_DIFFERENT, load_result_dirs
from ..bench.tables import paper_tables_markdown, table_one_markdown
from ..errors import InvalidInputError

HELP = "print the paper's Tables II-III or Table I, measured from lyapcert bench output directories"
DESCRIPTION = (
    "paper: Tables II and III of the cells beside the paper's, and the SEA ordering of the families; "
    "table-one: Table I measured from the cells (audit, Multi_Models, joint fit, curated sets) beside "
    "the paper's; expressiveness: the radial contradictions each family resolves, per set and fit; "
    "compare A B: two sweeps side by side with Welch's t per cell. Markdown on stdout."
)


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("table", choices=("paper", "table-one", "expressiveness", "compare"), help="which table")
    p.add_argument(
        "dirs",
        nargs="+",
        metavar="RESULTS_DIR",
        help="lyapcert bench output directories (holding cells/); a cell in several of them is counted once",
    )
    p.add_argument(
        "--allow-duplicate-cells",
        choices=ALLOW_DIFFERENT,
        default=None,
        metavar="first",
        help="when the same cell (same training settings) has other metrics in two directories, keep the copy of "
        "the first directory given (default: refuse, naming the two files and the first differing metric)",
    )


def run(args: argparse.Namespace) -> int:
    """Handler of ``lyapcert tables``: print the table; a directory without ``cells/`` is an error."""
    if args.table == "compare":
        if len(args.dirs) != 2:
            raise InvalidInputError(
                f"lyapcert tables compare needs exactly two directories (A B), got {len(args.dirs)}"
            )
        rows_a, rows_b = load_result_dirs(args.dirs[:1]), load_result_dirs(args.dirs[1:])
        print(compare_markdown(rows_a, rows_b, args.dirs[0], args.dirs[1]))
        return 0
    rows = load_result_dirs(
        args.dirs,
        allow_different=args.allow_duplicate_cells,
        note=lambda line: print(f"lyapcert tables: note: {line}", file=sys.stderr),
    )
    if args.table == "expressiveness":
        print(expressiveness_markdown(rows))
    else:
        print(paper_tables_markdown(rows) if args.table == "paper" else table_one_markdown(rows, sources=args.dirs))
    return 0

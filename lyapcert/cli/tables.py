"""``lyapcert tables {paper,table-one} RESULTS_DIR [RESULTS_DIR ...]``: the paper's tables from
``lyapcert bench`` output directories, as Markdown on stdout.

* ``paper`` -- Tables II and III of the cells beside the paper's, and the mean SEA of every
  family over the shapes they all have (:func:`lyapcert.bench.tables.paper_tables_markdown`);
* ``table-one`` -- Table I measured from the cells beside the paper's, with the evidence
  (:func:`lyapcert.bench.tables.table_one_markdown`).

The rows of all the directories are pooled, in the order given.
"""

from __future__ import annotations

import argparse

from ..bench.store import load_result_dirs
from ..bench.tables import paper_tables_markdown, table_one_markdown

HELP = "print the paper's Tables II-III or Table I, measured from lyapcert bench output directories"
DESCRIPTION = ("paper: Tables II and III of the cells beside the paper's, and the SEA ordering of the families; "
               "table-one: Table I measured from the cells (audit, Multi_Models, joint fit, curated sets) beside "
               "the paper's. Markdown on stdout.")


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("table", choices=("paper", "table-one"), help="which table")
    p.add_argument("dirs", nargs="+", metavar="RESULTS_DIR", help="lyapcert bench output directories (holding cells/)")


def run(args: argparse.Namespace) -> int:
    """Handler of ``lyapcert tables``: print the table; a directory without ``cells/`` is an error."""
    rows = load_result_dirs(args.dirs)
    print(paper_tables_markdown(rows) if args.table == "paper" else table_one_markdown(rows, sources=args.dirs))
    return 0

"""The box proof in one process and on a Dask cluster of 2 workers: the same verdict, the same leaves.

    python benchmarks/bench_dask.py RUN_DIR [RUN_DIR ...]            # e.g. runs fitted on stacked4
    python benchmarks/bench_dask.py RUN_DIR --workers 2 --time-limit 300

For each run (``lyapcert fit --out RUN_DIR``), :func:`lyapcert.verify.certify` on the run's default
box with the global route off (the engine), first in this process, then with ``client=`` a
``distributed.LocalCluster`` of ``--workers`` processes of one thread each on loopback; the table
gives both verdicts, whether the leaves are identical (corners, status, order), the boxes and the
seconds of each, and the load average. A search stopped by the time budget may stop elsewhere on
the cluster (docs/verification/certify.md, "Distributed"): the comparison is meant for searches
that finish.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def same_leaves(a: Any, b: Any) -> bool:
    """Whether two reports hold the same leaves in the same order (corners, status, proved)."""
    if a.leaves is None or b.leaves is None:
        return False
    return all(np.array_equal(a.leaves[k], b.leaves[k]) for k in ("lo", "hi", "status", "proved"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders of lyapcert fit")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--time-limit", type=float, default=300.0)
    args = parser.parse_args()

    import torch
    from distributed import Client, LocalCluster

    from lyapcert.run import Run
    from lyapcert.verify import certify

    torch.set_num_threads(1)
    print(f"load average at the start: {os.getloadavg()[0]:.1f}; {args.workers} workers, 1 thread each\n")
    print("| run | n | verdict (one process) | s | verdict (Dask) | s | identical leaves | boxes | load |")
    print("|---|---|---|---|---|---|---|---|---|")
    differ = 0
    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True)
    with cluster, Client(cluster) as client:
        for folder in args.runs:
            run = Run.load(folder)
            lo, hi, _ = run.default_domain()
            kw = dict(domain=(np.asarray(lo), np.asarray(hi)), time_limit=args.time_limit, global_route=False)
            t = time.perf_counter()
            one = certify(run.model, **kw)
            t_one = time.perf_counter() - t
            t = time.perf_counter()
            many = certify(run.model, client=client, **kw)
            t_many = time.perf_counter() - t
            same = same_leaves(one, many) and one.verdict == many.verdict
            differ += not same
            print(
                f"| {folder} | {one.dim} | {one.verdict} | {t_one:.1f} | {many.verdict} | {t_many:.1f} | "
                f"{'yes' if same else 'NO'} | {one.boxes['evaluated']} / {many.boxes['evaluated']} | "
                f"{os.getloadavg()[0]:.1f} |",
                flush=True,
            )
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())

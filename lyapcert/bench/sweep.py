"""A sweep: every (energy, shape, seed) cell, resumable, run inline or by any executor.

::

    from lyapcert.bench import SweepSettings, run_sweep, summarise
    rows = run_sweep(["qf", "ref"], ["Line"], 1, "results/demo", settings=SweepSettings.small())
    print(summarise("results/demo"))

:func:`run_sweep` runs :func:`~lyapcert.bench.cells.run_cell` for every cell whose file is
not yet in ``out/cells`` (:mod:`lyapcert.bench.store`), inline or through any
:class:`concurrent.futures.Executor` (a ``ProcessPoolExecutor``, or a Dask
``Client.get_executor()``), writes each cell's file as soon as it finishes, and at the end
the tables and ``summary.md``. A cell that raises is recorded with ``status = "error"`` and
its message and the sweep goes on; an (energy, fit) pair the energy does not support is
recorded with ``status = "skipped"``.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ..progress import Progress
from .cells import SweepSettings, empty_row, run_cell
from .shapes import resolve_shapes
from .store import cell_path, load_rows, read_row, read_sweep_record, summarise, write_cell, write_sweep_record, write_tables


def resolve_seeds(seeds: int | Iterable[int]) -> list[int]:
    """``3`` -> ``[0, 1, 2]``; a list is kept."""
    if isinstance(seeds, (int, np.integer)):
        return list(range(int(seeds)))
    return [int(s) for s in seeds]


def run_sweep(
    energies: str | Sequence[str],
    shapes: str | Sequence[str],
    seeds: int | Iterable[int],
    out: str | Path,
    *,
    executor: cf.Executor | None = None,
    settings: SweepSettings | dict[str, Any] | None = None,
    workers: int = 1,
    retry_errors: bool = False,
    progress: bool = True,
    command: str | None = None,
) -> list[dict[str, Any]]:
    """Run every (energy, shape, seed) cell not yet in ``out/cells`` and return the rows of
    all the requested cells (those run now and those found).

    ``energies`` and ``shapes`` are lists or comma-separated strings (shape groups expand,
    :func:`~lyapcert.bench.shapes.resolve_shapes`); ``seeds`` a count or a list
    (:func:`resolve_seeds`). ``executor``: any :class:`concurrent.futures.Executor`; ``None``
    runs inline when ``workers <= 1`` and in a ``ProcessPoolExecutor(workers)`` (spawned
    processes) otherwise. In parallel, cells use one torch thread unless ``settings.threads``
    says otherwise. ``retry_errors`` reruns the cells whose file records an error (or cannot
    be read). ``command`` is recorded in ``sweep.json`` and ``summary.md``; ``None`` keeps the
    one an earlier run recorded.
    """
    out = Path(out)
    energy_list = [e.strip() for e in energies.split(",")] if isinstance(energies, str) else list(energies)
    energy_list = [e for e in energy_list if e]
    shape_list, seed_list = resolve_shapes(shapes), resolve_seeds(seeds)
    parallel = executor is not None or workers > 1
    sdict = _settings_dict(settings, parallel)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    previous = read_sweep_record(out)
    if command is None:
        command = previous.get("command")
    record = {"command": command, "energies": energy_list, "shapes": shape_list, "seeds": seed_list,
              "settings": sdict, "runs": list(previous.get("runs", []))}
    write_sweep_record(out, record)
    started, t_start = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), time.perf_counter()

    keys = [(e, sh, sd) for e in energy_list for sh in shape_list for sd in seed_list]
    specs, done = _pending_cells(out, keys, sdict, retry_errors)
    n_err = 0
    with Progress(done + len(specs), label="bench", enabled=progress) as bar:
        bar.update(done, postfix=f"{done} already done")

        def finish(result: dict[str, Any]) -> None:
            nonlocal n_err
            write_cell(out, result)
            r = result["row"]
            n_err += r["status"] == "error"
            bar.update(1, postfix=f"{r['energy']} {r['shape']} s{r['seed']}: {r['status']}" + (f" ({n_err} errors)" if n_err else ""))

        executor_name = _run_cells(specs, finish, executor, workers) if parallel else _run_inline(specs, finish)

    record["runs"].append({
        "command": command, "started": started, "wall_s": round(time.perf_counter() - t_start, 1),
        "cells_run": len(specs), "cells_already_done": done, "errors": n_err,
        "executor": executor_name, "workers": workers, "cpu_count": os.cpu_count(),
    })
    write_sweep_record(out, record)

    wanted = set(keys)
    all_rows = load_rows(out)
    write_tables(out, all_rows)
    summarise(out)
    return [r for r in all_rows if (r["energy"], r["shape"], int(r["seed"])) in wanted]


def _settings_dict(settings: SweepSettings | dict[str, Any] | None, parallel: bool) -> dict[str, Any]:
    """The cells' settings as a plain dict; one torch thread per cell in parallel unless set."""
    if isinstance(settings, dict):
        settings = SweepSettings(**settings)
    sdict = (settings or SweepSettings()).as_dict()
    if parallel and sdict["threads"] is None:
        sdict["threads"] = 1
    return sdict


def _pending_cells(out: Path, keys: list[tuple[str, str, int]], sdict: dict[str, Any],
                   retry_errors: bool) -> tuple[list[dict[str, Any]], int]:
    """``(specs to run, number of cells already done)``. A cell is done when its file exists
    (with ``retry_errors``: and records no error). With ``settings.certify``, a note on
    stderr names the finished cells that were run without it (they stay uncertified)."""
    specs, done, uncertified = [], 0, 0
    for energy, shape, seed in keys:
        path = cell_path(out, energy, shape, seed)
        if path.exists():
            row = read_row(path)
            if sdict["certify"] and row is not None:
                uncertified += row["status"] == "ok" and not row.get("cert_verdict")
            if not (retry_errors and (row is None or row["status"] == "error")):
                done += 1
                continue
        specs.append({"energy": energy, "shape": shape, "seed": seed, "settings": sdict})
    if uncertified:
        print(f"lyapcert bench: note: {uncertified} finished cell(s) in {out} were run without --certify and are "
              "skipped, so they stay uncertified; use a new --out (or delete their files in cells/) to certify them",
              file=sys.stderr)
    return specs, done


def _run_inline(specs: list[dict[str, Any]], finish: Callable[[dict[str, Any]], None]) -> str:
    for spec in specs:
        finish(run_cell(spec))
    return "inline"


def _run_cells(specs: list[dict[str, Any]], finish: Callable[[dict[str, Any]], None],
               executor: cf.Executor | None, workers: int) -> str:
    """Submit every cell to ``executor`` (``None``: a spawned ``ProcessPoolExecutor(workers)``,
    shut down at the end) and pass each result to ``finish`` as it completes; a cell whose worker
    failed (died, could not pickle, ...) is recorded as an error. Returns the executor's
    class name."""
    own = executor is None
    if own:
        executor = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))
    try:
        futures = {executor.submit(run_cell, spec): spec for spec in specs}
        for fut in cf.as_completed(futures):
            try:
                result = fut.result()
            except Exception as exc:  # noqa: BLE001 -- the worker itself failed
                row = empty_row(futures[fut])
                row.update(status="error", error=f"{type(exc).__name__}: {exc}")
                result = {"row": row, "details": {"traceback": traceback.format_exc()}}
            finish(result)
    finally:
        if own:
            executor.shutdown(wait=True)
    return type(executor).__name__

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

One sweep at a time writes ``out``: the sweep holds ``out/sweep.lock`` throughout and another
refuses at once (or, with ``wait=True``, waits for it). Ctrl-C cancels the cells not yet
finished (stopping the workers of the pool the sweep made), records the run in ``sweep.json``
as interrupted and raises :class:`SweepInterrupted`; every finished cell's file is complete
and no partial file is left, so the same call resumes.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import functools
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from ..progress import Progress
from .cells import SweepSettings, empty_row, run_cell
from ..analysis.curated import SETS
from ..data import LASA_NAMES
from ..energies import names
from ..errors import InvalidInputError, UnknownNameError
from .shapes import resolve_shapes, shape_groups
from .store import (append_sweep_run, cell_path, load_rows, read_row, read_sweep_record, summarise, sweep_lock, write_cell,
                    write_sweep_record, write_tables)


def check_names(energies: Sequence[str], shapes: Sequence[str]) -> None:
    """Refuse, before any cell runs, an energy family or a shape that does not exist."""
    if not energies or not shapes:
        raise InvalidInputError(f"a sweep needs at least one energy and one shape; got energies {list(energies)}, shapes {list(shapes)}")
    bad = [e for e in energies if e not in names()]
    if bad:
        raise UnknownNameError(f"unknown energy famil{'y' if len(bad) == 1 else 'ies'} {bad}; expected some of {names()}")
    known = {n.lower() for n in LASA_NAMES} | set(SETS)
    bad = [sh for sh in shapes if sh.lower() not in known and sh not in known]
    if bad:
        raise UnknownNameError(f"unknown shape(s) {bad}; expected LASA shapes ({', '.join(LASA_NAMES)}), curated sets "
                               f"({', '.join(SETS)}) or groups ({', '.join(shape_groups())})")


def resolve_seeds(seeds: int | Iterable[int]) -> list[int]:
    """``3`` -> ``[0, 1, 2]``; a list is kept."""
    if isinstance(seeds, (int, np.integer)):
        return list(range(int(seeds)))
    return [int(s) for s in seeds]


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a sweep. The message says how many cells are done; their files are
    complete, the cells that were running left none, and the run is in ``sweep.json`` with
    ``interrupted: true``: the same call resumes."""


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
    wait: bool = False,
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
    one an earlier run recorded. The sweep holds ``out``'s lock
    (:func:`~lyapcert.bench.store.sweep_lock`) throughout; ``wait`` waits for a run that holds it.

    Raises:
        SweepInUseError: another run holds ``out`` and ``wait`` is false.
        SweepInterrupted: Ctrl-C; the cells that had not finished are cancelled (the workers
            of the executor made here are stopped), nothing partial is left in ``out``.
    """
    out = Path(out)
    energy_list = [e.strip() for e in energies.split(",")] if isinstance(energies, str) else list(energies)
    energy_list = [e for e in energy_list if e]
    shape_list, seed_list = resolve_shapes(shapes), resolve_seeds(seeds)
    check_names(energy_list, shape_list)
    parallel = executor is not None or workers > 1
    sdict = _settings_dict(settings, parallel)
    keys = [(e, sh, sd) for e in energy_list for sh in shape_list for sd in seed_list]
    with sweep_lock(out, wait=wait):
        (out / "cells").mkdir(parents=True, exist_ok=True)
        command = _start_record(out, command, {"energies": energy_list, "shapes": shape_list, "seeds": seed_list,
                                               "settings": sdict})
        run = {"command": command, "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               "executor": _executor_name(executor, parallel), "workers": workers, "cpu_count": os.cpu_count()}
        specs, done = _pending_cells(out, keys, sdict, retry_errors)
        execute = functools.partial(_run_cells, executor=executor, workers=workers) if parallel else _run_inline
        _run_and_record(out, specs, done, run, execute, progress)
        all_rows = load_rows(out)
        write_tables(out, all_rows)
        summarise(out)
    wanted = set(keys)
    return [r for r in all_rows if (r["energy"], r["shape"], int(r["seed"])) in wanted]


def _start_record(out: Path, command: str | None, grid: dict[str, Any]) -> str | None:
    """Write this run's command and grid at the top of ``sweep.json`` (the earlier runs kept)
    and return the command (``None``: the one recorded before)."""
    previous = read_sweep_record(out)
    if command is None:
        command = previous.get("command")
    write_sweep_record(out, {"command": command, **grid, "runs": list(previous.get("runs", []))})
    return command


def _executor_name(executor: cf.Executor | None, parallel: bool) -> str:
    """What ``sweep.json`` records as the run's executor."""
    if not parallel:
        return "inline"
    return type(executor).__name__ if executor is not None else cf.ProcessPoolExecutor.__name__


def _run_and_record(out: Path, specs: list[dict[str, Any]], done: int, run: dict[str, Any],
                    execute: Callable[[list[dict[str, Any]], Callable[[dict[str, Any]], None]], None],
                    progress: bool) -> None:
    """Run ``specs`` through ``execute(specs, finish)``, writing each cell's file as it finishes
    and showing progress, then append ``run`` with its counts to ``sweep.json``.

    Raises:
        SweepInterrupted: Ctrl-C; the run is recorded first, with ``interrupted: true``.
    """
    t_start = time.perf_counter()
    tally = {"cells_run": 0, "errors": 0}

    def record(interrupted: bool) -> None:
        append_sweep_run(out, {**run, "wall_s": round(time.perf_counter() - t_start, 1), **tally,
                               "cells_already_done": done, "interrupted": interrupted})

    try:
        with Progress(done + len(specs), label="bench", enabled=progress, initial=done) as bar:
            bar.update(0, postfix=f"{done} already done")

            def finish(result: dict[str, Any]) -> None:
                write_cell(out, result)
                r = result["row"]
                tally["cells_run"] += 1
                tally["errors"] += r["status"] == "error"
                n_err = tally["errors"]
                bar.update(1, postfix=f"{r['energy']} {r['shape']} s{r['seed']}: {r['status']}" + (f" ({n_err} errors)" if n_err else ""))

            execute(specs, finish)
    except KeyboardInterrupt:
        record(interrupted=True)
        raise SweepInterrupted(f"{done + tally['cells_run']} of {done + len(specs)} cells done, "
                               "rerun the same command to resume") from None
    record(interrupted=False)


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


def _run_inline(specs: list[dict[str, Any]], finish: Callable[[dict[str, Any]], None]) -> None:
    for spec in specs:
        finish(run_cell(spec))


def _run_cells(specs: list[dict[str, Any]], finish: Callable[[dict[str, Any]], None],
               executor: cf.Executor | None, workers: int) -> None:
    """Submit every cell to ``executor`` (``None``: a spawned ``ProcessPoolExecutor(workers)``,
    shut down at the end) and pass each result to ``finish`` as it completes; a cell whose worker
    failed (died, could not pickle, ...) is recorded as an error. If anything stops the loop
    (Ctrl-C), the cells not finished are cancelled and the pool made here is stopped at once:
    its workers, which ignore Ctrl-C themselves, are terminated."""
    own = executor is None
    children_before = set(mp.active_children())
    if own:
        executor = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_init_worker)
    futures: dict[cf.Future, dict[str, Any]] = {}
    try:
        with _sigint_ignored() if own else contextlib.nullcontext():  # our workers start with Ctrl-C ignored
            for spec in specs:
                futures[executor.submit(run_cell, spec)] = spec
        for fut in cf.as_completed(futures):
            finish(_result_of(fut, futures[fut]))
    except BaseException:
        for fut in futures:
            fut.cancel()
        if own:
            _terminate_children(children_before)
        raise
    finally:
        if own:
            executor.shutdown(wait=True, cancel_futures=True)


def _result_of(fut: cf.Future, spec: dict[str, Any]) -> dict[str, Any]:
    """The cell result of a finished future; an error row when its worker failed."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 -- the worker itself failed
        row = empty_row(spec)
        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
        return {"row": row, "details": {"traceback": traceback.format_exc()}}


def _init_worker() -> None:
    """Worker initializer: leave Ctrl-C to the sweep, which stops the pool."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _terminate_children(before: set[mp.process.BaseProcess]) -> None:
    """Terminate (SIGTERM) the live child processes started since ``before`` was taken: the
    pool's workers, even those still starting (importing torch) or in the middle of a cell.
    The pool, broken, then stops at once."""
    for child in mp.active_children():
        if child not in before:
            child.terminate()


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT in the block (from the main thread only; elsewhere a no-op), so processes
    started in it begin with Ctrl-C ignored; a Ctrl-C within the block is lost."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)  # None: set outside Python

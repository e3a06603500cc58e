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
import ctypes
import functools
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.curated import SETS
from ..data import LASA_NAMES
from ..datasets import STACKED_PREFIX, STACKED_PRESETS, resolve_kind, stacked_shapes
from ..energies import names
from ..errors import InvalidInputError, UnknownNameError
from ..progress import Progress
from .cells import SweepSettings, empty_row, run_cell
from .record import check_settings, finish_run, options_error, read_sweep_record, set_aside, start_run
from .shapes import resolve_shapes, shape_groups
from .store import (
    InvalidCellsError,
    cell_path,
    describe_invalid,
    load_rows,
    scan_cells,
    summarise,
    sweep_lock,
    write_cell,
    write_tables,
)


def check_names(energies: Sequence[str], shapes: Sequence[str]) -> None:
    """Refuse, before any cell runs, an energy family or a shape that does not exist (LASA shapes, curated
    sets and stacked LASA sets resolve as :func:`lyapcert.datasets.resolve_kind` does)."""
    if not energies or not shapes:
        raise InvalidInputError(
            f"a sweep needs at least one energy and one shape; got energies {list(energies)}, shapes {list(shapes)}"
        )
    bad = [e for e in energies if e not in names()]
    if bad:
        raise UnknownNameError(
            f"unknown energy famil{'y' if len(bad) == 1 else 'ies'} {bad}; expected some of {names()}"
        )
    bad = []
    for sh in shapes:
        try:
            if resolve_kind(sh) == "stacked":
                stacked_shapes(sh)  # the stacked set's own error for an unknown or repeated shape
        except UnknownNameError:
            bad.append(sh)
    if bad:
        raise UnknownNameError(
            f"unknown shape(s) {bad}; expected LASA shapes ({', '.join(LASA_NAMES)}), curated sets "
            f"({', '.join(SETS)}), stacked LASA sets ({', '.join(STACKED_PRESETS)} or {STACKED_PREFIX}A+B[+...]) "
            f"or groups ({', '.join(shape_groups())})"
        )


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
    new_sweep: bool = False,
) -> list[dict[str, Any]]:
    """Run every (energy, shape, seed) cell not yet in ``out/cells`` and return the rows of
    all the requested cells (those run now and those found).

    ``energies`` and ``shapes`` are lists or comma-separated strings (shape groups expand,
    :func:`~lyapcert.bench.shapes.resolve_shapes`); ``seeds`` a count or a list
    (:func:`resolve_seeds`). ``executor``: any :class:`concurrent.futures.Executor`; ``None``
    runs inline when ``workers <= 1`` and in a ``ProcessPoolExecutor(workers)`` (spawned
    processes that die with the sweep's process) otherwise. In parallel, cells use one torch
    thread unless ``settings.threads`` says otherwise. ``retry_errors`` reruns the cells whose
    file records an error. ``command`` is recorded in ``sweep.json`` and ``summary.md``;
    ``None`` keeps the one an earlier run recorded. The sweep holds ``out``'s lock
    (:func:`~lyapcert.bench.store.sweep_lock`) throughout; ``wait`` waits for a run that holds it.

    Before any cell runs: the settings must be those of the sweep already in ``out`` (its
    ``sweep.json`` and its cell files), unless ``new_sweep`` moves that sweep to
    ``out/superseded/<time>/`` first; every cell file of ``out/cells`` is checked
    (:func:`~lyapcert.bench.store.scan_cells`), and an invalid one among the requested cells is
    recomputed (a note on stderr names it and why), while one outside them is refused.

    Raises:
        SweepInUseError: another run holds ``out`` and ``wait`` is false.
        SweepOptionsError: ``settings`` differ from the sweep's in ``out`` (and not ``new_sweep``).
        SweepRecordError: ``out/sweep.json`` is damaged (and not ``new_sweep``).
        InvalidCellsError: an invalid cell file outside the requested cells.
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
        record = _prepare(out, sdict, new_sweep)
        specs, done = _pending_cells(out, keys, sdict, retry_errors)
        grid = {"energies": energy_list, "shapes": shape_list, "seeds": seed_list}
        run = {
            "command": command if command is not None else record.get("command"),
            "executor": _executor_name(executor, parallel),
            "workers": workers,
            "cpu_count": os.cpu_count(),
        }
        execute = functools.partial(_run_cells, executor=executor, workers=workers) if parallel else _run_inline
        run_id = start_run(out, record, run, grid, sdict)
        all_rows = _run_and_record(out, run_id, specs, done, execute, progress)
    wanted = set(keys)
    return [r for r in all_rows if (r["energy"], r["shape"], int(r["seed"])) in wanted]


def _prepare(out: Path, sdict: dict[str, Any], new_sweep: bool) -> dict[str, Any]:
    """``out``'s sweep record, after setting the previous sweep aside (``new_sweep``) or checking
    that its settings are ``sdict``'s; creates ``out/cells``."""
    if new_sweep:
        moved = set_aside(out)
        if moved is not None:
            print(f"lyapcert bench: note: --new-sweep: moved the previous sweep of {out} to {moved}", file=sys.stderr)
    record = read_sweep_record(out, strict=True)
    check_settings(out, record, sdict)
    if (out / "cells").exists() and not (out / "cells").is_dir():
        raise InvalidInputError(
            f"{out / 'cells'} is a file, expected the folder of the sweep's cell files; move it "
            "away, or use another --out"
        )
    (out / "cells").mkdir(parents=True, exist_ok=True)
    return record


def _executor_name(executor: cf.Executor | None, parallel: bool) -> str:
    """What ``sweep.json`` records as the run's executor."""
    if not parallel:
        return "inline"
    return type(executor).__name__ if executor is not None else cf.ProcessPoolExecutor.__name__


def _run_and_record(
    out: Path,
    run_id: str,
    specs: list[dict[str, Any]],
    done: int,
    execute: Callable[[list[dict[str, Any]], Callable[[dict[str, Any], dict[str, Any]], None]], None],
    progress: bool,
) -> list[dict[str, Any]]:
    """Run ``specs`` through ``execute(specs, finish)``, writing each cell's file as it finishes
    and showing progress, then the tables; mark run ``run_id`` of ``sweep.json`` finished,
    interrupted or failed with its counts. Returns every row of ``out``.

    Raises:
        SweepInterrupted: Ctrl-C; the run is recorded first, as interrupted.
    """
    t_start = time.perf_counter()
    tally = {"cells_run": 0, "errors": 0}

    def record(status: str, **extra: Any) -> None:
        finish_run(
            out,
            run_id,
            status,
            wall_s=round(time.perf_counter() - t_start, 1),
            **tally,
            cells_already_done=done,
            **extra,
        )

    try:
        with Progress(done + len(specs), label="bench", enabled=progress, initial=done) as bar:
            bar.update(0, postfix=f"{done} already done")

            def finish(spec: dict[str, Any], result: dict[str, Any]) -> None:
                write_cell(out, result, settings=spec["settings"])
                r = result["row"]
                tally["cells_run"] += 1
                tally["errors"] += r["status"] == "error"
                n_err = tally["errors"]
                bar.update(
                    1,
                    postfix=f"{r['energy']} {r['shape']} s{r['seed']}: {r['status']}"
                    + (f" ({n_err} errors)" if n_err else ""),
                )

            execute(specs, finish)
        all_rows = load_rows(out)
        write_tables(out, all_rows)
        summarise(out)
    except KeyboardInterrupt:
        record("interrupted")
        raise SweepInterrupted(
            f"{done + tally['cells_run']} of {done + len(specs)} cells done, rerun the same command to resume"
        ) from None
    except BaseException as exc:
        with contextlib.suppress(Exception):  # the original error matters more than the record's
            record("failed", error=f"{type(exc).__name__}: {exc}"[:500])
        raise
    record("finished")
    return all_rows


def _settings_dict(settings: SweepSettings | dict[str, Any] | None, parallel: bool) -> dict[str, Any]:
    """The cells' settings as a plain dict; one torch thread per cell in parallel unless set."""
    if isinstance(settings, dict):
        settings = SweepSettings(**settings)
    sdict = (settings or SweepSettings()).as_dict()
    if parallel and sdict["threads"] is None:
        sdict["threads"] = 1
    return sdict


def _pending_cells(
    out: Path, keys: list[tuple[str, str, int]], sdict: dict[str, Any], retry_errors: bool
) -> tuple[list[dict[str, Any]], int]:
    """``(specs to run, number of cells already done)``, after checking every file of
    ``out/cells`` (:func:`~lyapcert.bench.store.scan_cells`). A cell is done when its file is
    valid (with ``retry_errors``: and records no error); an invalid file among ``keys`` is
    recomputed, with a note on stderr naming it and why.

    Raises:
        SweepOptionsError: a valid cell file was run with other settings than ``sdict``.
        InvalidCellsError: an invalid cell file that is none of ``keys``.
    """
    scan = scan_cells(out, sdict)
    if scan.other_settings:
        p, diffs = next(iter(scan.other_settings.items()))
        raise options_error(
            out,
            f"{p} and {len(scan.other_settings) - 1} other cell file(s)" if len(scan.other_settings) > 1 else str(p),
            diffs,
        )
    paths = {cell_path(out, *key): key for key in keys}
    stray = {p: why for p, why in scan.invalid.items() if p not in paths}
    if stray:
        raise InvalidCellsError(
            f"{out / 'cells'} holds {len(stray)} invalid file(s) that are none of this run's cells: "
            f"{describe_invalid(stray)}; "
            "nothing was run. Delete them (or move them out of cells/), or rerun with the energies, shapes and seeds "
            "they are named for to recompute them"
        )
    redo = {p: why for p, why in scan.invalid.items() if p in paths}
    if redo:
        print(
            f"lyapcert bench: note: recomputing {len(redo)} invalid cell file(s) in {out / 'cells'}: "
            f"{describe_invalid(redo)}",
            file=sys.stderr,
        )
    specs, done = [], 0
    for path, (energy, shape, seed) in paths.items():
        row = scan.rows.get(path)
        if row is not None and not (retry_errors and row["status"] == "error"):
            done += 1
            continue
        specs.append({"energy": energy, "shape": shape, "seed": seed, "settings": sdict})
    return specs, done


def _run_inline(specs: list[dict[str, Any]], finish: Callable[[dict[str, Any], dict[str, Any]], None]) -> None:
    for spec in specs:
        finish(spec, run_cell(spec))


def _run_cells(
    specs: list[dict[str, Any]],
    finish: Callable[[dict[str, Any], dict[str, Any]], None],
    executor: cf.Executor | None,
    workers: int,
) -> None:
    """Submit every cell to ``executor`` (``None``: a spawned ``ProcessPoolExecutor(workers)``
    whose workers die with this process, :func:`_init_worker`; shut down at the end) and pass
    each result to ``finish`` as it completes; a cell whose worker failed (died, could not
    pickle, ...) is recorded as an error. If anything stops the loop (Ctrl-C), the cells not
    finished are cancelled and the pool made here is stopped at once: its workers, which ignore
    Ctrl-C themselves, are terminated."""
    own = executor is None
    children_before = set(mp.active_children())
    pool = (
        executor
        if executor is not None
        else cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_init_worker, initargs=(os.getpid(),)
        )
    )
    futures: dict[cf.Future, dict[str, Any]] = {}
    try:
        with _sigint_ignored() if own else contextlib.nullcontext():  # our workers start with Ctrl-C ignored
            for spec in specs:
                futures[pool.submit(run_cell, spec)] = spec
        for fut in cf.as_completed(futures):
            finish(futures[fut], _result_of(fut, futures[fut]))
    except BaseException:
        for fut in futures:
            fut.cancel()
        if own:
            _terminate_children(children_before)
        raise
    finally:
        if own:
            pool.shutdown(wait=True, cancel_futures=True)


def _result_of(fut: cf.Future, spec: dict[str, Any]) -> dict[str, Any]:
    """The cell result of a finished future; an error row when its worker failed."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 -- the worker itself failed
        row = empty_row(spec)
        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
        return {"row": row, "details": {"traceback": traceback.format_exc()}}


#: Seconds between two checks of a worker's watchdog that the sweep's process is alive.
WATCHDOG_INTERVAL = 0.5

#: Linux prctl option: the signal a process gets when its parent dies.
_PR_SET_PDEATHSIG = 1


def _init_worker(parent_pid: int | None = None) -> None:
    """Worker initializer: leave Ctrl-C to the sweep, which stops the pool; and die with the
    sweep's process ``parent_pid``, however it ends (``kill -9`` included), rather than stay
    blocked on the pool's queue for good. On Linux the kernel sends the worker SIGKILL when its
    parent dies (``prctl(PR_SET_PDEATHSIG)``); everywhere, a daemon thread checks every
    :data:`WATCHDOG_INTERVAL` seconds that the parent is still the worker's parent and ends the
    worker (``os._exit``) when it is not. A parent that died while the worker was starting
    (importing torch) is caught at once by the first check."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is None:
        return
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="lyapcert-parent-watchdog", daemon=True).start()


def _watch_parent(parent_pid: int) -> None:
    """End this process once ``parent_pid`` is no longer its parent (it died; the worker was
    adopted by init or a subreaper)."""
    while os.getppid() == parent_pid:
        time.sleep(WATCHDOG_INTERVAL)
    os._exit(1)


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

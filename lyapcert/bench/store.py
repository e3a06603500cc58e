"""The files of a sweep's output directory ``out``; every write is atomic.

* ``cells/<energy>__<shape>__<seed>.json`` -- one file per finished cell
  (``{"row": ..., "details": ...}``, :func:`write_cell`), written as soon as the cell
  finishes by the process that runs the sweep, so workers need no shared file system;
* ``cells.csv`` / ``cells.json`` -- the tidy table, one row per cell
  (:data:`~lyapcert.bench.cells.COLUMNS`, :func:`write_tables`);
* ``sweep.json`` -- the command and settings of the last run, and ``runs``: one record per
  run, appended when the run ends or is interrupted (:func:`read_sweep_record`,
  :func:`write_sweep_record`, :func:`append_sweep_run`);
* ``summary.md`` -- Tables II and III of the cells (:func:`summarise`);
* ``sweep.lock`` -- the :class:`filelock.FileLock` a sweep holds while it writes ``out``
  (:func:`sweep_lock`): a second sweep on the same ``out`` refuses at once, or waits.

A write goes to a temporary file beside its target and is renamed onto it, so a reader (or a
sweep interrupted mid-write) never sees a partial file, and the temporary file is removed
when the write fails or is interrupted.

In JSON, NaN is ``null`` and infinities are the strings ``"inf"`` / ``"-inf"``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import sys
import uuid
from pathlib import Path
from typing import Any, Iterator, Sequence

import filelock
import numpy as np

from ..errors import InvalidInputError, SweepInUseError
from .cells import COLUMNS, FLOAT_COLUMNS
from .tables import summary_markdown


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def cell_path(out: str | Path, energy: str, shape: str, seed: int) -> Path:
    """``out/cells/<energy>__<shape>__<seed>.json``, other characters than ``[A-Za-z0-9-_.]``
    replaced by ``_``."""
    return Path(out) / "cells" / f"{_safe(energy)}__{_safe(shape)}__{int(seed)}.json"


#: The lock file of a sweep's output directory (:func:`sweep_lock`).
LOCK_NAME = "sweep.lock"


def _atomic_write_text(path: Path, text: str) -> Path:
    """Write ``text`` to a temporary file beside ``path``, then rename it onto ``path``; the
    temporary file (unique to this call) is removed if anything, Ctrl-C included, stops it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def lock_path(out: str | Path) -> Path:
    """``out/sweep.lock``, the file :func:`sweep_lock` locks."""
    return Path(out) / LOCK_NAME


@contextlib.contextmanager
def sweep_lock(out: str | Path, *, wait: bool = False) -> Iterator[Path]:
    """Hold :func:`lock_path` (a :class:`filelock.FileLock`; on a local file system an OS lock,
    which the OS releases if the process dies) for the block, creating ``out`` if needed: one
    sweep at a time writes ``out``.

    ``wait``: when another run holds it, say so on stderr and wait for it; otherwise refuse at once.

    Raises:
        SweepInUseError: another run (process or thread) holds the lock and ``wait`` is false.
    """
    path = lock_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = filelock.FileLock(path)
    try:
        lock.acquire(timeout=0)
    except filelock.Timeout:
        if not wait:
            raise SweepInUseError(
                f"{Path(out)} is in use: another lyapcert bench run holds its lock {path} (expected a free "
                "output directory); wait for that run to finish, add --wait to queue behind it, or use another --out"
            ) from None
        print(f"lyapcert bench: note: another run holds {path}; waiting for it to finish", file=sys.stderr)
        lock.acquire()
    try:
        yield path
    finally:
        lock.release()


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (np.floating,)):
        return _jsonable(float(v))
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def _from_json_row(row: dict[str, Any]) -> dict[str, Any]:
    out = {c: row.get(c) for c in COLUMNS}
    for c in FLOAT_COLUMNS:
        v = out[c]
        out[c] = math.nan if v is None else float(v)
    return out


def write_cell(out: str | Path, result: dict[str, Any]) -> Path:
    """Write a :func:`~lyapcert.bench.cells.run_cell` result to its :func:`cell_path`."""
    row = result["row"]
    path = cell_path(out, row["energy"], row["shape"], row["seed"])
    return _atomic_write_text(path, json.dumps(_jsonable(result), indent=1))


def read_cell(path: str | Path) -> dict[str, Any]:
    """A cell file as ``{"row", "details"}``; the row has every column, NaN for missing floats.

    Raises:
        OSError, ValueError, KeyError: the file cannot be read or is not a cell file.
    """
    data = json.loads(Path(path).read_text())
    return {"row": _from_json_row(data["row"]), "details": data.get("details", {})}


def read_row(path: str | Path) -> dict[str, Any] | None:
    """The row of a cell file, or ``None`` if the file is foreign or damaged."""
    try:
        return read_cell(path)["row"]
    except (OSError, ValueError, KeyError):
        return None


def load_rows(out: str | Path) -> list[dict[str, Any]]:
    """Every cell row found in ``out/cells`` (foreign or damaged files left out), sorted by
    (energy, shape, seed)."""
    rows = [row for p in sorted((Path(out) / "cells").glob("*.json")) if (row := read_row(p)) is not None]
    return sorted(rows, key=lambda r: (str(r["energy"]), str(r["shape"]), int(r["seed"])))


def load_result_dirs(dirs: Sequence[str | Path]) -> list[dict[str, Any]]:
    """The rows of several sweep output directories, concatenated in the order given.

    Raises:
        InvalidInputError: a directory has no ``cells/`` (it is not a sweep output).
    """
    rows: list[dict[str, Any]] = []
    for d in dirs:
        if not (Path(d) / "cells").is_dir():
            raise InvalidInputError(f"{d} has no cells/ directory (expected a lyapcert bench output directory)")
        rows += load_rows(d)
    return rows


def write_tables(out: str | Path, rows: list[dict[str, Any]]) -> dict[str, Path]:
    """``cells.csv`` and ``cells.json`` (one row per cell, :data:`~lyapcert.bench.cells.COLUMNS`)."""
    out = Path(out)
    sio = io.StringIO()
    w = csv.DictWriter(sio, fieldnames=list(COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r.get(c) is None else r.get(c)) for c in COLUMNS})
    return {
        "csv": _atomic_write_text(out / "cells.csv", sio.getvalue()),
        "json": _atomic_write_text(out / "cells.json", json.dumps([_jsonable({c: r.get(c) for c in COLUMNS}) for r in rows], indent=1)),
    }


def read_sweep_record(out: str | Path) -> dict[str, Any]:
    """``out/sweep.json`` as a dict (empty when it is missing or unreadable)."""
    try:
        record = json.loads((Path(out) / "sweep.json").read_text())
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def write_sweep_record(out: str | Path, record: dict[str, Any]) -> Path:
    """Write ``out/sweep.json``."""
    return _atomic_write_text(Path(out) / "sweep.json", json.dumps(_jsonable(record), indent=1))


def append_sweep_run(out: str | Path, run: dict[str, Any]) -> Path:
    """Append ``run`` to the ``runs`` of ``out/sweep.json`` as it is on disk now (so no record
    written since this run read the file is lost); call it under :func:`sweep_lock`."""
    record = read_sweep_record(out)
    runs = record.get("runs")
    record["runs"] = [*(runs if isinstance(runs, list) else []), run]
    return write_sweep_record(out, record)


def summarise(out: str | Path, command: str | None = None) -> str:
    """Write ``out/summary.md`` (:func:`~lyapcert.bench.tables.summary_markdown` of the cell
    files) and return its text. The command is taken from ``out/sweep.json`` when not given."""
    if command is None:
        command = read_sweep_record(out).get("command")
    text = summary_markdown(load_rows(out), command)
    _atomic_write_text(Path(out) / "summary.md", text)
    return text

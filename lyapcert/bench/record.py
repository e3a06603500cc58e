"""``sweep.json``: what a sweep's output directory holds, and every run that wrote into it.

::

    {"format": 2, "command": "lyapcert bench ...",          # the last run's command
     "energies": [...], "shapes": [...], "seeds": [...],      # the last run's grid
     "settings": {...},                                       # the sweep's settings (its first run's)
     "runs": [{"id", "command", "settings", "energies", "shapes", "seeds", "started", "pid",
               "executor", "workers", "cpu_count", "status": "started", ...}, ...]}

A run is recorded *before* it does any work, with ``status: "started"``
(:func:`start_run`), and updated when it ends (:func:`finish_run`): ``"finished"``,
``"interrupted"`` (Ctrl-C) or ``"failed"`` (an error stopped it), with its wall time, the
cells run and the time it ended. A run killed outright (``kill -9``, a power cut) stays
``"started"``: visible as started and never finished. Every write is atomic
(:func:`lyapcert.atomic.write_json`).

The settings are the sweep's: a later run with other settings is refused
(:func:`check_settings`, :class:`SweepOptionsError`) rather than resuming the cells under a
new label; ``--new-sweep`` moves the previous sweep aside (:func:`set_aside`) and starts a
new one. Earlier formats are read: a ``sweep.json`` without ``runs`` (format 1) or without
some settings (those show as "(not recorded)", so such a sweep is resumed only by a run that
starts a new one).
"""

from __future__ import annotations

import json
import math
import os
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import write_json
from ..errors import InvalidInputError
from .cells import settings_diff

#: The file, and the format :func:`start_run` writes.
SWEEP_FILE = "sweep.json"
FORMAT = 2

#: Where :func:`set_aside` moves a previous sweep (``out/superseded/<UTC time>/``).
SUPERSEDED = "superseded"

#: The files of a sweep that :func:`set_aside` moves (``cells/`` and the tables built from it).
SWEEP_FILES = ("cells", SWEEP_FILE, "cells.csv", "cells.json", "summary.md")


class SweepRecordError(InvalidInputError):
    """``sweep.json`` cannot be read as a sweep record (not JSON, not an object, ``runs`` not a
    list): the message names the file and what to do."""


class SweepOptionsError(InvalidInputError):
    """A run's settings differ from those of the sweep in its output directory: the message
    names each differing setting with its two values, and the fixes (a new ``--out``, or
    ``--new-sweep``)."""


def jsonable(v: Any) -> Any:
    """``v`` with NumPy scalars as Python ones, NaN as ``None`` and infinities as the strings
    ``"inf"`` / ``"-inf"`` (so that it is valid JSON)."""
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else (None if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    return v


def now() -> str:
    """The UTC time as ``2026-12-20T11:59:55Z``."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def read_sweep_record(out: str | Path, *, strict: bool = False) -> dict[str, Any]:
    """``out/sweep.json`` as a dict; ``{}`` when it is missing.

    ``strict=False`` (for labels such as the summary's command): ``{}`` also when it cannot be
    read. ``strict=True`` (before a run writes into ``out``): a damaged record is an error, so
    that no run history is overwritten unseen.

    Raises:
        SweepRecordError: with ``strict``, the file is not JSON, not an object, or its ``runs``
            or ``settings`` have the wrong type.
    """
    path = Path(out) / SWEEP_FILE
    try:
        text = path.read_text()
    except FileNotFoundError:
        return {}
    except (OSError, UnicodeDecodeError) as exc:
        return _damaged(path, f"cannot be read ({exc})", strict)
    try:
        record = json.loads(text)
    except ValueError as exc:
        return _damaged(path, f"is not JSON ({exc})", strict)
    if not isinstance(record, dict):
        return _damaged(path, f"holds a JSON {type(record).__name__}, expected an object", strict)
    for key, kind in (("runs", list), ("settings", dict)):
        if key in record and not isinstance(record[key], kind):
            return _damaged(path, f"has '{key}' of type {type(record[key]).__name__}, expected {kind.__name__}", strict)
    return record


def _damaged(path: Path, what: str, strict: bool) -> dict[str, Any]:
    if strict:
        raise SweepRecordError(
            f"{path} {what}, so the sweep's settings and run history are unknown; restore it "
            f"(e.g. from git), or add --new-sweep to set the directory's sweep aside and start a new one"
        )
    return {}


def write_sweep_record(out: str | Path, record: dict[str, Any]) -> Path:
    """Write ``out/sweep.json`` atomically."""
    return write_json(Path(out) / SWEEP_FILE, jsonable(record), indent=1)


def _show(v: Any) -> str:
    return v if isinstance(v, str) else json.dumps(v)


def check_settings(out: str | Path, record: dict[str, Any], settings: dict[str, Any]) -> None:
    """Refuse a run whose ``settings`` differ from the sweep's (``record["settings"]``), before
    any work; a record without settings accepts any.

    Raises:
        SweepOptionsError: the settings differ (each difference named with both values).
    """
    recorded = record.get("settings")
    if not isinstance(recorded, dict):
        return
    diffs = settings_diff(recorded, settings)
    if diffs:
        raise options_error(Path(out), f"{Path(out) / SWEEP_FILE}", diffs)


def options_error(out: Path, where: str, diffs: list[tuple[str, Any, Any]]) -> SweepOptionsError:
    """The :class:`SweepOptionsError` for ``diffs`` between the settings recorded in ``where``
    and this run's."""
    shown = "; ".join(f"{name} {_show(a)} there, {_show(b)} now" for name, a, b in diffs[:8])
    more = f"; and {len(diffs) - 8} more" if len(diffs) > 8 else ""
    return SweepOptionsError(
        f"{out} holds a sweep run with other settings than this run's ({where}): {shown}{more}; resuming would "
        f"label its cells with settings they were not run with. Rerun with the sweep's settings to resume it, "
        f"use a new --out, or add --new-sweep to move that sweep to {out / SUPERSEDED}/ and start a new one"
    )


def set_aside(out: str | Path) -> Path | None:
    """Move the sweep in ``out`` (:data:`SWEEP_FILES` that exist) to
    ``out/superseded/<UTC time>/`` (each a rename, so nothing is copied or lost) and return
    that folder; ``None`` when there is no sweep to move."""
    out = Path(out)
    present = [name for name in SWEEP_FILES if (out / name).exists()]
    if not present:
        return None
    stamp = now().replace(":", "")
    dest = out / SUPERSEDED / stamp
    k = 1
    while dest.exists():
        k += 1
        dest = out / SUPERSEDED / f"{stamp}-{k}"
    dest.mkdir(parents=True)
    for name in present:
        os.replace(out / name, dest / name)
    return dest


def start_run(
    out: str | Path, record: dict[str, Any], run: dict[str, Any], grid: dict[str, Any], settings: dict[str, Any]
) -> str:
    """Record ``run`` (its command, grid, settings, start time, ``status: "started"``) in
    ``out/sweep.json`` before the run does any work; the earlier runs and the sweep's settings
    are kept (a record without settings takes these). Returns the run's id for
    :func:`finish_run`."""
    run_id = uuid.uuid4().hex[:12]
    runs = list(record.get("runs", []))
    runs.append(
        {"id": run_id, **run, **grid, "settings": settings, "started": now(), "pid": os.getpid(), "status": "started"}
    )
    sweep_settings = record["settings"] if isinstance(record.get("settings"), dict) else settings
    write_sweep_record(
        out, {"format": FORMAT, "command": run.get("command"), **grid, "settings": sweep_settings, "runs": runs}
    )
    return run_id


def finish_run(out: str | Path, run_id: str, status: str, **fields: Any) -> Path:
    """Mark run ``run_id`` of ``out/sweep.json`` as ended (``status``: ``"finished"``,
    ``"interrupted"`` or ``"failed"``) with ``fields`` (wall time, counts) and the end time;
    a record that lost the run (edited meanwhile) gets it appended."""
    record = read_sweep_record(out)
    runs = list(record.get("runs", []))
    ended = {"status": status, "interrupted": status == "interrupted", "ended": now(), **fields}
    for run in runs:
        if isinstance(run, dict) and run.get("id") == run_id:
            run.update(ended)
            break
    else:
        runs.append({"id": run_id, **ended})
    record["runs"] = runs
    return write_sweep_record(out, record)

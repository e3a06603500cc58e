"""The files of a sweep's output directory ``out``; every write is atomic (:mod:`lyapcert.atomic`).

* ``cells/<energy>__<shape>__<seed>.json`` -- one file per finished cell
  (``{"row", "settings", "details"}``, :func:`write_cell`), written as soon as the cell
  finishes by the process that runs the sweep, so workers need no shared file system;
* ``cells.csv`` / ``cells.json`` -- the tidy table, one row per cell
  (:data:`~lyapcert.bench.cells.COLUMNS`, :func:`write_tables`);
* ``sweep.json`` -- the sweep's settings and one record per run (:mod:`lyapcert.bench.record`);
* ``summary.md`` -- Tables II and III of the cells (:func:`summarise`);
* ``sweep.lock`` -- the :class:`filelock.FileLock` a sweep holds while it writes ``out``
  (:func:`sweep_lock`): a second sweep on the same ``out`` refuses at once, or waits.

Every cell file is checked when read (:func:`read_cell`, :func:`scan_cells`): it parses, its
row has the key columns with the right types, it is the cell its name says, and its settings
(or, for a file written before cells recorded them, its fit and epochs) are the sweep's.
:func:`load_rows` never returns the rows of a directory with an invalid cell file: it raises
:class:`InvalidCellsError` naming the files and why. Temporary files of interrupted writes
(:func:`lyapcert.atomic.is_temporary`) are skipped.

Several directories are pooled by :func:`load_result_dirs` (:func:`pool_cells`), each
experiment once: a cell in two directories with the same training settings must have the
same metrics and is merged into one row (the verification columns of whichever copy has them);
the same cell with other metrics is refused (:class:`DuplicateCellError`).

In JSON, NaN is ``null`` and infinities are the strings ``"inf"`` / ``"-inf"``.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import filelock

from ..atomic import is_temporary, write_json, write_text
from ..errors import InvalidInputError, SweepInUseError
from .cells import (
    BOOL_COLUMNS,
    COLUMNS,
    FLOAT_COLUMNS,
    INT_COLUMNS,
    NOT_RECORDED,
    STATUSES,
    STR_COLUMNS,
    row_settings_diff,
    settings_diff,
)
from .record import jsonable, options_error, read_sweep_record
from .tables import IDENTITY_COLUMNS, VERIFICATION_GROUPS, cell_label, first_metric_difference, summary_markdown


class InvalidCellsError(InvalidInputError):
    """Cell files of a sweep directory are damaged (empty, truncated, not a cell) or are not
    the cell their name says: the message names each file, why, and the fix."""


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def cell_path(out: str | Path, energy: str, shape: str, seed: int) -> Path:
    """``out/cells/<energy>__<shape>__<seed>.json``, other characters than ``[A-Za-z0-9-_.]``
    replaced by ``_``."""
    return Path(out) / "cells" / f"{_safe(energy)}__{_safe(shape)}__{int(seed)}.json"


#: The lock file of a sweep's output directory (:func:`sweep_lock`).
LOCK_NAME = "sweep.lock"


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


def _from_json_row(row: dict[str, Any]) -> dict[str, Any]:
    out = {c: row.get(c) for c in COLUMNS}
    for c in FLOAT_COLUMNS:
        v = out[c]
        out[c] = math.nan if v is None else float(v)
    return out


def write_cell(out: str | Path, result: dict[str, Any], settings: dict[str, Any] | None = None) -> Path:
    """Write a :func:`~lyapcert.bench.cells.run_cell` result to its :func:`cell_path`, with the
    ``settings`` it was run with (:meth:`~lyapcert.bench.cells.SweepSettings.as_dict`), which
    a resumed sweep checks against its own."""
    row = result["row"]
    path = cell_path(out, row["energy"], row["shape"], row["seed"])
    data = {
        "row": result["row"],
        **({"settings": settings} if settings is not None else {}),
        "details": result.get("details", {}),
    }
    return write_json(path, jsonable(data), indent=1)


class CellFileError(InvalidInputError):
    """One cell file is not a valid cell file; the message says why (for :func:`scan_cells`)."""


_FLOAT_STRINGS = ("inf", "-inf", "nan")


def _type_problem(column: str, v: Any) -> str | None:
    """Why ``v`` is not a value of ``column`` (``None`` when it is one)."""
    if v is None:
        return None
    if column in INT_COLUMNS:
        ok = isinstance(v, int) and not isinstance(v, bool)
    elif column in FLOAT_COLUMNS:
        ok = (isinstance(v, (int, float)) and not isinstance(v, bool)) or (
            isinstance(v, str) and v.lower() in _FLOAT_STRINGS
        )
    elif column in BOOL_COLUMNS:
        ok = isinstance(v, bool)
    elif column in STR_COLUMNS:
        ok = isinstance(v, str)
    else:
        ok = True
    return None if ok else f"'{column}' is {json.dumps(v)[:40]}"


def _check_row(row: Any) -> None:
    """Raise :class:`CellFileError` unless ``row`` is a cell row: its key columns present and
    not null, every column of the right type (a metric may be null: not computed, or NaN), a
    known status."""
    if not isinstance(row, dict):
        raise CellFileError("no 'row' object")
    missing = [c for c in ("energy", "shape", "seed", "fit", "status") if row.get(c) is None]
    if missing:
        raise CellFileError(f"its row lacks {', '.join(missing)}")
    bad = [p for c in COLUMNS if c in row and (p := _type_problem(c, row[c]))]
    if bad:
        raise CellFileError("wrong type: " + ", ".join(bad[:3]))
    if row["status"] not in STATUSES:
        raise CellFileError(f"status {row['status']!r}, expected one of {', '.join(STATUSES)}")


def read_cell(path: str | Path) -> dict[str, Any]:
    """A cell file as ``{"row", "settings", "details"}`` (``settings`` ``None`` in a file written
    before cells recorded them); the row has every column, NaN for missing floats.

    Raises:
        CellFileError: the file cannot be read, is empty, is not JSON, is not a cell file, or
            holds another cell than its name says (the message says which).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise CellFileError(f"cannot be read ({exc})") from None
    if not text.strip():
        raise CellFileError("empty")
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise CellFileError(f"not JSON, truncated? ({exc})") from None
    if not isinstance(data, dict):
        raise CellFileError(f"a JSON {type(data).__name__}, not a cell object")
    _check_row(data.get("row"))
    row = data["row"]
    expected = cell_path(".", row["energy"], row["shape"], row["seed"]).name
    if path.name != expected:
        raise CellFileError(
            f"holds the cell {row['energy']} / {row['shape']} / seed {row['seed']}, whose file is {expected}"
        )
    for key in ("settings", "details"):
        if data.get(key) is not None and not isinstance(data[key], dict):
            raise CellFileError(f"'{key}' is not an object")
    return {"row": _from_json_row(row), "settings": data.get("settings"), "details": data.get("details") or {}}


def read_row(path: str | Path) -> dict[str, Any] | None:
    """The row of a cell file, or ``None`` if it is not a valid cell file (:func:`read_cell`)."""
    try:
        return read_cell(path)["row"]
    except CellFileError:
        return None


@dataclasses.dataclass
class CellScan:
    """What :func:`scan_cells` found in ``out/cells``: the valid rows by file, the invalid files
    with the reason, and the valid files run with other settings, with the differences."""

    rows: dict[Path, dict[str, Any]]
    invalid: dict[Path, str]
    other_settings: dict[Path, list[tuple[str, Any, Any]]]
    others: list[Path]  # files in cells/ that are not JSON files (nor temporary ones)
    settings: dict[Path, dict[str, Any] | None] = dataclasses.field(default_factory=dict)  # of the valid rows' files


def scan_cells(out: str | Path, settings: dict[str, Any] | None) -> CellScan:
    """Read and check every ``*.json`` of ``out/cells`` (temporary files skipped): a file is
    invalid when :func:`read_cell` refuses it; a valid one whose settings (or, when it records
    none, its fit and epochs) differ from ``settings`` is listed with the differences
    (``settings`` ``None``: not compared)."""
    scan = CellScan({}, {}, {}, [])
    folder = Path(out) / "cells"
    for p in sorted(folder.iterdir()) if folder.is_dir() else []:
        if is_temporary(p) or p.is_dir():
            continue
        if p.suffix != ".json":
            scan.others.append(p)
            continue
        try:
            cell = read_cell(p)
        except CellFileError as exc:
            scan.invalid[p] = str(exc)
            continue
        if settings is not None:
            diffs = (
                settings_diff(cell["settings"], settings)
                if cell["settings"] is not None
                else row_settings_diff(cell["row"], settings)
            )
            if diffs:
                scan.other_settings[p] = diffs
                continue
        scan.rows[p] = cell["row"]
        scan.settings[p] = cell["settings"]
    return scan


def describe_invalid(invalid: dict[Path, str], limit: int = 5) -> str:
    """``a.json (empty), b.json (not JSON ...)`` for the first ``limit`` files, ``and N more``."""
    shown = ", ".join(f"{p.name} ({why})" for p, why in list(invalid.items())[:limit])
    return shown + (f", and {len(invalid) - limit} more" if len(invalid) > limit else "")


def _row_order(item: tuple[Path, dict[str, Any]]) -> tuple[str, str, int]:
    r = item[1]
    return str(r["energy"]), str(r["shape"]), int(r["seed"])


def load_cells(out: str | Path) -> list[tuple[Path, dict[str, Any], dict[str, Any] | None]]:
    """``[(file, row, settings)]`` for every cell of ``out/cells``, sorted by (energy, shape,
    seed), each file checked (:func:`scan_cells`, against the settings of ``out/sweep.json``
    when it records them); ``settings`` is the cell file's, else the sweep's, else ``None``.

    Raises:
        InvalidCellsError: a cell file is invalid (every one named, with why).
        SweepOptionsError: a cell file was run with other settings than the sweep's.
    """
    out = Path(out)
    recorded = read_sweep_record(out).get("settings")
    recorded = recorded if isinstance(recorded, dict) else None
    scan = scan_cells(out, recorded)
    if scan.invalid:
        raise InvalidCellsError(
            f"{out / 'cells'} holds {len(scan.invalid)} invalid cell file(s): "
            f"{describe_invalid(scan.invalid)}; no table "
            "is made from a directory with invalid cells: rerun the lyapcert bench command of its sweep.json to "
            "recompute them, or delete them"
        )
    if scan.other_settings:
        p, diffs = next(iter(scan.other_settings.items()))
        raise options_error(out, f"{p.name} against {out / 'sweep.json'}", diffs)
    return [(p, row, scan.settings.get(p) or recorded) for p, row in sorted(scan.rows.items(), key=_row_order)]


def load_rows(out: str | Path) -> list[dict[str, Any]]:
    """Every cell row of ``out/cells``, sorted by (energy, shape, seed), each file checked
    (:func:`load_cells`).

    Raises:
        InvalidCellsError: a cell file is invalid (every one named, with why).
        SweepOptionsError: a cell file was run with other settings than the sweep's.
    """
    return [row for _, row, _ in load_cells(out)]


def load_result_dirs(
    dirs: Sequence[str | Path], *, allow_different: str | None = None, note: Callable[[str], None] | None = None
) -> list[dict[str, Any]]:
    """The rows of several sweep output directories (:func:`load_cells`), in the order given,
    each experiment counted once (:func:`pool_cells`: a cell found in several directories is
    merged into its first copy). ``note`` receives the one-line notes of :class:`PoolReport`
    (default: printed to stderr).

    Raises:
        InvalidInputError: a directory has no ``cells/`` (it is not a sweep output), or no cell file.
        InvalidCellsError: a directory holds an invalid cell file.
        DuplicateCellError: one cell, with the same training settings, has other metrics in two
            directories (unless ``allow_different="first"``).
    """
    sources = []
    for d in dirs:
        cells = Path(d) / "cells"
        if not cells.is_dir():
            raise InvalidInputError(f"{d} has no cells/ directory (expected a lyapcert bench output directory)")
        found = load_cells(d)
        if not found:
            others = sorted(p.name for p in cells.iterdir() if not is_temporary(p))
            what = f"only {len(others)} other file(s): {', '.join(others[:5])}" if others else "nothing"
            raise InvalidInputError(
                f"{cells} holds no cell file ({what}); expected <energy>__<shape>__<seed>.json "
                "files written by lyapcert bench: run the sweep first, or pass its output directory"
            )
        sources.append((str(d), found))
    rows, report = pool_cells(sources, allow_different=allow_different)
    for line in report.lines():
        (note or (lambda text: print(f"lyapcert: note: {text}", file=sys.stderr)))(line)
    return rows


# ----------------------------------------------------------------------------- pooling directories

#: Settings that decide only the verification columns: a sweep with ``--certify`` trains and
#: measures the same models as one without.
VERIFICATION_SETTINGS: tuple[str, ...] = ("certify", "certify_global", "certify_time_limit", "certify_max_boxes")

#: The values of ``allow_different`` (``lyapcert tables --allow-duplicate-cells``).
ALLOW_DIFFERENT: tuple[str, ...] = ("first",)


class DuplicateCellError(InvalidInputError):
    """Two directories hold the same cell, trained with the same settings, with other metrics:
    not the same experiment after all (a code change between the sweeps?), so neither copy is
    picked silently."""


def training_difference(a: dict[str, Any] | None, b: dict[str, Any] | None) -> tuple[str, Any, Any] | None:
    """``(setting, a's value, b's value)`` for the first setting that can change a cell's
    metrics (all but :data:`~lyapcert.bench.cells.RESULT_NEUTRAL_SETTINGS` and
    :data:`VERIFICATION_SETTINGS`) on which two cells' settings differ; ``None`` when they
    agree, or when either is unknown (``None``). A setting only one of them records is not
    compared: the metrics then decide."""
    if a is None or b is None:
        return None
    for name, x, y in settings_diff(a, b):
        if name not in VERIFICATION_SETTINGS and not (x == NOT_RECORDED or y == NOT_RECORDED):
            return name, x, y
    return None


@dataclasses.dataclass
class PoolReport:
    """What :func:`pool_cells` merged, and how."""

    merged: dict[tuple[str, str], int] = dataclasses.field(default_factory=dict)  # (first dir, later dir) -> cells
    filled: int = 0  # merged cells whose verification columns came from the later directory (the first had none)
    conflicts: list[str] = dataclasses.field(default_factory=list)  # verification columns disagree: the first kept
    kept_first: list[str] = dataclasses.field(default_factory=list)  # other metrics, allow_different="first"
    distinct: list[str] = dataclasses.field(default_factory=list)  # same cell, other training settings: both kept

    def lines(self) -> list[str]:
        """The notes, one line each (none when nothing was found twice)."""

        def some(items: list[str]) -> str:
            return items[0] + (f"; and {len(items) - 1} more" if len(items) > 1 else "")

        out = []
        if self.merged:
            where = ", ".join(f"{k} in both {a} and {b}" for (a, b), k in self.merged.items())
            out.append(
                f"merged {sum(self.merged.values())} duplicate cell(s), each counted once (the same cell, training "
                f"settings and metrics): {where}"
                + (
                    f"; the verification columns of {self.filled} taken from the later directory (the first had none)"
                    if self.filled
                    else ""
                )
            )
        if self.conflicts:
            out.append(
                f"the verification columns of {len(self.conflicts)} merged cell(s) disagree, kept those of the first "
                f"directory given: {some(self.conflicts)}"
            )
        if self.kept_first:
            out.append(
                f"{len(self.kept_first)} merged cell(s) have other metrics in a later directory, kept the first "
                f"given (--allow-duplicate-cells first): {some(self.kept_first)}"
            )
        if self.distinct:
            out.append(
                f"{len(self.distinct)} cell(s) are in several directories with other training settings, pooled as "
                f"distinct cells: {some(self.distinct)}"
            )
        return out


Cell = tuple[Path, dict[str, Any], "dict[str, Any] | None"]


def pool_cells(
    sources: Sequence[tuple[str, Sequence[Cell]]], *, allow_different: str | None = None
) -> tuple[list[dict[str, Any]], PoolReport]:
    """Pool the cells (:func:`load_cells`) of several directories ``[(name, cells)]``, each
    experiment once. A cell is named by :data:`~lyapcert.bench.tables.IDENTITY_COLUMNS`
    (energy, shape, seed, fit, epochs) and its training settings (:func:`training_difference`:
    timings, host, threads and the certify settings are not part of it). A later copy of a
    cell is merged into the first: its rows must agree on every
    :data:`~lyapcert.bench.tables.METRIC_COLUMNS`; the merged row keeps each proof's
    verification columns (:data:`~lyapcert.bench.tables.VERIFICATION_GROUPS`) from whichever
    copy has them, the first given's when both do (a disagreement is noted). The same cell
    name with other training settings is another experiment: both rows are kept (noted).

    Returns:
        The rows, in the order given with later copies dropped, and the :class:`PoolReport`.

    Raises:
        DuplicateCellError: a cell has other metrics in two directories, naming the two files
            and the first differing metric (``allow_different="first"``: the first kept, noted).
    """
    if allow_different not in (None, *ALLOW_DIFFERENT):
        raise InvalidInputError(
            f"allow_different is {allow_different!r}, expected None or one of {', '.join(ALLOW_DIFFERENT)}"
        )
    report = PoolReport()
    kept: list[dict[str, Any]] = []
    by_name: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for d, cells in sources:
        for path, row, settings in cells:
            same = by_name.setdefault(tuple(row.get(c) for c in IDENTITY_COLUMNS), [])
            match = next((e for e in same if training_difference(e["settings"], settings) is None), None)
            if match is not None:
                _merge(match, (d, path, row), allow_different, report)
                continue
            if same:
                name, a, b = training_difference(same[0]["settings"], settings) or ("?", None, None)
                report.distinct.append(f"{cell_label(row)}: {name} {a!r} in {same[0]['dir']}, {b!r} in {d}")
            entry = {"dir": d, "path": path, "row": dict(row), "settings": settings}
            same.append(entry)
            kept.append(entry)
    return [e["row"] for e in kept], report


def _merge(
    first: dict[str, Any], later: tuple[str, Path, dict[str, Any]], allow_different: str | None, report: PoolReport
) -> None:
    """Merge ``later`` (directory, file, row) into the ``first`` copy of its cell (:func:`pool_cells`)."""
    d, path, row = later
    label = cell_label(row)
    diff = first_metric_difference(first["row"], row)
    if diff is not None:
        col, a, b = diff
        if allow_different is None:
            raise DuplicateCellError(
                f"{first['path']} and {path} hold the same cell, {label}, trained with the same settings, with other "
                f"results: {col} {a!r} in the first, {b!r} in the second (expected identical metrics, as one "
                "experiment gives: a code change between the two sweeps?); pass only one of the directories, or add "
                "--allow-duplicate-cells first to keep the first given"
            )
        report.kept_first.append(f"{label}: {col} {a!r} in {first['dir']}, {b!r} in {d}")
    filled = False
    for group in VERIFICATION_GROUPS.values():
        if row.get(group[0]) is None:
            continue
        if first["row"].get(group[0]) is None:
            first["row"].update({c: row.get(c) for c in group})
            filled = True
        elif (vd := first_metric_difference(first["row"], row, group[:-1])) is not None:
            report.conflicts.append(f"{label}: {vd[0]} {vd[1]!r} in {first['dir']}, {vd[2]!r} in {d}")
    report.filled += filled
    report.merged[(first["dir"], d)] = report.merged.get((first["dir"], d), 0) + 1


def write_tables(out: str | Path, rows: list[dict[str, Any]]) -> dict[str, Path]:
    """``cells.csv`` and ``cells.json`` (one row per cell, :data:`~lyapcert.bench.cells.COLUMNS`)."""
    out = Path(out)
    sio = io.StringIO()
    w = csv.DictWriter(sio, fieldnames=list(COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r.get(c) is None else r.get(c)) for c in COLUMNS})
    return {
        "csv": write_text(out / "cells.csv", sio.getvalue()),
        "json": write_json(out / "cells.json", [jsonable({c: r.get(c) for c in COLUMNS}) for r in rows], indent=1),
    }


def summarise(out: str | Path, command: str | None = None) -> str:
    """Write ``out/summary.md`` (:func:`~lyapcert.bench.tables.summary_markdown` of the cell
    files) and return its text. The command is taken from ``out/sweep.json`` when not given."""
    if command is None:
        command = read_sweep_record(out).get("command")
    text = summary_markdown(load_rows(out), command)
    write_text(Path(out) / "summary.md", text)
    return text

"""Demonstrations from files: NumPy ``.npz`` (read and write) and CSV with a header row.

Both loaders read arrays as stored and hand them to :func:`~lyapcert.data.from_arrays`,
which fills in what a file leaves out and checks everything; every mistake raises one
:mod:`lyapcert.errors` exception whose one-line message names the file and says what was
expected and what was found.

Units
-----
Numbers are read in *data units* and never converted: positions in any length unit (LASA:
millimetres), times in any time unit (e.g. seconds), velocities in length per time unit.
Training rescales positions and velocities by ``scale`` (see :mod:`lyapcert.data`); time is
never rescaled.

``.npz`` files
--------------
A zip archive written by ``numpy.savez`` holding plain numeric arrays (lyapcert never
unpickles, so object arrays are refused). Exactly one of two layouts:

* **stacked** (demos of equal length): ``positions`` ``(L, T, n)``; optional ``velocities``
  ``(L, T, n)``; ``times`` ``(L, T)`` or ``(T,)`` (shared by all demos);
* **per demo** (lengths may differ; what :func:`save_npz` writes): ``positions_0``,
  ``positions_1``, ... ``(T_k, n)``, numbered from 0 without gaps; optional ``velocities_k``
  ``(T_k, n)`` and ``times_k`` ``(T_k,)``, each for every demo or for none.

Optional keys in either layout: ``target`` ``(n,)``, ``scale`` (one positive number),
``name`` (0-d string) and ``units`` (0-d string: the length unit of the positions, such as
``"mm"`` or ``"m"``, shown in the figures' axis labels; ``units=`` or ``lyapcert fit --units``
override it, and without either the axes are labelled without a unit). No other key is accepted
(a misspelt ``velocity`` would otherwise be ignored silently). Times are required: a file
without them loads only with ``dt=`` (the sample period in the file's time unit; times are then
``k * dt``), and ``dt=`` is refused for a file that stores times.

CSV files
---------
UTF-8 text, comma separated, one sample per row, with a **header row** naming the columns:

* ``demo`` -- demo id (any text). Rows are grouped by id; demos are numbered 0, 1, ... in
  order of first appearance (error messages use these numbers and list the ids), and each
  demo keeps its rows in file order;
* ``t`` -- time, strictly increasing within each demo. The column may be left out when
  ``dt=`` is given (times ``k * dt`` per demo); ``dt=`` is refused when it is present;
* positions ``x1, x2, ..., xn`` (ordered by number) or else those of ``x, y, z`` present, or
  the columns named by ``position_columns=``;
* optional velocities ``v1..vn`` or ``vx, vy, vz`` (or ``velocity_columns=``), as many as
  positions. Other columns are ignored.

Example (``examples/data/demo3d.csv``)::

    demo,t,x,y,z
    0,0.0,1.0,0.5,0.3
    0,0.1,0.863266,0.571441,0.268381
    ...

What is inferred
----------------
* velocities, when absent: ``np.gradient(positions, times, axis=0)`` per demo;
* ``target``, when neither stored nor passed: the mean of the demos' final points;
* ``scale``, when neither stored nor passed: ``max |x - target|`` over all samples;
* ``name``: the file stem (or the stored ``name``), characters that are not printable kept
  as their escapes (``\\x1b``);
* ``units``: the stored ``units``, else none (a CSV has no place for it: pass ``units=``).

Keyword arguments ``target=``, ``target_tol=``, ``scale=``, ``name=`` and ``units=`` take
precedence over what the file stores (``target=None`` keeps the stored or inferred target).

What is refused
---------------
* a missing file, a directory, an empty or unreadable file (not a zip archive, truncated,
  not UTF-8 text), object arrays, unknown or misnumbered keys, mixed layouts
  (:class:`~lyapcert.errors.DataError`);
* a CSV without a header row (a first row of numbers), duplicate, missing or non-numeric
  cells, rows with more or fewer fields than the header (:class:`DataError`,
  :class:`InvalidInputError`);
* missing times without ``dt=``, or times with ``dt=``;
* wrong shapes, fewer than 2 samples per demo, state dimension below 2
  (:class:`~lyapcert.errors.DimensionError`);
* NaN, inf, entries larger than :data:`~lyapcert.data.validation.MAX_ABS` (``1e150``) in
  magnitude, positions whose extent around the target is below ``1e-150`` (their squares
  underflow), outliers (a sample more than ``1e6`` times the data's typical distance from
  the target or speed, named by demo and sample), and data whose finite-difference
  velocities or scaled coordinates would overflow float64
  (:class:`~lyapcert.errors.InvalidInputError`);
* times not strictly increasing, and demos not ending at a common target within
  ``target_tol * max |x - target|`` (:class:`DataError`).
"""

from __future__ import annotations

import csv
import difflib
import re
import zipfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path
from ..errors import DataError, DimensionError, InvalidInputError, LyapcertError
from .arrays import DEFAULT_TARGET_TOL, from_arrays
from .demonstrations import Demonstrations
from .validation import check_positions, demo_list

# ---------------------------------------------------------------------------------------
# Shared
# ---------------------------------------------------------------------------------------


def _require_file(path: Path, what: str) -> None:
    """DataError unless ``path`` is an existing regular file."""
    if path.is_dir():
        raise DataError(f"{path} is a directory; expected {what}")
    if not path.exists():
        raise DataError(f"{path}: no such file; expected {what}")


@contextmanager
def _about(path: Path, note: str = "") -> Iterator[None]:
    """Re-raise a :class:`LyapcertError` with ``path`` in front of its message (and ``note``
    after it when the message names a demo)."""
    try:
        yield
    except LyapcertError as exc:
        msg = str(exc)
        if not msg.startswith(str(path)):
            msg = f"{path}: {msg}"
        if note and "demo " in msg:
            msg += note
        raise type(exc)(msg) from exc


def _check_positions(positions: Any) -> None:
    """The checks :func:`from_arrays` makes of the positions, run early so that their shape
    errors come before a complaint about missing times."""
    n = None
    for k, p in enumerate(demo_list(positions, "positions", 2)):
        n = check_positions(p, k, n).shape[1]


def _time_source(path: Path, has_times: bool, dt: Any, what: str) -> None:
    """Times come from the file or from ``dt``, exactly one of them."""
    if has_times and dt is not None:
        raise InvalidInputError(
            f"{path} stores {what}, so dt= must not be given (got dt={dt!r}); drop dt= or the times"
        )
    if not has_times and dt is None:
        raise DataError(
            f"{path} has no {what}: pass dt= (lyapcert fit: --dt; the sample period, in the file's time unit) to use "
            f"times k * dt, or store {what}"
        )


def _options(stem: str, stored: dict[str, Any], target: Any, target_tol: Any, kw: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :func:`from_arrays`: the file's ``stored`` options, overridden by
    ``kw`` and by ``target`` unless it is None; ``name`` defaults to ``stem``."""
    opts: dict[str, Any] = {"name": stem, "target_tol": target_tol, **stored, **kw}
    if target is not None:
        opts["target"] = target
    return opts


# ---------------------------------------------------------------------------------------
# NPZ
# ---------------------------------------------------------------------------------------

_STACKED = ("positions", "velocities", "times")
_STORED_OPTIONS = ("target", "scale", "name", "units")
_PER_DEMO = re.compile(r"^(positions|velocities|times)_(0|[1-9]\d*)$")
_NPZ_EXPECTED = (
    "a 'positions' array (L, T, n) or keys 'positions_0', 'positions_1', ... (T_k, n), with "
    "optional velocities and times of the same layout and optional 'target', 'scale', 'name', 'units'"
)


def _describe_bytes(path: Path) -> str:
    """What a file that is not a zip archive holds, for the error message."""
    size = path.stat().st_size
    if size == 0:
        return "the file is empty (0 bytes)"
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head.startswith(b"\x93NUMPY"):
        return "it holds a single .npy array (write a .npz archive with numpy.savez(path, positions=...))"
    if head.startswith(b"PK"):
        return f"it starts like a zip archive but its {size} bytes cannot be read as one (truncated or corrupt?)"
    return f"found {size} bytes starting with {head!r}, not a zip archive as numpy.savez writes"


def _npz_entry(f: Any, key: str, path: Path) -> np.ndarray:
    """The array stored under ``key``; DataError for object arrays and non-array members."""
    try:
        arr = f[key]
    except ValueError:
        raise DataError(
            f"{path}: entry {key!r} is not a plain numeric array (an object array, as numpy writes for "
            "demos of different lengths, or a corrupt entry) and lyapcert does not unpickle; store "
            "demos of different lengths as 'positions_0', 'positions_1', ..."
        ) from None
    if not isinstance(arr, np.ndarray):
        raise DataError(f"{path}: entry {key!r} is not a NumPy array (a zip member numpy.savez did not write)")
    return arr


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of the archive at ``path``; DataError if it is not a readable ``.npz``."""
    _require_file(path, "a .npz archive of demonstrations")
    try:
        if not zipfile.is_zipfile(path):
            raise DataError(f"{path} is not a .npz archive: {_describe_bytes(path)}")
        with np.load(path, allow_pickle=False) as f:
            return {k: _npz_entry(f, k, path) for k in f.files}
    except LyapcertError:
        raise
    except OSError as exc:
        raise DataError(f"{path} cannot be read: {exc.strerror or type(exc).__name__}") from None
    except Exception as exc:  # a damaged archive fails in many ways (zlib, zipfile, numpy)
        raise DataError(
            f"{path} is a zip archive but not a readable .npz archive (truncated or corrupt?): {type(exc).__name__}"
        ) from None


def _check_npz_keys(data: dict[str, np.ndarray], path: Path) -> None:
    """DataError for an empty archive, no positions, unknown keys or mixed layouts."""
    if not data:
        raise DataError(f"{path} holds no arrays; expected {_NPZ_EXPECTED}")
    unknown = sorted(k for k in data if k not in _STACKED + _STORED_OPTIONS and not _PER_DEMO.match(k))
    hints = [
        f"{k!r} -> {m[0]!r}" for k in unknown if (m := difflib.get_close_matches(k, _STACKED + _STORED_OPTIONS, 1))
    ]
    hint = f" (did you mean {', '.join(hints)}?)" if hints else ""
    per_demo = sorted(k for k in data if _PER_DEMO.match(k))
    stacked = [k for k in _STACKED if k in data]
    if "positions" not in data and not any(k.startswith("positions_") for k in per_demo):
        raise DataError(
            f"{path} has neither layout: expected a 'positions' array (L, T, n) or keys "
            f"'positions_0', 'positions_1', ...; found keys {sorted(data)}{hint}"
        )
    if unknown:
        raise DataError(f"{path}: unexpected key(s) {unknown}{hint}; expected {_NPZ_EXPECTED}")
    if stacked and per_demo:
        raise DataError(
            f"{path} mixes the two layouts: stacked key(s) {stacked} and per-demo key(s) "
            f"{per_demo[:4]}{' ...' if len(per_demo) > 4 else ''}; use one"
        )


def _npz_options(data: dict[str, np.ndarray], path: Path) -> dict[str, Any]:
    """``name``, ``units``, ``target`` and ``scale`` stored in the file (removed from ``data``)."""
    opts: dict[str, Any] = {}
    for key in ("name", "units"):
        if key in data:
            text = data.pop(key)
            if text.shape != () or text.dtype.kind not in "US":
                raise DataError(f"{path}: {key!r} must be a 0-d string; got dtype {text.dtype}, shape {text.shape}")
            value = text.item()
            opts[key] = value.decode("utf-8", "replace") if isinstance(value, bytes) else str(value)
    if "target" in data:
        opts["target"] = data.pop("target")
    if "scale" in data:
        scale = data.pop("scale")
        if scale.size != 1 or scale.dtype.kind not in "iuf":
            raise InvalidInputError(
                f"{path}: 'scale' must be one positive number; got dtype {scale.dtype}, shape {scale.shape}"
            )
        opts["scale"] = float(scale.reshape(()))
    return opts


def _per_demo_arrays(data: dict[str, np.ndarray], path: Path) -> tuple[list, list | None, list | None]:
    """``(positions, velocities, times)`` of the per-demo layout ``positions_k``, ...."""
    idx = sorted(int(m.group(2)) for k in data if (m := _PER_DEMO.match(k)) and m.group(1) == "positions")
    if idx != list(range(len(idx))):
        raise DataError(f"{path}: per-demo keys must be positions_0..positions_{len(idx) - 1}; got indices {idx}")
    pos = [data[f"positions_{k}"] for k in idx]
    optional: dict[str, list[np.ndarray] | None] = {}
    for key in ("velocities", "times"):
        have = sorted(int(m.group(2)) for k in data if (m := _PER_DEMO.match(k)) and m.group(1) == key)
        stray = [f"{key}_{k}" for k in have if k >= len(idx)]
        if stray:
            raise DataError(
                f"{path}: {stray} belong to no demo; the positions are positions_0..positions_{len(idx) - 1}"
            )
        if have and len(have) != len(idx):
            missing = [f"{key}_{k}" for k in idx if k not in have]
            raise DataError(f"{path}: give {key}_k for every demo or for none; missing {missing}")
        optional[key] = [data[f"{key}_{k}"] for k in idx] if have else None
    return pos, optional["velocities"], optional["times"]


def load_npz(
    path: str | Path,
    *,
    dt: float | None = None,
    target: Any = None,
    target_tol: float | None = DEFAULT_TARGET_TOL,
    **kw: Any,
) -> Demonstrations:
    """Load demonstrations from a ``.npz`` file (data units; format in the module docstring).

    Args:
        path: the archive.
        dt: sample period for a file without times (times ``k * dt``); refused if the file
            stores times.
        target: ``(n,)`` common end point; None keeps the stored ``target`` or the mean of
            the final points.
        target_tol: every demo must end within ``target_tol * max |x - target|`` of the
            target; None skips the check.
        **kw: ``scale=``, ``name=``, ``units=`` for :func:`~lyapcert.data.from_arrays` (they
            take precedence over the stored keys; ``name`` defaults to the file stem).

    Raises:
        DataError, InvalidInputError, DimensionError: see "What is refused" above.
    """
    path = Path(path)
    data = _read_npz(path)
    _check_npz_keys(data, path)
    opts = _options(path.stem, _npz_options(data, path), target, target_tol, kw)
    with _about(path):
        pos: np.ndarray | list[np.ndarray]
        vel: np.ndarray | list[np.ndarray] | None
        tim: np.ndarray | list[np.ndarray] | None
        if "positions" in data:
            pos, vel, tim = data["positions"], data.get("velocities"), data.get("times")
        else:
            pos, vel, tim = _per_demo_arrays(data, path)
        _check_positions(pos)
        _time_source(path, tim is not None, dt, "'times'" if "positions" in data else "'times_k'")
        return from_arrays(pos, vel, tim, dt=dt, **opts)


def save_npz(demos: Demonstrations, path: str | Path) -> Path:
    """Write ``demos`` in the per-demo layout read by :func:`load_npz`; returns the path.

    Stores ``positions_k``, ``velocities_k``, ``times_k``, ``target``, ``scale``, ``name``
    and (when known) ``units``, so :func:`load_npz` gives back the same container. The file
    is written at ``path`` exactly (no ``.npz`` suffix is appended).
    """
    if not isinstance(demos, Demonstrations):
        raise InvalidInputError(f"save_npz needs a Demonstrations; got {type(demos).__name__}")
    path = Path(path)
    arrays: dict[str, Any] = {  # Any: np.savez's allow_pickle is a keyword of another type
        "target": demos.target,
        "scale": np.array(demos.scale),
        "name": np.array(demos.name),
    }
    if demos.units is not None:
        arrays["units"] = np.array(demos.units)
    for k in range(demos.n_demos):
        arrays[f"positions_{k}"] = demos.positions[k]
        arrays[f"velocities_{k}"] = demos.velocities[k]
        arrays[f"times_{k}"] = demos.times[k]
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:  # the old file or the whole new one
        np.savez(fh, **arrays)
    return path


# ---------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------

_CSV_COLUMNS = (
    "'demo' (demo id), 't' (time), positions 'x1'..'xn' or 'x', 'y'[, 'z'] and optional "
    "velocities 'v1'..'vn' or 'vx', 'vy'[, 'vz']"
)


def _numbered(header: list[str], letter: str) -> list[str]:
    """The columns ``<letter>1, <letter>2, ...`` of ``header``, sorted by number."""
    pat = re.compile(rf"^{letter}(\d+)$")
    return sorted((h for h in header if pat.match(h)), key=lambda h: int(h[1:]))


def _is_number(cell: str) -> bool:
    """Whether ``cell`` parses as a float (a data cell, not a column name)."""
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _read_csv(path: Path) -> tuple[list[str] | None, list[tuple[int, list[str]]]]:
    """The stripped first non-blank row (None for an empty file) and the later non-blank rows
    with their line numbers; DataError if the file is not UTF-8 CSV text."""
    _require_file(path, "a CSV file of demonstrations")
    line = 0
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            rows = []
            for r in reader:
                line = reader.line_num
                if any(c.strip() for c in r):
                    rows.append((line, r))
    except (UnicodeDecodeError, csv.Error) as exc:
        where = f" (near line {line + 1})" if line else ""
        raise DataError(f"{path} is not UTF-8 CSV text{where}: {exc}") from None
    except OSError as exc:
        raise DataError(f"{path} cannot be read: {exc.strerror or type(exc).__name__}") from None
    if not rows:
        return None, []
    return [h.strip() for h in rows[0][1]], rows[1:]


def _check_header(path: Path, header: list[str] | None, dt: Any) -> list[str]:
    """The header, checked: present, not data, no duplicates, ``demo`` and ``t`` (unless ``dt``)."""
    if header is None:
        raise DataError(f"{path} is empty; expected a header row naming {_CSV_COLUMNS}, then one row per sample")
    required = ["demo"] + (["t"] if dt is None else [])
    missing = [c for c in required if c not in header]
    if missing and any(_is_number(h) for h in header):
        n = len(header) - 2
        example = (
            f"; for {len(header)} columns e.g. 'demo,t,{','.join(f'x{i + 1}' for i in range(n))}'" if n >= 2 else ""
        )
        raise DataError(
            f"{path} has no header row: its first row {header} holds numbers; a header row is expected "
            f"naming the columns {_CSV_COLUMNS}{example}"
        )
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise DataError(f"{path}: duplicate column names {dup} in header {header}")
    if missing:
        alt = " (or pass dt=, lyapcert fit: --dt, for samples evenly spaced in time)" if "t" in missing else ""
        raise DataError(
            f"{path}: missing required column(s) {missing}; header is {header}; expected {_CSV_COLUMNS}{alt}"
        )
    if dt is not None and "t" in header:
        raise InvalidInputError(
            f"{path} has a 't' column, so dt= must not be given (got dt={dt!r}); drop dt= or the column"
        )
    return header


def _csv_columns(
    path: Path, header: list[str], position_columns: Sequence[str] | None, velocity_columns: Sequence[str] | None
) -> tuple[list[str], list[str]]:
    """The position and velocity columns: as given, or found by name (see :func:`load_csv`)."""
    if position_columns is None:
        position_columns = _numbered(header, "x") or [c for c in ("x", "y", "z") if c in header]
        if not position_columns:
            raise DataError(
                f"{path}: no position columns found; expected x1..xn or x, y, z (or pass "
                f"position_columns=); header is {header}"
            )
    if velocity_columns is None:
        velocity_columns = _numbered(header, "v") or [c for c in ("vx", "vy", "vz") if c in header]
        if velocity_columns and len(velocity_columns) != len(position_columns):
            raise DimensionError(
                f"{path}: found {len(velocity_columns)} velocity columns {velocity_columns} for "
                f"{len(position_columns)} position columns {list(position_columns)}"
            )
    position_columns, velocity_columns = list(position_columns), list(velocity_columns or [])
    absent = [c for c in position_columns + velocity_columns if c not in header]
    if absent:
        raise DataError(f"{path}: column(s) {absent} not in header {header}")
    return position_columns, velocity_columns


def _csv_blocks(
    path: Path, header: list[str], rows: list[tuple[int, list[str]]], columns: list[str]
) -> tuple[list[str], list[np.ndarray]]:
    """The demo ids in order of first appearance and one ``(T_k, len(columns))`` float64
    block per id."""
    col = {h: i for i, h in enumerate(header)}
    groups: dict[str, list[list[float]]] = {}
    for line, r in rows:
        if len(r) != len(header):
            raise DataError(
                f"{path}, line {line}: expected {len(header)} fields as in the header {header}, got {len(r)} "
                f"({','.join(r)[:80]!r})"
            )
        values = []
        for c in columns:
            cell = r[col[c]].strip()
            try:
                values.append(float(cell))
            except ValueError:
                raise InvalidInputError(f"{path}, line {line}, column {c!r}: expected a number, got {cell!r}") from None
        groups.setdefault(r[col["demo"]].strip(), []).append(values)
    if not groups:
        raise InvalidInputError(f"{path} has a header but no data rows")
    return list(groups), [np.array(g, dtype=np.float64).reshape(len(g), len(columns)) for g in groups.values()]


def _id_note(ids: list[str]) -> str:
    """How demo numbers map to the file's demo ids (empty when they coincide)."""
    if ids == [str(k) for k in range(len(ids))]:
        return ""
    shown = ", ".join(f"{k}={i!r}" for k, i in enumerate(ids[:8])) + (", ..." if len(ids) > 8 else "")
    return f" (demos are numbered by first appearance of their id: {shown})"


def load_csv(
    path: str | Path,
    position_columns: Sequence[str] | None = None,
    velocity_columns: Sequence[str] | None = None,
    *,
    dt: float | None = None,
    target: Any = None,
    target_tol: float | None = DEFAULT_TARGET_TOL,
    **kw: Any,
) -> Demonstrations:
    """Load demonstrations from a CSV file with a header row (data units; format in the
    module docstring).

    Args:
        path: the CSV file.
        position_columns: position column names, in order (default: ``x1..xn`` or ``x, y, z``).
        velocity_columns: velocity column names (default: ``v1..vn`` or ``vx, vy, vz`` if
            present, else velocities by finite differences).
        dt: sample period for a file without a ``t`` column (times ``k * dt`` per demo);
            refused if the file has one.
        target: ``(n,)`` common end point; None: the mean of the final points.
        target_tol: every demo must end within ``target_tol * max |x - target|`` of the
            target; None skips the check.
        **kw: ``scale=``, ``name=``, ``units=`` for :func:`~lyapcert.data.from_arrays`
            (``name`` defaults to the file stem).

    Raises:
        DataError, InvalidInputError, DimensionError: see "What is refused" above.
    """
    path = Path(path)
    first, rows = _read_csv(path)
    header = _check_header(path, first, dt)
    pos_cols, vel_cols = _csv_columns(path, header, position_columns, velocity_columns)
    time_cols = ["t"] if dt is None else []
    ids, blocks = _csv_blocks(path, header, rows, time_cols + pos_cols + vel_cols)
    n_t, n_pos = len(time_cols), len(pos_cols)
    times = [b[:, 0] for b in blocks] if n_t else None
    pos = [b[:, n_t : n_t + n_pos] for b in blocks]
    vel = [b[:, n_t + n_pos :] for b in blocks] if vel_cols else None
    with _about(path, _id_note(ids)):
        return from_arrays(pos, vel, times, dt=dt, **_options(path.stem, {}, target, target_tol, kw))

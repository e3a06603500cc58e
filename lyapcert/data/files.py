"""Demonstrations from files: NumPy ``.npz`` (both ways) and CSV with a header row.

Both loaders read arrays in data units and hand them to :func:`~lyapcert.data.from_arrays`
(which fills in what a file leaves out and checks the common target); keyword arguments go
there too, and ``name`` defaults to the file stem.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..errors import DataError, DimensionError, InvalidInputError
from .arrays import from_arrays
from .demonstrations import Demonstrations

# ---------------------------------------------------------------------------------------
# NPZ
# ---------------------------------------------------------------------------------------

_PER_DEMO = re.compile(r"^positions_(\d+)$")


def _npz_options(data: dict[str, np.ndarray], stem: str) -> dict[str, Any]:
    """``name``, ``target`` and ``scale`` stored in the file (removed from ``data``)."""
    opts: dict[str, Any] = {"name": stem}
    if "name" in data:
        opts["name"] = str(data.pop("name"))
    if "target" in data:
        opts["target"] = data.pop("target")
    if "scale" in data:
        opts["scale"] = float(np.asarray(data.pop("scale")).reshape(()))
    return opts


def _per_demo_arrays(data: dict[str, np.ndarray], path: Path) -> tuple[list, list | None, list | None]:
    """``(positions, velocities, times)`` of the per-demo layout ``positions_k``, ...."""
    idx = sorted(int(m.group(1)) for k in data if (m := _PER_DEMO.match(k)))
    if not idx:
        raise DataError(
            f"{path} has neither layout: expected a 'positions' array (L, T, n) or keys "
            f"'positions_0', 'positions_1', ...; found keys {sorted(data)}"
        )
    if idx != list(range(len(idx))):
        raise DataError(f"{path}: per-demo keys must be positions_0..positions_{len(idx) - 1}; got indices {idx}")
    pos = [data[f"positions_{k}"] for k in idx]
    optional: dict[str, list[np.ndarray] | None] = {}
    for key in ("velocities", "times"):
        have = [k for k in idx if f"{key}_{k}" in data]
        if have and len(have) != len(idx):
            missing = [f"{key}_{k}" for k in idx if k not in have]
            raise DataError(f"{path}: give {key}_k for every demo or for none; missing {missing}")
        optional[key] = [data[f"{key}_{k}"] for k in idx] if have else None
    return pos, optional["velocities"], optional["times"]


def load_npz(path: str | Path, **kw: Any) -> Demonstrations:
    """Load demonstrations from a ``.npz`` file (data units).

    Two layouts are accepted:

    * stacked: ``positions`` ``(L, T, n)``, optional ``velocities`` ``(L, T, n)`` and
      ``times`` ``(L, T)`` or ``(T,)``;
    * per demo: ``positions_0, positions_1, ...`` ``(T_k, n)``, optional ``velocities_k``
      ``(T_k, n)`` and ``times_k`` ``(T_k,)`` (velocities/times for all demos or none).

    Optional keys in either layout: ``target`` ``(n,)``, ``scale`` (0-d) and ``name`` (0-d
    string). Keyword arguments are passed to :func:`~lyapcert.data.from_arrays` and take
    precedence over those keys; ``name`` defaults to the file stem.
    """
    path = Path(path)
    with np.load(path, allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    opts = _npz_options(data, path.stem)
    opts.update(kw)
    if "positions" in data:
        return from_arrays(data["positions"], data.get("velocities"), data.get("times"), **opts)
    return from_arrays(*_per_demo_arrays(data, path), **opts)


def save_npz(demos: Demonstrations, path: str | Path) -> Path:
    """Write ``demos`` in the per-demo layout read by :func:`load_npz`; returns the path.

    Stores ``positions_k``, ``velocities_k``, ``times_k``, ``target``, ``scale`` and
    ``name``, so :func:`load_npz` gives back the same container. The file is written at
    ``path`` exactly (no ``.npz`` suffix is appended).
    """
    if not isinstance(demos, Demonstrations):
        raise InvalidInputError(f"save_npz needs a Demonstrations; got {type(demos).__name__}")
    path = Path(path)
    arrays: dict[str, np.ndarray] = {
        "target": demos.target,
        "scale": np.array(demos.scale),
        "name": np.array(demos.name),
    }
    for k in range(demos.n_demos):
        arrays[f"positions_{k}"] = demos.positions[k]
        arrays[f"velocities_{k}"] = demos.velocities[k]
        arrays[f"times_{k}"] = demos.times[k]
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


# ---------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------


def _numbered(header: list[str], letter: str) -> list[str]:
    """The columns ``<letter>1, <letter>2, ...`` of ``header``, sorted by number."""
    pat = re.compile(rf"^{letter}(\d+)$")
    return sorted((h for h in header if pat.match(h)), key=lambda h: int(h[1:]))


def _read_csv(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """The stripped header and the non-blank rows with their line numbers."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise DataError(f"{path} is empty; expected a header row with 'demo', 't' and position columns") from None
        rows = [(reader.line_num, r) for r in reader if any(c.strip() for c in r)]
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise DataError(f"{path}: duplicate column names {dup} in header {header}")
    missing = [c for c in ("demo", "t") if c not in header]
    if missing:
        raise DataError(f"{path}: missing required column(s) {missing}; header is {header}")
    return header, rows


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
) -> list[np.ndarray]:
    """One ``(T_k, len(columns))`` float64 block per demo id, in order of first appearance."""
    col = {h: i for i, h in enumerate(header)}
    groups: dict[str, list[list[float]]] = {}
    for line, r in rows:
        if len(r) != len(header):
            raise DataError(f"{path}, line {line}: {len(r)} fields, header has {len(header)}")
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
    return [np.array(g, dtype=np.float64) for g in groups.values()]


def load_csv(
    path: str | Path,
    position_columns: Sequence[str] | None = None,
    velocity_columns: Sequence[str] | None = None,
    **kw: Any,
) -> Demonstrations:
    """Load demonstrations from a CSV file with a header row (data units).

    Required columns: ``demo`` (demo id; rows are grouped by id, demos ordered by first
    appearance, rows kept in file order) and ``t`` (time). Positions default to the
    columns ``x1..xn`` (sorted by number) or else those of ``x, y, z`` present; velocities
    default to ``v1..vn`` or ``vx, vy, vz`` if present, else they are computed by finite
    differences. Other keyword arguments go to :func:`~lyapcert.data.from_arrays`; ``name``
    defaults to the file stem.
    """
    path = Path(path)
    header, rows = _read_csv(path)
    pos_cols, vel_cols = _csv_columns(path, header, position_columns, velocity_columns)
    blocks = _csv_blocks(path, header, rows, ["t"] + pos_cols + vel_cols)
    n_pos = len(pos_cols)
    times = [b[:, 0] for b in blocks]
    pos = [b[:, 1 : 1 + n_pos] for b in blocks]
    vel = [b[:, 1 + n_pos :] for b in blocks] if vel_cols else None
    opts: dict[str, Any] = {"name": path.stem}
    opts.update(kw)
    return from_arrays(pos, vel, times, **opts)

"""Every set of demonstrations lyapcert knows by name, and files, through one loader.

:func:`load_dataset` resolves, in this order,

1. a path (a :class:`~pathlib.Path`, or a string ending in ``.npz`` / ``.csv``): the file,
   read by :func:`lyapcert.data.load_npz` or :func:`lyapcert.data.load_csv`;
2. a curated set (:data:`lyapcert.analysis.curated.SETS`: synthetic sets with and without
   radial contradictions, the lifted LASA shape);
3. a LASA shape (:data:`lyapcert.data.LASA_NAMES`, matched case-insensitively);
4. a stacked LASA set (:func:`load_stacked`): ``stacked:Snake+Leaf_1+BendedLine`` (2 or more
   distinct LASA shapes joined by ``+``, each matched case-insensitively) or one of the presets
   of :data:`STACKED_PRESETS` (``stacked2``, ``stacked4``, ``stacked6``, ``stacked8``).

A name that is none of them is one :class:`~lyapcert.errors.UnknownNameError` listing the valid
names of every kind. ``lyapcert fit`` / ``diagnose`` (``--shape``, ``--curated``) and
``lyapcert bench`` load their data through it.

Each kind of named set is one entry of :data:`KINDS`: its names and its loader. A new kind is
one more entry there.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .analysis.curated import SETS, curated
from .data import LASA_NAMES, Demonstrations, from_arrays, load_csv, load_lasa, load_npz
from .errors import InvalidInputError, UnknownNameError

#: The file suffixes :func:`load_dataset` reads, and their loaders.
FILE_LOADERS: dict[str, Callable[..., Demonstrations]] = {".npz": load_npz, ".csv": load_csv}


@dataclasses.dataclass(frozen=True)
class DatasetKind:
    """One kind of named set: its names, how one is loaded (``load(name, downsample)``) and the
    sampling step used when none is given."""

    label: str
    names: Callable[[], tuple[str, ...]]
    load: Callable[[str, int], Demonstrations]
    default_downsample: int
    #: names this kind holds beyond :attr:`names` (the ``stacked:`` form), or None
    accepts: Callable[[str], bool] | None = None


def _curated(name: str, step: int) -> Demonstrations:
    demos = curated(name)
    return demos.downsample(step) if step > 1 else demos


#: The prefix of a stacked LASA set's name: ``stacked:A+B[+C...]``.
STACKED_PREFIX = "stacked:"

#: The stacks of the NCDS benchmark (issue #27): 2-, 4-, 6- and 8-D (``stacked2`` is Snake alone).
STACKED_PRESETS: dict[str, tuple[str, ...]] = {
    "stacked2": ("Snake",),
    "stacked4": ("Snake", "Leaf_1"),
    "stacked6": ("Snake", "Leaf_1", "BendedLine"),
    "stacked8": ("Snake", "Leaf_1", "BendedLine", "JShape_2"),
}


def stacked_shapes(name: str) -> tuple[str, ...]:
    """The LASA shapes a stacked name holds, as spelled in :data:`~lyapcert.data.LASA_NAMES`.

    Raises:
        UnknownNameError: not a preset nor ``stacked:...``, or an unknown shape (its message
            lists the LASA shapes).
        InvalidInputError: fewer than 2 shapes after ``stacked:``, or one shape twice.
    """
    if name in STACKED_PRESETS:
        return STACKED_PRESETS[name]
    if not name.startswith(STACKED_PREFIX):
        raise UnknownNameError(
            f"unknown stacked LASA set {name!r}; expected one of {list(STACKED_PRESETS)} "
            f"or {STACKED_PREFIX}SHAPE+SHAPE[+...] (e.g. {STACKED_PREFIX}Snake+Leaf_1)"
        )
    parts = name[len(STACKED_PREFIX) :].split("+")
    lower = {n.lower(): n for n in LASA_NAMES}
    unknown = [p for p in parts if p.strip().lower() not in lower]
    if unknown:
        raise UnknownNameError(
            f"unknown LASA shape {unknown[0].strip()!r} in {name!r}; valid shapes: {', '.join(LASA_NAMES)}"
        )
    shapes = tuple(lower[p.strip().lower()] for p in parts)
    if len(shapes) < 2:
        raise InvalidInputError(
            f"{name!r} stacks {len(shapes)} shape; expected 2 or more joined by '+' "
            f"(e.g. {STACKED_PREFIX}Snake+Leaf_1); one shape alone is its LASA name ({shapes[0]!r})"
        )
    twice = sorted({s for s in shapes if shapes.count(s) > 1})
    if twice:
        raise InvalidInputError(
            f"{name!r} stacks {', '.join(twice)} more than once; expected distinct shapes (a repeated "
            "shape gives identical blocks: the motion would lie on a subspace); remove the repeat"
        )
    return shapes


def load_stacked(name: str, downsample: int = 5) -> Demonstrations:
    """k LASA shapes side by side as one 2k-D set (the NCDS protocol): demo i of the set is demo
    i of every shape (LASA has 7 per shape), positions and velocities stacked in the order of
    the name (block j, columns ``2j, 2j+1``, is shape j), in mm and mm/s, target the origin.

    ``name``: ``stacked:A+B[+...]`` or a preset of :data:`STACKED_PRESETS` (see
    :func:`stacked_shapes` for what is refused). LASA's demos all have 1000 samples, but their
    durations differ, by demo and by shape. So demo i is put on one time grid: the time stamps
    of the shape whose demo i lasts longest (the first such in the name); every other shape's
    demo i is resampled onto it by linear interpolation of its positions and of its velocities
    (:func:`numpy.interp`), and after it ends it stays at its end point (the origin, where
    every LASA demo ends at rest: velocity 0). The longest shape's block is its LASA demo
    unchanged. Then every ``downsample``-th sample is kept, as :func:`~lyapcert.data.load_lasa`
    does. The set's name is the shapes joined by ``+`` (``Snake+Leaf_1``); ``stacked2`` is
    :func:`~lyapcert.data.load_lasa` of Snake itself.
    """
    shapes = stacked_shapes(name)
    if len(shapes) == 1:
        return load_lasa(shapes[0], downsample=downsample)
    sets = [load_lasa(s, downsample=1) for s in shapes]
    positions, velocities, times = [], [], []
    for i in range(min(d.n_demos for d in sets)):
        grid = max((d.times[i] for d in sets), key=lambda t: t[-1])  # max keeps the first of equals
        blocks = [_resample(d.times[i], d.positions[i], d.velocities[i], grid) for d in sets]
        positions.append(np.hstack([b[0] for b in blocks]))
        velocities.append(np.hstack([b[1] for b in blocks]))
        times.append(grid)
    demos = from_arrays(
        positions, velocities, times, target=np.zeros(2 * len(shapes)), name="+".join(shapes), units="mm"
    )
    return demos.downsample(downsample) if downsample > 1 else demos


def _resample(t: np.ndarray, pos: np.ndarray, vel: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``pos`` and ``vel`` (sampled at ``t``) at the times ``grid``, linearly interpolated; held at
    their last values after ``t[-1]``; unchanged when ``grid`` is ``t``."""
    if grid is t or np.array_equal(grid, t):
        return np.array(pos), np.array(vel)
    interp = [[np.interp(grid, t, a[:, j]) for j in range(a.shape[1])] for a in (pos, vel)]
    return np.stack(interp[0], axis=1), np.stack(interp[1], axis=1)


def _is_stacked(name: str) -> bool:
    return name.startswith(STACKED_PREFIX)


def shape_kind(name: str) -> str:
    """The kind ``--shape NAME`` loads: ``"stacked"`` for a stacked LASA name (a preset of
    :data:`STACKED_PRESETS` or ``stacked:...``), else ``"lasa"`` (whose error lists the shapes)."""
    return "stacked" if name in STACKED_PRESETS or _is_stacked(name) else "lasa"


#: kind -> its names and loader, in the order names are resolved (a curated name wins).
KINDS: dict[str, DatasetKind] = {
    "curated": DatasetKind("curated sets", lambda: tuple(SETS), _curated, 1),
    "lasa": DatasetKind("LASA shapes", lambda: tuple(LASA_NAMES), lambda n, s: load_lasa(n, downsample=s), 5),
    "stacked": DatasetKind("stacked LASA", lambda: tuple(STACKED_PRESETS), load_stacked, 5, _is_stacked),
}


def dataset_names() -> dict[str, tuple[str, ...]]:
    """The names of every kind of named set (:data:`KINDS`)."""
    return {kind: k.names() for kind, k in KINDS.items()}


def is_path(source: Any) -> bool:
    """Whether :func:`load_dataset` reads ``source`` as a file rather than a name."""
    return isinstance(source, Path) or (isinstance(source, str) and Path(source).suffix.lower() in FILE_LOADERS)


def _unknown(name: str) -> UnknownNameError:
    every = [n for names in dataset_names().values() for n in names]
    close = difflib.get_close_matches(name.lower(), [n.lower() for n in every], n=3, cutoff=0.6)
    spelled = {n.lower(): n for n in every}
    hint = f"did you mean {' or '.join(repr(spelled[c]) for c in close)}? " if close else ""
    listed = "; ".join(f"{k.label}: {', '.join(k.names())}" for k in KINDS.values())
    return UnknownNameError(
        f"unknown dataset {name!r}; {hint}valid names: {listed}; or {STACKED_PREFIX}SHAPE+SHAPE[+...] of LASA "
        "shapes; or a .npz / .csv file"
    )


def resolve_kind(name: str) -> str:
    """The kind of :data:`KINDS` that holds ``name`` (LASA names case-insensitively).

    Raises:
        UnknownNameError: ``name`` is no set of any kind (the message lists them all).
    """
    for kind, k in KINDS.items():
        names = k.names()
        if name in names or (kind == "lasa" and name.lower() in {n.lower() for n in names}):
            return kind
        if k.accepts is not None and k.accepts(name):
            return kind
    raise _unknown(name)


def load_dataset(
    source: str | Path, *, kind: str | None = None, downsample: int | None = None, **file_options: Any
) -> Demonstrations:
    """The demonstrations ``source`` names (module docstring): a file, a curated set, a LASA
    shape or a stacked LASA set. ``kind`` (a key of :data:`KINDS`) restricts the name to one kind, with that kind's
    own error; ``downsample`` keeps every k-th sample (default: the kind's own step, 5 for
    LASA, 1 for the curated sets and files); ``file_options`` go to the file's loader.

    Raises:
        UnknownNameError: an unknown name (or ``kind``).
        InvalidInputError: ``file_options`` for a named set, or a file of another suffix.
    """
    if is_path(source):
        path = Path(source)
        loader = FILE_LOADERS.get(path.suffix.lower())
        if loader is None:
            raise InvalidInputError(f"{path}: expected a .npz or .csv file of demonstrations")
        demos = loader(path, **file_options)
        return demos.downsample(downsample) if downsample and downsample > 1 else demos
    if file_options:
        raise InvalidInputError(f"{sorted(file_options)} apply to files only; the named set {source!r} carries its own")
    if not isinstance(source, str):
        raise InvalidInputError(f"a dataset is a name or a path; got {type(source).__name__}")
    if kind is not None and kind not in KINDS:
        raise UnknownNameError(f"unknown kind of dataset {kind!r}; expected one of {list(KINDS)}")
    chosen = KINDS[kind] if kind is not None else KINDS[resolve_kind(source)]
    return chosen.load(source, chosen.default_downsample if downsample is None else downsample)

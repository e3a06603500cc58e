"""Every set of demonstrations lyapcert knows by name, and files, through one loader.

:func:`load_dataset` resolves, in this order,

1. a path (a :class:`~pathlib.Path`, or a string ending in ``.npz`` / ``.csv``): the file,
   read by :func:`lyapcert.data.load_npz` or :func:`lyapcert.data.load_csv`;
2. a curated set (:data:`lyapcert.analysis.curated.SETS`: synthetic sets with and without
   radial contradictions, the lifted LASA shape);
3. a LASA shape (:data:`lyapcert.data.LASA_NAMES`, matched case-insensitively).

A name that is none of them is one :class:`~lyapcert.errors.UnknownNameError` listing the valid
names of every kind. ``lyapcert fit`` / ``diagnose`` (``--shape``, ``--curated``) and
``lyapcert bench`` load their data through it.

Each kind of named set is one entry of :data:`KINDS`: its names and its loader. A new kind
(issue #27: "stacked LASA", several LASA shapes as one set) is one more entry there.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .analysis.curated import SETS, curated
from .data import LASA_NAMES, Demonstrations, load_csv, load_lasa, load_npz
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


def _curated(name: str, step: int) -> Demonstrations:
    demos = curated(name)
    return demos.downsample(step) if step > 1 else demos


#: kind -> its names and loader, in the order names are resolved (a curated name wins).
KINDS: dict[str, DatasetKind] = {
    "curated": DatasetKind("curated sets", lambda: tuple(SETS), _curated, 1),
    "lasa": DatasetKind("LASA shapes", lambda: tuple(LASA_NAMES), lambda n, s: load_lasa(n, downsample=s), 5),
    # issue #27 adds "stacked LASA" here (its names and its loader)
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
    return UnknownNameError(f"unknown dataset {name!r}; {hint}valid names: {listed}; or a .npz / .csv file")


def resolve_kind(name: str) -> str:
    """The kind of :data:`KINDS` that holds ``name`` (LASA names case-insensitively).

    Raises:
        UnknownNameError: ``name`` is no set of any kind (the message lists them all).
    """
    for kind, k in KINDS.items():
        names = k.names()
        if name in names or (kind == "lasa" and name.lower() in {n.lower() for n in names}):
            return kind
    raise _unknown(name)


def load_dataset(
    source: str | Path, *, kind: str | None = None, downsample: int | None = None, **file_options: Any
) -> Demonstrations:
    """The demonstrations ``source`` names (module docstring): a file, a curated set or a LASA
    shape. ``kind`` (a key of :data:`KINDS`) restricts the name to one kind, with that kind's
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

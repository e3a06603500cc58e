"""The shapes a sweep runs on: LASA shapes, curated sets and the named groups of both."""

from __future__ import annotations

from collections.abc import Sequence

from ..analysis.curated import SETS
from ..data import LASA_HARDEST6, LASA_NAMES, Demonstrations
from ..datasets import load_dataset, resolve_kind

_MULTI = "Multi_Models"


def shape_groups() -> dict[str, tuple[str, ...]]:
    """The named groups of ``--shapes``: ``hardest6`` (the paper's Table II), ``all26`` (the
    single-motion LASA shapes of Table III), ``multi`` (``Multi_Models_1..4``) and ``curated``
    (:data:`lyapcert.analysis.curated.SETS`)."""
    return {
        "hardest6": tuple(LASA_HARDEST6),
        "all26": tuple(n for n in LASA_NAMES if not n.startswith(_MULTI)),
        "multi": tuple(n for n in LASA_NAMES if n.startswith(_MULTI)),
        "curated": tuple(SETS),
    }


def resolve_shapes(spec: str | Sequence[str]) -> list[str]:
    """Expand group names (:func:`shape_groups`) in a comma-separated string or a list; other
    names are kept as given (checked when the cell loads them), and duplicates are dropped
    keeping the first."""
    items = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else [str(s).strip() for s in spec]
    groups = shape_groups()
    out: list[str] = []
    for item in items:
        if not item:
            continue
        for name in groups.get(item, (item,)):
            if name not in out:
                out.append(name)
    return out


def load_shape(name: str, downsample: int = 5, curated_downsample: int = 1) -> Demonstrations:
    """Demonstrations of a curated set (every ``curated_downsample``-th sample) or of a LASA
    shape (every ``downsample``-th sample), by :func:`lyapcert.datasets.load_dataset`.

    Raises:
        UnknownNameError: ``name`` is neither (the message lists the names of both).
    """
    kind = resolve_kind(name)
    return load_dataset(name, kind=kind, downsample=curated_downsample if kind == "curated" else downsample)

"""What a run says about itself (``model.pt``'s ``extra``), read by one rule.

:class:`RunInfo` is the typed view of the metadata :func:`lyapcert.fit_model` saves with the
model: how the model's coordinates map to the data's units (``x = target + scale * x_s``), the
extent of the training samples (``data_box``, model coordinates), the data's name and units,
the energy family and every other setting of the fit (``options``). :meth:`RunInfo.from_dict`
reads it strictly, the same way for every reader (``lyapcert audit``, ``export``, figures):

* ``scale``: one finite number > 0 (absent: 1, a model saved from Python without ``extra``);
* ``target``: ``dim`` finite numbers (absent: the origin);
* ``data_box``: ``{"lo": [...], "hi": [...]}`` of ``dim`` finite numbers each, ``lo <= hi``
  (absent: none).

Anything else is refused with :class:`RunFileError`, naming the file: a run edited by hand or
paired with another model's metadata is not read by defaults.
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import InvalidInputError, ModelFileError

#: The keys :class:`RunInfo` types; every other saved key is one of its ``options``.
TYPED_KEYS = ("data", "units", "dim", "scale", "target", "data_box", "energy")


class RunFileError(ModelFileError, InvalidInputError):
    """A run directory whose files are damaged or disagree with each other (the message names
    the file). Both a :class:`ModelFileError` and an :class:`InvalidInputError`, the two types
    the readers of a run raised before there was one owner."""


def _frame(info: Mapping[str, Any], dim: int, source: str) -> tuple[float, np.ndarray]:
    scale, target = info.get("scale", 1.0), info.get("target", [0.0] * dim)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (np.isfinite(scale) and scale > 0):
        raise RunFileError(
            f"{source}: the run's 'scale' must be one finite number > 0 (the length of its model "
            f"coordinates in data units); got {scale!r}: re-fit the run (lyapcert fit) or repair its file"
        )
    try:
        vec = np.asarray(target, dtype=float)
    except (TypeError, ValueError):
        vec = None
    if vec is None or vec.shape != (dim,) or not np.all(np.isfinite(vec)):
        got = f"{np.size(target)} entries: {target!r}" if vec is not None and vec.ndim == 1 else repr(target)
        raise RunFileError(
            f"{source}: the run's 'target' must be {dim} finite numbers for its {dim}-D model; got "
            f"{got[:200]}: re-fit the run (lyapcert fit) or repair its file"
        )
    return float(scale), vec


def _data_box(info: Mapping[str, Any], dim: int, source: str) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    extent = info.get("data_box")
    if extent is None:
        return None
    lo: np.ndarray | None
    hi: np.ndarray | None
    try:
        lo, hi = np.asarray(extent["lo"], dtype=float), np.asarray(extent["hi"], dtype=float)
    except (KeyError, TypeError, ValueError, IndexError):
        lo = hi = None
    if (
        lo is None
        or hi is None
        or lo.shape != (dim,)
        or hi.shape != (dim,)
        or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi))
    ):
        raise RunFileError(
            f"{source}: the run's 'data_box' must be {{'lo': [...], 'hi': [...]}} of {dim} finite numbers "
            f"each with lo <= hi for its {dim}-D model; got {str(extent)[:200]}: re-fit the run "
            f"(lyapcert fit) or repair its file"
        )
    return tuple(lo.tolist()), tuple(hi.tolist())


def _text(info: Mapping[str, Any], key: str, source: str) -> str | None:
    value = info.get(key)
    if value is not None and not isinstance(value, str):
        raise RunFileError(
            f"{source}: the run's {key!r} must be a string or null; got {value!r}: re-fit the run "
            f"(lyapcert fit) or repair its file"
        )
    return value


@dataclasses.dataclass(frozen=True)
class RunInfo:
    """The typed metadata of a run (module docstring).

    Attributes:
        dim: the model's state dimension.
        scale, target: the model's coordinates in the data's units, ``x = target + scale * x_s``.
        recorded: whether the run saved ``scale`` or ``target`` (False: the identity, a model
            saved from Python without them).
        data_box: ``(lo, hi)`` of the training samples in model coordinates, or None.
        data, units: the data's name and length unit (None when unknown).
        energy: the energy family's name as the fit recorded it (None when not recorded).
        options: every other saved setting (energy and field options, epochs, seed, ...).
        saved: the metadata exactly as saved (what :meth:`as_dict` returns).
    """

    dim: int
    scale: float = 1.0
    target: tuple[float, ...] = ()
    recorded: bool = False
    data_box: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    data: str | None = None
    units: str | None = None
    energy: str | None = None
    options: Mapping[str, Any] = dataclasses.field(default_factory=lambda: types.MappingProxyType({}))
    saved: Mapping[str, Any] = dataclasses.field(default_factory=lambda: types.MappingProxyType({}))

    @classmethod
    def from_dict(cls, info: Mapping[str, Any], dim: int, source: str = "the run") -> RunInfo:
        """Read the saved metadata ``info`` of a ``dim``-D model strictly (module docstring);
        ``source`` (the model file) names the run in the error.

        Raises:
            RunFileError: a ``scale``, ``target``, ``data_box``, ``data`` or ``units`` of the
                wrong kind or length.
        """
        if not isinstance(info, Mapping):
            raise RunFileError(f"{source}: the run's metadata must be a JSON object; got {type(info).__name__}")
        saved_dim = info.get("dim", dim)
        if saved_dim != dim or isinstance(saved_dim, bool):
            raise RunFileError(
                f"{source}: the run's metadata is about a {saved_dim!r}-D model but the model is {dim}-D "
                f"(another model's metadata?): re-fit the run (lyapcert fit) or repair its file"
            )
        scale, target = _frame(info, dim, source)
        box = _data_box(info, dim, source)
        energy = info.get("energy")
        return cls(
            dim=dim,
            scale=scale,
            target=tuple(target.tolist()),
            recorded=info.get("scale") is not None or info.get("target") is not None,
            data_box=box,
            data=_text(info, "data", source),
            units=_text(info, "units", source),
            energy=energy if isinstance(energy, str) else None,
            options=types.MappingProxyType({k: v for k, v in info.items() if k not in TYPED_KEYS}),
            saved=types.MappingProxyType(dict(info)),
        )

    @property
    def target_array(self) -> np.ndarray:
        """``target`` as a float64 array of shape ``(dim,)``."""
        return np.asarray(self.target, dtype=float).reshape(self.dim)

    def as_dict(self) -> dict[str, Any]:
        """The metadata as saved (a copy)."""
        return dict(self.saved)

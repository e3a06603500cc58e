"""The files lyapcert writes for models and energies, and the one validator that reads them.

A model file (:meth:`lyapcert.StableDynamics.save`, format :data:`MODEL_FORMAT`) is a dict of
:data:`MODEL_ENTRIES` whose ``energy`` entry is an energy file's dict; an energy file
(:meth:`lyapcert.energies.Energy.save`, format :data:`ENERGY_FORMAT`) is a dict of
:data:`ENERGY_ENTRIES`. Both are read with ``torch.load(weights_only=True)``
(:func:`lyapcert.torch_files.read_weights_only`: nothing but tensors and plain containers is
unpickled) and checked here, by one rule, before anything is built:

* every entry present with its type (an ``int`` is not a ``bool``);
* the JSON entries (``config_json``, ``extra_json``) JSON objects;
* an energy of ``dim >= 1`` and dtype one of :data:`ENERGY_DTYPES`;
* every weight a finite, dense, floating tensor named by a string.

:func:`read_model_file` and :func:`read_energy_file` read and check a file;
:func:`check_model_dict` and :func:`check_energy_dict` check a dict already in memory.
Rebuilding the objects is their classes' business: :func:`lyapcert.load_model` (the field
around its energy) and :func:`lyapcert.energies.from_file_dict` (the energy).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, NamedTuple

import torch

from .errors import ModelFileError
from .torch_files import few, read_weights_only

MODEL_FORMAT = "lyapcert-model/1"
ENERGY_FORMAT = "lyapcert-energy/1"
#: The entries of a model file (:meth:`StableDynamics.to_file_dict`) and their types.
MODEL_ENTRIES: dict[str, type] = {
    "format": str,
    "energy": dict,
    "config_json": str,
    "net_state_dict": dict,
    "extra_json": str,
}
#: The entries of an energy file (:meth:`Energy.to_file_dict`, also a model file's ``energy``).
ENERGY_ENTRIES = {"format": str, "family": str, "dim": int, "dtype": str, "config_json": str, "state_dict": dict}
#: The dtypes an energy is saved in.
ENERGY_DTYPES = ("float32", "float64")


class ModelEntries(NamedTuple):
    """A model file's entries, checked: its energy's dict, the field's config, the field
    network's weights and the saved metadata (``extra``)."""

    energy: dict[str, Any]
    config: dict[str, Any]
    net_state_dict: dict[str, torch.Tensor]
    extra: dict[str, Any]


def not_a_model(path: Path | str, found: str) -> ModelFileError:
    """The error for a file that is no lyapcert model at all; ``found`` says what it holds."""
    return ModelFileError(f"{path} is not a lyapcert model file: {found}")


def inconsistent(path: Path | str, found: str, kind: str = "model") -> ModelFileError:
    """The error for a lyapcert file of ``kind`` (``"model"``, ``"energy file"``) whose
    entries do not fit together."""
    return ModelFileError(f"{path} is not a consistent lyapcert {kind}: {found}")


def describe(obj: Any) -> str:
    """A short description of a loaded object that is not a lyapcert dict."""
    if isinstance(obj, torch.Tensor):
        return f"a tensor of shape {tuple(obj.shape)}"
    if isinstance(obj, (list, tuple)):
        return f"a {type(obj).__name__} of {len(obj)} items"
    return f"a {type(obj).__name__}"


def check_entries(d: dict[Any, Any], spec: dict[str, type], where: str, path: Path | str, kind: str = "model") -> None:
    """ModelFileError unless ``d`` has every entry of ``spec`` with its type."""
    missing = [k for k in spec if k not in d]
    if missing:
        raise inconsistent(path, f"{where}entries {missing} are missing (found {sorted(map(str, d))})", kind)
    wrong = [
        f"{k!r} is {type(d[k]).__name__}, expected {t.__name__}"
        for k, t in spec.items()
        if not isinstance(d[k], t) or (t is int and isinstance(d[k], bool))
    ]
    if wrong:
        raise inconsistent(path, f"{where}entries have the wrong type: {'; '.join(wrong)}", kind)


def json_object(text: str, what: str, path: Path | str, kind: str = "model") -> dict[str, Any]:
    """The JSON object stored as ``text``; ModelFileError if it is not one."""
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        raise inconsistent(path, f"its {what} is not valid JSON (starts {text[:40]!r})", kind) from None
    if not isinstance(value, dict):
        raise inconsistent(path, f"its {what} holds a JSON {type(value).__name__}, expected an object", kind)
    return value


def check_weights(sd: dict[Any, Any], what: str, path: Path | str, kind: str = "model") -> None:
    """ModelFileError unless every entry of ``sd`` is a finite floating dense tensor named by a str."""
    for k, t in sd.items():
        if not isinstance(k, str) or not isinstance(t, torch.Tensor):
            raise inconsistent(path, f"its {what} weights hold {k!r}: {type(t).__name__}, expected named tensors", kind)
        if t.layout != torch.strided or not t.is_floating_point():
            raise inconsistent(
                path,
                f"its {what} weight {k!r} has dtype {t.dtype} ({t.layout}), expected a dense floating tensor",
                kind,
            )
        n_bad = int((~torch.isfinite(t)).sum())
        if n_bad:
            raise inconsistent(
                path, f"its {what} weight {k!r} holds {n_bad} NaN or infinite entries (of {t.numel()})", kind
            )


def check_energy_entries(entry: dict[str, Any], path: Path | str, in_model: bool = False) -> dict[str, Any]:
    """Check an energy's dict (an energy file's, or with ``in_model`` a model file's
    ``energy`` entry); returns its config (``config_json`` read)."""
    kind, where, subject = ("model", "its energy's ", "its energy") if in_model else ("energy file", "its ", "it")
    check_entries(entry, ENERGY_ENTRIES, where, path, kind)
    if entry["format"] != ENERGY_FORMAT:
        raise inconsistent(path, f"{subject} has format {entry['format']!r}, expected {ENERGY_FORMAT!r}", kind)
    if entry["dim"] < 1 or entry["dtype"] not in ENERGY_DTYPES:
        raise inconsistent(
            path,
            f"{subject} has dim {entry['dim']} and dtype {entry['dtype']!r}, expected dim >= 1 "
            f"and one of {ENERGY_DTYPES}",
            kind,
        )
    config = json_object(entry["config_json"], "energy config_json" if in_model else "config_json", path, kind)
    check_weights(entry["state_dict"], "energy", path, kind)
    return config


def check_energy_dict(obj: Any, path: Path | str) -> dict[str, Any]:
    """Check the dict read from an energy file (module docstring); returns its config.

    Raises:
        ModelFileError: the file's format is not :data:`ENERGY_FORMAT`, or an entry is
            missing, mistyped or out of range (the message says which).
    """
    if not isinstance(obj, dict) or obj.get("format") != ENERGY_FORMAT:
        got = obj.get("format") if isinstance(obj, dict) else type(obj).__name__
        raise ModelFileError(f"{path} is not a lyapcert energy file (expected format {ENERGY_FORMAT!r}, got {got!r})")
    return check_energy_entries(obj, path)


def check_model_dict(obj: Any, path: Path | str) -> ModelEntries:
    """Check the dict read from a model file (module docstring).

    Raises:
        ModelFileError: not a lyapcert model dict (no or another ``format``), or an entry
            missing, mistyped or out of range, its energy's included (the message says which).
    """
    if not isinstance(obj, dict):
        raise not_a_model(
            path, f"it holds {describe(obj)}; expected the dict lyapcert writes (format {MODEL_FORMAT!r})"
        )
    if "format" not in obj:
        raise not_a_model(
            path,
            f"it holds a dict with keys {few(sorted(map(str, obj)), 8)} and no 'format' entry; "
            f"expected format {MODEL_FORMAT!r}",
        )
    if obj["format"] != MODEL_FORMAT:
        raise ModelFileError(
            f"{path} is not a lyapcert model file (expected format {MODEL_FORMAT!r}, got {obj['format']!r})"
        )
    check_entries(obj, MODEL_ENTRIES, "its ", path)
    config = json_object(obj["config_json"], "field config_json", path)
    extra = json_object(obj["extra_json"], "extra_json", path)
    check_weights(obj["net_state_dict"], "field network", path)
    check_energy_entries(obj["energy"], path, in_model=True)
    return ModelEntries(obj["energy"], config, obj["net_state_dict"], extra)


def read_model_file(path: str | Path) -> tuple[Path, ModelEntries]:
    """Read and check a model file (``path``, or ``path/model.pt`` for a run directory);
    returns the file's path and its entries.

    Raises:
        ModelFileError: no such file, a file that is not a lyapcert model, or one that is not
            consistent (:func:`check_model_dict`).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "model.pt"
    if not path.is_file():
        raise ModelFileError(f"no lyapcert model at {path}" + (" (it is a directory)" if path.is_dir() else ""))
    return path, check_model_dict(read_weights_only(path, "model"), path)


def read_energy_file(path: str | Path) -> dict[str, Any]:
    """Read and check an energy file; returns its dict (:func:`check_energy_dict`).

    Raises:
        ModelFileError: no such file, a file that is not a lyapcert energy, or one that is not
            consistent.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"no energy file at {path}" + (" (it is a directory)" if path.is_dir() else ""))
    obj = read_weights_only(path, "energy")
    check_energy_dict(obj, path)
    return obj

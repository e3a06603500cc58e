"""The hash that binds a report or an export to the weights it is about.

A verdict is a statement about one set of weights and one configuration. File times cannot
say which (``git checkout``, ``cp -r`` and unzip all reorder them), so every report and every
export records :func:`model_sha256` of what it verified, and a reader compares it with the
model it holds (:func:`check_bound`).

The hash is SHA-256 over a canonical serialisation of what :meth:`to_file_dict` saves (a
:class:`~lyapcert.dynamics.StableDynamics` or an :class:`~lyapcert.energies.Energy`): every
string and JSON entry as UTF-8, every tensor as its name, dtype, shape and raw little-endian
bytes, in sorted key order. Metadata that does not change what is computed (``extra_json``:
the data scale and target, the fit's history) is left out, so a model re-saved with other
metadata keeps its hash. Any change of a weight, even in the last bit, or of an option
changes it.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np
import torch

#: Entries of a model file dict that do not change what the model computes.
UNHASHED_ENTRIES = frozenset({"extra_json"})


def _feed(h: Any, key: str, value: Any) -> None:
    h.update(len(key).to_bytes(4, "little") + key.encode("utf-8"))
    if isinstance(value, torch.Tensor):
        t = value.detach().cpu().contiguous()
        header = f"tensor:{str(t.dtype).removeprefix('torch.')}:{tuple(t.shape)}"
        h.update(header.encode("utf-8"))
        h.update(t.numpy().astype(t.numpy().dtype.newbyteorder("<"), copy=False).tobytes())
    elif isinstance(value, dict):
        h.update(f"dict:{len(value)}".encode())
        for k in sorted(value):
            _feed(h, str(k), value[k])
    elif isinstance(value, np.ndarray):
        _feed(h, key, torch.from_numpy(np.ascontiguousarray(value)))
    else:
        h.update(("json:" + json.dumps(value, sort_keys=True)).encode("utf-8"))


def file_dict_sha256(file_dict: dict[str, Any]) -> str:
    """SHA-256 (hex) of a model or energy file dict, without :data:`UNHASHED_ENTRIES`."""
    h = hashlib.sha256()
    _feed(h, "lyapcert-model", {k: v for k, v in file_dict.items() if k not in UNHASHED_ENTRIES})
    return h.hexdigest()


def model_sha256(obj: Any) -> str | None:
    """SHA-256 of a model's (or an energy's) weights and configuration, or None for objects
    lyapcert cannot serialise (a CasADi function, a user's energy without ``to_file_dict``):
    reports about those say that they are not bound to weights."""
    to_file_dict = getattr(obj, "to_file_dict", None)
    if not callable(to_file_dict):
        return None
    try:
        return file_dict_sha256(to_file_dict())
    except (TypeError, ValueError, AttributeError, RuntimeError):
        return None


def short(sha: str | None) -> str:
    """The first 12 hex digits of a hash, for messages (``"unbound"`` for None)."""
    return "unbound" if sha is None else sha[:12]

"""Reading the torch files lyapcert writes (models and energies) without trusting them.

:func:`read_weights_only` is ``torch.load(path, weights_only=True)`` (tensors and plain
containers only: nothing else is unpickled, so a file cannot run code) whose failure is one
:class:`~lyapcert.errors.ModelFileError` line saying what the file holds. It never passes on
torch's own message, which recommends ``weights_only=False``, the unsafe remedy.
"""

from __future__ import annotations

import pickle
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from .errors import ModelFileError


def read_weights_only(path: Path, kind: str = "model") -> Any:
    """``torch.load(path, weights_only=True, map_location="cpu")``.

    Raises:
        ModelFileError: ``"<path> is not a lyapcert <kind> file: <what it holds>"`` for an
            empty, truncated or corrupt file, random bytes, another zip archive, or a torch
            file holding objects other than tensors and plain containers.
    """
    try:
        with warnings.catch_warnings():  # a damaged pickle header makes torch warn before failing
            warnings.filterwarnings("ignore", message="Detected pickle protocol", category=UserWarning)
            return torch.load(path, weights_only=True, map_location="cpu")
    except Exception as exc:  # torch fails on foreign files in many ways; say what was found instead
        try:
            found = describe_unreadable(path, exc)
        except Exception:  # the zip directory itself is damaged (bad names, offsets, ...)
            found = f"a damaged file torch cannot read ({type(exc).__name__})"
        raise ModelFileError(f"{path} is not a lyapcert {kind} file: {found}") from None


def describe_unreadable(path: Path, exc: BaseException) -> str:
    """What a file that ``torch.load`` could not read holds (never torch's own message)."""
    size = path.stat().st_size
    if size == 0:
        return "the file is empty (0 bytes)"
    if not zipfile.is_zipfile(path):
        with open(path, "rb") as fh:
            head = fh.read(8)
        if head.startswith(b"PK"):
            return (
                f"it starts like a torch (zip) archive but its {size} bytes cannot be read as one "
                "(truncated or corrupt?)"
            )
        return f"found {size} bytes starting with {head!r}, not a torch archive"
    with zipfile.ZipFile(path) as z:
        entries = z.namelist()
    if not any(e.endswith("data.pkl") for e in entries):
        return f"it is a zip archive but not a torch file (no data.pkl among its entries {few(entries)})"
    if isinstance(exc, pickle.UnpicklingError):
        return (
            "it is a torch file holding Python objects other than tensors and plain containers, which "
            "lyapcert does not unpickle (unpickling can run arbitrary code)"
        )
    return f"it is a torch archive that cannot be read (truncated or corrupt?; {type(exc).__name__})"


def few(items: Sequence[Any], k: int = 4) -> str:
    """``items`` as a list, cut after ``k`` with the number left out."""
    shown = ", ".join(repr(i) for i in items[:k])
    return f"[{shown}{f', ... ({len(items) - k} more)' if len(items) > k else ''}]"


def state_dict_diff(expected: dict[str, torch.Tensor], saved: dict[str, torch.Tensor]) -> str:
    """How ``saved`` differs from ``expected`` in keys and shapes ('' if it does not)."""
    missing = [k for k in expected if k not in saved]
    unexpected = [k for k in saved if k not in expected]
    shapes = [
        f"{k!r} has shape {tuple(saved[k].shape)}, expected {tuple(t.shape)}"
        for k, t in expected.items()
        if k in saved and saved[k].shape != t.shape
    ]
    parts = [f"missing {few(missing)}"] if missing else []
    parts += [f"unexpected {few(unexpected)}"] if unexpected else []
    parts += shapes[:3] + ([f"{len(shapes) - 3} more shape mismatches"] if len(shapes) > 3 else [])
    return "; ".join(parts)

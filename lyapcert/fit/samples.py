"""Training samples: demonstrated positions and velocities as checked ``(N, n)`` tensors."""

from __future__ import annotations

import numpy as np
import torch

from ..errors import DimensionError, InvalidInputError


def training_samples(
    positions: np.ndarray | torch.Tensor, velocities: np.ndarray | torch.Tensor, dim: int, dtype: torch.dtype
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(x, v)``: the samples as finite ``(N, dim)`` tensors of ``dtype``, in training coordinates.

    Raises :class:`DimensionError` unless both have shape ``(N, dim)``, and
    :class:`InvalidInputError` if either holds a NaN or an infinity.
    """
    x = torch.as_tensor(np.asarray(positions), dtype=dtype)
    v = torch.as_tensor(np.asarray(velocities), dtype=dtype)
    if x.shape != v.shape or x.ndim != 2 or x.shape[1] != dim:
        raise DimensionError(
            f"positions and velocities must both have shape (N, {dim}), got {tuple(x.shape)} and {tuple(v.shape)}"
        )
    for what, a in (("positions", x), ("velocities", v)):
        bad = int((~torch.isfinite(a)).sum())
        if bad:
            raise InvalidInputError(f"{what} contain {bad} non-finite entr{'y' if bad == 1 else 'ies'} (NaN or inf)")
    return x, v

"""Energy alignment: how well ``-gradV`` follows the demonstrated velocities (Eqs. 25-26).

    E1 = 1 + mean_i cos(gradV(xi_i), xi_dot_i)
    E2 = 1 + mean_i tanh(beta cos(gradV(xi_i), xi_dot_i)),   beta = 10

over all demonstration samples; 0 is perfect alignment (every sample moving straight
downhill), 2 the worst. The paper prints ``|xi|`` where the cosine needs ``|xi_dot|`` in the
denominator; lyapcert uses the cosine by default and offers the printed form with
``form="paper"`` (``gradV . xi_dot / (|xi| |gradV|)``, which is not scale-free and can leave
[-1, 1]). Samples where ``gradV`` or ``xi_dot`` vanishes carry no direction: they are excluded
and counted.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from ..errors import DimensionError, UnknownNameError


@dataclasses.dataclass(frozen=True)
class Alignment:
    """E1, E2, the per-sample scores and the classification of each sample."""

    e1: float
    e2: float
    cosine: np.ndarray  # (N_used,)
    aligned: np.ndarray  # (N,) bool: gradV . xi_dot < 0; False for excluded samples
    used: np.ndarray  # (N,) bool
    form: str
    beta: float

    @property
    def n_excluded(self) -> int:
        return int((~self.used).sum())

    @property
    def violating_share(self) -> float:
        """Share of the used samples with ``gradV . xi_dot >= 0`` (moving uphill or level)."""
        return float(1.0 - self.aligned[self.used].mean()) if self.used.any() else 0.0


def _gradient(energy, x: np.ndarray) -> np.ndarray:
    if energy is None:  # the fixed V = xi^T xi of the paper's Fig. 1
        return 2.0 * x
    return energy.grad(torch.as_tensor(x, dtype=energy.dtype)).detach().numpy()


def energy_alignment(
    energy, positions: np.ndarray, velocities: np.ndarray, *, beta: float = 10.0, form: str = "cosine"
) -> Alignment:
    """E1 and E2 of ``energy`` (``None`` for ``V = xi^T xi``) on samples in the energy's coordinates."""
    if form not in ("cosine", "paper"):
        raise UnknownNameError(f"form must be 'cosine' or 'paper', got {form!r}")
    x, v = np.asarray(positions, dtype=float), np.asarray(velocities, dtype=float)
    if x.shape != v.shape or x.ndim != 2:
        raise DimensionError(f"positions and velocities must both be (N, n), got {x.shape} and {v.shape}")
    g = _gradient(energy, x)
    gn, vn, xn = np.linalg.norm(g, axis=1), np.linalg.norm(v, axis=1), np.linalg.norm(x, axis=1)
    used = (gn > 0) & (vn > 0) & (xn > 0 if form == "paper" else True)
    dot = np.sum(g * v, axis=1)
    denom = gn * (vn if form == "cosine" else xn)
    cos = dot[used] / denom[used]
    e1 = 1.0 + float(np.mean(cos)) if cos.size else float("nan")
    e2 = 1.0 + float(np.mean(np.tanh(beta * cos))) if cos.size else float("nan")
    return Alignment(e1, e2, cos, (dot < 0) & used, used, form, beta)

"""QF: the quadratic energy of SEDS, ``V(x) = x^T P x`` with ``P = L L^T + eps I``."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from .base import Energy, EnergyProperties, gram_factor, numpy_weights
from .registry import register


@register("qf")
class QuadraticEnergy(Energy):
    """``V(x) = x^T P x``, ``P = L L^T + eps I`` with ``L`` lower triangular and learned.

    ``eps > 0`` makes ``P`` positive definite for every ``L``, so ``V`` is positive definite,
    radially unbounded, convex, and has the target as its only critical point
    (``gradV = 2 P x``). ``L`` starts at the identity.

    Args:
        dim: state dimension.
        eps: the floor on the eigenvalues of ``P``.
    """

    properties = EnergyProperties(
        positive_definite=True,
        radially_unbounded=True,
        unique_minimum=True,
        radially_increasing=True,
        convex=True,
    )
    has_closed_form_grad = True
    has_gradient_norm_bound = True
    fit_methods = ("joint", "energy-first", "convex")

    def __init__(self, dim: int, *, eps: float = 1e-3, dtype: torch.dtype = torch.float64) -> None:
        super().__init__(dim, dtype)
        if not eps > 0:
            raise ValueError(f"eps must be > 0, got {eps}")
        self._record_config(eps=float(eps))
        self.eps = float(eps)
        self.L = torch.nn.Parameter(torch.eye(dim, dtype=dtype))

    @property
    def P(self) -> torch.Tensor:
        L = torch.tril(self.L)
        return L @ L.T + self.eps * torch.eye(self.dim, dtype=self.L.dtype)

    def gram_features(self, x: torch.Tensor) -> torch.Tensor:
        """``phi(x) = x``: QF is the Gram form ``V = x^T P x``."""
        return x

    def set_gram_matrix(self, G: np.ndarray) -> None:
        """``P := G``; requires the eigenvalues of ``G`` above ``eps``."""
        with torch.no_grad():
            self.L.copy_(torch.as_tensor(gram_factor(G, self.eps, self.dim), dtype=self.L.dtype))

    def _energy(self, x: torch.Tensor) -> torch.Tensor:
        return torch.einsum("ni,ij,nj->n", x, self.P, x)

    def _energy_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        px = x @ self.P
        return (px * x).sum(-1), 2 * px

    def _casadi(self, x: Any) -> Any:
        import casadi as ca

        return ca.bilin(ca.DM(numpy_weights(self.P)), x, x)

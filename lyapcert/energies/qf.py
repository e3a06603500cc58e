"""QF: the quadratic energy of SEDS, ``V(x) = x^T P x`` with ``P = L L^T + eps I``."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
import torch

from .base import Energy, EnergyProperties, definiteness_issue, gram_factor, numpy_weights
from .far import mul_pow2
from .option_spec import Real
from .registry import register


@register("qf")
class QuadraticEnergy(Energy):
    """``V(x) = x^T P x``, ``P = L L^T + eps I`` with ``L`` lower triangular and learned.

    ``eps > 0`` makes ``P`` positive definite for every ``L``, so ``V`` is positive definite,
    radially unbounded, convex, and has the target as its only critical point
    (``gradV = 2 P x``). ``L`` starts at the identity.

    Args:
        dim: state dimension.

    Keyword Args:
        eps (float): the floor on the eigenvalues of ``P``.
    """

    properties = EnergyProperties.convex_positive_definite()
    global_argument = "convex"
    option_spec = (Real("eps", 1e-3, above=0),)
    eps: float  # the option, set by Energy.__init__ (annotated for the type checker)
    has_closed_form_grad = True
    has_gradient_norm_bound = True
    fit_methods = ("joint", "energy-first", "convex")

    def __init__(self, dim: int, **options: Any) -> None:
        super().__init__(dim, **options)
        self.L = torch.nn.Parameter(torch.eye(self.dim, dtype=self.dtype))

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

    def _far_value_and_grad(self, u: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """At ``x = 2^k u``: ``V = 2^(2k) u^T P u`` and ``gradV = 2^k (2 P u)``; ``P u`` is formed
        from ``|u| < 1``, so ``P x`` never meets ``inf - inf``."""
        pu = u @ self.P
        return mul_pow2((pu * u).sum(-1), 2 * k), mul_pow2(2 * pu, k.unsqueeze(-1))

    def float64_construction_issues(self) -> list[str]:
        """``P`` as the float64 matrix the energy and its twin use must be positive definite."""
        issue = definiteness_issue("P = L L^T + eps I", self.P)
        return [issue] if issue else []

    def _casadi(self, x: Any) -> Any:
        return ca.bilin(ca.DM(numpy_weights(self.P)), x, x)

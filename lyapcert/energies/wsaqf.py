"""WSAQF: the weighted sum of asymmetric quadratic functions of CLF-DM (Khansari-Zadeh & Billard 2014).

    V(x) = x^T P_0 x + sum_{l=1..L} [max(0, a_l(x))]^2,    a_l(x) = x^T P_l (x - mu_l),

with every ``P_l = L_l L_l^T + eps I`` (``L_l`` lower triangular, learned) and learned centres
``mu_l``. A term is switched on only on the side ``a_l > 0`` of the quadric ``a_l = 0``,
which passes through the target; "asymmetric" refers to ``V(x) != V(-x)``.

**Gradient.** With ``P_l`` symmetric,

    gradV(x) = 2 P_0 x + sum_l 2 max(0, a_l) (2 P_l x - P_l mu_l).

**Smoothness.** ``max(0, a)^2`` has a continuous first derivative ``2 max(0, a)`` but a
jumping second one (``2`` for ``a > 0``, ``0`` for ``a < 0``), so ``V`` is C1 and not C2: its
Hessian jumps by ``2 grad a_l grad a_l^T`` across every switching surface ``a_l = 0``
(including at the target, where every surface passes).

**What holds for every weight** (``P_l`` positive definite):

* *Positive definite and radially unbounded*: ``V >= x^T P_0 x >= eps |x|^2``.
* *Radially increasing, hence unique minimum*: ``x . grad a_l = 2 x^T P_l x - x^T P_l mu_l
  = a_l + x^T P_l x``, which is ``> 0`` wherever the term is on (``a_l > 0``). Hence
  ``x . gradV >= 2 x^T P_0 x > 0`` for ``x != 0``: ``V`` strictly increases along every ray
  and ``|gradV(x)| >= 2 eps |x|`` -- no spurious critical point for any ``mu_l``, however far
  from the target and however small ``P_0``.
* *Convex*: ``a_l`` is a convex quadratic (Hessian ``2 P_l``), ``max(0, a_l)`` is convex and
  ``>= 0``, and ``t -> t^2`` is convex and non-decreasing on ``t >= 0``, so every term is
  convex and ``V`` is strictly convex. This needs ``P_l`` positive semidefinite; a variant
  with indefinite ``P_l`` would lose convexity (and the ray argument above).

**Initialisation**: ``L_0 = I`` (``P_0 ~ I``), ``L_l = I / 2`` and ``mu_l ~ 0.3 N(0, I)``
(lyapcert trains in scaled coordinates with ``max |x| = 1``), so a fresh ``V`` is close to
``|x|^2`` on the unit ball with mild asymmetric corrections.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import torch

from .base import Energy, EnergyProperties, definiteness_issue, numpy_weights
from .far import mul_pow2, sum_pow2
from .option_spec import Integer, Real, Size
from .registry import register


@register("wsaqf")
class WSAQFEnergy(Energy):
    """``V(x) = x^T P_0 x + sum_l max(0, x^T P_l (x - mu_l))^2`` (CLF-DM), ``P_l = L_l L_l^T + eps I``.

    See the module docstring for the gradient and for why ``V`` is positive definite,
    radially increasing and convex for every weight, and C1 but not C2.

    Args:
        dim: state dimension.

    Keyword Args:
        terms (int): ``L``, the number of asymmetric terms (at least 1).
        eps (float): the floor on the eigenvalues of every ``P_l`` (``> 0``).
    """

    properties = EnergyProperties.convex_positive_definite(smoothness="C1")
    # the options, set by Energy.__init__ from option_spec (annotated for the type checker)
    terms: int
    eps: float
    global_argument = "convex"
    option_spec = (
        Integer(
            "terms",
            2,
            minimum=1,
            size=Size(lambda n, c: c["terms"] * (2 * n * n + n), "L_l, P_l and mu_l hold L (2n^2 + n)"),
        ),
        Real("eps", 1e-3, above=0),
    )
    has_closed_form_grad = True
    has_gradient_norm_bound = True
    far_power = 4  # a_l ~ |x|^2, V ~ |x|^4

    def __init__(self, dim: int, **options: Any) -> None:
        super().__init__(dim, **options)
        eye = torch.eye(self.dim, dtype=self.dtype)
        self.L0 = torch.nn.Parameter(eye.clone())
        self.L = torch.nn.Parameter(0.5 * eye.repeat(self.terms, 1, 1))
        self.mu = torch.nn.Parameter(0.3 * torch.randn(self.terms, self.dim, dtype=self.dtype))

    @property
    def P0(self) -> torch.Tensor:
        """``P_0 = L_0 L_0^T + eps I``, shape ``(n, n)``."""
        L = torch.tril(self.L0)
        return L @ L.T + self.eps * torch.eye(self.dim, dtype=L.dtype)

    @property
    def P(self) -> torch.Tensor:
        """``P_l = L_l L_l^T + eps I`` stacked, shape ``(terms, n, n)``."""
        L = torch.tril(self.L)
        return L @ L.transpose(-1, -2) + self.eps * torch.eye(self.dim, dtype=L.dtype)

    def _parts(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(P_0 x, P_l x, P_l (x - mu_l), a_l)`` of shapes ``(N, n), (N, L, n), (N, L, n), (N, L)``."""
        P = self.P
        p0x = x @ self.P0
        px = torch.einsum("lij,nj->nli", P, x)
        pd = torch.einsum("lij,nlj->nli", P, x[:, None, :] - self.mu[None])
        a = (x[:, None, :] * pd).sum(-1)
        return p0x, px, pd, a

    def _energy(self, x: torch.Tensor) -> torch.Tensor:
        p0x, _, _, a = self._parts(x)
        return (p0x * x).sum(-1) + torch.relu(a).square().sum(-1)

    def _energy_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        p0x, px, pd, a = self._parts(x)
        on = torch.relu(a)
        v = (p0x * x).sum(-1) + on.square().sum(-1)
        # 2 P_l x - P_l mu_l = P_l x + P_l (x - mu_l)
        g = 2 * p0x + 2 * (on.unsqueeze(-1) * (px + pd)).sum(1)
        return v, g

    def _far_value_and_grad(self, u: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """At ``x = 2^k u``: ``a_l = 2^(2k) b_l`` with ``b_l = u^T (P_l u - 2^-k P_l mu_l)``, so

            V     = 2^(2k) u^T P_0 u + 2^(4k) sum_l max(0, b_l)^2,
            gradV = 2^k 2 P_0 u + 2^(3k) sum_l 2 max(0, b_l) (2 P_l u - 2^-k P_l mu_l),

        each sum taken at the exponent of its largest term (:func:`~lyapcert.energies.far.sum_pow2`).
        """
        P = self.P
        k1 = k.unsqueeze(-1)
        p0u = u @ self.P0
        pu = torch.einsum("lij,nj->nli", P, u)
        pmu = mul_pow2(torch.einsum("lij,lj->li", P, self.mu).unsqueeze(0), -k1.unsqueeze(-1))  # (N, L, n)
        pd = pu - pmu
        on = torch.relu((u.unsqueeze(1) * pd).sum(-1))
        v = sum_pow2([((p0u * u).sum(-1), 2 * k), (on.square().sum(-1), 4 * k)])
        g = sum_pow2([(2 * p0u, k1), (2 * (on.unsqueeze(-1) * (pu + pd)).sum(1), 3 * k1)])
        return v, g

    def float64_construction_issues(self) -> list[str]:
        """``P_0`` and every ``P_l``, as the float64 matrices the energy and its twin use, must
        be positive definite (positivity and convexity rest on them)."""
        issues = [definiteness_issue("P_0 = L_0 L_0^T + eps I", self.P0)]
        issues += [definiteness_issue(f"P_{j + 1} = L L^T + eps I", P) for j, P in enumerate(self.P)]
        return [i for i in issues if i]

    def _casadi(self, x: Any) -> Any:
        P, mu = numpy_weights(self.P), numpy_weights(self.mu)
        v = ca.bilin(ca.DM(numpy_weights(self.P0)), x, x)
        for j in range(self.terms):
            a = ca.dot(x, ca.mtimes(ca.DM(P[j]), x - ca.DM(mu[j])))
            v = v + ca.fmax(0, a) ** 2
        return v

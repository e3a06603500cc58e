"""SOS: a sum-of-squares polynomial energy ``V(x) = m(x)^T Q m(x)``.

``m(x)`` lists every monomial of ``x`` of degree ``1..d`` (see :func:`monomial_exponents`),
``Q = L L^T + eps I`` with ``L`` lower triangular and learned, so ``V`` is a polynomial of
degree ``2d`` that is a sum of squares by construction. For ``n = 2, d = 2``,
``m = [x1, x2, x1^2, x1 x2, x2^2]``; in general ``m`` has ``C(n + d, d) - 1`` entries.

**Gradient.** ``gradV = 2 J(x)^T Q m(x)`` with ``J = dm/dx``, whose entries are
``d x^alpha / d x_j = alpha_j x^(alpha - e_j)``: again monomials of ``m`` (or the constant 1),
so the closed form only gathers from ``[1, m(x)]``. Monomials are built as exact products
(each degree-``k`` monomial is a degree-``k-1`` one times one coordinate), never with
``pow``, so ``V`` and every derivative are finite at ``x = 0`` (no ``0 ** 0`` or ``0 ** -1``).

**What holds for every weight**:

* *Positive definite*: ``m(x)`` contains ``x`` itself, so ``m(x) != 0`` for ``x != 0`` and
  ``V >= eps |m(x)|^2 >= eps |x|^2 > 0``.
* *Radially unbounded*: by the same bound.
* *Not* unique-minimum, radially increasing or convex in general: along ``x_1`` with
  ``Q`` coupling ``x1`` and ``x1^2`` the restriction is ``a t^2 - b t^3 + c t^4``, which is a
  sum of squares for ``b^2 < 4ac`` yet has a second local minimum at ``t > 0`` whenever
  ``b^2 > 32 a c / 9`` (the tests plant one). Smooth (C-infinity) everywhere.

**Far from the target** (``max_i |x_i| > 2^(768 / (2d))``, where the monomials would overflow
into ``0 * inf`` and ``inf - inf`` in ``m^T Q``), ``V`` and ``gradV`` are sums over the total
degree ``t`` of ``2^(tk)`` times coefficients formed from ``u = 2^-k x``
(:meth:`SOSEnergy._far_value_and_grad`): ``V = +inf`` exactly where it exceeds the float range.

**Initialisation**: ``L`` diagonal with ``1`` on the linear monomials and ``0.1`` on the
higher ones, so a fresh ``V ~ |x|^2`` on the unit ball (lyapcert's scaled coordinates).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import casadi as ca
import numpy as np
import torch

from ..errors import DimensionError, InvalidInputError
from .base import Energy, EnergyProperties, definiteness_issue, gram_factor, numpy_weights
from .far import sum_pow2
from .option_spec import Integer, Real, Size
from .registry import register


def _index_tuples(dim: int, degree: int) -> list[tuple[int, ...]]:
    """Monomials as sorted tuples of variable indices (``x1^2 x2`` -> ``(0, 0, 1)``), in order."""
    return [c for k in range(1, degree + 1) for c in itertools.combinations_with_replacement(range(dim), k)]


def monomial_exponents(dim: int, degree: int) -> np.ndarray:
    """Exponent vectors of all monomials of degree ``1..degree`` in ``dim`` variables.

    Returns an integer array of shape ``(C(dim + degree, degree) - 1, dim)``. Order: by degree,
    then graded-lexicographic with ``x1 > x2 > ...``, largest first (``x1^2, x1 x2, x2^2``).

    Example:
        >>> monomial_exponents(2, 2).tolist()
        [[1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    """
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise DimensionError(f"dim must be an integer >= 1, got {dim!r}")
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 1:
        raise InvalidInputError(f"degree must be an integer >= 1, got {degree!r}")
    tuples = _index_tuples(int(dim), int(degree))
    exps = np.zeros((len(tuples), int(dim)), dtype=np.int64)
    for row, t in enumerate(tuples):
        for i in t:
            exps[row, i] += 1
    return exps


def _gram_entries(dim: int, config: Any) -> int:
    """``(2d + 1) M^2``: ``L``, ``Q`` and the ``2d - 1`` masks of ``Q`` by pair degree, for the
    ``M = C(n + d, d) - 1`` monomials of degree ``1..d``."""
    degree = config["degree"]
    return (2 * degree + 1) * (math.comb(dim + degree, degree) - 1) ** 2


#: What ``degree`` allocates (its upper bound).
DEGREE_SIZE = Size(_gram_entries, "M = C(n+d, d) - 1 monomials, L, Q and the 2d-1 masks of Q by degree hold (2d+1) M^2")


@register("sos")
class SOSEnergy(Energy):
    """``V(x) = m(x)^T Q m(x)``, ``m`` = monomials of degree ``1..degree``, ``Q = L L^T + eps I``.

    Positive definite and radially unbounded for every weight; may have spurious local
    minima and saddles (see the module docstring).

    Args:
        dim: state dimension.

    Keyword Args:
        degree (int): ``d``, the highest monomial degree in ``m`` (``V`` has degree ``2d``).
        eps (float): the floor on the eigenvalues of ``Q`` (``> 0``).
    """

    properties = EnergyProperties(
        positive_definite=True,
        radially_unbounded=True,
        unique_minimum=False,
        radially_increasing=False,
        convex=False,
        smoothness="Cinf",
    )
    # the options, set by Energy.__init__ from option_spec (annotated for the type checker)
    degree: int
    eps: float
    # buffers (register_buffer in __init__)
    _parent_idx: torch.Tensor
    _var_idx: torch.Tensor
    _deriv_idx: torch.Tensor
    _deriv_coef: torch.Tensor
    _pair_masks: torch.Tensor
    option_spec = (Integer("degree", 2, minimum=1, size=DEGREE_SIZE), Real("eps", 1e-3, above=0))
    global_argument = None  # no family argument: the general search
    has_closed_form_grad = True
    fit_methods = ("joint", "energy-first", "convex")

    def __init__(self, dim: int, **options: Any) -> None:
        super().__init__(dim, **options)
        tuples = _index_tuples(self.dim, self.degree)
        where = {t: i for i, t in enumerate(tuples)}
        self.size = len(tuples)
        # Monomial k >= n is monomial parent[k] times x[var[k]].
        parent = [where[t[:-1]] for t in tuples[self.dim :]]
        var = [t[-1] for t in tuples[self.dim :]]
        self._parent, self._var = parent, var
        # Rows of parent/var for degree k = 2..d: monomials of one degree are built at once.
        counts = [math.comb(self.dim + k - 1, k) for k in range(2, self.degree + 1)]
        bounds = np.concatenate([[0], np.cumsum(counts)]).astype(int).tolist()
        self._levels = list(zip(bounds[:-1], bounds[1:]))
        self.register_buffer("_parent_idx", torch.tensor(parent, dtype=torch.long), persistent=False)
        self.register_buffer("_var_idx", torch.tensor(var, dtype=torch.long), persistent=False)
        # d m_k / d x_j = coef[k, j] * [1, m][deriv[k, j]]  (index 0 is the constant 1).
        exps = monomial_exponents(self.dim, self.degree)
        deriv = np.zeros((self.size, self.dim), dtype=np.int64)
        for k, t in enumerate(tuples):
            for j in set(t):
                rest = list(t)
                rest.remove(j)
                deriv[k, j] = 0 if not rest else where[tuple(rest)] + 1
        self.register_buffer("_deriv_idx", torch.as_tensor(deriv), persistent=False)
        self.register_buffer("_deriv_coef", torch.as_tensor(exps, dtype=self.dtype), persistent=False)
        self._exponents = exps
        # Far form: Q restricted to the pairs (a, b) of total degree t = deg a + deg b.
        deg = exps.sum(1)
        total = deg[:, None] + deg[None, :]
        self._pair_degrees = list(range(2, 2 * self.degree + 1))
        masks = np.stack([total == t for t in self._pair_degrees]).astype(np.float64)
        self.register_buffer("_pair_masks", torch.as_tensor(masks, dtype=self.dtype), persistent=False)
        diag = torch.tensor([1.0 if len(t) == 1 else 0.1 for t in tuples], dtype=self.dtype)
        self.L = torch.nn.Parameter(torch.diag(diag))

    @property
    def far_power(self) -> int:
        """``V`` has degree ``2 d``."""
        return 2 * self.degree

    @property
    def exponents(self) -> np.ndarray:
        """The exponent vectors of ``m``, shape ``(M, n)`` (see :func:`monomial_exponents`)."""
        return self._exponents.copy()

    @property
    def Q(self) -> torch.Tensor:
        """``Q = L L^T + eps I``, shape ``(M, M)``."""
        L = torch.tril(self.L)
        return L @ L.T + self.eps * torch.eye(self.size, dtype=L.dtype)

    def monomials(self, x: Any) -> torch.Tensor:
        """``m(x)`` for ``x`` of shape ``(..., n)``; returns ``(..., M)``."""
        flat, batch = self.as_points(x)
        return self._monomials(flat).reshape(*batch, self.size)

    def _monomials(self, x: torch.Tensor) -> torch.Tensor:
        m = x
        for lo, hi in self._levels:
            new = m[:, self._parent_idx[lo:hi]] * x[:, self._var_idx[lo:hi]]
            m = torch.cat([m, new], dim=-1)
        return m

    def gram_features(self, x: torch.Tensor) -> torch.Tensor:
        """``phi(x) = m(x)``: SOS is the Gram form ``V = m^T Q m`` (for the convex fit)."""
        return self._monomials(x)

    def set_gram_matrix(self, G: np.ndarray) -> None:
        """``Q := G``; requires the eigenvalues of ``G`` above ``eps``."""
        with torch.no_grad():
            self.L.copy_(torch.as_tensor(gram_factor(G, self.eps, self.size), dtype=self.L.dtype))

    def _energy(self, x: torch.Tensor) -> torch.Tensor:
        m = self._monomials(x)
        return ((m @ self.Q) * m).sum(-1)

    def _jacobian(self, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        """``J = dm/dx`` at ``x`` with monomials ``m = m(x)``, shape ``(N, M, n)``."""
        ext = torch.cat([torch.ones_like(x[:, :1]), m], dim=-1)
        return self._deriv_coef * ext[:, self._deriv_idx]

    def _energy_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m = self._monomials(x)
        qm = m @ self.Q
        jac = self._jacobian(x, m)
        return (qm * m).sum(-1), 2 * torch.einsum("nm,nmj->nj", qm, jac)

    def _far_value_and_grad(self, u: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """At ``x = 2^k u`` a monomial of degree ``j`` is ``2^(jk) m_a(u)`` and its derivative
        ``2^((j-1)k) J_a(u)``; grouping the pairs of ``Q`` by total degree ``t``,

            V = sum_t 2^(tk) m(u)^T Q_t m(u),    gradV = sum_t 2^((t-1)k) 2 J(u)^T Q_t m(u),

        with ``Q_t`` the entries of ``Q`` on pairs of degree ``t``; every coefficient is formed
        from ``|u| < 1`` and the sums are taken at the exponent of their largest term.
        """
        m = self._monomials(u)
        jac = self._jacobian(u, m)
        Q = self.Q
        values, grads = [], []
        for t, mask in zip(self._pair_degrees, self._pair_masks):
            qm = m @ (Q * mask)
            values.append(((qm * m).sum(-1), t * k))
            grads.append((2 * torch.einsum("nm,nmj->nj", qm, jac), (t - 1) * k.unsqueeze(-1)))
        return sum_pow2(values), sum_pow2(grads)

    def float64_construction_issues(self) -> list[str]:
        """``Q`` as the float64 matrix the energy and its twin use must be positive definite."""
        issue = definiteness_issue("Q = L L^T + eps I", self.Q)
        return [issue] if issue else []

    def _casadi(self, x: Any) -> Any:
        m = self._casadi_monomials(x)
        return ca.bilin(ca.DM(numpy_weights(self.Q)), m, m)

    def _casadi_monomials(self, x: Any) -> Any:
        cols = [x[i] for i in range(self.dim)]
        for p, j in zip(self._parent, self._var):
            cols.append(cols[p] * x[j])
        return ca.vertcat(*cols)

    def gram_lower_bound_casadi(self, x: Any, c: Any) -> Any:
        """``L(x; c) = ((Q + Q^T) m(c))^T m(x) - m(c)^T Q m(c)``, with ``V(x) >= L(x; c)`` for
        every ``x`` and ``c``, and ``L(c; c) = V(c)``: with ``Q`` positive semidefinite (its
        symmetric part, all that ``m^T Q m`` sees), ``(m(x) - m(c))^T Q (m(x) - m(c)) >= 0``
        expands to it (the tangent of the quadratic form in the monomials). ``L`` has degree
        ``d`` in ``x`` (``V`` has ``2 d``) and is linear in the monomials, so its enclosure over
        a box around ``c`` keeps their first-order terms together (with affine forms) where
        ``V``'s double sum of products does not. Holds for the twin's ``Q`` as stored (float64)
        exactly when that matrix is positive semidefinite: :meth:`float64_construction_issues`
        says when it is not, and then the bound must not be used
        (:func:`lyapcert.verify.globally.families.declares_gram_bound`)."""
        Q = ca.DM(numpy_weights(self.Q))
        mc = self._casadi_monomials(c)
        w = ca.mtimes(Q, mc) + ca.mtimes(Q.T, mc)  # (Q + Q^T) m(c): no symmetry of the float64 Q assumed
        return ca.dot(w, self._casadi_monomials(x)) - ca.bilin(Q, mc, mc)

"""NEUM: the neural energy function with a unique minimum (Jin et al., ICRA 2024).

    V(x) = w^T tanh(A z(x) + b) - w^T tanh(A z(0) + b) + alpha |x|^2,
    z(x) = [r^(1+e), r^e x] / s,     r = |x|,

with ``m = units`` hidden units (``A`` is ``m x (n+1)``, ``w, b`` have ``m`` entries), an
exponent ``e > 0``, a data scale ``s > 0`` and ``alpha > 0``. Write ``A = [A_0, A_1]`` with
``A_0`` the first column (``m``) and ``A_1`` the rest (``m x n``).

**Constraints** ``w > 0``, ``A_0 > 0`` and ``A_0^2 > |A_1|^2`` row by row. They are built into
the parametrisation, so that an unconstrained optimiser cannot leave the constraint set:

    w   = softplus(w_raw) + floor,
    c   = softplus(c_raw) + floor,
    A_1 = A1 (free),
    A_0 = sqrt((1 + slack) |A_1|^2 + c^2),

with ``floor = 1e-8`` and ``slack = 1e-6``. Then ``A_0 > 0`` and ``A_0^2 - |A_1|^2 = slack
|A_1|^2 + c^2 > 0`` for *every* raw value. ``slack`` and ``floor`` change nothing in exact
arithmetic beyond a relative margin of ``1e-6``; they keep the inequalities strict in
floating point too, where ``softplus`` underflows to 0 for raw values below about -745 and
``c^2`` vanishes next to ``|A_1|^2`` once ``c < 1e-8 |A_1|``.

**Why the constraints make V increase along every ray.** Along ``x = t d`` (``|d| = 1``,
``t > 0``): ``r = t``, so ``z(t d) = t^(1+e) [1, d] / s`` and

    a_i(t) := (A z(t d))_i = t^(1+e) k_i / s,    k_i = A_0i + A_1i . d.

By Cauchy-Schwarz ``A_1i . d >= -|A_1i|``, so ``k_i >= A_0i - |A_1i| > 0`` (``A_0i > 0`` and
``A_0i^2 > |A_1i|^2``). Each ``a_i`` is therefore strictly increasing in ``t``, ``tanh`` is
strictly increasing and ``w_i > 0``, so ``w^T tanh(A z(t d) + b)`` is strictly increasing, and so
is ``alpha t^2``:

    dV/dt = (1 + e) t^e / s * sum_i w_i sech^2(a_i + b_i) k_i + 2 alpha t > 0.

Consequences, for every weight: ``V(0) = 0`` and ``V > 0`` elsewhere (positive definite);
``gradV(x) . x / |x| = dV/dt > 0``, so ``gradV != 0`` away from the target (unique minimum),
indeed ``gradV(x) . x >= 2 alpha |x|^2``; and the ``tanh`` part is non-negative, so
``V >= alpha |x|^2`` (radially unbounded -- the ``tanh`` part alone is bounded, by
``2 sum w``, which is why ``alpha > 0`` is needed); and ``V``'s maximum on a ball ``|x| <= r``
lies on its sphere (``V(x) < V(r x / |x|)``). ``V`` is not convex in general.

**Smoothness and the target.** ``V`` is C-infinity away from the target. At the target
``V = O(r^(1+e))`` and ``|gradV| = O(r^e) -> 0``, so ``V`` is C1 with ``gradV(0) = 0``, but not
C2 for ``e < 1`` (the Hessian grows like ``r^(e-1)``): ``e > 0`` is what makes ``V``
differentiable at the target (``e = 0`` would give a cone). ``r^e = exp(e/2 log r^2)`` is
evaluated on a safe radius: for ``r <= tiny = 1e-100`` lyapcert sets ``r := 0``, ``r^e := 0``
(hence ``z := 0``) through ``where`` on both branches (``if_else`` in CasADi), so no ``log 0``
or ``0 * inf`` reaches autograd; ``V`` and ``gradV`` are exact there (``V = alpha |x|^2``).

**Evaluation.** ``tanh(a + b) - tanh(b)`` is computed as ``tanh(a) (1 - tanh(a + b) tanh(b))``
(the subtraction formula of ``tanh``), which is exactly 0 at ``a = 0`` -- so ``V(0) = 0`` and
``gradV(0) = 0`` exactly -- has no cancellation for small ``a`` and is ``>= 0`` for ``a >= 0``
in floating point as well (``|tanh| <= 1``).

**Defaults.** ``units = 10`` (the paper's width for hard shapes); ``e = 0.1`` (a small
positive exponent: near the target ``V ~ r^1.1``, close to the paper's cone-like growth while
keeping ``gradV`` continuous); ``alpha = 1e-3`` (the quadratic term is negligible on the data
region, ``max |x| = 1`` in lyapcert's scaled coordinates, but guarantees
``|gradV(x)| >= 2 alpha |x|`` and growth at infinity); ``scale = 1.0`` (``s``, matching that
scaling). Initialisation: ``w = 1 / units`` (so the ``tanh`` part is at most ~2 on the data
region), ``c = 1``, ``A_1`` uniform in ``+-1/sqrt(n)``, ``b`` uniform in ``[-1, 1]``.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np
import torch

from .base import Energy, EnergyProperties, numpy_weights
from .far import mul_pow2, sum_pow2
from .option_spec import Integer, Real, Size
from .registry import register

#: Added to ``softplus`` so that ``w`` and ``c`` stay strictly positive in floating point.
FLOOR = 1e-8
#: Relative slack in ``A_0^2 = (1 + SLACK) |A_1|^2 + c^2``.
SLACK = 1e-6
#: Radius below which ``r`` and ``r^e`` are defined as 0 (see the module docstring).
TINY = 1e-100


@register("neum")
class NEUMEnergy(Energy):
    """``V = w^T [tanh(A z(x) + b) - tanh(b)] + alpha |x|^2``, ``z = [r^(1+e), r^e x] / s`` (NEUM).

    Increasing along every ray from the target for all weights (see the module docstring).

    Args:
        dim: state dimension.

    Keyword Args:
        units (int): ``m``, the number of ``tanh`` units (rows of ``A``).
        e (float): the exponent ``e`` in ``z``, in ``(0, 1]``.
        alpha (float): weight of ``alpha |x|^2`` (``> 0``).
        scale (float): the data scale ``s > 0`` dividing ``z``.

    Parameters: ``w_raw``, ``c_raw`` (raw, any real value), ``A1`` and ``b`` (free).
    """

    properties = EnergyProperties(
        positive_definite=True,
        radially_unbounded=True,
        unique_minimum=True,
        radially_increasing=True,
        convex=False,
        smoothness="Cinf",
        ball_max_on_sphere=True,  # V(x) < V(r x / |x|) for 0 < |x| < r, V(0) = 0: radially increasing
    )
    # the options, set by Energy.__init__ from option_spec (annotated for the type checker)
    units: int
    e: float
    alpha: float
    scale: float
    _e1: torch.Tensor  # a buffer
    global_argument = "neum_rays"
    option_spec = (
        Integer(
            "units",
            10,
            minimum=1,
            size=Size(lambda n, c: c["units"] * (n + 4), "A = [A_0, A_1], b, w and c hold m (n + 4)"),
        ),
        Real("e", 0.1, above=0, at_most=1),
        Real("alpha", 1e-3, above=0),
        Real("scale", 1.0, above=0),
    )
    has_closed_form_grad = True

    def __init__(self, dim: int, **options: Any) -> None:
        super().__init__(dim, **options)
        dim, dtype, m = self.dim, self.dtype, self.units
        bound = 1.0 / math.sqrt(dim)
        self.w_raw = torch.nn.Parameter(torch.full((m,), math.log(math.expm1(1.0 / m)), dtype=dtype))
        self.c_raw = torch.nn.Parameter(torch.full((m,), math.log(math.expm1(1.0)), dtype=dtype))
        self.A1 = torch.nn.Parameter(torch.empty(m, dim, dtype=dtype).uniform_(-bound, bound))
        self.b = torch.nn.Parameter(torch.empty(m, dtype=dtype).uniform_(-1.0, 1.0))
        e1 = torch.zeros(dim, dtype=dtype)
        e1[0] = 1.0
        self.register_buffer("_e1", e1, persistent=False)

    # ----------------------------------------------------------------- parametrisation
    @property
    def w(self) -> torch.Tensor:
        """Output weights ``w = softplus(w_raw) + floor > 0``."""
        return torch.nn.functional.softplus(self.w_raw) + FLOOR

    @property
    def A0(self) -> torch.Tensor:
        """First column ``A_0 = sqrt((1 + slack) |A_1|^2 + c^2) > |A_1|``, ``c = softplus(c_raw) + floor``."""
        c = torch.nn.functional.softplus(self.c_raw) + FLOOR
        return torch.sqrt((1 + SLACK) * (self.A1 * self.A1).sum(-1) + c * c)

    @property
    def A(self) -> torch.Tensor:
        """The full ``m x (n+1)`` matrix ``[A_0, A_1]``."""
        return torch.cat([self.A0.unsqueeze(-1), self.A1], dim=-1)

    # ----------------------------------------------------------------- maths
    def _polar(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``(r^2, r, r^e, away, r^2_safe)``: ``away`` is ``r > TINY``; there ``r^2_safe = r^2``,
        elsewhere ``r := 0``, ``r^e := 0`` and ``r^2_safe := 1`` (a radius safe to divide by)."""
        r2 = (x * x).sum(-1)
        # float32 (the trainer's Adam stage): TINY^2 is 0 there, so its smallest normal ** (1/4)
        tiny = TINY if x.dtype == torch.float64 else max(TINY, torch.finfo(x.dtype).tiny ** 0.25)
        away = r2 > tiny * tiny
        r2s = torch.where(away, r2, torch.ones_like(r2))
        zero = torch.zeros_like(r2)
        r = torch.where(away, torch.sqrt(r2s), zero)
        p = torch.where(away, torch.exp((0.5 * self.e) * torch.log(r2s)), zero)
        return r2, r, p, away, r2s

    def features(self, x: Any) -> torch.Tensor:
        """``z(x) = [r^(1+e), r^e x] / s``, shape ``(..., n+1)``."""
        flat, batch = self.as_points(x)
        _, r, p, _, _ = self._polar(flat)
        z = torch.cat([(p * r).unsqueeze(-1), p.unsqueeze(-1) * flat], dim=-1) / self.scale
        return z.reshape(*batch, self.dim + 1)

    def _pre(self, x: torch.Tensor, A0: torch.Tensor):
        """``a = A z(x) = r^e (r A_0 + A_1 x) / s`` and the polar quantities."""
        r2, r, p, away, r2s = self._polar(x)
        a = p.unsqueeze(-1) * (r.unsqueeze(-1) * A0 + x @ self.A1.T) / self.scale
        return a, r2, r, p, away, r2s

    def _tanh_part(self, a: torch.Tensor, w: torch.Tensor):
        """``sum_i w_i (tanh(a_i + b_i) - tanh(b_i))`` as ``w . tanh(a) (1 - tanh(a + b) tanh(b))``."""
        tu = torch.tanh(a + self.b)
        return (w * torch.tanh(a) * (1 - tu * torch.tanh(self.b))).sum(-1), tu

    def _energy(self, x: torch.Tensor) -> torch.Tensor:
        a, r2, *_ = self._pre(x, self.A0)
        return self._tanh_part(a, self.w)[0] + self.alpha * r2

    def _energy_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``gradV = (r^e / s) [((1 + e) c.A_0 + e (A_1^T c) . d) d + A_1^T c] + 2 alpha x``,

        with ``c_i = w_i sech^2(a_i + b_i)`` and ``d = x / r`` (``d := e_1`` at the target, where
        ``r^e = 0`` makes the bracket irrelevant). Derived from
        ``grad a_i = (r^e / s) [((1 + e) A_0i + e A_1i . d) d + A_1i]``.
        """
        A0, w = self.A0, self.w
        a, r2, r, p, away, r2s = self._pre(x, A0)
        tanh_part, tu = self._tanh_part(a, w)
        d = torch.where(away.unsqueeze(-1), x * torch.rsqrt(r2s).unsqueeze(-1), self._e1)
        grad = (p / self.scale).unsqueeze(-1) * self._bracket(tu, w, A0, d) + 2 * self.alpha * x
        return tanh_part + self.alpha * r2, grad

    def _bracket(self, tu: torch.Tensor, w: torch.Tensor, A0: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """``((1 + e) c.A_0 + e (A_1^T c) . d) d + A_1^T c`` with ``c_i = w_i (1 - tu_i^2)``, so that
        ``gradV = (r^e / s) bracket + 2 alpha x``; bounded (``|c_i| <= w_i``, ``|d| = 1``)."""
        c = w * (1 - tu * tu)
        v = c @ self.A1  # (N, n): A_1^T c
        radial = (1 + self.e) * (c * A0).sum(-1) + self.e * (v * d).sum(-1)
        return radial.unsqueeze(-1) * d + v

    def _far_value_and_grad(self, u: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """At ``x = 2^k u`` with ``rho = |u|`` and ``d = u / rho``: ``r = 2^k rho`` and
        ``r^e = 2^q pt``, ``q = floor(e k)``, ``pt = 2^(e k - q) rho^e`` (``log r`` never formed), so

            a     = 2^(q + k) pt (rho A_0 + A_1 u) / s,
            V     = w . tanh(a) (1 - tanh(a + b) tanh(b)) + 2^(2k) alpha rho^2,
            gradV = 2^q (pt / s) bracket + 2^k 2 alpha u,

        each sum taken at the exponent of its largest term (``a = +-inf`` where it overflows:
        ``tanh`` saturates and ``c = 0`` in the bracket).
        """
        A0, w = self.A0, self.w
        rho2 = (u * u).sum(-1)
        rho = torch.sqrt(rho2)
        ek = self.e * k.to(u.dtype)
        q = torch.floor(ek)
        pt = torch.exp((ek - q) * math.log(2.0) + self.e * torch.log(rho))
        q = q.to(torch.int64)
        a = mul_pow2(pt.unsqueeze(-1) * (rho.unsqueeze(-1) * A0 + u @ self.A1.T) / self.scale, (q + k).unsqueeze(-1))
        tanh_part, tu = self._tanh_part(a, w)
        bracket = self._bracket(tu, w, A0, u / rho.unsqueeze(-1))
        v = sum_pow2([(tanh_part, 0), (self.alpha * rho2, 2 * k)])
        g = sum_pow2(
            [((pt / self.scale).unsqueeze(-1) * bracket, q.unsqueeze(-1)), (2 * self.alpha * u, k.unsqueeze(-1))]
        )
        return v, g

    # ----------------------------------------------------------------- CasADi twin
    def _casadi(self, x: Any) -> Any:
        A0 = ca.DM(numpy_weights(self.A0))
        A1 = ca.DM(numpy_weights(self.A1))
        w = ca.DM(numpy_weights(self.w))
        b_np = numpy_weights(self.b)
        b, tb = ca.DM(b_np), ca.DM(np.tanh(b_np))
        r2 = ca.dot(x, x)
        away = r2 > TINY * TINY
        r2s = ca.if_else(away, r2, 1.0)
        r = ca.if_else(away, ca.sqrt(r2s), 0.0)
        p = ca.if_else(away, ca.exp((0.5 * self.e) * ca.log(r2s)), 0.0)
        a = p * (r * A0 + ca.mtimes(A1, x)) / self.scale
        tanh_part = ca.dot(w, ca.tanh(a) * (1 - ca.tanh(a + b) * tb))
        return tanh_part + self.alpha * r2

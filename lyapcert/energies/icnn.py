"""ICNN: the convex energy of Manek & Kolter (2019), an input-convex network made positive definite.

    V(x) = sigma(g(x) - g(0)) + eps |x|^2,

with ``g`` an input-convex neural network (Amos et al. 2017) of ``K = len(hidden)`` hidden
layers,

    z_1     = act(W_0 x + b_0),
    z_{k+1} = act(U_k z_k + W_k x + b_k),          k = 1, ..., K - 1,
    g(x)    = U_K z_K + W_K x,

and ``sigma`` the smoothed ReLU of Manek & Kolter with smoothing width ``d > 0``

    sigma(s) = 0              for s <= 0,
               s^2 / (2 d)    for 0 < s < d,
               s - d / 2      for s >= d,

written as ``sigma(s) = min(max(s, 0), d)^2 / (2 d) + max(s - d, 0)`` (the same function,
built from ``fmin``/``fmax`` only, which interval arithmetic handles exactly).

**Why it is convex for every weight.** The hidden-path weights are ``U_k = softplus(U_raw_k)``,
so ``U_k >= 0`` elementwise whatever the raw (trained) values are; the skip weights ``W_k``
and biases ``b_k`` are free. ``act = softplus`` is convex and non-decreasing, so by induction
every ``z_k`` is convex in ``x`` (a non-negative combination of convex functions plus an
affine one, passed through a convex non-decreasing map), hence ``g`` is convex. ``sigma`` is
convex and non-decreasing, so ``sigma(g - g(0))`` is convex, and ``eps |x|^2`` makes ``V``
*strictly* (indeed ``2 eps``-strongly) convex. There is no output bias: it would cancel in
``g(x) - g(0)``.

**Consequences** (all by construction, for all weights):

* ``V(0) = sigma(0) = 0`` and ``V(x) >= eps |x|^2 > 0`` for ``x != 0`` (positive definite,
  radially unbounded).
* ``gradV(0) = sigma'(0) grad g(0) = 0`` since ``sigma'(0) = 0``. For the convex part
  ``f = sigma(g - g(0))``, convexity gives ``grad f(x) . x >= f(x) - f(0) >= 0``, hence
  ``gradV(x) . x >= 2 eps |x|^2`` and ``|gradV(x)| >= 2 eps |x|``: the target is the only
  critical point (unique minimum), and ``d/dt V(t d) = gradV(t d) . d >= 2 eps t > 0``
  (radially increasing).
* Where ``g(x) <= g(0)`` the first term is flat (zero) and ``V = eps |x|^2``; its gradient
  ``2 eps x`` still does not vanish. With a small ``eps`` the energy can therefore be very
  shallow in such regions (``|gradV| ~ 2 eps |x|``) -- the price of the construction.

**Smoothness.** ``softplus`` is C-infinity but ``sigma`` is only C1 (its second derivative
jumps at ``s = 0`` and ``s = d``), so ``V`` is C1 -- declared honestly as ``"C1"``.

**Exactness and accuracy at the target.** ``g(x) - g(0)`` is not formed by subtracting two
evaluations of ``g``: that would cancel catastrophically near the target (``s ~ 1e-9`` carried
with an absolute error ``~1e-16 |g|``, i.e. a relative error ``~1e-6`` in ``sigma'(s)``) and
would leave ``V(0) = sigma(rounding) != 0`` unless patched. Instead the *difference network*
is propagated layer by layer. With ``p_k`` the pre-activations at ``x = 0`` (``p_0 = b_0``,
``p_k = U_k act(p_{k-1}) + b_k``) and ``D_k = pre_k(x) - p_k``:

    D_0 = W_0 x,     dz_{k+1} = act(p_k + D_k) - act(p_k),
    D_k = U_k dz_k + W_k x,     g(x) - g(0) = U_K dz_K + W_K x,

with the softplus increment evaluated as ``log1p(sigmoid(p) expm1(D))`` for ``|D| < 1`` (no
cancellation; ``expm1(D) = 2 tanh(D/2) / (1 - tanh(D/2))``) and as the plain difference
otherwise (``where``/``if_else`` on both branches, each finite). At ``x = 0`` every ``D_k`` and
``dz_k`` is exactly 0, so ``V(0) = 0`` and ``gradV(0) = 0`` exactly, in torch and in CasADi.

**Softplus** is evaluated as ``relu(z) + log1p(exp(-|z|))`` (no overflow, no threshold
switch: torch's built-in softplus returns ``z`` above 20, a downward jump of ~2e-9 that would
break monotonicity). The CasADi twin is :func:`lyapcert.nets.casadi_activation`.

**Defaults.** ``hidden = (64, 64)`` (Manek & Kolter use ICNNs of a few wide layers),
``eps = 1e-3`` (small, so that the learned convex shape dominates on the data region, which
lyapcert scales to ``max |x| = 1``), ``smoothing = 0.1`` (``d``; small compared with the
range of ``g`` on the data, so ``sigma`` is close to a ReLU but C1). Initialisation: free
weights and biases uniform in ``+-1/sqrt(fan_in)`` (PyTorch's ``nn.Linear`` rule); raw
hidden-path weights set so that ``U_k`` is uniform in ``[0.5, 1.5] / fan_in`` (each hidden
unit starts near the mean of the previous layer, so ``g`` does not blow up with depth).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import torch

from ..nets import casadi_activation, softplus
from .base import Energy, EnergyProperties, numpy_weights
from .far import mul_pow2, sum_pow2
from .option_spec import Real, Size, Widths
from .registry import register


def _layer_entries(dim: int, config: Any) -> int:
    """``sum_k out_k (n + 1 + in_k)``: the skip weights ``W_k``, the biases and ``U_k`` of every layer."""
    widths = config["hidden"]
    outs, ins = [*widths, 1], [0, *widths]
    return sum(out * (dim + 1 + prev) for out, prev in zip(outs, ins))


def softplus_increment(p: torch.Tensor, D: torch.Tensor) -> torch.Tensor:
    """``softplus(p + D) - softplus(p)`` without cancellation for small ``D``.

    For ``|D| < 1``: ``log1p(sigmoid(p) expm1(D))`` with ``expm1(D) = 2 tanh(D/2) / (1 - tanh(D/2))``
    (the same ops as the CasADi twin); otherwise the plain difference. Both branches are
    evaluated on safe inputs, so no inf or NaN reaches autograd. Exactly 0 at ``D = 0``.
    """
    small = D.abs() < 1
    t = torch.tanh(torch.where(small, D, torch.zeros_like(D)) / 2)
    near = torch.log1p(torch.sigmoid(p) * (2 * t / (1 - t)))
    far = softplus(p + D) - softplus(p)
    return torch.where(small, near, far)


def scaled_softplus_increment(p: torch.Tensor, Dt: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """``(softplus(p + 2^k Dt) - softplus(p)) / 2^k`` for any integer ``k`` (broadcast), never NaN.

    Where ``|D| = |2^k Dt| <= 2 |p| + 2^11``, :func:`softplus_increment` at ``D`` (finite), scaled
    back. Beyond, ``|p + D| > 2^11``, where ``softplus(p + D) = relu(p + D)`` exactly in float
    (``log1p(exp(-2^11)) = 0``), so the increment is ``relu(Dt + 2^-k p) - 2^-k softplus(p)``,
    which stays finite when ``D`` itself would overflow.
    """
    D = mul_pow2(Dt, k)
    big = D.abs() > 2 * p.abs() + 2.0**11
    near = mul_pow2(softplus_increment(p, torch.where(big, torch.zeros_like(D), D)), -k)
    far = torch.relu(Dt + mul_pow2(p, -k)) - mul_pow2(softplus(p), -k)
    return torch.where(big, far, near)


def smoothed_relu(s: torch.Tensor, d: float) -> torch.Tensor:
    """Manek & Kolter's smoothed ReLU: ``0`` (s <= 0), ``s^2/(2d)`` (0 < s < d), ``s - d/2`` (s >= d).

    Convex, non-decreasing and C1, with ``sigma(0) = sigma'(0) = 0``; see the module docstring.
    """
    c = torch.clamp(s, 0.0, d)
    return c * c / (2 * d) + torch.relu(s - d)


def smoothed_relu_derivative(s: torch.Tensor, d: float) -> torch.Tensor:
    """``sigma'(s) = min(max(s, 0), d) / d``: continuous, 0 for ``s <= 0`` and 1 for ``s >= d``."""
    return torch.clamp(s, 0.0, d) / d


def _inverse_softplus(u: torch.Tensor) -> torch.Tensor:
    return torch.log(torch.expm1(u))


@register("icnn")
class ICNNEnergy(Energy):
    """Convex energy ``V = sigma(g(x) - g(0)) + eps |x|^2`` with ``g`` input-convex (Manek & Kolter).

    Args:
        dim: state dimension.

    Keyword Args:
        hidden (tuple[int, ...]): widths of the hidden layers of ``g`` (at least one layer).
        eps (float): weight of the strongly convex term ``eps |x|^2`` (``> 0``); gives
            ``|gradV(x)| >= 2 eps |x|``.
        smoothing (float): width ``d > 0`` of the quadratic piece of the smoothed ReLU ``sigma``.

    Parameters: ``W`` (skip weights ``W_0 .. W_K``, free), ``b`` (hidden biases, free) and
    ``U_raw`` (raw hidden-path weights; the network uses ``U = softplus(U_raw) >= 0``).
    """

    properties = EnergyProperties.convex_positive_definite(smoothness="C1")
    # the options, set by Energy.__init__ from option_spec (annotated for the type checker)
    hidden: tuple[int, ...]
    eps: float
    smoothing: float
    global_argument = "convex"
    option_spec = (
        Widths(
            "hidden",
            (64, 64),
            non_empty=True,
            size=Size(_layer_entries, "W_k, b_k and U_k hold sum_k w_k (n + 1 + w_(k-1))"),
        ),
        Real("eps", 1e-3, above=0),
        Real("smoothing", 0.1, above=0),
    )
    has_closed_form_grad = True
    has_gradient_norm_bound = True

    def __init__(self, dim: int, **options: Any) -> None:
        super().__init__(dim, **options)
        dim, dtype, widths = self.dim, self.dtype, self.hidden
        outs = [*widths, 1]
        self.W = torch.nn.ParameterList()
        self.b = torch.nn.ParameterList()
        self.U_raw = torch.nn.ParameterList()
        for k, out in enumerate(outs):
            fan_in = dim + (widths[k - 1] if k > 0 else 0)
            bound = 1.0 / math.sqrt(fan_in)
            self.W.append(torch.nn.Parameter(torch.empty(out, dim, dtype=dtype).uniform_(-bound, bound)))
            if k < len(widths):
                self.b.append(torch.nn.Parameter(torch.empty(out, dtype=dtype).uniform_(-bound, bound)))
            if k > 0:
                prev = widths[k - 1]
                u = torch.empty(out, prev, dtype=dtype).uniform_(0.5 / prev, 1.5 / prev)
                self.U_raw.append(torch.nn.Parameter(_inverse_softplus(u)))

    # ----------------------------------------------------------------- parametrisation
    @property
    def U(self) -> list[torch.Tensor]:
        """The hidden-path weights ``U_1 .. U_K = softplus(U_raw)``, non-negative by construction."""
        return [torch.nn.functional.softplus(raw) for raw in self.U_raw]

    # ----------------------------------------------------------------- the network g
    def _g(self, x: torch.Tensor, U: list[torch.Tensor]) -> torch.Tensor:
        """``g(x)`` itself (not shifted), shape ``(N,)``."""
        K = len(self.hidden)
        z = softplus(torch.addmm(self.b[0], x, self.W[0].T))
        for k in range(1, K):
            z = softplus(torch.addmm(self.b[k], z, U[k - 1].T) + x @ self.W[k].T)
        return (z @ U[K - 1].T + x @ self.W[K].T).squeeze(-1)

    def convex_part(self, x: Any) -> torch.Tensor:
        """``g(x)``, the input-convex network itself (not shifted by ``g(0)``), shape ``(...)``."""
        flat, batch = self.as_points(x)
        return self._g(flat, self.U).reshape(batch)

    def _shifted(self, x: torch.Tensor, need_grad: bool):
        """``s = g(x) - g(0)`` by the difference network (module docstring), shape ``(N,)``, and
        if asked ``grad g(x)``, shape ``(N, n)``, by a written-out backward pass that autograd
        can differentiate once."""
        U = self.U
        K = len(self.hidden)
        p = self.b[0]
        D = x @ self.W[0].T
        pres = [p + D]
        dz = softplus_increment(p, D)
        for k in range(1, K):
            p = U[k - 1] @ softplus(p) + self.b[k]
            D = dz @ U[k - 1].T + x @ self.W[k].T
            pres.append(p + D)
            dz = softplus_increment(p, D)
        s = (dz @ U[K - 1].T + x @ self.W[K].T).squeeze(-1)
        if not need_grad:
            return s, None
        return s, self._grad_g(pres, U)

    def _grad_g(self, pres: list[torch.Tensor], U: list[torch.Tensor]) -> torch.Tensor:
        """``grad g`` from the pre-activations ``pres`` of the hidden layers, shape ``(N, n)``:
        ``grad g = W_K^T + sum_k W_{k-1}^T delta_k``, ``delta_K = U_K^T * act'(pre_K)``,
        ``delta_{k-1} = (U_{k-1}^T delta_k) * act'(pre_{k-1})``, ``act' = sigmoid``."""
        K = len(self.hidden)
        delta = U[K - 1] * torch.sigmoid(pres[K - 1])  # dg / dpre_{K-1}
        grad = self.W[K].expand(pres[0].shape[0], -1) + delta @ self.W[K - 1]
        for k in range(K - 1, 0, -1):
            delta = (delta @ U[k - 1]) * torch.sigmoid(pres[k - 1])
            grad = grad + delta @ self.W[k - 1]
        return grad

    def _far_shifted(self, u: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(s / 2^k, grad g(x))`` at ``x = 2^k u``: the difference network of :meth:`_shifted`
        with every ``D_k`` and ``dz_k`` divided by ``2^k`` (:func:`scaled_softplus_increment`);
        the pre-activations ``p_k + D_k`` of the backward pass as floats (``+-inf`` where they
        overflow, where ``sigmoid`` is exactly 0 or 1)."""
        U = self.U
        K = len(self.hidden)
        k1 = k.unsqueeze(-1)
        p = self.b[0]
        Dt = u @ self.W[0].T
        pres = [p + mul_pow2(Dt, k1)]
        dz = scaled_softplus_increment(p, Dt, k1)
        for j in range(1, K):
            p = U[j - 1] @ softplus(p) + self.b[j]
            Dt = dz @ U[j - 1].T + u @ self.W[j].T
            pres.append(p + mul_pow2(Dt, k1))
            dz = scaled_softplus_increment(p, Dt, k1)
        return (dz @ U[K - 1].T + u @ self.W[K].T).squeeze(-1), self._grad_g(pres, U)

    def _far_value_and_grad(self, u: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """At ``x = 2^k u`` with ``s = 2^k st``: ``sigma(s) = min(max(s, 0), d)^2 / (2d) +
        2^k relu(st - 2^-k d)``, so

            V     = c^2 / (2d) + 2^k relu(st - 2^-k d) + 2^(2k) eps |u|^2,   c = min(max(s, 0), d),
            gradV = sigma'(s) grad g(x) + 2^k 2 eps u,

        each sum taken at the exponent of its largest term.
        """
        st, grad = self._far_shifted(u, k)
        d = self.smoothing
        s = mul_pow2(st, k)
        c = torch.clamp(s, 0.0, d)
        linear = torch.relu(st - mul_pow2(torch.full_like(st, d), -k))
        v = sum_pow2([(c * c / (2 * d), 0), (linear, k), (self.eps * (u * u).sum(-1), 2 * k)])
        g = sum_pow2([(smoothed_relu_derivative(s, d).unsqueeze(-1) * grad, 0), (2 * self.eps * u, k.unsqueeze(-1))])
        return v, g

    def _energy(self, x: torch.Tensor) -> torch.Tensor:
        s, _ = self._shifted(x, need_grad=False)
        return smoothed_relu(s, self.smoothing) + self.eps * (x * x).sum(-1)

    def _energy_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``gradV = sigma'(g(x) - g(0)) grad g(x) + 2 eps x``, with ``grad g`` by the chain rule
        ``grad g = W_K^T + sum_k W_{k-1}^T delta_k``, ``delta_K = U_K^T * act'(pre_K)``,
        ``delta_{k-1} = (U_{k-1}^T delta_k) * act'(pre_{k-1})``, ``act' = sigmoid``."""
        s, grad = self._shifted(x, need_grad=True)
        v = smoothed_relu(s, self.smoothing) + self.eps * (x * x).sum(-1)
        gv = smoothed_relu_derivative(s, self.smoothing).unsqueeze(-1) * grad + 2 * self.eps * x
        return v, gv

    # ----------------------------------------------------------------- CasADi twin
    def _casadi(self, x: Any) -> Any:
        U = [ca.DM(numpy_weights(u)) for u in self.U]
        W = [ca.DM(numpy_weights(w)) for w in self.W]
        K = len(self.hidden)
        with torch.no_grad():  # pre-activations at the target, as constants
            ps = [self.b[0]]
            for k in range(1, K):
                ps.append(self.U[k - 1] @ softplus(ps[-1]) + self.b[k])

        def increment(p: torch.Tensor, D: Any) -> Any:
            sig, sp = ca.DM(numpy_weights(torch.sigmoid(p))), ca.DM(numpy_weights(softplus(p)))
            pc = ca.DM(numpy_weights(p))
            small = ca.fabs(D) < 1
            t = ca.tanh(ca.if_else(small, D, 0) / 2)
            near = ca.log1p(sig * (2 * t / (1 - t)))
            far = casadi_activation("softplus", pc + D) - sp
            return ca.if_else(small, near, far)

        dz = increment(ps[0], ca.mtimes(W[0], x))
        for k in range(1, K):
            dz = increment(ps[k], ca.mtimes(U[k - 1], dz) + ca.mtimes(W[k], x))
        s = ca.mtimes(U[K - 1], dz) + ca.mtimes(W[K], x)
        d = self.smoothing
        c = ca.fmin(ca.fmax(s, 0), d)
        return c * c / (2 * d) + ca.fmax(s - d, 0) + self.eps * ca.dot(x, x)

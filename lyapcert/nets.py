"""Small multilayer perceptrons with a torch form and a CasADi twin from the same weights.

:class:`MLP` is an ordinary fully connected network. :class:`ParallelMLP` holds ``k``
*independent* networks of identical shape (the paper's three direction networks
``omega, alpha, beta`` of Eq. 15) and evaluates them with one matrix product per layer (the
``k`` networks as one block-diagonal network): mathematically the same as running them one
after another, in one operation a layer instead of ``k``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import casadi as ca
import numpy as np
import torch

from .errors import DimensionError, UnknownNameError

ACTIVATIONS = ("tanh", "softplus", "relu", "sigmoid", "silu")


def softplus(z: torch.Tensor) -> torch.Tensor:
    """``log(1 + exp(z))`` as ``relu(z) + log1p(exp(-|z|))``, smooth and overflow-free: the
    formula of the CasADi twin (:func:`casadi_activation`), term for term.

    Not ``torch.nn.functional.softplus``, which returns ``z`` itself above its threshold 20: a
    jump of ``log1p(exp(-20)) ~ 2e-9`` that the exact twin does not make, so the two would
    differ by far more than float64 rounding wherever a pre-activation exceeds 20. ``-|z|`` is
    written ``z - 2 relu(z)`` so that autograd returns the true derivative ``sigmoid(0) = 1/2``
    at ``z = 0`` (``abs`` and ``relu`` both have derivative 0 there).
    """
    pos = torch.relu(z)
    return pos + torch.log1p(torch.exp(z - 2 * pos))


def _torch_activation(name: str):
    return {
        "tanh": torch.tanh,
        "softplus": softplus,
        "relu": torch.relu,
        "sigmoid": torch.sigmoid,
        "silu": torch.nn.functional.silu,
    }[name]


def _torch_activation_derivative(name: str, z: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """``act'(z)`` given the pre-activation ``z`` and the output ``h = act(z)``."""
    if name == "tanh":
        return 1 - h * h
    if name == "sigmoid":
        return h * (1 - h)
    if name == "softplus":
        return torch.sigmoid(z)
    if name == "relu":
        return (z > 0).to(z.dtype)
    s = torch.sigmoid(z)  # silu
    return s * (1 + z * (1 - s))


def casadi_activation(name: str, z: Any) -> Any:
    """The CasADi twin of :func:`_torch_activation` applied elementwise to ``z``."""
    if name == "tanh":
        return ca.tanh(z)
    if name == "softplus":  # numerically stable log(1 + exp(z)), as torch's softplus
        return ca.fmax(z, 0) + ca.log1p(ca.exp(-ca.fabs(z)))
    if name == "relu":
        return ca.fmax(z, 0)
    if name == "sigmoid":
        return 1 / (1 + ca.exp(-z))
    if name == "silu":
        return z / (1 + ca.exp(-z))
    raise UnknownNameError(f"unknown activation {name!r}; expected one of {ACTIVATIONS}")


def check_activation(name: str) -> str:
    """``name`` if it is one of :data:`ACTIVATIONS`, else :class:`UnknownNameError`."""
    if name not in ACTIVATIONS:
        raise UnknownNameError(f"unknown activation {name!r}; expected one of {ACTIVATIONS}")
    return name


def _as_np(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().to(torch.float64).numpy()


def layer_shapes(n_in: int, hidden: Sequence[int], n_out: int) -> list[tuple[int, int]]:
    """``(fan_in, fan_out)`` of every layer of a network ``n_in -> *hidden -> n_out``, input first."""
    sizes = [n_in, *hidden, n_out]
    return list(zip(sizes[:-1], sizes[1:]))


class _Activated(torch.nn.Module):
    """What :class:`MLP` and :class:`ParallelMLP` share: the checked hidden activation."""

    def __init__(self, activation: str) -> None:
        super().__init__()
        self.activation = check_activation(activation)
        self._act = _torch_activation(activation)


class MLP(_Activated):
    """``x -> W_L act(... act(W_1 x + b_1)) + b_L``, no activation on the output layer.

    Initialisation is PyTorch's default for ``nn.Linear`` (uniform in +-1/sqrt(fan_in)).
    """

    def __init__(
        self, n_in: int, hidden: Sequence[int], n_out: int, activation: str = "tanh", dtype: torch.dtype = torch.float64
    ) -> None:
        super().__init__(activation)
        shapes = layer_shapes(n_in, hidden, n_out)
        self.layers = torch.nn.ModuleList(torch.nn.Linear(a, b, dtype=dtype) for a, b in shapes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers[:-1]:
            x = self._act(layer(x))
        return self.layers[-1](x)

    def linears(self) -> list[torch.nn.Linear]:
        """:attr:`layers` typed: each is the ``nn.Linear`` built in ``__init__`` (a ``ModuleList``
        reads as plain modules to a type checker)."""
        return [cast(torch.nn.Linear, layer) for layer in self.layers]

    def forward_with_derivative(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(N(x), dN/dx)`` for a network of one input, ``x`` of shape ``(N, 1)``.

        Forward-mode differentiation written out: on the first layer the tangent is the
        weight column itself (no product needed), so the derivative costs one extra matrix
        product per further layer. Used for the rotation-angle networks ``theta_i(r_s)``.
        """
        layers = self.linears()
        if layers[0].in_features != 1:
            raise DimensionError(
                f"forward_with_derivative needs a one-input network, got {layers[0].in_features} inputs"
            )
        act = self.activation
        dx = None
        for layer in layers[:-1]:
            z = layer(x)
            x = self._act(z)
            tangent = layer.weight.T if dx is None else dx @ layer.weight.T
            dx = tangent * _torch_activation_derivative(act, z, x)
        last = layers[-1]
        if dx is None:  # no hidden layer: an affine map
            return last(x), last.weight.T.expand(x.shape[0], -1)
        return last(x), dx @ last.weight.T

    def casadi(self, x: Any) -> Any:
        """The same network on a CasADi column ``x`` of shape ``(n_in, 1)``."""
        for i, layer in enumerate(self.linears()):
            x = ca.mtimes(ca.DM(_as_np(layer.weight)), x) + ca.DM(_as_np(layer.bias))
            if i < len(self.layers) - 1:
                x = casadi_activation(self.activation, x)
        return x


class ParallelMLP(_Activated):
    """``k`` independent MLPs of the same shape, evaluated together.

    ``forward(x)`` maps ``(N, n_in)`` to ``(k, N, n_out)``; network ``j`` has its own weights
    ``weight_l[j]`` and biases ``bias_l[j]``. Initialisation matches ``nn.Linear``.
    """

    def __init__(
        self,
        k: int,
        n_in: int,
        hidden: Sequence[int],
        n_out: int,
        activation: str = "tanh",
        dtype: torch.dtype = torch.float64,
    ) -> None:
        super().__init__(activation)
        self.k = k
        self.weights = torch.nn.ParameterList()
        self.biases = torch.nn.ParameterList()
        for a, b in layer_shapes(n_in, hidden, n_out):
            bound = 1.0 / math.sqrt(a)
            self.weights.append(torch.nn.Parameter(torch.empty(k, a, b, dtype=dtype).uniform_(-bound, bound)))
            self.biases.append(torch.nn.Parameter(torch.empty(k, 1, b, dtype=dtype).uniform_(-bound, bound)))

    def _stacked_weights(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per layer, the ``k`` networks as one matrix: inputs concatenated on the first layer
        (shared input), block-diagonal afterwards; biases concatenated."""
        out = []
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if i == 0:
                big = w.permute(1, 0, 2).reshape(w.shape[1], -1)  # (n_in, k * width)
            else:
                big = torch.block_diag(*w.unbind(0))
            out.append((big, b.reshape(-1)))
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_with_vjp(x, need_vjp=False)[0]

    def forward_with_vjp(self, x: torch.Tensor, need_vjp: bool = True):
        """``(out, vjp)``: ``out = forward(x)`` of shape ``(k, N, n_out)`` and
        ``vjp(c) = sum_j J_j(x)^T c[j]`` for a sequence ``c`` of ``k`` cotangents ``(N, n_out)``.

        The ``k`` networks run as one network with block-diagonal weights (the same numbers,
        one matrix product a layer). The backward pass is written out, not autograd, so that
        it can itself be differentiated by autograd at first order.
        """
        layers = self._stacked_weights()
        last = len(layers) - 1
        derivs = []
        h = x
        for i, (w, b) in enumerate(layers):
            z = torch.addmm(b, h, w)
            if i < last:
                h = self._act(z)
                if need_vjp:
                    derivs.append(_torch_activation_derivative(self.activation, z, h))
            else:
                h = z
        n_out = self.weights[-1].shape[-1]
        out = h.reshape(x.shape[0], self.k, n_out).permute(1, 0, 2)

        def vjp(c: Sequence[torch.Tensor]) -> torch.Tensor:
            g = torch.cat(list(c), dim=-1)  # (N, k * n_out), the stacked networks' output layout
            for i in range(last, -1, -1):
                g = g @ layers[i][0].T
                if i > 0:
                    g = g * derivs[i - 1]
            return g

        return out, vjp

    def casadi(self, x: Any) -> list[Any]:
        """The ``k`` networks on a CasADi column ``x``; a list of ``(n_out, 1)`` expressions."""
        outs = []
        last = len(self.weights) - 1
        for j in range(self.k):
            h = x
            for i, (w, b) in enumerate(zip(self.weights, self.biases)):
                h = ca.mtimes(ca.DM(_as_np(w[j]).T), h) + ca.DM(_as_np(b[j]).reshape(-1))
                if i < last:
                    h = casadi_activation(self.activation, h)
            outs.append(h)
        return outs

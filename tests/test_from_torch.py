"""lyapcert.verify.from_torch: a plain torch.nn.Module as a CasADi function for the verifiers.

The rebuilt function equals the module (float64) for every covered layer and op, the module
is left as it was, anything not covered is named in a clear error, and a torch V and f go
through largest_sublevel end to end.
"""

from __future__ import annotations

import copy

import casadi as ca
import numpy as np
import pytest
import torch

from lyapcert.errors import DimensionError, InvalidInputError, UnsupportedTorchError
from lyapcert.verify import SublevelSet, certify, from_torch, largest_sublevel


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def evaluate(fn, X):
    return np.array(fn.map(X.shape[0])(X.T), dtype=float).T


def reference(module, X):
    """The module itself in float64 (on a copy)."""
    with torch.no_grad():
        return copy.deepcopy(module).double()(torch.as_tensor(X)).reshape(X.shape[0], -1).numpy()


@pytest.mark.parametrize("act", [torch.nn.Tanh(), torch.nn.ReLU(), torch.nn.Sigmoid(), torch.nn.Softplus(),
                                 torch.nn.Softplus(beta=3.0, threshold=2.0), torch.nn.LeakyReLU(0.1), torch.nn.ELU(0.7),
                                 torch.nn.SiLU(), torch.nn.Softsign(), torch.nn.Hardtanh(-0.5, 0.8), torch.nn.Identity()])
def test_sequential_networks_are_rebuilt_exactly(act):
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(3, 16), act, torch.nn.Linear(16, 8), torch.nn.Dropout(0.2),
                              torch.nn.Flatten(), torch.nn.Linear(8, 3)).eval()
    fn = from_torch(net, 3, check_box=([-4.0] * 3, [4.0] * 3))
    X = np.random.default_rng(1).uniform(-4, 4, size=(300, 3))
    np.testing.assert_allclose(evaluate(fn, X), reference(net, X), rtol=1e-12, atol=1e-12)
    assert fn.size1_out(0) == 3 and isinstance(fn, ca.Function)
    assert next(net.parameters()).dtype == torch.float32  # the module is left as it was


class Lyapunov(torch.nn.Module):
    """V(x) = N(x) - N(0) - gradN(0) . x + 0.01 |x|^2, with a buffer, slicing and reductions."""

    def __init__(self):
        super().__init__()
        self.net = torch.nn.Sequential(torch.nn.Linear(2, 10), torch.nn.Tanh(), torch.nn.Linear(10, 1))
        self.register_buffer("zero", torch.zeros(1, 2))
        self.lin = torch.nn.Linear(2, 1, bias=False)
        with torch.no_grad():
            z = torch.zeros(1, 2, requires_grad=True)
            with torch.enable_grad():
                (g,) = torch.autograd.grad(self.net(z).sum(), z)
            self.lin.weight.copy_(-g)

    def forward(self, x):
        quad = 0.01 * (x**2).sum(dim=1, keepdim=True) + torch.square(x[:, 0:1]) * 0.0
        out = self.net(x) - self.net(self.zero) + self.lin(x) + quad
        return torch.cat([out, x[:, 1:2] * 0.0], dim=-1).sum(-1) / 1.0


def test_custom_forward_with_buffers_slices_and_reductions():
    torch.manual_seed(3)
    V = Lyapunov()
    fn = from_torch(V, 2)
    X = np.random.default_rng(2).uniform(-1, 1, size=(200, 2))
    np.testing.assert_allclose(evaluate(fn, X)[:, 0], reference(V, X)[:, 0], rtol=1e-12, atol=1e-13)
    x = ca.SX.sym("x", 2)
    grad0 = ca.Function("g", [x], [ca.gradient(fn(x), x)])(np.zeros(2)).full().ravel()
    assert abs(float(fn(np.zeros(2)))) < 1e-15 and np.abs(grad0).max() < 1e-7


class Functional(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.register_buffer("W", torch.linspace(-1.0, 1.0, 6).reshape(2, 3))

    def forward(self, x):
        h = torch.nn.functional.softplus(x @ self.W, beta=2.0) - torch.tanh(x).mean(dim=-1, keepdim=True)
        return torch.exp(-torch.abs(h)).sum(dim=1) + torch.sigmoid(x[:, 0]) * torch.relu(x[:, 1]) + x[:, 0].pow(3)


def test_functional_ops_and_methods():
    fn = from_torch(Functional(), 2, check_box=([-2.0, -2.0], [2.0, 2.0]))
    X = np.random.default_rng(4).uniform(-2, 2, size=(100, 2))
    np.testing.assert_allclose(evaluate(fn, X)[:, 0], reference(Functional(), X)[:, 0], rtol=1e-12)


class BatchMean(torch.nn.Module):
    def forward(self, x):
        return x.sum(dim=0)


class Erf(torch.nn.Module):
    def forward(self, x):
        return torch.erf(x).sum(-1)


class Branchy(torch.nn.Module):
    def forward(self, x):
        return x.sum(-1) if x.sum() > 0 else -x.sum(-1)


def test_uncovered_layers_and_ops_are_named():
    with pytest.raises(UnsupportedTorchError, match=r"layer '1' \(torch\.nn\.modules\.activation\.GELU\).*covered layers: Linear"):
        from_torch(torch.nn.Sequential(torch.nn.Linear(2, 3), torch.nn.GELU()), 2)
    with pytest.raises(UnsupportedTorchError, match="erf"):
        from_torch(Erf(), 2)
    with pytest.raises(UnsupportedTorchError, match="dim=0"):
        from_torch(BatchMean(), 2)
    with pytest.raises(InvalidInputError, match="cannot trace"):
        from_torch(Branchy(), 2)
    with pytest.raises(InvalidInputError, match="training mode"):
        from_torch(torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.Dropout(0.5)), 2)
    with pytest.raises(InvalidInputError, match="torch.nn.Module"):
        from_torch(lambda x: x, 2)
    with pytest.raises(DimensionError):
        from_torch(torch.nn.Linear(2, 1), 0)
    with pytest.raises(DimensionError, match="cannot rebuild node 'linear'"):
        from_torch(torch.nn.Linear(3, 1), 2)


def test_a_misread_op_is_caught_by_the_check_against_the_module(monkeypatch):
    """The rebuilt function is compared with the module: a converter that reads tanh as its
    cubic Taylor polynomial is refused, not handed to the verifiers."""
    import sys

    torch.manual_seed(2)
    net = torch.nn.Sequential(torch.nn.Linear(2, 8), torch.nn.Tanh(), torch.nn.Linear(8, 1)).eval()
    monkeypatch.setitem(sys.modules["lyapcert.verify.from_torch"].UNARY, "tanh", lambda v: v - v ** 3 / 3)
    with pytest.raises(InvalidInputError, match="differs from the module"):
        from_torch(FunctionalTanh(net), 2)


class FunctionalTanh(torch.nn.Module):
    """``torch.tanh`` as a function call (traced to UNARY["tanh"]), not the Tanh layer."""

    def __init__(self, net):
        super().__init__()
        self.a, self.b = net[0], net[2]

    def forward(self, x):
        return self.b(torch.tanh(self.a(x)))


def test_a_torch_energy_and_field_certify_a_sublevel_set():
    torch.manual_seed(0)
    L = torch.nn.Linear(2, 2, bias=False)
    with torch.no_grad():
        L.weight.copy_(torch.tensor([[1.0, 0.3], [0.0, 0.8]]))

    class Quadratic(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.L = L

        def forward(self, x):
            return (self.L(x) ** 2).sum(-1)

    field = torch.nn.Sequential(torch.nn.Linear(2, 2, bias=False))
    with torch.no_grad():
        field[0].weight.copy_(torch.tensor([[-1.0, 2.0], [-2.0, -1.0]]))
    V, f = from_torch(Quadratic(), 2), from_torch(field, 2)
    box = ([-1.0, -1.0], [1.0, 1.0])
    rep = largest_sublevel(V, f, box, time_limit=10)
    assert rep.certified and rep.c == pytest.approx(rep.boundary_min["sampled"], rel=2e-3)
    assert certify(V, f, domain=SublevelSet(0.5 * rep.c, within=box), time_limit=10).certified

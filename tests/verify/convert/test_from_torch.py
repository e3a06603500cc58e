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
from lyapcert.verify import SublevelSet, certify, certify_sublevel, from_torch, largest_sublevel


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
    with pytest.raises(UnsupportedTorchError, match=r"layer '1' \(torch\.nn\.modules\.activation\.GELU\).*covered layers: .*Linear"):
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
    monkeypatch.setitem(sys.modules["lyapcert.verify.convert.torch_ops"].UNARY, "tanh", lambda v: v - v ** 3 / 3)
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
    assert certify_sublevel(V, f, domain=SublevelSet(0.5 * rep.c, within=box), time_limit=10).certified


class AddAlpha(torch.nn.Module):
    """``V = |x|^2 - 10 relu(x0 - 1)`` written ``torch.add(|x|^2, relu(x0 - 1), alpha=-10)``."""

    def forward(self, x):
        return torch.add((x ** 2).sum(-1, keepdim=True), torch.relu(x[:, 0:1] - 1.0), alpha=-10)


class SoftplusThreshold(torch.nn.Module):
    """``V = |x|^2 - 10 (softplus(h) - log1p(exp(10 h)) / 10)``, ``h = 40 (x0 - 1.75)``: the
    softplus term is ``< 1e-12`` on the check box; read with ``beta = 10`` it cancels everywhere."""

    def forward(self, x):
        h = 40.0 * (x[:, 0:1] - 1.75)
        sp = torch.nn.functional.softplus(h, threshold=10)
        return (x ** 2).sum(-1, keepdim=True) - 10.0 * sp + torch.log1p(torch.exp(10.0 * h))


@pytest.mark.parametrize("module,bad", [(AddAlpha(), [1.9, 0.0]), (SoftplusThreshold(), [1.75, 0.0])])
def test_keyword_arguments_are_read_by_name(module, bad):
    """Issue 25, item 4: ``alpha`` of add was dropped and softplus's ``threshold`` was read as
    ``beta``; both misreads vanish on the check box, and V was certified on ``[-2, 2]^2`` where
    the module's V is negative. Now the function is the module's, and is not certified."""
    V = from_torch(module, 2)
    X = np.random.default_rng(0).uniform(-2, 2, size=(300, 2))
    np.testing.assert_allclose(evaluate(V, X), reference(module, X), rtol=1e-9, atol=1e-9)
    assert reference(module, np.array([bad]))[0, 0] < 0
    assert not certify(V, None, domain=([-2.0, -2.0], [2.0, 2.0]), time_limit=20).certified


F_ = torch.nn.functional
#: For each covered op, calls that set each of its parameters to a non-default value, on a
#: ``(batch, 4)`` tensor ``h``: each must be rebuilt as torch computes it, or refused by name.
CALLS = {
    "add": [lambda h: torch.add(h, h[:, 0:1], alpha=-2.5), lambda h: h.add(h, alpha=3), lambda h: torch.add(h, 2.0)],
    "sub": [lambda h: torch.sub(h, h * h, alpha=0.5), lambda h: h.sub(1.5, alpha=2), lambda h: h - 2.0],
    "mul": [lambda h: torch.mul(h, h), lambda h: h.mul(-3.0), lambda h: 2 * h],
    "div": [lambda h: torch.div(h, 3.0), lambda h: torch.div(h, h + 5.0, rounding_mode="floor"),
            lambda h: h.div(2.0, rounding_mode="trunc"), lambda h: torch.true_divide(h, 4.0), lambda h: 1.0 / (h + 5)],
    "pow": [lambda h: torch.pow(h, 3), lambda h: h.pow(2), lambda h: h ** 0.5, lambda h: torch.pow(2.0, h)],
    "matmul": [lambda h, m: torch.matmul(h, m.W42), lambda h, m: h @ m.W43],
    "softplus": [lambda h: F_.softplus(h, 3.0), lambda h: F_.softplus(h, threshold=0.5), lambda h: F_.softplus(h, 2.0, 1.0),
                 lambda h: F_.softplus(h, beta=0.5, threshold=2.0)],
    "leaky_relu": [lambda h: F_.leaky_relu(h, 0.3), lambda h: F_.leaky_relu(h, negative_slope=-0.2),
                   lambda h: F_.leaky_relu(h * 1.0, 0.1, True)],
    "elu": [lambda h: F_.elu(h, 0.4), lambda h: F_.elu(h * 1.0, alpha=2.0, inplace=True)],
    "hardtanh": [lambda h: F_.hardtanh(h, -0.3, 0.6), lambda h: F_.hardtanh(h * 1.0, min_val=-2.0, max_val=0.1, inplace=True)],
    "clamp": [lambda h: torch.clamp(h, -0.5, 0.5), lambda h: h.clamp(min=0.2), lambda h: torch.clip(h, max=-0.1),
              lambda h: torch.clamp(h, 0.5, -0.5)],
    "sum": [lambda h: torch.sum(h, 1, True), lambda h: h.sum(dim=-1), lambda h: h.sum((1,)), lambda h: h.sum(0),
            lambda h: torch.sum(h, -1, dtype=torch.float32), lambda h: torch.sum(h)],
    "mean": [lambda h: torch.mean(h, -1, keepdim=True), lambda h: h.mean(1), lambda h: h.mean(dim=1, dtype=torch.float64)],
    "cat": [lambda h: torch.cat([h, h * 2], dim=1), lambda h: torch.cat((h, h), -1), lambda h: torch.cat([h, h])],
    "linear": [lambda h, m: F_.linear(h, m.W24), lambda h, m: F_.linear(h, m.W34, m.b3)],
    "relu": [lambda h: torch.relu(h), lambda h: F_.relu(h), lambda h: F_.relu(h * 1.0, inplace=True), lambda h: h.relu()],
    "silu": [lambda h: F_.silu(h), lambda h: F_.silu(h * 1.0, inplace=True)],
    **{name: [lambda h, name=name: getattr(torch, name)(h), lambda h, name=name: getattr(h, name)()]
       for name in ("tanh", "sigmoid", "exp", "log", "log1p", "sqrt", "abs", "sin", "cos", "square", "neg")},
    "softsign": [lambda h: F_.softsign(h)],
}


class Call(torch.nn.Module):
    def __init__(self, call):
        super().__init__()
        self.lin, self.call = torch.nn.Linear(2, 4), call

        for name, shape in {"W42": (4, 2), "W43": (4, 3), "W24": (2, 4), "W34": (3, 4), "b3": (3,)}.items():
            self.register_buffer(name, torch.linspace(-1.0, 1.0, int(np.prod(shape))).reshape(shape))

    def forward(self, x):
        h = self.lin(x)
        code = self.call.__code__
        return self.call(h, self) if "m" in code.co_varnames[:code.co_argcount] else self.call(h)


def test_every_covered_call_is_rebuilt_as_torch_computes_it_or_refused_by_name():
    from lyapcert.verify.convert.torch_ops import ARGUMENTS

    assert set(CALLS) == set(ARGUMENTS)  # a newly covered op needs its calls here
    torch.manual_seed(0)
    X = np.random.default_rng(5).uniform(-3, 3, size=(64, 2))
    for op, calls in CALLS.items():
        for k, call in enumerate(calls):
            module = Call(call).eval()
            try:
                V = from_torch(module, 2, check_points=0)
            except UnsupportedTorchError as exc:
                assert "differs" not in str(exc)
                continue
            ref = reference(module, X)
            np.testing.assert_allclose(evaluate(V, X), ref, rtol=1e-12, atol=1e-12, equal_nan=True, err_msg=f"{op}[{k}]")


def test_the_argument_table_names_every_parameter_of_torch_s_signatures():
    """Every parameter of every covered function's real signatures (torch's schemas for the
    builtins) is in the converter's table, but ``out`` (not traced into a value: refused)."""
    import inspect

    from torch.fx.operator_schemas import get_signature_for_torch_op

    from lyapcert.verify.convert.torch_ops import ARGUMENTS, FUNCTIONS

    missing = []
    for target, op in FUNCTIONS.items():
        try:
            signatures = [inspect.signature(target)]
        except (TypeError, ValueError):
            signatures = get_signature_for_torch_op(target) or []
        assert signatures, target
        for sig in signatures:
            names = list(sig.parameters)
            if names and names[0] in ("input", "tensors"):  # the tensor overloads
                missing += [f"{op}: {n}" for n in names if n not in ARGUMENTS[op] and n != "out"]
    assert not missing, missing


@torch.fx.wrap
def relu(x):  # a user function that shares torch's name
    return x * 2.0


class UserRelu(torch.nn.Module):
    def forward(self, x):
        return relu(x).sum(-1)


class InPlace(torch.nn.Module):
    def __init__(self, later):
        super().__init__()
        self.later = later

    def forward(self, x):
        h = x * 1.0
        y = h.add_(1.0)
        return (h * 2.0 if self.later else y * 2.0).sum(-1)


class InPlaceLayer(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.act = torch.nn.ReLU(inplace=True)

    def forward(self, x):
        h = x - 0.5
        return (self.act(h) + h).sum(-1)


def test_functions_are_matched_by_identity_and_mutations_are_not_lost():
    """A wrapped user function called ``relu`` is not torch's relu (it was read as one); an
    in-place op whose operand is read afterwards (``h.add_(1); h * 2``, ``ReLU(inplace=True)``)
    is refused (it was read as if out of place); one nobody reads afterwards is rebuilt."""
    with pytest.raises(UnsupportedTorchError, match="relu is not covered"):
        from_torch(UserRelu(), 2)
    with pytest.raises(UnsupportedTorchError, match="mutates 'mul'"):
        from_torch(InPlace(True), 2)
    with pytest.raises(UnsupportedTorchError, match="mutates 'sub'"):
        from_torch(InPlaceLayer(), 2)
    X = np.random.default_rng(0).uniform(-1, 1, size=(20, 2))
    np.testing.assert_allclose(evaluate(from_torch(InPlace(False), 2), X)[:, 0], reference(InPlace(False), X)[:, 0])


class KinkFarOut(torch.nn.Module):
    """``V = |x|^2 - 10 relu(x0 - 1.5)``: negative at ``x = (2.5, 0)``; the ReLU term is 0 on
    the check box ``[-1, 1]^2``."""

    def forward(self, x):
        return (x ** 2).sum(-1, keepdim=True) - 10.0 * torch.relu(x[:, 0:1] - 1.5)


def minus_identity():
    f = torch.nn.Linear(2, 2, bias=False)
    with torch.no_grad():
        f.weight.copy_(-torch.eye(2))
    return f


def test_a_misread_invisible_on_the_check_box_is_refused_on_the_certified_box(monkeypatch):
    """Follow-up of issue 25: a converter that reads ``relu`` as 0 agrees with the module on
    the check box ``[-1, 1]^2`` (the term is 0 there) and was certified positive on ``[-3, 3]^2``
    (the misread V is ``|x|^2``), by certify, largest_sublevel and certify on a SublevelSet.
    Now each re-checks the conversion on the box it certifies before any proof, and refuses
    naming the point; a faithful conversion gets a note with the box and the points."""
    import sys

    box = ([-3.0, -3.0], [3.0, 3.0])
    V_ok, f = from_torch(KinkFarOut(), 2), from_torch(minus_identity(), 2)
    rep = certify(V_ok, None, domain=box, time_limit=10)
    assert not rep.certified and rep.n_counterexamples  # the module's V < 0 near (2.5, 0): found
    assert any(n.startswith("conversion: the converted energy equals its source at 1024 random points of the box [-3, -3]")
               for n in rep.notes)
    monkeypatch.setitem(sys.modules["lyapcert.verify.convert.torch_ops"].UNARY, "relu", lambda v: 0 * ca.fmax(v, 0))
    V = from_torch(KinkFarOut(), 2)  # passes its own check on [-1, 1]^2
    for run in (lambda: certify(V, None, domain=box, time_limit=10),
                lambda: certify(V, f, domain=box, time_limit=10),
                lambda: largest_sublevel(V, f, box, time_limit=10),
                lambda: certify_sublevel(V, f, domain=SublevelSet(4.0, within=box), time_limit=10)):
        with pytest.raises(InvalidInputError, match=r"re-checked against its source on the box \[-3, -3\] .. \[3, 3\] "
                                                    r"before any proof: from_torch: .* differs from the module at x = "):
            run()


class TwoLayer(torch.nn.Module):
    def __init__(self, beta=1.0):
        super().__init__()
        self.a, self.b, self.act = torch.nn.Linear(2, 4), torch.nn.Linear(4, 1), torch.nn.Softplus(beta=beta)

    def forward(self, x):
        return self.b(self.act(self.a(x)))


def test_reports_about_a_converted_module_are_bound_to_its_weights_and_code():
    """Follow-up of issue 25: a function from from_torch was 'unbound'. Now it is tagged with a
    hash of the module's state_dict, class and traced code: the same module gives the same
    report hash, other weights or another layer argument another one."""
    from lyapcert.verify.core.report_base import binding

    torch.manual_seed(0)
    m1, m2 = TwoLayer(), TwoLayer()
    m3 = copy.deepcopy(m1)
    m3.act = torch.nn.Softplus(beta=2.0)
    h = [binding(from_torch(m, 2))["model_sha256"] for m in (m1, m2, m3, copy.deepcopy(m1))]
    assert None not in h and len(set(h[:3])) == 3 and h[3] == h[0]
    rep = certify(from_torch(m1, 2), None, domain=([-1.0, -1.0], [1.0, 1.0]), time_limit=2, max_boxes=500)
    assert rep.model_sha256 == h[0] and "torch module's weights" in rep.model_hash_of
    pair = [binding(from_torch(KinkFarOut(), 2), from_torch(f, 2))["model_sha256"] for f in (minus_identity(), TwoLayer())]
    assert None not in pair and pair[0] != pair[1]


def test_certify_global_rechecks_a_converted_pair_and_never_proves_it_on_r_n(monkeypatch):
    """A converted function is checked by samples on boxes; certify_global re-checks it on cubes
    from rho0 to rho_inf (a mismatch is a refusal) and keeps the 'conversion' obligation open."""
    import sys

    from lyapcert.verify.globally.proof import certify_global

    V, f = from_torch(KinkFarOut(), 2), from_torch(minus_identity(), 2)
    cert = certify_global((V, f), time_limit=1, falsifier_samples=0, rho_inf=1e3)
    conv = cert.obligation("conversion")
    assert conv.status == "open" and "energy and field" in conv.method and not cert.proved
    monkeypatch.setitem(sys.modules["lyapcert.verify.convert.torch_ops"].UNARY, "relu", lambda v: 0 * ca.fmax(v, 0))
    with pytest.raises(InvalidInputError, match="certify_global: the converted energy was re-checked"):
        certify_global((from_torch(KinkFarOut(), 2), f), time_limit=1, falsifier_samples=0, rho_inf=1e3)


class NoneParameter(torch.nn.Module):
    def __init__(self, fn, **kwargs):
        super().__init__()
        self.fn, self.kwargs = fn, kwargs

    def forward(self, x):
        return self.fn(x, **self.kwargs).sum(-1)


@pytest.mark.parametrize("fn, name", [(torch.nn.functional.leaky_relu, "negative_slope"), (torch.nn.functional.elu, "alpha")])
def test_a_number_parameter_given_as_none_is_refused_by_name(fn, name):
    # torch.fx traces these calls without checking their arguments; float(None) used to surface as
    # "cannot rebuild node ...: float() argument must be ..." (a DimensionError naming no parameter)
    with pytest.raises(UnsupportedTorchError, match=f"{name} must be a Python number; got NoneType"):
        from_torch(NoneParameter(fn, **{name: None}), 2)

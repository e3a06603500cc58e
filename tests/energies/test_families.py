"""The shared suite: every registered energy family, random weights, random points, n = 2, 3.

A family is covered here the moment it is registered. Claims a family declares in its
``properties`` are checked on sampled points; claims it does not make are not assumed.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
import scipy.optimize
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.energies import Energy, ICNNEnergy, NEUMEnergy, QuadraticEnergy, family, from_file_dict, load_energy
from lyapcert.energies import make, names, options, register
from lyapcert.energies.option_spec import Real
from lyapcert.errors import DimensionError, InvalidInputError, MissingCapabilityError, ModelFileError, UnknownNameError

from tests.helpers import random_energy, random_points, unit_directions

FAMILIES = names()
DIMS = (2, 3)
seeds = st.integers(0, 2**20)
scales = st.floats(0.5, 2.0)


def close(a, b, tol=1e-9):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.all(np.abs(a - b) <= tol * (1.0 + np.abs(a)))


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_zero_at_target_and_positive_elsewhere(name, dim, seed, scale):
    V = random_energy(name, dim, seed, scale)
    zero = torch.zeros(1, dim, dtype=torch.float64)
    v0, g0 = V.value_and_grad(zero)
    assert v0.item() == 0.0
    assert torch.all(g0 == 0)
    if family(name).properties.positive_definite:
        x = random_points(dim, 200, seed)
        assert torch.all(V(x) > 0), "declared positive definite but V <= 0 at a sampled point"


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_torch_and_casadi_agree(name, dim, seed, scale):
    V = random_energy(name, dim, seed, scale)
    x = random_points(dim, 64, seed + 1, radius=3.0)
    v, g = V.value_and_grad(x)
    for symbol in ("SX", "MX"):
        F = V.casadi_function(symbol)
        vc, gc = F(x.numpy().T)
        assert close(np.array(vc).ravel(), v.numpy()), symbol
        assert close(np.array(gc).T, g.numpy()), symbol


@pytest.mark.parametrize("name", [n for n in FAMILIES if family(n).has_closed_form_grad])
@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_closed_form_gradient_equals_autograd_to_second_order(name, dim, seed, scale):
    V = random_energy(name, dim, seed, scale)
    x = random_points(dim, 50, seed + 2)
    weights = torch.randn(50, dim, dtype=torch.float64, generator=torch.Generator().manual_seed(seed))
    va, ga = V.value_and_grad(x, create_graph=True)
    vc, gc = V.value_and_grad(x, create_graph=True, method="closed_form")
    assert close(vc.detach(), va.detach(), 1e-12) and close(gc.detach(), ga.detach(), 1e-11)
    params = list(V.parameters())
    da = torch.autograd.grad((ga * weights).sum() + va.sum(), params)
    dc = torch.autograd.grad((gc * weights).sum() + vc.sum(), params)
    for a, c in zip(da, dc):
        assert close(c, a, 1e-9)


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
def test_finite_at_and_near_the_target_and_far_away(name, dim):
    V = random_energy(name, dim, seed=7, weight_scale=1.5)
    d = unit_directions(dim, 20, seed=3)
    F = V.casadi_function()
    for radius in (0.0, 1e-12, 1e-6, 1.0, 1e6):
        x = d * radius
        v, g = V.value_and_grad(x)
        assert torch.isfinite(v).all() and torch.isfinite(g).all(), f"non-finite at |x| = {radius}"
        vc, gc = F(x.numpy().T)
        assert np.isfinite(np.array(vc)).all() and np.isfinite(np.array(gc)).all(), f"CasADi non-finite at {radius}"


@pytest.mark.parametrize("name", FAMILIES)
def test_batching_and_dtype_rules(name):
    V = make(name, 3)
    x = random_points(3, 24, seed=0).reshape(2, 4, 3, 3)
    out = V(x)
    assert out.shape == (2, 4, 3)
    assert torch.equal(out.reshape(-1), V(x.reshape(-1, 3)))
    assert V.grad(x).shape == x.shape
    assert out.dtype == torch.float64 and next(V.parameters()).dtype == torch.float64
    assert torch.allclose(V(x.numpy()), out)  # NumPy input is converted
    with pytest.raises(InvalidInputError, match="float32"):
        V(x.float())
    with pytest.raises(InvalidInputError, match="floating"):
        V(torch.ones(2, 3, dtype=torch.int64))
    with pytest.raises(DimensionError, match=r"\(\.\.\., 3\)"):
        V(torch.zeros(5, 2, dtype=torch.float64))
    bad = x.clone()
    bad[0, 0, 0, 1] = float("nan")
    with pytest.raises(InvalidInputError, match="non-finite"):
        V(bad)
    V32 = make(name, 3, dtype=torch.float32)
    assert V32(x.float()).dtype == torch.float32


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
def test_save_load_round_trip_is_bit_exact(name, dim, tmp_path):
    V = random_energy(name, dim, seed=11, weight_scale=1.3)
    path = V.save(tmp_path / "v.pt")
    W = load_energy(path)
    assert type(W) is type(V) and W.config == V.config and W.dim == dim
    x = random_points(dim, 100, seed=5)
    assert torch.equal(V(x), W(x))
    assert torch.equal(V.grad(x), W.grad(x))
    obj = torch.load(path, weights_only=True)  # loads without pickled code
    assert obj["family"] == name


@pytest.mark.parametrize("name", [n for n in FAMILIES if family(n).properties.radially_unbounded])
@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_declared_radially_unbounded(name, dim, seed, scale):
    V = random_energy(name, dim, seed, scale)
    d = unit_directions(dim, 50, seed)
    inside = V(random_points(dim, 500, seed, radius=1.0)).max()
    far = V(1e3 * d)
    assert torch.all(far > 100 * inside), "V on the |x| = 1000 shell does not exceed 100x its max on the unit ball"
    assert torch.all(V(1e5 * d) > far)


@pytest.mark.parametrize("name", [n for n in FAMILIES if family(n).properties.radially_increasing])
@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_declared_radially_increasing(name, dim, seed, scale):
    V = random_energy(name, dim, seed, scale)
    d = unit_directions(dim, 40, seed)
    t = torch.linspace(1e-3, 3.0, 300, dtype=torch.float64)
    rays = t[:, None, None] * d[None]  # (T, D, n)
    values = V(rays)
    assert torch.all(values[1:] > values[:-1]), "V does not increase along a ray"
    slope = (V.grad(rays) * d[None]).sum(-1)
    assert torch.all(slope > 0)


def _min_gradient_ratio(V, dim: int, seed: int, starts: int = 8) -> float:
    """Smallest ``|gradV(x)| / |x|`` found by L-BFGS from random starts in 0.05 <= |x| <= 2.

    All starts are optimised together: the objective is the sum of the per-start ratios,
    which is separable, so one L-BFGS run on the stacked variables searches from each start.
    """
    rng = np.random.default_rng(seed)

    def ratios(u):
        r = 0.05 + 1.95 * torch.sigmoid(u[:, 0])
        x = r[:, None] * u[:, 1:] / u[:, 1:].norm(dim=1, keepdim=True).clamp_min(1e-12)
        g = V.grad(x, create_graph=True)
        return (g * g).sum(-1) / r**2

    def objective(flat):
        u = torch.as_tensor(flat, dtype=torch.float64).reshape(starts, dim + 1).requires_grad_(True)
        h = ratios(u).sum()
        (dh,) = torch.autograd.grad(h, u)
        return float(h.detach()), dh.numpy().ravel()

    u0 = np.concatenate([rng.normal(size=(starts, 1)), rng.normal(size=(starts, dim))], axis=1).ravel()
    res = scipy.optimize.minimize(objective, u0, jac=True, method="L-BFGS-B", options={"maxiter": 300})
    with torch.no_grad():
        best = ratios(torch.as_tensor(res.x).reshape(starts, dim + 1)).min()
    return float(np.sqrt(float(best)))


@pytest.mark.parametrize("name", [n for n in FAMILIES if family(n).properties.unique_minimum])
@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])  # 3-D: 30 s more, the slow run
@settings(max_examples=max(4, settings.default.max_examples // 3))  # each example is a local search
@given(seed=seeds, scale=scales)
def test_declared_unique_minimum_has_no_critical_point(name, dim, seed, scale):
    V = random_energy(name, dim, seed, scale)
    assert _min_gradient_ratio(V, dim, seed) > 1e-4


@pytest.mark.parametrize("name", [n for n in FAMILIES if family(n).properties.convex])
@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_declared_convex(name, dim, seed, scale):
    V = random_energy(name, dim, seed, scale)
    a, b = random_points(dim, 200, seed), random_points(dim, 200, seed + 1)
    lam = torch.rand(200, 1, dtype=torch.float64, generator=torch.Generator().manual_seed(seed))
    lhs = V(lam * a + (1 - lam) * b)
    rhs = lam[:, 0] * V(a) + (1 - lam[:, 0]) * V(b)
    assert torch.all(lhs <= rhs + 1e-12 * (1 + rhs.abs()))


def test_critical_point_search_finds_a_planted_critical_point():
    """The unique-minimum check can fail: on a paper-faithful REF with lambda = 0 at r = 1 it
    finds gradV = 0 away from the target."""
    V = make("ref_paper", 2)
    from tests.energies.test_ref import plant_vanishing_lambda

    plant_vanishing_lambda(V, radius=1.0)
    assert _min_gradient_ratio(V, 2, seed=0) < 1e-6


def test_registry_errors_are_helpful():
    with pytest.raises(UnknownNameError, match="registered families are") as err:
        make("reff", 2)
    assert "'ref'" in str(err.value)
    with pytest.raises(UnknownNameError, match="valid options"):
        make("ref", 2, trems=5)
    with pytest.raises(DimensionError):
        make("qf", 1)
    assert {"qf", "ref", "ref_paper"} <= set(names())


@pytest.mark.parametrize("name", FAMILIES)
def test_options_are_declared_once_for_defaults_config_and_validation(name):
    """``options(name)`` is the default ``config``, in declaration order and JSON; every
    declared option rejects a value of the wrong type with a message naming the family, the
    option, what it accepts and the value received."""
    defaults = options(name)
    assert list(defaults) == [opt.name for opt in family(name).option_spec]
    assert make(name, 2).config == defaults == make(name, 2, **defaults).config
    assert json.loads(json.dumps(defaults)) == defaults
    for opt in family(name).option_spec:
        with pytest.raises(InvalidInputError) as err:
            make(name, 2, **{opt.name: "abc"})
        assert str(err.value) == f"option {opt.name!r} of {name!r} expects {opt.expects}, got 'abc'"


def test_option_errors_say_what_is_allowed():
    with pytest.raises(InvalidInputError, match=r"^option 'terms' of 'ref' expects an integer >= 1, got 'abc'$"):
        make("ref", 2, terms="abc")
    with pytest.raises(InvalidInputError, match=r"^option 'tiny' of 'ref' expects a number in \(0, 1e-10\), got 0.1$"):
        make("ref", 2, tiny=0.1)
    with pytest.raises(InvalidInputError, match=r"^option 'e' of 'neum' expects a number in \(0, 1\], got 2$"):
        make("neum", 2, e=2)
    with pytest.raises(InvalidInputError, match=r"'activation' of 'ref_paper' expects one of 'tanh', .*'silu', got 'gelu'$"):
        make("ref_paper", 2, activation="gelu")
    with pytest.raises(InvalidInputError, match=r"'hidden' of 'icnn' expects a non-empty list of integers >= 1"):
        make("icnn", 2, hidden=[])
    with pytest.raises(InvalidInputError, match=r"'eps' of 'qf' expects a finite number > 0, got inf$"):
        make("qf", 2, eps=float("inf"))
    assert make("ref", 2, hidden=(), rotation_hidden=[3]).config["hidden"] == []


def test_a_file_from_an_edited_family_is_reported_as_inconsistent():
    obj = make("qf", 2).to_file_dict()
    obj["config_json"] = json.dumps({"eps": 1e-3, "rank": 2})
    with pytest.raises(ModelFileError, match=r"v.pt is inconsistent with energy family 'qf'.*\['rank'\].*changed"):
        from_file_dict(obj, "v.pt")
    obj["config_json"] = json.dumps({"eps": -1.0})
    with pytest.raises(ModelFileError, match="v.pt is inconsistent with energy family 'qf': option 'eps' of 'qf'"):
        from_file_dict(obj, "v.pt")


def test_a_missing_capability_raises_missing_capability_error():
    icnn = make("icnn", 2)
    with pytest.raises(MissingCapabilityError, match="not in Gram form"):
        icnn.gram_features(torch.zeros(3, 2, dtype=torch.float64))
    with pytest.raises(MissingCapabilityError, match="not in Gram form"):
        icnn.set_gram_matrix(np.eye(2))
    with pytest.raises(MissingCapabilityError, match="has_gradient_norm_bound is False"):
        make("neum", 2).gradient_norm_lower_bound_casadi(ca.SX.sym("x", 2, 1))

    class AutogradOnlyQF(QuadraticEnergy):
        has_closed_form_grad = False

    V, x = AutogradOnlyQF(2), random_points(2, 10, seed=0)
    with pytest.raises(MissingCapabilityError, match="has no closed-form gradient"):
        V.grad(x, method="closed_form")
    assert torch.equal(V.grad(x, method="auto"), V.grad(x))
    assert issubclass(MissingCapabilityError, TypeError)


def test_registration_rejects_flags_that_disagree_with_the_implementation():
    class ClaimsABound(NEUMEnergy):  # not convex, and no bound of its own
        has_gradient_norm_bound = True

    class HidesItsBound(QuadraticEnergy):  # convex and positive definite: the bound holds
        has_gradient_norm_bound = False

    class ClaimsGramForm(ICNNEnergy):
        fit_methods = ("joint", "energy-first", "convex")

    class ClaimsAClosedForm(QuadraticEnergy):
        _energy_and_grad = Energy._energy_and_grad

    class ShadowsAnAttribute(QuadraticEnergy):
        option_spec = (Real("dim", 1.0),)

    for cls, flag in [
        (ClaimsABound, "has_gradient_norm_bound is True"),
        (HidesItsBound, "has_gradient_norm_bound is False"),
        (ClaimsGramForm, "'convex' in fit_methods is True"),
        (ClaimsAClosedForm, "has_closed_form_grad is True"),
        (ShadowsAnAttribute, r"option\(s\) \['dim'\]"),
    ]:
        with pytest.raises(TypeError, match=flag):
            register(f"never_{cls.__name__}")(cls)
    assert not any(n.startswith("never_") for n in names())


def test_to_casadi_rejects_a_wrong_symbol():
    V = make("qf", 3)
    with pytest.raises(DimensionError, match=r"\(3, 1\)"):
        V.to_casadi(ca.SX.sym("x", 2, 1))


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_structural_gradient_norm_bound_holds_where_a_family_has_one(name, dim, seed, scale):
    """``gradient_norm_lower_bound_casadi``, which certify uses for Eq. 9's guard: where a
    family declares ``has_gradient_norm_bound``, its ``(lb, cond)`` has ``|gradV| >= lb``
    wherever ``cond >= 0`` (convex positive definite families ``lb = V / |x|``, REF its Eq. 24
    bound); the others raise MissingCapabilityError."""
    V = random_energy(name, dim, seed, scale)
    x = ca.SX.sym("x", dim, 1)
    if not family(name).has_gradient_norm_bound:
        with pytest.raises(MissingCapabilityError, match="has_gradient_norm_bound is False"):
            V.gradient_norm_lower_bound_casadi(x)
        return
    bound = V.gradient_norm_lower_bound_casadi(x)
    P = torch.cat([random_points(dim, 200, seed, radius=3.0), 1e-6 * unit_directions(dim, 20, seed + 1)])
    lb, cond = (np.broadcast_to(np.array(a, dtype=float).ravel(), (P.shape[0],)) for a in ca.Function("b", [x], list(bound))(P.numpy().T))
    g = V.grad(P).norm(dim=-1).numpy()
    applies = cond >= 0
    assert np.all(lb[applies] <= g[applies] * (1 + 1e-9) + 1e-300)


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_guard_ratio_bound_holds_where_a_family_has_one(name, dim, seed, scale):
    """``guard_ratio_lower_bound_casadi``, with which certify proves Eq. 9's relative guard
    (``|gradV|^2 > gamma V^2 / |x|^2`` where ``q > gamma``): ``|gradV|^2 |x|^2 >= q V^2``
    wherever ``cond >= 0`` (convex positive definite families ``q = 1``, REF ``4 / D^2``); a
    family without a structural bound has none (``None``)."""
    V = random_energy(name, dim, seed, scale)
    x = ca.SX.sym("x", dim, 1)
    ratio = V.guard_ratio_lower_bound_casadi(x)
    if not family(name).has_gradient_norm_bound:
        assert ratio is None
        return
    assert ratio is not None
    P = torch.cat([random_points(dim, 200, seed, radius=3.0), 1e-6 * unit_directions(dim, 20, seed + 1)])
    q, cond = (np.broadcast_to(np.array(a, dtype=float).ravel(), (P.shape[0],)) for a in ca.Function("q", [x], list(ratio))(P.numpy().T))
    lhs = (V.grad(P) ** 2).sum(-1).numpy() * (P**2).sum(-1).numpy()
    rhs = q * V(P).detach().numpy() ** 2
    applies = cond >= 0
    assert np.all(rhs[applies] <= lhs[applies] * (1 + 1e-9) + 1e-300)
    assert np.all(q > 0)


# ------------------------------------------------------------------ smoothness (issue 25)
def _variants():
    """Every family with its defaults and with each other value of each choice option (REF's
    ``activation``): the instances whose smoothness the family must derive from its options."""
    out = []
    for name in FAMILIES:
        out.append((name, {}))
        for opt in family(name).option_spec:
            out += [(name, {opt.name: c}) for c in getattr(opt, "choices", ()) if c != opt.default]
    return out


def _largest_gradient_jump(V, dim: int, seed: int, points: int = 4001, sub: int = 200) -> float:
    """Along a random segment that avoids the target: the step of ``gradV`` between two
    neighbouring points that changes most, re-measured on ``sub`` steps inside it. The ratio
    (largest sub-step over the whole step) is about ``1 / sub`` where ``gradV`` is continuous
    (its change shrinks with the step) and about 1 at a jump (all of it happens in one
    sub-step)."""
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-2, 2, size=(2, dim))
    a += 0.5 * np.sign(a)  # keep the segment away from the target, where NEUM's Hessian is unbounded
    t = np.linspace(0.0, 1.0, points)[:, None]
    g = V.grad(torch.as_tensor(a + t * (b - a))).numpy()
    steps = np.linalg.norm(np.diff(g, axis=0), axis=1)
    i = int(np.argmax(steps))
    s = np.linspace(t[i, 0], t[i + 1, 0], sub + 1)[:, None]
    gs = V.grad(torch.as_tensor(a + s * (b - a))).numpy()
    return float(np.linalg.norm(np.diff(gs, axis=0), axis=1).max() / max(steps[i], 1e-300))


@pytest.mark.parametrize("name,opts", _variants(), ids=lambda v: str(v) if isinstance(v, str) else ",".join(f"{k}={x}" for k, x in v.items()))
@settings(max_examples=6, deadline=None)
@given(seed=seeds, scale=scales)
def test_declared_smoothness_is_what_the_instance_computes(name, opts, seed, scale):
    """The claim certifiers read (``V.smoothness``) is derived from the instance's options and
    holds on sampled segments: where it says C1, ``gradV`` has no jump; the class-level claim
    (what holds for every option) is never stronger than an instance's. Issue 25: REF with
    ``activation="relu"`` declared C-infinity and its gradient jumps."""
    from lyapcert.energies import at_least

    V = random_energy(name, 2, seed, scale, **opts)
    assert at_least(V.smoothness, family(name).properties.smoothness)
    if at_least(V.smoothness, "C1"):
        assert max(_largest_gradient_jump(V, 2, seed + k) for k in range(3)) < 0.2, f"{name} {opts} declares {V.smoothness}"


def test_ref_with_relu_is_only_c0_and_its_gradient_jumps():
    """The plant: REF's ReLU networks make ``gradV`` jump, so its smoothness must be C0 (and
    the default tanh REF's, C-infinity); the jump detector sees the difference."""
    relu = random_energy("ref", 2, 0, 1.0, activation="relu")
    assert relu.smoothness == "C0" and make("ref", 2).smoothness == "Cinf"
    assert make("ref_paper", 2, activation="relu").smoothness == "C0"
    assert max(_largest_gradient_jump(relu, 2, k) for k in range(3)) > 0.5
    assert max(_largest_gradient_jump(random_energy("ref", 2, 0, 1.0), 2, k) for k in range(3)) < 0.2


# ------------------------------------------------------------------ sizes: declared upper bounds
def sizing_options(name):
    return [opt for opt in family(name).option_spec if getattr(opt, "size", None) is not None]


#: A value of each sizing option far beyond memory in 2-D (SOS degree=1000 hung building 5e5 monomials).
HUGE = {"degree": 1000, "terms": 10**9, "units": 10**9, "hidden": [10**5, 10**5], "rotation_hidden": [10**5, 10**5]}


@pytest.mark.parametrize("name", FAMILIES)
def test_every_sizing_option_is_bounded_by_what_it_allocates(name):
    """Each option that sizes memory (a degree, terms, units, layer widths) declares what it
    allocates; a value beyond MAX_ENTRIES is refused at once in one line naming the option,
    the family, the dimension and why. Old: ``make("sos", 2, degree=1000)`` hung."""
    from lyapcert.energies.option_spec import MAX_ENTRIES

    assert {o.name for o in family(name).option_spec} & set(HUGE) == {o.name for o in sizing_options(name)}
    for opt in sizing_options(name):
        with pytest.raises(InvalidInputError) as err:
            make(name, 2, **{opt.name: HUGE[opt.name]})
        text = str(err.value)
        assert "\n" not in text and text.startswith(f"option {opt.name!r} of {name!r} in 2-D ")
        assert f"{MAX_ENTRIES:.0e} (80 MB)" in text and opt.size.what in text and f"got {HUGE[opt.name]}" in text


@pytest.mark.parametrize("name, option", [(n, o.name) for n in FAMILIES for o in sizing_options(n) if o.name != "hidden"
                                          and o.name != "rotation_hidden"])
def test_the_named_limit_of_an_integer_option_is_exact_and_holds_its_allocation(name, option):
    """The largest value the message names builds, and what it builds (parameters and buffers)
    fits in MAX_ENTRIES; one more is refused. In 8-D SOS stops at degree 4 (M = 494)."""
    from lyapcert.energies.option_spec import MAX_ENTRIES

    with pytest.raises(InvalidInputError, match=r" is at most (\d+) ") as err:
        make(name, 2, **{option: HUGE[option]})
    limit = int(str(err.value).split(" is at most ")[1].split()[0])
    built = make(name, 2, **{option: limit})
    held = sum(t.numel() for t in [*built.parameters(), *built.buffers()])
    assert held <= MAX_ENTRIES
    with pytest.raises(InvalidInputError, match=f"is at most {limit} "):
        make(name, 2, **{option: limit + 1})


def test_sos_degree_bound_follows_the_monomial_count():
    """C(n+d, d) - 1 monomials and (2d+1) M^2 entries: degree 28 in 2-D (M = 434, 1.1e7
    entries) was built before, and refused now; 8-D allows degree 4, not 5."""
    with pytest.raises(InvalidInputError, match=r"^option 'degree' of 'sos' in 2-D is at most 27 \(M = C\(n\+d, d\)"):
        make("sos", 2, degree=28)
    assert make("sos", 8, degree=4).size == 494
    with pytest.raises(InvalidInputError, match=r"in 8-D is at most 4 .*got 5$"):
        make("sos", 8, degree=5)
    with pytest.raises(InvalidInputError, match=r"'hidden' of 'icnn' in 2-D is too large .*use fewer or narrower layers"):
        make("icnn", 2, hidden=[3200, 3200])  # 1.0e7 entries of U_2 alone: built (80 MB) before
    with pytest.raises(InvalidInputError, match=r"'terms' of 'ref' in 2-D is at most"):  # the option set is named
        make("ref", 2, terms=10**7)
    with pytest.raises(InvalidInputError, match=r"expects a non-empty list of integers >= 1 \(layer widths, at most 64"):
        make("icnn", 2, hidden=[1] * 65)

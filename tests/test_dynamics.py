"""The projected stable field of Eq. 5: the decrease guarantee, the equilibrium, CasADi twin, io."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from lyapcert.dynamics import StableDynamics, load_model
from lyapcert.energies import make, names
from lyapcert.errors import InvalidInputError, ModelFileError, UnknownNameError

from tests.helpers import random_energy, random_points, unit_directions

FAMILIES = [n for n in names() if n != "ref_paper"]


def random_model(name: str, dim: int, seed: int, scale: float = 1.0, **options) -> StableDynamics:
    energy = random_energy(name, dim, seed, scale)
    torch.manual_seed(seed + 1)
    model = StableDynamics(energy, hidden=(32, 32), **options)
    with torch.no_grad():
        for p in model.net.parameters():
            p.mul_(3 * scale)  # a strong nominal field that often points uphill
    return model


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("rho", ["energy", "quadratic"])
@given(seed=st.integers(0, 2**20), scale=st.floats(0.5, 2.0), dim=st.sampled_from([2, 3, 4]))
def test_decrease_condition_eq10_where_the_guard_is_inactive(name, rho, seed, scale, dim):
    """``Vdot <= -rho`` wherever ``|gradV|^2 >= guard`` (Eqs. 7-10), and the projection is active somewhere."""
    model = random_model(name, dim, seed, scale, rho=rho)
    t = model.terms(random_points(dim, 400, seed, radius=3.0))
    g2 = (t["gradV"] ** 2).sum(-1)
    ok = g2 >= model.guard
    assert ok.all()
    assert torch.all(t["Vdot"][ok] <= -t["rho"][ok] * (1 - 1e-9) + 1e-12)
    uphill = (t["o"] * t["gradV"]).sum(-1) + t["rho"] > 0
    assert torch.all((t["f"] - t["o"]).norm(dim=-1)[~uphill] == 0)  # inactive projection leaves o alone


def test_guard_region_is_where_the_guarantee_lapses():
    """Below the guard only part of the correction is applied; that is the documented lapse."""
    model = StableDynamics(make("qf", 2), hidden=(8,), guard=1.0, guard_mode="absolute", center=False)
    with torch.no_grad():  # o = (1, 1): uphill at x = (0.05, 0.05)
        model.net.layers[-1].weight.zero_()
        model.net.layers[-1].bias.fill_(1.0)
    x = torch.tensor([[0.05, 0.05]], dtype=torch.float64)  # |gradV|^2 ~ 0.02 < guard
    t = model.terms(x)
    assert (t["gradV"] ** 2).sum() < model.guard
    assert t["Vdot"].item() > 0  # not even decreasing
    g2 = (t["gradV"] ** 2).sum()
    share = g2 / model.guard
    expected = (1 - share) * (t["o"] * t["gradV"]).sum() - share * t["rho"]
    assert torch.allclose(t["Vdot"], expected.reshape(1))


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("center", [True, False])
def test_target_is_an_equilibrium_only_when_centred(name, center):
    model = random_model(name, 2, seed=3, center=center)
    f0 = model(torch.zeros(1, 2, dtype=torch.float64))
    if center:
        assert torch.all(f0 == 0)
    else:
        assert f0.abs().max() > 0  # f(0) = o(0): the paper's Eq. 5 leaves it free


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", [2, 3])
def test_field_is_finite_at_near_and_far_from_target(name, dim):
    model = random_model(name, dim, seed=5)
    F = model.casadi_function()
    d = unit_directions(dim, 10, seed=2)
    for radius in (0.0, 1e-12, 1e-6, 1.0, 1e6):
        x = d * radius
        t = model.terms(x)
        for key in ("f", "V", "gradV", "Vdot"):
            assert torch.isfinite(t[key]).all(), f"{key} non-finite at |x| = {radius}"
        assert np.isfinite(np.array(F(x.numpy().T)[0])).all()


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", [2, 3])
@given(seed=st.integers(0, 2**20))
def test_torch_and_casadi_fields_agree(name, dim, seed):
    model = random_model(name, dim, seed)
    x = random_points(dim, 50, seed, radius=3.0)
    t = model.terms(x)
    for symbol in ("SX", "MX"):
        f, v, g, vdot = model.casadi_function(symbol)(x.numpy().T)
        for ours, theirs in ((t["f"], np.array(f).T), (t["V"], np.array(v).ravel()), (t["Vdot"], np.array(vdot).ravel())):
            assert np.all(np.abs(ours.numpy() - theirs) <= 1e-9 * (1 + np.abs(ours.numpy())))


@pytest.mark.parametrize("name", FAMILIES)
def test_closed_form_and_autograd_fields_train_identically(name):
    a = random_model(name, 2, seed=9, grad_method="auto")
    b = random_model(name, 2, seed=9, grad_method="autograd")
    x = random_points(2, 64, seed=1)
    target = torch.randn(64, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    grads = []
    for m in (a, b):
        loss = ((m(x, create_graph=True) - target) ** 2).mean()
        grads.append(torch.autograd.grad(loss, list(m.parameters())))
    for ga, gb in zip(*grads):
        assert torch.allclose(ga, gb, rtol=1e-9, atol=1e-12)


def test_model_save_load_round_trip_is_bit_exact(tmp_path):
    model = random_model("ref", 3, seed=4, rho="quadratic", rho_scale=0.3)
    path = model.save(tmp_path / "m.pt", extra={"scale": 2.5})
    loaded, extra = load_model(path)
    assert extra == {"scale": 2.5} and loaded.config == model.config
    x = random_points(3, 80, seed=8)
    assert torch.equal(model(x), loaded(x))
    with pytest.raises(ModelFileError, match="no lyapcert model"):
        load_model(tmp_path / "missing.pt")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ModelFileError, match="not a lyapcert model"):
        load_model(tmp_path / "other.pt")


def test_bad_options_are_rejected_with_the_valid_ones():
    V = make("qf", 2)
    with pytest.raises(UnknownNameError, match="energy"):
        StableDynamics(V, rho="exp")
    with pytest.raises(InvalidInputError, match="rho_scale"):
        StableDynamics(V, rho_scale=0.0)
    with pytest.raises(InvalidInputError, match="Energy"):
        StableDynamics(lambda x: x)

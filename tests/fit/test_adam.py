"""lyapcert's Adam is torch.optim.Adam(fused=True), bit for bit, without importing torch.optim."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.errors import InvalidInputError
from lyapcert.fit.adam import Adam, fused_kernel_available, make_adam

pytestmark = pytest.mark.skipif(not fused_kernel_available(), reason="this torch has no fused Adam kernel")


def _params(shapes, dtype, seed):
    g = torch.Generator().manual_seed(seed)
    return [torch.nn.Parameter(torch.randn(s, dtype=dtype, generator=g)) for s in shapes]


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    lr=st.floats(1e-4, 0.5),
    shapes=st.lists(st.lists(st.integers(1, 6), min_size=0, max_size=3).map(tuple), min_size=1, max_size=4),
    dtype=st.sampled_from([torch.float64, torch.float32]),
    skip_every=st.integers(2, 6),
)
def test_the_update_equals_torch_fused_adam_bit_for_bit(seed, lr, shapes, dtype, skip_every):
    ours, theirs = _params(shapes, dtype, seed), _params(shapes, dtype, seed)
    a, b = Adam(ours, lr), torch.optim.Adam(theirs, lr=lr, fused=True)
    g = torch.Generator().manual_seed(seed + 1)
    for k in range(12):
        for i, (p, q) in enumerate(zip(ours, theirs)):
            if (k + i) % skip_every == 0:  # a parameter without a gradient this step is skipped
                p.grad = q.grad = None
            else:
                grad = 10.0 ** (4 * torch.rand((), generator=g).item() - 2) * torch.randn(p.shape, dtype=dtype, generator=g)
                p.grad, q.grad = grad.clone(), grad.clone()
        a.step()
        b.step()
        for p, q in zip(ours, theirs):
            assert torch.equal(p, q)
    a.zero_grad()
    assert all(p.grad is None for p in ours)


def test_mixed_dtypes_are_stepped_per_dtype():
    ours = _params([(3,)], torch.float64, 0) + _params([(2, 2)], torch.float32, 1)
    theirs = _params([(3,)], torch.float64, 0) + _params([(2, 2)], torch.float32, 1)
    a, b = Adam(ours, 0.05), torch.optim.Adam(theirs, lr=0.05, fused=True)
    for _ in range(3):
        for p, q in zip(ours, theirs):
            p.grad = torch.ones_like(p)
            q.grad = torch.ones_like(q)
        a.step()
        b.step()
    assert all(torch.equal(p, q) for p, q in zip(ours, theirs))


def test_bad_arguments_are_rejected():
    p = _params([(2,)], torch.float64, 0)
    with pytest.raises(InvalidInputError, match="empty"):
        Adam([], 0.01)
    for lr in (0.0, -1.0, float("nan")):
        with pytest.raises(InvalidInputError, match="lr"):
            Adam(p, lr)
    with pytest.raises(InvalidInputError, match="betas"):
        Adam(p, 0.01, betas=(0.9, 1.0))
    with pytest.raises(InvalidInputError, match="floating CPU"):
        Adam([torch.nn.Parameter(torch.zeros(2, dtype=torch.complex128))], 0.01)
    assert isinstance(make_adam(p, 0.01), Adam)

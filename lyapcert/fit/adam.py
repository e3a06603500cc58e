"""Adam for lyapcert's training loops: PyTorch's fused CPU kernel, called without ``torch.optim``.

The update is Adam's (Kingma & Ba 2015), with PyTorch's defaults ``betas = (0.9, 0.999)`` and
``eps = 1e-8``, and no weight decay:

    m_t = beta1 m_{t-1} + (1 - beta1) g_t,    v_t = beta2 v_{t-1} + (1 - beta2) g_t^2,
    p_t = p_{t-1} - lr / (1 - beta1^t) * m_t / (sqrt(v_t) / sqrt(1 - beta2^t) + eps).

:class:`Adam` runs it through the same kernel as ``torch.optim.Adam(fused=True)``
(``torch._fused_adam_``), so the numbers are the same bit for bit (tested). Why not use
``torch.optim.Adam`` itself: constructing any ``torch.optim`` optimiser imports
``torch._dynamo`` (its methods are wrapped to disable the compiler), a slow import that
calling the kernel directly avoids. Where the fused kernel does not exist (older torch),
:func:`make_adam` falls back to ``torch.optim.Adam``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import cast

import torch

from ..errors import InvalidInputError


def fused_kernel_available() -> bool:
    """Whether this torch has the fused Adam kernel that :class:`Adam` calls."""
    return hasattr(torch, "_fused_adam_") and hasattr(torch, "_foreach_add_")


class Adam:
    """Adam over ``params`` with learning rate ``lr`` (see the module docstring).

    The interface is the part of ``torch.optim.Optimizer`` that lyapcert uses:
    :meth:`zero_grad` and :meth:`step`. Parameters whose ``grad`` is ``None`` at a step are
    skipped, and their step count does not advance, as in ``torch.optim.Adam``.
    """

    def __init__(
        self,
        params: Iterable[torch.nn.Parameter],
        lr: float,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:
        self.params = list(params)
        if not self.params:
            raise InvalidInputError("Adam got an empty parameter list")
        if not (math.isfinite(lr) and lr > 0):
            raise InvalidInputError(f"lr must be a finite number > 0, got {lr}")
        if not all(0 <= b < 1 for b in betas):
            raise InvalidInputError(f"betas must lie in [0, 1), got {betas}")
        if not eps > 0:
            raise InvalidInputError(f"eps must be > 0, got {eps}")
        if not fused_kernel_available():
            raise RuntimeError("this torch has no fused Adam kernel; use torch.optim.Adam")
        for p in self.params:
            if p.device.type != "cpu" or not torch.is_floating_point(p):
                raise InvalidInputError(f"Adam here takes floating CPU parameters, got {p.dtype} on {p.device}")
        self.lr, self.betas, self.eps = float(lr), (float(betas[0]), float(betas[1])), float(eps)
        self.exp_avgs = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self.exp_avg_sqs = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        # The fused kernel keeps its step counts as float32 scalars, as torch.optim.Adam does.
        self.steps = [torch.zeros((), dtype=torch.float32) for _ in self.params]

    def zero_grad(self, set_to_none: bool = True) -> None:
        for p in self.params:
            if set_to_none:
                p.grad = None
            elif p.grad is not None:
                p.grad.zero_()

    @torch.no_grad()
    def step(self) -> None:
        groups: dict[torch.dtype, list[int]] = {}
        for i, p in enumerate(self.params):
            if p.grad is not None:
                groups.setdefault(p.dtype, []).append(i)
        for idx in groups.values():
            steps = [self.steps[i] for i in idx]
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(
                [self.params[i] for i in idx],
                [cast(torch.Tensor, self.params[i].grad) for i in idx],  # idx: the parameters with a gradient
                [self.exp_avgs[i] for i in idx],
                [self.exp_avg_sqs[i] for i in idx],
                [],
                steps,
                amsgrad=False,
                lr=self.lr,
                beta1=self.betas[0],
                beta2=self.betas[1],
                weight_decay=0.0,
                eps=self.eps,
                maximize=False,
                grad_scale=None,
                found_inf=None,
            )


def make_adam(params: Iterable[torch.nn.Parameter], lr: float):
    """:class:`Adam` where this torch has the fused kernel (CPU parameters), else ``torch.optim.Adam``."""
    params = list(params)
    if fused_kernel_available() and all(p.device.type == "cpu" for p in params):
        return Adam(params, lr)
    return torch.optim.Adam(params, lr=lr)

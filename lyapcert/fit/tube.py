"""Corrective samples in a tube around the demonstrations.

Eq. 2's loss sees the field only *on* the demonstrations, so nothing in it says what a
reproduction should do once it has drifted off them: the error of a rollout accumulates, and
SEA (the area between rollout and demonstration) measures exactly that accumulation. The tube
adds, for each demonstration sample ``(xi_i, xi_dot_i)``, ``copies`` samples at

    xi_i + delta,        target velocity  xi_dot_i - k delta,
    delta ~ N(0, sigma^2 (I - t_i t_i^T)),   t_i = xi_dot_i / |xi_dot_i|,

i.e. offsets across the direction of motion (along it an offset is only a shift in time)
whose target velocity is the demonstration's plus a pull back onto it at rate ``k`` (per unit
of the data's time). A field that fits them makes the demonstrations attracting in their
neighbourhood, so that small errors decay instead of accumulating (the idea of noise
injection with corrective labels in imitation learning, e.g. DART, Laskey et al. 2017).
Where ``|xi_dot_i|`` is zero (at the target) the offset is isotropic. ``sigma`` is in the
scaled coordinates the models are trained in (a fraction of the data's scale).

The samples are drawn once, from ``seed``, so the objective is a fixed function of the
parameters (the best iterate and L-BFGS need that). They change the loss only: the field is
Eq. 5 at every step, so the guarantee of Eqs. 7-10 is untouched. With ``copies = 0`` the
objective is Eq. 2's exactly (the paper-faithful setting).
"""

from __future__ import annotations

import torch

from ..errors import InvalidInputError


def tube_samples(
    x: torch.Tensor, v: torch.Tensor, sigma: float, rate: float, copies: int, seed: int = 0, stride: int = 1
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(x, v)`` followed by ``copies`` corrective copies of every ``stride``-th sample
    (module docstring): ``N + copies * ceil(N / stride)`` rows."""
    if x.ndim != 2 or x.shape != v.shape:
        raise InvalidInputError(
            f"expected positions and velocities of one shape (N, n), got {tuple(x.shape)} and {tuple(v.shape)}"
        )
    if not (sigma >= 0 and rate >= 0) or copies < 0 or stride < 1:
        raise InvalidInputError(
            f"need sigma >= 0, rate >= 0, copies >= 0 and stride >= 1, got {sigma}, {rate}, {copies}, {stride}"
        )
    if copies == 0 or sigma == 0:
        return x, v
    g = torch.Generator().manual_seed(int(seed) + 7919)
    x0, v0 = x[::stride], v[::stride]
    speed = v0.norm(dim=1, keepdim=True)
    moving = speed > 0
    t = torch.where(moving, v0 / torch.where(moving, speed, torch.ones_like(speed)), torch.zeros_like(v0))
    xs, vs = [x], [v]
    for _ in range(copies):
        z = sigma * torch.randn(x0.shape, generator=g, dtype=x.dtype)
        delta = z - (z * t).sum(dim=1, keepdim=True) * t  # across the motion; isotropic where t = 0
        xs.append(x0 + delta)
        vs.append(v0 - rate * delta)
    return torch.cat(xs), torch.cat(vs)

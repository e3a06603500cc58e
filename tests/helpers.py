"""Helpers shared by the test modules: random energies, random points."""

from __future__ import annotations

import numpy as np
import torch

from lyapcert.energies import make


def random_energy(name: str, dim: int, seed: int, weight_scale: float = 1.0, **options):
    """Energy ``name`` with weights drawn from ``seed`` and then scaled by ``weight_scale``.

    Scaling every weight and bias widens the family of functions explored beyond PyTorch's
    default initialisation (saturated networks, sharp rotations, large directional variation).
    """
    torch.manual_seed(seed)
    energy = make(name, dim, **options)
    with torch.no_grad():
        for p in energy.parameters():
            p.mul_(weight_scale).add_(0.1 * weight_scale * torch.randn_like(p))
    return energy


def random_points(dim: int, n: int, seed: int, radius: float = 2.0) -> torch.Tensor:
    """``n`` points with directions uniform on the sphere and radii log-uniform in [1e-3, radius]."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, dim))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = np.exp(rng.uniform(np.log(1e-3), np.log(radius), size=(n, 1)))
    return torch.as_tensor(d * r, dtype=torch.float64)


def unit_directions(dim: int, n: int, seed: int) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, dim))
    return torch.as_tensor(d / np.linalg.norm(d, axis=1, keepdims=True), dtype=torch.float64)

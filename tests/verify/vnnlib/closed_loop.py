"""The issue's target network: a 6-D closed loop of the peers' kind, exported to ONNX by torch.

State ``x = (p, v)`` in R^3 x R^3; a ReLU controller ``u = W2 relu(W1 x)`` (``W1 = [K; -K]``,
``W2 = [I, -I]``: ``u = K x``, plus a small random ReLU part); trigonometric dynamics ``p' = v``,
``v' = -sin(p) + u``; one Euler step ``x+ = x + dt f(x, u)``; a quadratic Lyapunov function
``V = x^T P x`` with ``P`` from the discrete Lyapunov equation of the linearisation. The
network's outputs are ``Y_0 = V(x+) - V(x)`` and ``Y_1 = V(x)``.
"""

from __future__ import annotations

import io

import numpy as np
import scipy.linalg
import torch

DT = 0.05
GAINS = (2.0, 3.0)


def lyapunov_matrix() -> np.ndarray:
    k1, k2 = GAINS
    Ac = np.block([[np.zeros((3, 3)), np.eye(3)], [-(1 + k1) * np.eye(3), -k2 * np.eye(3)]])
    A = np.eye(6) + DT * Ac
    return scipy.linalg.solve_discrete_lyapunov(A.T, DT * np.eye(6))


class ClosedLoop6(torch.nn.Module):
    def __init__(self, seed: int = 0) -> None:
        super().__init__()
        g = torch.Generator().manual_seed(seed)
        k1, k2 = GAINS
        K = torch.cat([-k1 * torch.eye(3), -k2 * torch.eye(3)], dim=1)
        extra = 0.05 * torch.randn(4, 6, generator=g, dtype=torch.float64)
        self.W1 = torch.nn.Parameter(torch.cat([K.double(), -K.double(), extra]), requires_grad=False)
        out_extra = 0.05 * torch.randn(3, 4, generator=g, dtype=torch.float64)
        self.W2 = torch.nn.Parameter(
            torch.cat([torch.eye(3), -torch.eye(3), out_extra], dim=1).double(), requires_grad=False
        )
        self.register_buffer("P", torch.tensor(lyapunov_matrix(), dtype=torch.float64))

    def forward(self, x):
        u = torch.relu(x @ self.W1.T) @ self.W2.T
        p, v = x[:, 0:3], x[:, 3:6]
        x_next = torch.cat([p + DT * v, v + DT * (-torch.sin(p) + u)], dim=1)
        V = ((x @ self.P) * x).sum(dim=1, keepdim=True)
        V_next = ((x_next @ self.P) * x_next).sum(dim=1, keepdim=True)
        return torch.cat([V_next - V, V], dim=1)


def closed_loop_onnx(dtype: torch.dtype = torch.float64) -> bytes:
    """The model's ONNX bytes (weights and input of ``dtype``, a dynamic batch axis)."""
    buf = io.BytesIO()
    torch.onnx.export(
        ClosedLoop6().to(dtype).eval(),
        torch.zeros(1, 6, dtype=dtype),
        buf,
        dynamo=False,
        input_names=["x"],
        output_names=["y"],
        dynamic_axes={"x": {0: "batch"}, "y": {0: "batch"}},
    )
    return buf.getvalue()


def box_property(lo, hi, assertion: str) -> str:
    """A VNN-LIB file: inputs in ``[lo, hi]``, outputs ``Y_0, Y_1``, and ``assertion``."""
    lines = [f"(declare-const X_{i} Real)" for i in range(len(lo))] + [
        "(declare-const Y_0 Real)",
        "(declare-const Y_1 Real)",
    ]
    for i, (a, b) in enumerate(zip(lo, hi)):
        lines += [f"(assert (>= X_{i} {a}))", f"(assert (<= X_{i} {b}))"]
    return "\n".join(lines + [assertion]) + "\n"

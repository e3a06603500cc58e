"""The projected stable dynamical system of the paper's Eq. 5.

    f(xi) = o(xi) - ReLU(o(xi)^T gradV(xi) + rho(xi)) / D(xi) * gradV(xi),
    D(xi) = max(|gradV(xi)|^2, G(xi)),

``o`` is a multilayer perceptron (default 2 hidden layers of 200, ``tanh``), ``V`` any lyapcert
energy, ``rho`` a positive-definite function and ``G`` the *guard* (the paper divides by
``|gradV|^2`` alone, which is 0/0 at the target and unbounded near any spurious critical point).

**The guarantee, exactly.** Where ``|gradV|^2 >= G`` the field satisfies Eqs. 7-10:
``Vdot = gradV . f <= -rho(xi)`` (equality where the projection is active). Where
``|gradV|^2 < G`` only a fraction ``s = |gradV|^2 / G`` of the correction is applied and
``Vdot = (1 - s) o.gradV - s rho`` may be positive.

**Two guards** (``guard_mode``):

* ``"relative"`` (default): ``G = gamma V^2 / |xi|^2`` (``gamma = 1e-8``). It is scale free:
  unchanged when ``V`` is multiplied by a constant or ``xi`` is rescaled, and for an energy
  that is quadratic-like at the target and at infinity it is a fixed fraction of
  ``|gradV|^2``. The guard is inactive exactly where ``|gradV| |xi| >= sqrt(gamma) V``; for the
  convex positive-definite families ``gradV . xi >= V`` (so any ``gamma <= 1`` works), for REF
  ``|gradV| |xi| >= 2 V / prod_i (1 + 2 |theta_i'| r_s,i)``. When that inequality holds on all of
  ``R^n`` minus the target, ``Vdot <= -rho`` holds *globally*, which is what
  :func:`lyapcert.verify.certify_global` proves. The field stays continuous with
  ``f(0) = 0``: where the guard is active, ``|ReLU(.) gradV / D| <= |o| + rho |xi| /
  (sqrt(gamma) V)``, which tends to 0 at the target for ``rho = rho_scale V``. At ``xi = 0``
  exactly ``D = 0`` and the numerator is ``ReLU(0 + 0) = 0``; lyapcert divides by 1 there.
* ``"absolute"``: ``G = guard`` (``1e-12``), the constant floor of lyapcert's first releases
  (model files without a ``guard_mode`` load with it). Its guarantee lapses wherever
  ``|gradV|^2 < guard``: always around the target, so it can never be proved globally.

**The target is an equilibrium.** At ``xi = 0``, ``gradV = 0`` and Eq. 5 gives
``f(0) = o(0)``, which the paper leaves free. By default (``center=True``) lyapcert uses
``o(xi) = N(xi) - N(0)`` so that ``f(0) = 0`` exactly.

**Default rho.** ``rho = rho_scale * V`` (``rho="energy"``, ``rho_scale = 0.1``), as in Manek &
Kolter (2019). Then ``Vdot <= -0.1 V`` wherever the guard is inactive: V decays at least like
``exp(-0.1 t)``, a rate that does not change when ``V`` is rescaled. ``rho="quadratic"``
gives ``rho = rho_scale * |xi|^2`` instead.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import casadi as ca
import torch

from .energies import Energy, from_file_dict
from .energies.base import numpy_weights
from .errors import InvalidInputError, ModelFileError, UnknownNameError
from .nets import MLP

RHO_MODES = ("energy", "quadratic")
GUARD_MODES = ("relative", "absolute")
#: Floor on ``|xi|^2`` in ``V / |xi|`` of the relative guard (``V`` vanishes there faster).
RADIUS_SQ_FLOOR = 1e-300
FILE_FORMAT = "lyapcert-model/1"


class StableDynamics(torch.nn.Module):
    """The field ``f`` of Eq. 5 around an energy ``V``.

    Args:
        energy: the certificate ``V`` (any :class:`lyapcert.energies.Energy`).
        hidden: hidden widths of ``o``.
        activation: hidden activation of ``o``.
        rho: ``"energy"`` (``rho = rho_scale V``) or ``"quadratic"`` (``rho = rho_scale |xi|^2``).
        rho_scale: the positive factor of ``rho``.
        guard_mode: ``"relative"`` (``G = gamma V^2 / |xi|^2``) or ``"absolute"`` (``G = guard``);
            see the module docstring.
        gamma: the factor of the relative guard, in ``(0, 1]``.
        guard: the constant of the absolute guard.
        center: use ``o(xi) = N(xi) - N(0)`` so that ``f(0) = 0``.
        grad_method: how ``gradV`` is computed: ``"auto"`` (the energy's closed form where it
            has one, else autograd) or ``"autograd"``. Both give the same numbers (tested);
            the closed form is first-order differentiable, so training through ``gradV``
            avoids autograd's double backward.
    """

    def __init__(
        self,
        energy: Energy,
        *,
        hidden: Sequence[int] = (200, 200),
        activation: str = "tanh",
        rho: str = "energy",
        rho_scale: float = 0.1,
        guard: float = 1e-12,
        guard_mode: str = "relative",
        gamma: float = 1e-8,
        center: bool = True,
        grad_method: str = "auto",
    ) -> None:
        super().__init__()
        if not isinstance(energy, Energy):
            raise InvalidInputError(f"energy must be a lyapcert Energy, got {type(energy).__name__}")
        if rho not in RHO_MODES:
            raise UnknownNameError(f"unknown rho {rho!r}; expected one of {RHO_MODES}")
        if not rho_scale > 0:
            raise InvalidInputError(f"rho_scale must be > 0 (rho must be positive definite), got {rho_scale}")
        if not guard > 0:
            raise InvalidInputError(f"guard must be > 0, got {guard}")
        if guard_mode not in GUARD_MODES:
            raise UnknownNameError(f"unknown guard_mode {guard_mode!r}; expected one of {GUARD_MODES}")
        if not 0 < gamma <= 1:
            raise InvalidInputError(f"gamma must be in (0, 1], got {gamma}")
        self.energy = energy
        self.dim = energy.dim
        self.config = {
            "hidden": [int(h) for h in hidden],
            "activation": activation,
            "rho": rho,
            "rho_scale": float(rho_scale),
            "guard": float(guard),
            "guard_mode": guard_mode,
            "gamma": float(gamma),
            "center": bool(center),
            "grad_method": grad_method,
        }
        if grad_method not in ("auto", "autograd"):
            raise UnknownNameError(f"unknown grad_method {grad_method!r}; expected 'auto' or 'autograd'")
        self.grad_method = grad_method
        self.rho_mode, self.rho_scale, self.guard, self.center = rho, float(rho_scale), float(guard), bool(center)
        self.guard_mode, self.gamma = guard_mode, float(gamma)
        self.net = MLP(self.dim, self.config["hidden"], self.dim, activation, energy.dtype)

    @property
    def dtype(self) -> torch.dtype:
        return self.energy.dtype

    # ------------------------------------------------------------------ torch form
    def nominal(self, x: torch.Tensor) -> torch.Tensor:
        """``o(x)`` on ``(N, n)`` input: the unconstrained network, centred if configured."""
        if not self.center:
            return self.net(x)
        out = self.net(torch.cat([x, x.new_zeros(1, self.dim)]))
        return out[:-1] - out[-1:]

    def rho(self, x: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """``rho(x)`` given ``V(x)``; positive definite."""
        if self.rho_mode == "energy":
            return self.rho_scale * v
        return self.rho_scale * (x * x).sum(-1)

    def guard_term(self, x: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """``G(x)``, the second argument of ``D = max(|gradV|^2, G)`` (module docstring)."""
        if self.guard_mode == "absolute":
            return torch.full_like(v, self.guard)
        q = v / torch.sqrt(torch.clamp((x * x).sum(-1), min=RADIUS_SQ_FLOOR))
        return self.gamma * q * q

    def denominator(self, x: torch.Tensor, v: torch.Tensor, g2: torch.Tensor) -> torch.Tensor:
        """``D = max(|gradV|^2, G)``, with 1 where ``D = 0`` (only at the target, where the
        numerator ``ReLU(o . gradV + rho)`` is 0 too)."""
        d = torch.maximum(g2, self.guard_term(x, v))
        return torch.where(d > 0, d, torch.ones_like(d))

    def terms(self, x: Any, create_graph: bool = False) -> dict[str, torch.Tensor]:
        """``f``, ``o``, ``V``, ``gradV``, ``rho`` and ``Vdot`` at ``x`` of shape ``(..., n)``.

        Args:
            create_graph: keep the graph through ``gradV`` (needed to train on ``f``).
        """
        flat, batch = self.energy.as_points(x)
        out = self.terms_points(flat, create_graph)
        return {k: t.reshape(*batch, -1) if t.ndim == 2 else t.reshape(batch) for k, t in out.items()}

    def terms_points(
        self, flat: torch.Tensor, create_graph: bool, with_vdot: bool = True, track_nominal: bool = False
    ) -> dict[str, torch.Tensor]:
        """:meth:`terms` on validated ``(N, n)`` input (the training loop calls this directly).

        ``create_graph`` keeps the graph through ``V`` and ``gradV``; ``track_nominal`` keeps
        it through ``o`` only (training ``o`` against a frozen ``V``).
        """
        v, g = self.energy.value_and_grad_points(flat, create_graph=create_graph, method=self.grad_method)
        with torch.set_grad_enabled(create_graph or track_nominal):
            o = self.nominal(flat)
            rho = self.rho(flat, v)
            g2 = (g * g).sum(-1)
            push = torch.relu((o * g).sum(-1) + rho) / self.denominator(flat, v, g2)
            f = o - push.unsqueeze(-1) * g
            out = {"f": f, "o": o, "V": v, "gradV": g, "rho": rho}
            if with_vdot:
                out["Vdot"] = (f * g).sum(-1)
        return out

    def forward(self, x: Any, create_graph: bool = False) -> torch.Tensor:
        """``f(x)`` of Eq. 5 for ``x`` of shape ``(..., n)``."""
        return self.terms(x, create_graph=create_graph)["f"]

    # ------------------------------------------------------------------ CasADi twin
    def to_casadi(self, x: Any) -> Any:
        """``f`` as a CasADi expression of the column symbol ``x`` (ReLU as ``fmax``)."""
        v = self.energy.to_casadi(x)
        g = ca.gradient(v, x)
        o = self.net.casadi(x)
        if self.center:
            o = o - ca.DM(numpy_weights(self.net(torch.zeros(1, self.dim, dtype=self.dtype))[0]))
        rho = self.rho_scale * (v if self.rho_mode == "energy" else ca.dot(x, x))
        push = ca.fmax(ca.dot(o, g) + rho, 0) / self.denominator_casadi(x, v, ca.dot(g, g))
        return o - push * g

    def guard_term_casadi(self, x: Any, v: Any) -> Any:
        """:meth:`guard_term` as a CasADi expression of the column ``x`` and ``v = V(x)``."""
        if self.guard_mode == "absolute":
            return self.guard
        q = v / ca.sqrt(ca.fmax(ca.dot(x, x), RADIUS_SQ_FLOOR))
        return self.gamma * q * q

    def denominator_casadi(self, x: Any, v: Any, g2: Any) -> Any:
        """:meth:`denominator` as a CasADi expression."""
        d = ca.fmax(g2, self.guard_term_casadi(x, v))
        return ca.if_else(d > 0, d, 1)

    def casadi_function(self, symbol: str = "SX") -> Any:
        """``casadi.Function('f', [x], [f, V, gradV, Vdot])``."""
        x = getattr(ca, symbol).sym("x", self.dim, 1)
        v = self.energy.to_casadi(x)
        g = ca.gradient(v, x)
        f = self.to_casadi(x)
        return ca.Function("f", [x], [f, v, g, ca.dot(g, f)], ["x"], ["f", "V", "gradV", "Vdot"])

    # ------------------------------------------------------------------ io
    def to_file_dict(self, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        """A ``weights_only``-safe dict: the energy's dict, this field's config and weights."""
        return {
            "format": FILE_FORMAT,
            "energy": self.energy.to_file_dict(),
            "config_json": json.dumps(self.config, sort_keys=True),
            "net_state_dict": {k: t.detach().clone() for k, t in self.net.state_dict().items()},
            "extra_json": json.dumps(extra or {}, sort_keys=True),
        }

    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> Path:
        """Save energy and field weights plus configs; ``extra`` is JSON metadata (e.g. data scale)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(self.to_file_dict(extra), path)
        return path


def load_model(path: str | Path) -> tuple[StableDynamics, dict[str, Any]]:
    """Load a model saved with :meth:`StableDynamics.save`; returns ``(model, extra)``."""
    path = Path(path)
    if path.is_dir():
        path = path / "model.pt"
    if not path.exists():
        raise ModelFileError(f"no lyapcert model at {path}")
    obj = torch.load(path, weights_only=True, map_location="cpu")
    if not isinstance(obj, dict) or obj.get("format") != FILE_FORMAT:
        got = obj.get("format") if isinstance(obj, dict) else type(obj).__name__
        raise ModelFileError(f"{path} is not a lyapcert model file (expected format {FILE_FORMAT!r}, got {got!r})")
    energy = from_file_dict(obj["energy"], path)
    config = json.loads(obj["config_json"])
    config.setdefault("guard_mode", "absolute")  # files written before the relative guard existed
    model = StableDynamics(energy, **config)
    model.net.load_state_dict(obj["net_state_dict"])
    return model, json.loads(obj["extra_json"])


"""Training a candidate ``V`` for a given field on the simulated cost-to-go (:mod:`.targets`).

The candidate is a registered energy family (``energies.make(name, dim)``: positive definite by
construction) or :class:`PlainNetwork`, ``W(x) = N(x) - N(0)`` with ``N`` a tanh network (as
the peers' learned ``V``; ``W(0) = 0`` by construction, ``W > 0`` only where the verifier
proves it). With ``T = log(1 + min(J, j_clip))`` (option ``target = "log"``; the rate ``1 / (1
+ J)`` below is ``phi'(J)`` of the target ``phi``, :class:`~lyapcert.given.targets.Target`) and
``q = |x|^2``:

**Stage 1, the Zubov-type fit.** ``mean (W - T)^2`` over all samples, plus, on the samples
with ``J < j_clip`` (in the region, not clipped), the residual of the decay law ``d/dt T =
-q / (1 + J)`` and a hinge that asks for at least ``0.3`` of that decay::

    0.3 mean ((Wdot + q/(1+J)) / (q + 0.05))^2 + 3 mean (relu(Wdot + 0.3 q/(1+J)) / (q + 0.05))^2

(``Wdot = gradW . f`` with ``f`` evaluated once at the samples; the weight ``1 / (q + 0.05)``
keeps the small decay near the target, ``O(q)``, as visible as the large one further out).
The value fit alone leaves ``Wdot`` to chance; the residual makes the fit a Lyapunov function
of this ``f``, not just of the samples' values; the hinge, one-sided, is what the verifier
checks.

**Stage 2, the level-set shaping.** A sublevel certificate ``{W <= c}`` is as large as the
largest level at which ``Wdot < 0`` holds on the whole set and the set stays in the box and
in the region. So the level ``l = log(1 + j_level)`` is chosen in advance and shaped: the
samples with ``J <= j_inner`` are pushed below ``l - m``, those with ``J >= j_clip`` (outside
the region, or nearly) above ``l + m``, and the hinge on ``Wdot`` (the decay at least ``0.3
q / (1 + J)``) is enforced where ``W <= l + 3 m``: the band the proof will look at. The value
fit stays on with weight 0.1, so the shape elsewhere is kept. With ``direction_weight > 0``
the direction of ``gradW`` is also pulled towards that of ``gradJ`` (:func:`direction_loss`).
The verifier then finds the largest level it can prove, near ``l`` when the shaping worked,
lower otherwise.

**Near the target** both stages add the hinge relative to ``q`` on samples of a small ball
around it (:func:`near_hinge`, weights :data:`NEAR_WEIGHTS`): there ``Wdot = O(q)`` and the weights above
make its sign invisible, while the proof needs it from the excluded ball outwards.

Float32 Adam with a cosine learning-rate schedule (the proof is of the float64 copy), fixed
seeds: the same options give the same weights on one machine and torch build.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
import torch

from ..energies import Energy, registry
from .targets import Target

#: The near-target hinge's weight in stage 1 and in stage 2 (:func:`near_hinge`). Measured (one
#: run each, default budget, load ~2; certified areas of Van der Pol mu = 1 / mu = 3 /
#: two-machine): (0.3, 3) 13.15 / 17.00 / 8.34; (0.03, 0.3) 13.30 / 18.91 / 9.14; (0.01, 0.1)
#: 13.38 / 18.34 / 9.41; (0.003, 0.03) 13.46 / 18.42 / 9.28; none 13.45 / - / 8.93. The hinge is
#: relative (divided by ``|x|^2``), so a large weight lets a few points next to the target
#: outweigh the whole level set.
NEAR_WEIGHTS = (0.01, 0.1)

#: The file format of a saved :class:`PlainNetwork`.
NETWORK_FORMAT = "lyapcert-given-network/1"


class PlainNetwork(torch.nn.Module):
    """``W(x) = N(x) - N(0)``, ``N`` a tanh network of the given hidden widths (the peers' ``V``)."""

    family = "network"

    def __init__(self, dim: int, hidden: list[int], dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        layers: list[torch.nn.Module] = []
        width = dim
        for h in hidden:
            layers += [torch.nn.Linear(width, h), torch.nn.Tanh()]
            width = h
        layers.append(torch.nn.Linear(width, 1))
        self.net = torch.nn.Sequential(*layers).to(dtype)
        self.register_buffer("zero", torch.zeros(1, dim, dtype=dtype))
        self.dim, self.hidden = int(dim), [int(h) for h in hidden]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (self.net(x) - self.net(self.zero))[:, 0]

    def value_and_directional(self, x: torch.Tensor, d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(W(x), gradW(x) . d)`` row by row in one forward pass (forward-mode: the tangent
        ``dh`` of each layer, ``dh' = (1 - tanh(z)^2) (A dh)``), without the double backward of
        autograd; the same numbers as :func:`torch.autograd.grad` up to rounding."""
        lins = [m for m in self.net if isinstance(m, torch.nn.Linear)]  # Linear, Tanh, ..., Linear
        h, dh = x, d
        for lin in lins[:-1]:
            h = torch.tanh(lin(h))
            dh = (1 - h * h) * (dh @ lin.weight.T)
        last = lins[-1]
        return (last(h) - self.net(self.zero))[:, 0], (dh @ last.weight.T)[:, 0]

    def to_file_dict(self) -> dict[str, Any]:
        """The weights and configuration (what :func:`~lyapcert.fingerprint.model_sha256` hashes)."""
        return {
            "format": NETWORK_FORMAT,
            "family": self.family,
            "dim": self.dim,
            "hidden": list(self.hidden),
            "state_dict": {k: v.detach().clone() for k, v in self.state_dict().items()},
        }


@dataclasses.dataclass
class TrainingData:
    """Samples ``X``, the field ``F`` at them, the clipped cost-to-go ``J``, the target ``T =
    phi(J)`` and its rate ``R = phi'(J)`` (:class:`~lyapcert.given.targets.Target`),
    the masks ``inside`` (``J < j_clip``), ``inner`` (``J <= j_inner``), ``outer`` (``J >= j_clip``)
    and ``near`` (in the ball of radius ``near`` around the target, ``near`` > 0)."""

    X: torch.Tensor
    F: torch.Tensor
    J: torch.Tensor
    T: torch.Tensor
    R: torch.Tensor
    inside: torch.Tensor
    inner: torch.Tensor
    outer: torch.Tensor
    near: torch.Tensor
    D: torch.Tensor
    graded: torch.Tensor

    @classmethod
    def of(
        cls,
        X: np.ndarray,
        F: np.ndarray,
        J: np.ndarray,
        j_clip: float,
        j_inner: float,
        near: float = 0.0,
        face_band: tuple[np.ndarray, np.ndarray, float] | None = None,
        target: Target | None = None,
        directions: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> TrainingData:
        """``face_band = (lo, hi, b)``: ``inner`` leaves out the samples within ``b`` times the
        side of a face of the box ``[lo, hi]`` (the face samples are pushed above the level).
        ``directions = (D, graded)``: the unit directions of ``gradJ`` and the rows that have one
        (:func:`~lyapcert.given.samples.target_directions`; none without)."""
        inner = J <= j_inner
        if face_band is not None:
            lo, hi, b = face_band
            gap = np.minimum(X - lo, hi - X) / (hi - lo)
            inner &= np.min(gap, axis=1) > b
        Jc = np.minimum(J, j_clip)
        target = Target("log") if target is None else target
        t = torch.float32
        D, graded = directions if directions is not None else (np.zeros_like(X), np.zeros(len(X), dtype=bool))
        return cls(
            torch.tensor(X, dtype=t),
            torch.tensor(F, dtype=t),
            torch.tensor(Jc, dtype=t),
            torch.tensor(target.value(Jc), dtype=t),
            torch.tensor(target.rate(Jc), dtype=t),
            torch.tensor(J < j_clip),
            torch.tensor(inner),
            torch.tensor(J >= j_clip),
            torch.tensor((np.sum(X**2, axis=1) <= near**2) & (J < j_clip)),
            torch.tensor(D, dtype=t),
            torch.tensor(graded),
        )


def v_and_vdot(model: torch.nn.Module, X: torch.Tensor, F: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(W, Wdot = gradW . F)`` at the rows of ``X``, differentiable in the weights: forward-mode
    for :class:`PlainNetwork`, autograd's double backward for a family."""
    if isinstance(model, PlainNetwork):
        return model.value_and_directional(X, F)
    x = X.clone().requires_grad_(True)
    v = model(x)
    (g,) = torch.autograd.grad(v.sum(), x, create_graph=True)
    return v, (g * F).sum(-1)


def gradients(model: torch.nn.Module, X: torch.Tensor) -> torch.Tensor:
    """``gradW`` at the rows of ``X``, differentiable in the weights (forward mode, one pass per
    coordinate, for :class:`PlainNetwork`; autograd's double backward for a family)."""
    n = X.shape[1]
    if isinstance(model, PlainNetwork):
        eye = torch.eye(n, dtype=X.dtype)
        _, dw = model.value_and_directional(X.repeat(n, 1), eye.repeat_interleave(len(X), dim=0))
        return dw.reshape(n, len(X)).T
    x = X.clone().requires_grad_(True)
    (g,) = torch.autograd.grad(model(x).sum(), x, create_graph=True)
    return g


def direction_loss(model: torch.nn.Module, d: TrainingData, i: torch.Tensor) -> torch.Tensor:
    """``mean |gradW / |gradW| - D|`` over the samples ``i`` that have a direction ``D`` of
    ``gradJ`` (zero when none has): the level sets of ``W`` turned parallel to those of ``J``.
    Where ``gradW`` is parallel to ``gradJ``, ``Wdot = (|gradW| / |gradJ|) (-|x|^2) < 0``; near
    the region's boundary the flow is nearly tangent to the level sets, so the decrease hangs on
    their direction, which the value fit and the hinge on ``Wdot`` constrain only weakly
    (docs/verification/fit-certificate.md, measured there). Not squared: a small angle still
    pulls (the margin near the boundary is an angle of about ``1e-3``)."""
    j = i[d.graded[i]]
    if j.numel() == 0:
        return torch.zeros(())
    g = gradients(model, d.X[j])
    return (g / (g.norm(dim=1, keepdim=True) + 1e-12) - d.D[j]).norm(dim=1).mean()


def near_hinge(model: torch.nn.Module, d: TrainingData, batch: int) -> torch.Tensor:
    """The decrease hinge relative to ``q = |x|^2`` on the samples of the small ball around the
    target (``mean (relu(Wdot + 0.3 q / (1 + J)) / q)^2``): there ``Wdot`` is ``O(q)`` and the
    hinge weighted by ``1 / (q + 0.05)`` does not see it, and a level that holds the ball is
    refuted by the first point next to it where ``W`` does not decrease."""
    near = torch.nonzero(d.near).ravel()
    if near.numel() == 0:
        return torch.zeros(())
    j = near[torch.randint(0, near.numel(), (batch,))]
    _, vd = v_and_vdot(model, d.X[j], d.F[j])
    q = (d.X[j] ** 2).sum(-1)
    return ((torch.relu(vd + 0.3 * q * d.R[j]) / (q + 1e-6)) ** 2).mean()


def stage1(model: torch.nn.Module, d: TrainingData, steps: int, batch: int, lr: float) -> None:
    """The Zubov-type fit (module docstring)."""
    idx_in = torch.nonzero(d.inside).ravel()
    if steps == 0 or idx_in.numel() == 0:
        return
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps, eta_min=lr / 300)
    for _ in range(steps):
        i = torch.randint(0, len(d.X), (batch,))
        j = idx_in[torch.randint(0, idx_in.numel(), (batch,))]
        fit = ((model(d.X[i]) - d.T[i]) ** 2).mean()
        _, vd = v_and_vdot(model, d.X[j], d.F[j])
        q = (d.X[j] ** 2).sum(-1)
        rate = -q * d.R[j]
        w = q + 0.05
        loss = fit + 0.3 * (((vd - rate) / w) ** 2).mean() + 3.0 * ((torch.relu(vd - 0.3 * rate) / w) ** 2).mean()
        loss = loss + NEAR_WEIGHTS[0] * near_hinge(model, d, batch // 4)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()


def stage2(
    model: torch.nn.Module,
    d: TrainingData,
    steps: int,
    batch: int,
    lr: float,
    level: float,
    m: float,
    direction_weight: float = 0.0,
) -> None:
    """The level-set shaping around ``level`` with margin ``m`` (module docstring)."""
    if steps == 0:
        return
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps, eta_min=lr / 100)
    for _ in range(steps):
        loss = shaping_loss(model, d, torch.randint(0, len(d.X), (batch,)), level, m, direction_weight)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()


def shaping_loss(
    model: torch.nn.Module, d: TrainingData, i: torch.Tensor, level: float, m: float, direction_weight: float = 0.0
) -> torch.Tensor:
    """The shaping stage's loss on the samples ``i`` (module docstring): the value fit (weight
    0.1), the inner points below ``level - m`` and the outer ones above ``level + m`` (10), the
    decrease hinge in the band ``W <= level + 3 m`` (30), the near-target hinge
    (``NEAR_WEIGHTS[1]``) and the direction loss (``direction_weight``, :func:`direction_loss`)."""
    v, vd = v_and_vdot(model, d.X[i], d.F[i])
    q = (d.X[i] ** 2).sum(-1)
    loss = 0.1 * ((v - d.T[i]) ** 2).mean()
    for sel, gap in ((d.inner[i], torch.relu(v - (level - m))), (d.outer[i], torch.relu((level + m) - v))):
        if bool(sel.any()):
            loss = loss + 10 * (gap[sel] ** 2).mean()
    rel = (v.detach() <= level + 3 * m) & (q > 0.0025)
    if bool(rel.any()):
        hinge = torch.relu(vd + 0.3 * q * d.R[i]) / (q + 0.05)
        loss = loss + 30 * (hinge[rel] ** 2).mean()
    loss = loss + NEAR_WEIGHTS[1] * near_hinge(model, d, len(i) // 4)
    if direction_weight > 0:
        loss = loss + direction_weight * direction_loss(model, d, i)
    return loss


def candidate(energy: str, dim: int, hidden: list[int], energy_options: dict[str, Any]) -> torch.nn.Module:
    """The float32 model trained: :class:`PlainNetwork` or the energy family ``energy``."""
    if energy == "network":
        return PlainNetwork(dim, hidden)
    return registry.make(energy, dim, dtype=torch.float32, **energy_options)


def as_float64(model: torch.nn.Module) -> torch.nn.Module:
    """The float64 copy the verifier is given (the same weights, widened exactly)."""
    if isinstance(model, PlainNetwork):
        out = PlainNetwork(model.dim, model.hidden, dtype=torch.float64)
        out.load_state_dict({k: v.to(torch.float64) for k, v in model.state_dict().items()})
        return out.eval()
    assert isinstance(model, Energy)
    cfg = dict(model.config)
    out64 = registry.make(model.family, model.dim, dtype=torch.float64, **cfg)
    out64.load_state_dict({k: v.to(torch.float64) for k, v in model.state_dict().items()})
    return out64.eval()


def train(model: torch.nn.Module, d: TrainingData, opt: dict[str, Any], level: float, seed: int) -> dict[str, float]:
    """Both stages with the options of :func:`~lyapcert.given.fit.fit_certificate`; returns seconds."""
    torch.manual_seed(seed)
    t0 = time.perf_counter()
    stage1(model, d, opt["steps"], opt["batch"], opt["lr"])
    t1 = time.perf_counter()
    stage2(model, d, opt["shape_steps"], 2 * opt["batch"], opt["lr"] / 3, level, opt["margin"], opt["direction_weight"])
    return {"stage 1": t1 - t0, "stage 2": time.perf_counter() - t1}


def hard_points(
    model: torch.nn.Module, lo: np.ndarray, hi: np.ndarray, field_np: Any, level: float, m: float, k: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Points of the shaped band where the decrease is weak: ``k`` uniform points of the box whose
    float32 ``W <= level + 3 m`` (the band the proof looks at), away from the target (``q >
    0.0025``), with ``Wdot >= -0.05 q``; returns them and the field there. (The proof's own
    counterexamples are points of the same kind; sampling finds many more per second.)"""
    rng = np.random.default_rng(seed)
    X = rng.uniform(lo, hi, (k, lo.size))
    F = field_np(X)
    Xt, Ft = torch.tensor(X, dtype=torch.float32), torch.tensor(F, dtype=torch.float32)
    v, vd = v_and_vdot(model, Xt, Ft)
    q = (Xt**2).sum(-1)
    keep = ((v <= level + 3 * m) & (q > 0.0025) & (vd >= -0.05 * q)).detach().numpy()
    return X[keep], F[keep]


def refine_stage(
    model: torch.nn.Module, d: TrainingData, hard: tuple[np.ndarray, np.ndarray], opt: dict[str, Any], level: float
) -> None:
    """The shaping stage continued (:func:`stage2`'s losses at a tenth of its learning rate) with
    a decrease hinge on the ``hard`` points, ``30 mean (relu(Wdot + 0.1 q) / (q + 0.05))^2``: the
    counterexample-guided round of :func:`~lyapcert.given.fit.fit_certificate`."""
    Xh, Fh = (torch.tensor(a, dtype=torch.float32) for a in hard)
    steps, batch, m = opt["refine_steps"], 2 * opt["batch"], opt["margin"]
    if steps == 0 or len(Xh) == 0:
        return
    opt_ = torch.optim.Adam(model.parameters(), lr=opt["lr"] / 30)
    for _ in range(steps):
        loss = shaping_loss(model, d, torch.randint(0, len(d.X), (batch,)), level, m, opt["direction_weight"])
        j = torch.randint(0, len(Xh), (batch // 2,))
        _, vdh = v_and_vdot(model, Xh[j], Fh[j])
        qh = (Xh[j] ** 2).sum(-1)
        loss = loss + 30 * ((torch.relu(vdh + 0.1 * qh) / (qh + 0.05)) ** 2).mean()
        opt_.zero_grad()
        loss.backward()
        opt_.step()

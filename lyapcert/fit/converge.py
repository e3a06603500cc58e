"""A training schedule that converges: the default of :func:`lyapcert.fit.fit_model`.

The loss is Eq. 2's, ``L(theta) = mean |f(xi) - xi_dot|^2`` (as :func:`~lyapcert.fit.joint.
fit_joint`). What changes is how it is minimised; each part answers one failure of the plain
constant-rate Adam loop of Section IV-A:

1. **Adam** at the constant rate ``lr`` (or, with ``lr_final``, a cosine decay to it) for at
   most ``epochs`` epochs. Measured on LASA Snake (REF, seeds 0-2): a cosine decay to 1e-3 or
   1e-4 ended at a *higher* loss than the constant rate (2.4e-3 against 2.1e-3 after 1000
   epochs), so the default keeps the rate constant and leaves the settling to the polish and
   the best iterate (constant-rate Adam oscillates late: a 3000-epoch Snake run ended at loss
   2.86e-3 after 1.60e-3 thirteen epochs earlier).
2. **A nominal term against the dead gradient of Eq. 5** (see below), with weight
   ``nominal_weight`` decaying linearly to 0 over the first ``nominal_fraction`` of the
   epochs (default: all of them). The term costs Eq. 2 nothing at its optimum (below), and
   a term switched off half-way let the dead gradient come back: Snake seed 2 fell into the
   bad optimum again (SEA 600-715 mm^2, loss 3.3e-3) with 450 or 550 epochs and the term
   gone after half of them, and with the term over all epochs it did not (SEA 135-140).
3. **The best iterate is kept**: the parameters of the lowest Eq. 2 loss seen (measured at
   every Adam epoch, whatever the nominal weight, and every L-BFGS evaluation) are the ones
   returned, not the last.
4. **A plateau stop**: Adam ends early once its best Eq. 2 loss has improved by less than
   ``plateau_rtol`` (relative) over ``plateau_window`` epochs, after the nominal term is gone
   (with the default ``nominal_fraction = 1`` the term is gone only at the end, so the stop
   applies to schedules that end the term earlier).
5. **An L-BFGS polish** (``torch.optim.LBFGS``, strong Wolfe line search) for at most
   ``polish_iterations`` iterations on Eq. 2's loss, from the best Adam iterate: full-batch
   quasi-Newton steps reach in a hundred iterations what Adam reaches in thousands of epochs.
6. **Restarts** (``restarts > 1``): that many independent short Adam runs from different
   seeds (``restart_epochs`` each), the one with the lowest Eq. 2 loss continued. Off by
   default (it costs ``restarts x restart_epochs`` epochs).
7. **A corrective tube** (``tube_copies`` copies, ``tube_sigma``, ``tube_rate``;
   :mod:`lyapcert.fit.tube`): samples offset across the motion whose target velocity pulls
   back onto the demonstration. Eq. 2's loss is then taken over the demonstration samples
   and the tube samples together (the record's ``data_loss`` is Eq. 2's on the
   demonstrations alone). It is the one part that changes the objective: the others make
   the optimiser reach Eq. 2's minimum, but on Snake a lower Eq. 2 loss stopped buying a
   lower SEA (seed 1: 1.82e-3 -> 1.63e-3 with 1500 epochs and 300 polish iterations left
   SEA at 161-167 mm^2), because SEA measures how a rollout's errors accumulate off the
   data, which Eq. 2 does not see. ``tube_copies=0`` restores Eq. 2's objective exactly.
8. **Mixed precision** (``adam_dtype``, default ``"float32"``): the Adam stage (and the
   restarts) train a float32 copy of the model (:meth:`~lyapcert.dynamics.StableDynamics.
   with_dtype`); its best iterate is cast back and the L-BFGS polish, the best-iterate rule
   and every reported loss run in the model's own float64. Adam's steps are noisy at the
   1e-3 level anyway, far above float32's 1e-7 rounding, and the float32 epoch costs about
   half the float64 one (its matrix products and ``tanh`` are twice as fast): on Snake the
   whole fit took 10.7 s against 18.6 s with ``adam_dtype="float64"``, at the same kept loss
   (2.60e-3 against 2.59e-3). The returned model is float64, as certificates need.
   ``adam_dtype="float64"`` trains in float64 throughout; a model that cannot be copied (a
   subclass of ``StableDynamics``, an unregistered energy) is trained in its own dtype and the
   record's ``adam_dtype`` says why.

**The dead gradient, and why the nominal term removes it.** Where the projection is active
(``a = o . gradV > -rho``), Eq. 5 gives ``f = (I - g g^T / |g|^2) o - rho g / |g|^2`` with
``g = gradV``, so ``df/do = I - g g^T / |g|^2``: the component of ``o`` along ``g`` does not
reach ``f``, and Eq. 2's loss gives it no gradient. If ``o`` points uphill on a whole region at
some point of training, nothing pulls it back, and ``f``'s speed down the gradient is pinned
at ``rho / |g|`` there (on LASA Snake, seed 2: 1.7-2.2 mm/s against the demonstration's ~13).
The default nominal term (``nominal="correction"``) is ``beta mean |f - o|^2 = beta mean
(ReLU(a + rho) / |g|)^2``, the size of the correction Eq. 5 applies. It is zero where ``o``
already decreases ``V`` fast enough, and elsewhere its gradient is exactly along ``g``, the
direction Eq. 2's loss cannot see: it pulls ``o`` down to the boundary of the projection,
after which ``f = o`` and Eq. 2's gradient takes over. Moving ``o`` along ``g`` inside the
active region does not change ``f``, so every ``f`` the projection can produce is reached by
an ``o`` with a zero term (``o = f`` itself, where the guard is inactive: ``f . g = -rho``
there): the term never competes
with Eq. 2's loss for ``f``, it only picks, among the ``o`` that give the same ``f``, one that
keeps the gradient alive. (``nominal="velocity"``,
``beta mean |o - xi_dot|^2``, also revives the gradient, but it pulls every component of
``o`` towards the data, and on Snake seed 0 it led to a worse optimum.) The term acts on the
loss only: the field is Eq. 5 exactly at every step, so the guarantee of Eqs. 7-10 (``Vdot <=
-rho`` wherever the guard is inactive) holds for the returned model as for any other.
The polish runs without the term, and the best iterate is chosen by the objective without the
term (Eq. 2's loss over the demonstrations and the tube).

Measured on LASA Snake, REF, 1400 points (one thread, two runs at a time on this 2-core
machine), seeds 0-2: the paper's loop (1000 constant-rate Adam epochs, last iterate) gave
losses 2.06e-3, 1.86e-3 and 3.23e-3 and mean SEA 169, 175 and 1008 mm^2. Without the tube
(700 epochs, the term over the first half, 150 L-BFGS iterations): 1.75e-3, 1.82e-3, 1.74e-3
and SEA 158, 199, 144; more epochs or polish lowered the loss further but not the SEA. The
default (the tube at sigma 0.02 and rate 3, the term over all 600 epochs, 150 L-BFGS
iterations; ``results/hardest6``) gives SEA 131, 144 and 119 (131 +- 12) at a per-coordinate
V_rmse of 2.21 mm/s (the paper's Table II: 126 +- 52 and 2.46).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from typing import Any

import numpy as np
import torch

from ..dynamics import StableDynamics
from ..errors import InvalidInputError, MissingCapabilityError, TrainingDivergedError
from ..progress import Progress
from ._perf import training_loop
from .adam import make_adam
from .joint import FitResult
from .samples import training_samples
from .tube import tube_samples


@dataclasses.dataclass(frozen=True)
class TrainSettings:
    """The schedule of :func:`fit_converged` (module docstring, whose items each field names)."""

    epochs: int = 600
    lr: float = 0.01
    lr_final: float | None = None
    nominal_weight: float = 0.1
    nominal_fraction: float = 1.0
    nominal: str = "correction"
    plateau_window: int = 100
    plateau_rtol: float = 1e-3
    polish_iterations: int = 150
    restarts: int = 1
    restart_epochs: int = 100
    tube_copies: int = 1
    tube_sigma: float = 0.02
    tube_rate: float = 3.0
    tube_stride: int = 1
    adam_dtype: str = "float32"

    def check(self) -> TrainSettings:
        ints = (
            "epochs",
            "plateau_window",
            "polish_iterations",
            "restarts",
            "restart_epochs",
            "tube_copies",
            "tube_stride",
        )
        for k in ints:
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InvalidInputError(f"training setting {k} must be an integer >= 0, got {v!r}")
        if self.epochs < 1 or self.restarts < 1 or self.tube_stride < 1:
            raise InvalidInputError(
                f"epochs, restarts and tube_stride must be >= 1, got {self.epochs}, {self.restarts} "
                f"and {self.tube_stride}"
            )
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise InvalidInputError(f"lr must be a finite number > 0, got {self.lr}")
        if self.lr_final is not None and not 0 < self.lr_final <= self.lr:
            raise InvalidInputError(f"need 0 < lr_final <= lr, got lr = {self.lr}, lr_final = {self.lr_final}")
        if self.adam_dtype not in ("float32", "float64"):
            raise InvalidInputError(f"adam_dtype must be 'float32' or 'float64', got {self.adam_dtype!r}")
        if self.nominal not in ("correction", "velocity"):
            raise InvalidInputError(f"nominal must be 'correction' or 'velocity', got {self.nominal!r}")
        if not (
            math.isfinite(self.tube_sigma)
            and self.tube_sigma >= 0
            and math.isfinite(self.tube_rate)
            and self.tube_rate >= 0
        ):
            raise InvalidInputError(
                f"tube_sigma and tube_rate must be finite and >= 0, got {self.tube_sigma} and {self.tube_rate}"
            )
        if not (self.nominal_weight >= 0 and 0 <= self.nominal_fraction <= 1 and self.plateau_rtol >= 0):
            raise InvalidInputError(
                "nominal_weight >= 0, nominal_fraction in [0, 1] and plateau_rtol >= 0 are required"
            )
        return self


class _Best:
    """The lowest Eq. 2 loss seen and a copy of the parameters that gave it."""

    def __init__(self, params: list[torch.nn.Parameter]) -> None:
        self.params = params
        self.loss, self.where = math.inf, ""
        self.state: list[torch.Tensor] | None = None

    def offer(self, loss: float, where: str) -> None:
        if loss < self.loss:
            self.loss, self.where = loss, where
            self.state = [p.detach().clone() for p in self.params]

    def restore(self) -> None:
        if self.state is not None:
            _load(self.params, self.state)


def _load(params: list[torch.nn.Parameter], state: list[torch.Tensor]) -> None:
    """Copy the saved tensors ``state`` into ``params``, in place."""
    with torch.no_grad():
        for p, saved in zip(params, state):
            p.copy_(saved)


def _losses(
    model: StableDynamics, x: torch.Tensor, v: torch.Tensor, beta: float, nominal: str = "correction"
) -> tuple[torch.Tensor, float]:
    """The training objective (Eq. 2 plus ``beta`` times the nominal term) and Eq. 2's value."""
    t = model.terms_points(x, create_graph=True, with_vdot=False, track_nominal=True)
    fit = torch.mean((t["f"] - v) ** 2)
    value = float(fit.detach())
    if not math.isfinite(value):
        raise TrainingDivergedError(f"training loss became {value}; try a smaller lr or check the data scale")
    if beta > 0:
        if nominal == "velocity":
            return fit + beta * torch.mean((t["o"] - v) ** 2), value
        return fit + beta * torch.mean(((t["f"] - t["o"]) ** 2).sum(-1)), value  # the correction Eq. 5 applies
    return fit, value


def _adam_stage(
    model: StableDynamics,
    x,
    v,
    s: TrainSettings,
    epochs: int,
    best: _Best,
    history: list[float],
    bar: Progress,
    label: str,
) -> dict[str, Any]:
    """Adam with the cosine rate and the nominal term; returns the stage's record."""
    params = list(model.parameters())
    opt = make_adam(params, s.lr)
    nominal_until = (
        s.nominal_fraction * epochs if s.nominal_weight > 0 else 0.0
    )  # no term: the plateau rule applies at once
    stop_epoch = None
    for epoch in range(epochs):
        if s.lr_final is not None:
            _set_lr(opt, s.lr_final + 0.5 * (s.lr - s.lr_final) * (1 + math.cos(math.pi * epoch / max(epochs - 1, 1))))
        beta = s.nominal_weight * max(0.0, 1.0 - epoch / nominal_until) if nominal_until > 0 else 0.0
        opt.zero_grad(set_to_none=True)
        loss, value = _losses(model, x, v, beta, s.nominal)
        loss.backward()
        best.offer(value, f"{label} epoch {epoch}")  # Eq. 2's value, comparable whatever beta is
        opt.step()
        history.append(value)
        bar.update(1, postfix=f"{label}, loss {value:.4g}")
        w = s.plateau_window
        if beta == 0 and w and epoch >= nominal_until + w and _plateaued(history, w, s.plateau_rtol):
            stop_epoch = epoch
            break
    return {"epochs": len(history), "stopped_on_plateau_at": stop_epoch}


def _plateaued(history: list[float], window: int, rtol: float) -> bool:
    """The best loss of the last ``window`` epochs improved on the best before them by less than ``rtol``."""
    before, recent = min(history[:-window]), min(history[-window:])
    return recent > before * (1 - rtol)


def _set_lr(opt: Any, lr: float) -> None:
    if hasattr(opt, "param_groups"):
        for g in opt.param_groups:
            g["lr"] = lr
    else:
        opt.lr = lr


def _polish(
    model: StableDynamics, x, v, iterations: int, best: _Best, history: list[float], bar: Progress | None = None
) -> dict[str, Any]:
    """L-BFGS (strong Wolfe) on Eq. 2's loss; every evaluation is offered to ``best`` and
    counted on ``bar`` (which holds ``iterations`` steps for it: the line search can take a
    few evaluations more, which the bar does not count past its end)."""
    if iterations <= 0:
        return {"iterations": 0, "evaluations": 0}
    opt = torch.optim.LBFGS(
        list(model.parameters()),
        lr=1.0,
        max_iter=iterations,
        history_size=20,
        tolerance_grad=1e-12,
        tolerance_change=1e-14,
        line_search_fn="strong_wolfe",
    )
    evals = [0]

    def closure() -> torch.Tensor:
        opt.zero_grad(set_to_none=True)
        loss, value = _losses(model, x, v, 0.0)
        loss.backward()
        evals[0] += 1
        history.append(value)
        best.offer(value, f"polish evaluation {evals[0]}")
        if bar is not None:
            bar.update(1 if bar.count < bar.total - 1 else 0, postfix=f"L-BFGS, loss {value:.4g}")
        return loss

    with contextlib.suppress(TrainingDivergedError):  # a line-search trial diverged: the best iterate is kept
        opt.step(closure)
    state = opt.state_dict()["state"].get(0, {})
    return {"iterations": int(state.get("n_iter", 0)), "evaluations": evals[0]}


def fit_converged(
    model: StableDynamics,
    positions: Any,
    velocities: Any,
    settings: TrainSettings = TrainSettings(),
    *,
    progress: bool = True,
    seed: int = 0,
) -> FitResult:
    """Train ``model`` (energy and ``o`` together) by the schedule of the module docstring.

    Returns a :class:`~lyapcert.fit.joint.FitResult` whose ``loss_history`` is Eq. 2's loss
    at every Adam epoch and L-BFGS evaluation, and whose ``convergence`` records each stage;
    the model is left at the best iterate.
    """
    s = settings.check()
    x_data, v_data = training_samples(positions, velocities, model.dim, model.dtype)
    x, v = tube_samples(x_data, v_data, s.tube_sigma, s.tube_rate, s.tube_copies, seed=seed, stride=s.tube_stride)
    start = time.perf_counter()
    record: dict[str, Any] = {"settings": dataclasses.asdict(s)}
    total = s.epochs + (s.restarts * s.restart_epochs if s.restarts > 1 else 0) + s.polish_iterations
    with training_loop(), Progress(total, label="fit", enabled=progress) as bar:
        work, record["adam_dtype"] = _adam_model(model, s.adam_dtype)
        try:
            history = _adam_part(work, x, v, s, bar, seed, record)
        except TrainingDivergedError as exc:
            if work is model:
                raise
            # the float32 copy overflowed where float64 does not: the whole Adam stage again in
            # float64 (``model`` still holds its initial weights), and the record says why
            record["adam_dtype"] = f"float64 (the float32 stage diverged: {exc})"
            bar.count = 0
            work = model
            history = _adam_part(model, x, v, s, bar, seed, record)
        if work is not model:  # the best Adam iterate, cast back, is where the float64 polish starts
            model.load_state_dict(work.state_dict())
        best = _Best(list(model.parameters()))
        best.offer(_data_loss(model, x, v), record["adam"]["best_at"])
        t0 = time.perf_counter()
        record["polish"] = _polish(model, x, v, s.polish_iterations, best, history, bar)
        record["polish"]["seconds"] = time.perf_counter() - t0
        bar.update(bar.total - bar.count)  # the bar ends full whatever the line searches took
        best.restore()
    record.update(
        best_loss=best.loss,
        best_at=best.where,
        last_loss=history[-1] if history else math.nan,
        samples=len(x),
        data_loss=_data_loss(model, x_data, v_data),
    )
    return FitResult(history, time.perf_counter() - start, record)


def _adam_part(
    work: StableDynamics,
    x: torch.Tensor,
    v: torch.Tensor,
    s: TrainSettings,
    bar: Progress,
    seed: int,
    record: dict[str, Any],
) -> list[float]:
    """Restarts (if any) and the Adam stage on ``work`` (the samples cast to its dtype); ``work``
    is left at its best iterate and ``record`` gets each stage's record. Returns the history."""
    xw, vw = x.to(work.dtype), v.to(work.dtype)
    if s.restarts > 1:
        record["restarts"] = _restarts(work, xw, vw, s, bar, seed)
    history: list[float] = []
    best = _Best(list(work.parameters()))
    t0 = time.perf_counter()
    record["adam"] = _adam_stage(work, xw, vw, s, s.epochs, best, history, bar, "adam")
    record["adam"]["seconds"] = time.perf_counter() - t0
    record["adam"]["best_loss"], record["adam"]["best_at"] = best.loss, best.where
    bar.update(s.epochs - record["adam"]["epochs"])  # the epochs a plateau stop skipped
    best.restore()
    return history


def _adam_model(model: StableDynamics, adam_dtype: str) -> tuple[StableDynamics, str]:
    """The model the Adam stage trains, and its dtype: a ``float32`` copy of ``model`` when
    ``adam_dtype`` asks for one (the polish then runs on ``model`` itself), else ``model``.
    A model :meth:`~lyapcert.dynamics.StableDynamics.with_dtype` cannot copy (a subclass, an
    unregistered energy) is trained in its own dtype, and the record says why."""
    dtype = getattr(torch, adam_dtype)
    if dtype == model.dtype:
        return model, adam_dtype
    try:
        return model.with_dtype(dtype), adam_dtype
    except MissingCapabilityError:
        return (
            model,
            f"{str(model.dtype).removeprefix('torch.')} (a {type(model).__name__} around "
            f"{type(model.energy).__name__} has no {adam_dtype} copy)",
        )


def _data_loss(model: StableDynamics, x: torch.Tensor, v: torch.Tensor) -> float:
    """Eq. 2's loss on the demonstrations alone (without the tube) at the current parameters."""
    return float(torch.mean((model(x).detach() - v) ** 2))


def _restarts(model: StableDynamics, x, v, s: TrainSettings, bar: Progress, seed: int) -> dict[str, Any]:
    """Short Adam runs from ``s.restarts`` initialisations; ``model`` is left at the best start."""
    inits = []
    for k in range(s.restarts):
        if k:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(10_007 * (seed + 1) + k)
                _reinitialise(model)
        start_state = [p.detach().clone() for p in model.parameters()]
        best = _Best(list(model.parameters()))
        hist: list[float] = []
        _adam_stage(
            model, x, v, dataclasses.replace(s, plateau_window=0), s.restart_epochs, best, hist, bar, f"restart {k}"
        )
        inits.append((best.loss, start_state))
        _load(list(model.parameters()), start_state)  # back to this start's initial weights
    losses = [loss for loss, _ in inits]
    chosen = int(np.argmin(losses))
    _load(list(model.parameters()), inits[chosen][1])
    return {"losses": losses, "chosen": chosen, "epochs_each": s.restart_epochs}


def _reinitialise(model: StableDynamics) -> None:
    """Fresh weights for every parameter of ``model``: PyTorch's default initialisation where a
    submodule has ``reset_parameters``, else a small perturbation of the current value."""
    done: set[int] = set()
    for m in model.modules():
        if m is not model and hasattr(m, "reset_parameters") and isinstance(m, torch.nn.Linear):
            m.reset_parameters()
            done.update(id(p) for p in m.parameters(recurse=False))
    with torch.no_grad():
        for p in model.parameters():
            if id(p) not in done:
                p.add_(0.3 * torch.randn_like(p) * (p.abs().mean() + 0.1))

"""The certificate interface shared by every energy family.

An :class:`Energy` is a candidate Lyapunov function ``V : R^n -> R`` with its minimum at the
target, which lyapcert always places at the origin (the data are shifted so that the target
is 0, see :mod:`lyapcert.data`). The base class does the shared work, as a gpytorch kernel's
base does: it validates inputs once, computes ``gradV`` by autograd, saves and loads, and
exposes the CasADi twin. A family implements only its maths:

* ``_energy(x)``   -- ``V`` in torch, for ``x`` of shape ``(N, n)``, returning ``(N,)``;
* ``_casadi(x)``   -- the same function rebuilt from the current weights as a CasADi
  expression of a column symbol ``x`` (SX or MX) of shape ``(n, 1)``;
* ``properties``   -- a class-level :class:`EnergyProperties` stating what holds *by
  construction* for every value of the weights (tests check every claim);
* ``option_spec``  -- its keyword options, declared once (:mod:`lyapcert.energies.option_spec`);
* capability flags -- ``has_closed_form_grad``, ``has_gradient_norm_bound`` and
  ``fit_methods``, read directly by callers; a call that needs a capability the family does
  not declare raises :class:`~lyapcert.errors.MissingCapabilityError`;
* ``_far_value_and_grad(u, k)`` -- ``V`` and ``gradV`` at ``x = 2^k u`` in scaled arithmetic
  (:mod:`lyapcert.energies.far`), used for the rows with ``max_i |x_i| > far_threshold``,
  where the ordinary formulas would overflow into NaN. A family without one refuses such
  rows with :class:`~lyapcert.errors.InvalidInputError`.

**No NaN at any finite input.** Rows below ``far_threshold`` go through ``_energy`` /
``_energy_and_grad`` unchanged (bit for bit); the far rows through the far form, which gives
``V = +inf`` exactly where ``V`` exceeds the float range and ``gradV`` entries that are finite
or ``+-inf`` with their sign. Far rows carry their ``gradV`` into autograd
(:class:`~lyapcert.energies.far.FarValue`) but no gradient with respect to the weights.
"""

from __future__ import annotations

import dataclasses
import json
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, ClassVar

import casadi as ca
import numpy as np
import torch

from ..atomic import atomic_path
from ..errors import DimensionError, InvalidInputError, MissingCapabilityError, UnknownNameError
from ..model_files import ENERGY_FORMAT as FILE_FORMAT
from ..model_files import check_energy_dict
from .far import FarValue, far_threshold, mul_pow2, scale_rows
from .option_spec import Option, resolve

GRAD_METHODS = ("autograd", "closed_form", "auto")


@dataclasses.dataclass(frozen=True)
class EnergyProperties:
    """What holds for an energy family by construction, for all weights.

    Attributes:
        positive_definite: ``V(0) = 0`` and ``V(x) > 0`` for ``x != 0``.
        radially_unbounded: ``V(x) -> inf`` as ``|x| -> inf``.
        unique_minimum: the target is the only critical point (``gradV(x) != 0`` for
            ``x != 0``), so no spurious minimum or saddle exists.
        radially_increasing: ``t -> V(t d)`` is strictly increasing on ``t > 0`` for every
            unit direction ``d`` (straight rays from the target).
        convex: ``V`` is convex.
        smoothness: one of :data:`SMOOTHNESS` away from the target: ``"C0"`` (continuous and
            piecewise smooth, e.g. through ReLU kinks: ``gradV`` jumps), ``"C1"``, ``"C2"`` or
            ``"Cinf"``. On the class, what holds for *every* value of the options; an
            instance's own (:attr:`Energy.smoothness`) is derived from its options.
        ball_max_on_sphere: ``max_{|x| <= r} V = max_{|x| = r} V`` for every ``r > 0`` (``V`` does not
            decrease along the rays of a map that keeps ``|x|`` and fixes 0; needs ``positive_definite``),
            so :func:`~lyapcert.verify.largest_sublevel` may bound ``V`` on its ball off the target.
    """

    positive_definite: bool
    radially_unbounded: bool
    unique_minimum: bool
    radially_increasing: bool
    convex: bool = False
    smoothness: str = "Cinf"
    ball_max_on_sphere: bool = False

    @classmethod
    def convex_positive_definite(cls, smoothness: str = "Cinf") -> EnergyProperties:
        """The properties of a convex ``V`` with ``V(0) = 0 < V(x)`` for ``x != 0``.

        Convexity and ``V(0) = 0`` give ``gradV(x) . x >= V(x) > 0`` for ``x != 0``, so the
        target is the only critical point and ``t -> V(t d)`` strictly increases on ``t > 0``;
        convexity along rays gives ``V(x) >= |x| min_{|d|=1} V(d)`` for ``|x| >= 1``, a
        positive minimum over the compact sphere, so ``V`` is radially unbounded.
        """
        return cls(True, True, True, True, convex=True, smoothness=smoothness)  # PD, RU, UM, RI

    def __post_init__(self) -> None:
        if self.smoothness not in SMOOTHNESS:
            raise TypeError(f"EnergyProperties: smoothness must be one of {SMOOTHNESS}, got {self.smoothness!r}")
        if self.ball_max_on_sphere and not self.positive_definite:  # V(0) = 0 <= V(z) on the sphere
            raise TypeError("EnergyProperties: ball_max_on_sphere needs positive_definite=True, got False")

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


#: The smoothness classes of :class:`EnergyProperties`, weakest first.
SMOOTHNESS = ("C0", "C1", "C2", "Cinf")


def at_least(smoothness: str, wanted: str) -> bool:
    """Whether the class ``smoothness`` implies ``wanted`` (both in :data:`SMOOTHNESS`)."""
    return SMOOTHNESS.index(smoothness) >= SMOOTHNESS.index(wanted)


class Energy(torch.nn.Module, ABC):
    """Abstract base of every energy family.

    Args:
        dim: state dimension ``n`` (at least 2).
        dtype: parameter dtype; float64 by default, as certificates need it.
        **options: the family's keyword options (``option_spec``). They are validated here,
            recorded as :attr:`config` and set as attributes of the same name (a list of
            widths as a tuple).

    Subclasses call ``super().__init__(dim, **options)`` first, then build parameters.
    """

    #: Registry name of the family, set by :func:`lyapcert.energies.register`.
    family: ClassVar[str] = ""
    #: What holds by construction; every concrete family must declare it.
    properties: ClassVar[EnergyProperties]
    #: The family's argument that the relative guard of Eq. 5 is never active on ``R^n``
    #: (:mod:`lyapcert.verify.globally.families` holds the proofs, keyed by this name): one
    #: of :data:`GLOBAL_ARGUMENTS`, or ``None`` to send the global proof to the general
    #: search. Every concrete family must declare it (no default), checked by
    #: :func:`check_declarations`; the proof re-checks the claim on the object.
    global_argument: ClassVar[str | None]
    #: Whether the family writes ``gradV`` out in closed form (``_energy_and_grad``); the
    #: closed form is differentiable by autograd at first order, which makes training through
    #: ``gradV`` cheaper than autograd's double backward. Tests hold it equal to autograd.
    has_closed_form_grad: ClassVar[bool] = False
    #: How the family can be learned: ``"joint"`` (with ``o``, Eq. 2), ``"energy-first"``
    #: (alignment, then ``o``), ``"convex"`` (an SDP; families in Gram form
    #: ``V = phi(x)^T G phi(x)`` that implement ``gram_features`` and ``set_gram_matrix``).
    fit_methods: ClassVar[tuple[str, ...]] = ("joint", "energy-first")
    #: Whether the family bounds ``|gradV|`` from below in closed form
    #: (:meth:`gradient_norm_lower_bound_casadi`), for the guard test of Eq. 9.
    has_gradient_norm_bound: ClassVar[bool] = False
    #: The family's keyword options, declared once (see :mod:`lyapcert.energies.option_spec`).
    option_spec: ClassVar[tuple[Option, ...]] = ()

    @property
    def far_power(self) -> int:
        """``p`` such that ``V`` and the intermediate quantities of ``gradV`` grow at most like
        ``|x|^p``; it sets :attr:`far_threshold` (a family may compute it from its options, or
        set it as a class attribute). 2 unless the family says otherwise."""
        return 2

    def __init__(self, dim: int, *, dtype: torch.dtype = torch.float64, **options: Any) -> None:
        super().__init__()
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 2:
            raise DimensionError(f"dim must be an integer >= 2, got {dim!r}")
        if dtype not in (torch.float32, torch.float64):
            raise InvalidInputError(f"dtype must be torch.float64 or torch.float32, got {dtype}")
        self.dim = int(dim)
        self._dtype = dtype
        self._config = resolve(self.option_spec, self.family or type(self).__name__, options, self.dim)
        for name, value in self._config.items():
            setattr(self, name, tuple(value) if isinstance(value, list) else value)

    def __setattr__(self, name: str, value: Any) -> None:
        """Options are fixed at construction: what the energy computes, its recorded ``config``
        (saved and hashed, :mod:`lyapcert.fingerprint`) and the proofs "by construction" rest
        on the values validated then (NEUM's ``alpha = 0`` voids radial unboundedness; a new
        ``hidden`` would not rebuild the networks)."""
        if name in self.__dict__.get("_config", ()) and name in self.__dict__:
            raise InvalidInputError(
                f"option {name!r} of {self.family or type(self).__name__!r} is fixed at construction (the energy, its "
                f"saved config and its proofs rest on it); build a new one: make({self.family!r}, {self.dim}, "
                f"**{{**energy.config, {name!r}: {value!r}}})"
            )
        super().__setattr__(name, value)

    # ------------------------------------------------------------------ config / io
    @property
    def config(self) -> dict[str, Any]:
        """The keyword options that rebuild this energy with ``make(family, dim, **config)``."""
        return dict(self._config)

    @property
    def dtype(self) -> torch.dtype:
        return self._dtype

    @property
    def smoothness(self) -> str:
        """The smoothness of what this energy computes, away from the target (one of
        :data:`SMOOTHNESS`): derived from its options by the family (:meth:`_smoothness`, e.g.
        REF with ``activation="relu"`` is only ``"C0"``), else the family's declaration
        ``properties.smoothness``. The certifiers read this, never the class's claim alone:
        Eq. 9, the projected field's continuity and Lyapunov's theorem need ``"C1"``."""
        own = self._smoothness()
        return type(self).properties.smoothness if own is None else own

    def _smoothness(self) -> str | None:
        """A family whose smoothness depends on its options returns it here (None: the
        class declaration holds for every option)."""
        return None

    def to_file_dict(self) -> dict[str, Any]:
        """A ``torch.load(weights_only=True)``-safe dict holding family, config and weights."""
        return {
            "format": FILE_FORMAT,
            "family": self.family,
            "dim": self.dim,
            "dtype": str(self._dtype).removeprefix("torch."),
            "config_json": json.dumps(self._config, sort_keys=True),
            "state_dict": {k: v.detach().clone() for k, v in self.state_dict().items()},
        }

    def save(self, path: str | Path) -> Path:
        """Save weights and config to ``path`` (a torch file, written atomically); see :func:`load_energy`."""
        path = Path(path)
        with atomic_path(path) as tmp:
            torch.save(self.to_file_dict(), tmp)
        return path

    # ------------------------------------------------------------------ validation
    def as_points(self, x: Any) -> tuple[torch.Tensor, tuple[int, ...]]:
        """Check ``x`` once: returns it flattened to ``(N, n)`` plus the batch shape."""
        if isinstance(x, torch.Tensor):
            if not torch.is_floating_point(x):
                raise InvalidInputError(
                    f"{type(self).__name__} expects a floating tensor of dtype {self._dtype}, got dtype {x.dtype}"
                )
            if x.dtype != self._dtype:
                raise InvalidInputError(
                    f"{type(self).__name__} has dtype {self._dtype} but the input has dtype {x.dtype}; "
                    f"convert the input (x.to({self._dtype})) or the model (model.to({x.dtype}))"
                )
        else:
            try:
                arr = np.asarray(x, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(
                    f"expected an array of shape (..., {self.dim}), got {type(x).__name__}"
                ) from exc
            x = torch.as_tensor(arr, dtype=self._dtype)
        if x.ndim == 0 or x.shape[-1] != self.dim:
            raise DimensionError(
                f"{type(self).__name__} of dimension {self.dim} expects shape (..., {self.dim}), got {tuple(x.shape)}"
            )
        if not bool(torch.isfinite(x).all()):
            bad = int((~torch.isfinite(x)).sum())
            raise InvalidInputError(f"input contains {bad} non-finite entr{'y' if bad == 1 else 'ies'} (NaN or inf)")
        batch = tuple(x.shape[:-1])
        return x.reshape(-1, self.dim), batch

    # ------------------------------------------------------------------ public maths
    def forward(self, x: Any) -> torch.Tensor:
        """``V(x)`` for ``x`` of shape ``(..., n)``; returns shape ``(...)``."""
        flat, batch = self.as_points(x)
        return self._value(flat).reshape(batch)

    def grad(self, x: Any, create_graph: bool = False, method: str = "autograd") -> torch.Tensor:
        """``dV/dx``, shape ``(..., n)``; by autograd unless ``method`` says otherwise.

        Args:
            create_graph: keep the graph so that the gradient can itself be differentiated
                (training through ``gradV``, as the projected field of Eq. 5 requires).
            method: ``"autograd"``, ``"closed_form"`` (families with
                ``has_closed_form_grad``) or ``"auto"`` (closed form where available).
        """
        return self.value_and_grad(x, create_graph=create_graph, method=method)[1]

    def value_and_grad(
        self, x: Any, create_graph: bool = False, method: str = "autograd"
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(V(x), dV/dx)`` computed with one forward pass (see :meth:`grad`)."""
        flat, batch = self.as_points(x)
        return self.value_and_grad_points(flat, create_graph=create_graph, batch=batch, method=method)

    def value_and_grad_points(
        self,
        flat: torch.Tensor,
        create_graph: bool,
        batch: tuple[int, ...] | None = None,
        method: str = "autograd",
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(V, gradV)`` on already-validated ``(N, n)`` input (for callers that validated)."""
        if method not in GRAD_METHODS:
            raise UnknownNameError(f"unknown gradient method {method!r}; expected one of {GRAD_METHODS}")
        if method == "closed_form" and not self.has_closed_form_grad:
            raise MissingCapabilityError(
                f"{type(self).__name__} has no closed-form gradient (has_closed_form_grad is False); "
                "use method='autograd' or 'auto'"
            )
        if method != "autograd" and self.has_closed_form_grad:
            with torch.set_grad_enabled(create_graph):
                v, g = self._value_and_grad_closed(flat)
            if batch is not None:
                v, g = v.reshape(batch), g.reshape(*batch, self.dim)
            return v, g
        with torch.enable_grad():
            xg = flat if (flat.requires_grad and create_graph) else flat.detach().requires_grad_(True)
            v = self._value(xg)
            (g,) = torch.autograd.grad(v.sum(), xg, create_graph=create_graph)
        if not create_graph:
            v, g = v.detach(), g.detach()
        if batch is not None:
            v, g = v.reshape(batch), g.reshape(*batch, self.dim)
        return v, g

    # ------------------------------------------------------------------ far from the target
    @property
    def far_threshold(self) -> float:
        """``max_i |x_i|`` beyond which a row is evaluated by the far form (``2^(768 / far_power)``
        in float64, :func:`lyapcert.energies.far.far_threshold`); at or below it, by the
        family's ordinary formulas."""
        return far_threshold(self._dtype, self.far_power)

    def far_value_and_grad(self, x: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """``(V(x), gradV(x))`` by the family's scaled far form at any non-zero ``x``, the form
        :meth:`forward` and :meth:`value_and_grad` use beyond :attr:`far_threshold` (no graph).
        It equals the ordinary formulas up to rounding wherever both are finite."""
        flat, batch = self.as_points(x)
        zero = (flat == 0).all(-1)
        if bool(zero.any()):
            raise InvalidInputError(
                f"far_value_and_grad expected points other than the target x = 0, got {int(zero.sum())} zero row(s)"
            )
        with torch.no_grad():
            v, g = self._far_value_and_grad(*scale_rows(flat))
        return v.reshape(batch), g.reshape(*batch, self.dim)

    def _far_rows(self, x: torch.Tensor) -> torch.Tensor | None:
        """The mask of rows with ``max_i |x_i| > far_threshold``, or ``None`` if there is none."""
        far = x.detach().abs().amax(-1) > self.far_threshold
        return far if bool(far.any()) else None

    def _far_parts(self, x: torch.Tensor, far: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(V, gradV)`` by the far form on the rows ``far``, 0 on the others; no graph."""
        with torch.no_grad():
            v_far, g_far = self._far_value_and_grad(*scale_rows(x.detach()[far]))
            v = torch.zeros(x.shape[0], dtype=x.dtype, device=x.device)
            g = torch.zeros(x.shape, dtype=x.dtype, device=x.device)
            v[far], g[far] = v_far, g_far
        return v, g

    def _near(self, x: torch.Tensor, far: torch.Tensor) -> torch.Tensor:
        """``x`` with its far rows replaced by the target, for the ordinary formulas."""
        return torch.where(far.unsqueeze(-1), torch.zeros_like(x), x)

    def _value(self, x: torch.Tensor) -> torch.Tensor:
        """``V`` on validated ``(N, n)`` input: ordinary rows by ``_energy``, far rows by the far form."""
        far = self._far_rows(x)
        if far is None:
            return self._energy(x)
        v_far, g_far = self._far_parts(x, far)
        return torch.where(far, FarValue.apply(x, v_far, g_far), self._energy(self._near(x, far)))

    def _value_and_grad_closed(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(V, gradV)`` in closed form: ordinary rows by ``_energy_and_grad``, far rows by the far form."""
        far = self._far_rows(x)
        if far is None:
            return self._energy_and_grad(x)
        v_far, g_far = self._far_parts(x, far)
        v, g = self._energy_and_grad(self._near(x, far))
        return torch.where(far, v_far, v), torch.where(far.unsqueeze(-1), g_far, g)

    def _far_value_and_grad(self, u: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(V, gradV)`` at ``x = 2^k u`` (``u`` of shape ``(N, n)`` with ``1/2 <= max_i |u_i| < 1``,
        ``k`` int64 of shape ``(N,)``), never NaN. A family without a far form refuses."""
        worst = float(mul_pow2(u.abs().amax(-1), k).max())
        raise InvalidInputError(
            f"{type(self).__name__} evaluates V only where max_i |x_i| <= {self.far_threshold:.6g} "
            f"(it has no scaled far form); expected such a point, got max_i |x_i| = {worst:.6g}"
        )

    def to_casadi(self, x: Any) -> Any:
        """``V`` as a CasADi expression of the column symbol ``x`` (SX or MX, shape ``(n, 1)``).

        Built from the current weights as constants; no ``casadi.Callback``. The gradient is
        ``casadi.gradient(V, x)``.
        """
        shape = tuple(x.shape)
        if shape not in ((self.dim, 1),):
            raise DimensionError(f"to_casadi expects a column symbol of shape ({self.dim}, 1), got {shape}")
        return self._casadi(x)

    def casadi_function(self, symbol: str = "SX") -> Any:
        """A ``casadi.Function('V', [x], [V, gradV])`` built from :meth:`to_casadi`."""
        x = getattr(ca, symbol).sym("x", self.dim, 1)
        v = self.to_casadi(x)
        return ca.Function("V", [x], [v, ca.gradient(v, x)], ["x"], ["V", "gradV"])

    # ------------------------------------------------------------------ family hooks
    @abstractmethod
    def _energy(self, x: torch.Tensor) -> torch.Tensor:
        """``V`` on validated input of shape ``(N, n)``; returns ``(N,)``."""

    @abstractmethod
    def _casadi(self, x: Any) -> Any:
        """``V`` as a CasADi expression of a validated ``(n, 1)`` symbol."""

    def gram_features(self, x: torch.Tensor) -> torch.Tensor:
        """``phi(x)`` of shape ``(N, k)`` for families in Gram form ``V = phi^T G phi``
        (those with ``"convex"`` in ``fit_methods``)."""
        raise MissingCapabilityError(self._not_gram_form())

    def set_gram_matrix(self, G: np.ndarray) -> None:
        """Set the weights so that ``V = phi^T G phi`` (Gram-form families only)."""
        raise MissingCapabilityError(self._not_gram_form())

    def _not_gram_form(self) -> str:
        return f"{type(self).__name__} is not in Gram form ('convex' is not in its fit methods {self.fit_methods})"

    def gradient_norm_lower_bound_casadi(self, x: Any) -> tuple[Any, Any]:
        """``(lb, cond)``: CasADi expressions of the column ``x`` with ``|gradV(x)| >= lb(x)``
        wherever ``cond(x) >= 0``, used by :func:`lyapcert.verify.certify` for the
        ``|gradV|^2 > guard`` test of Eq. 9 in place of the looser enclosure of the gradient
        graph. Only for families with ``has_gradient_norm_bound``; the others raise
        :class:`~lyapcert.errors.MissingCapabilityError`.
        """
        if not self.has_gradient_norm_bound:
            raise MissingCapabilityError(
                f"{type(self).__name__} declares no structural lower bound on |gradV| "
                "(has_gradient_norm_bound is False); bound the gradient's enclosure instead"
            )
        return self._gradient_norm_lower_bound(x)

    def _gradient_norm_lower_bound(self, x: Any) -> tuple[Any, Any]:
        """The bound of :meth:`gradient_norm_lower_bound_casadi`; by default the convex one.

        For a convex ``V`` with ``V(0) = 0``, convexity gives ``V(0) >= V(x) + gradV(x) . (0 - x)``,
        i.e. ``gradV(x) . x >= V(x)``, so ``|gradV(x)| >= V(x) / |x|`` everywhere (``cond = 1``).
        :func:`check_declarations` admits this default only for families declared convex and
        positive definite; others with the flag override it (REF, from Eq. 24).
        """
        cond = ca.DM(-1.0) if self.float64_construction_issues() else ca.DM(1.0)  # convex only if its matrices are
        return self.to_casadi(x) / ca.sqrt(ca.dot(x, x)), cond

    def guard_ratio_lower_bound_casadi(self, x: Any) -> tuple[Any, Any] | None:
        """``(q, cond)``: CasADi expressions of the column ``x`` with

            |gradV(x)|^2 |x|^2 >= q(x) V(x)^2   wherever cond(x) >= 0,

        or ``None`` where the family declares no such bound. On the Eq. 9 route with the relative
        guard ``G = gamma V^2 / |x|^2`` (:mod:`lyapcert.dynamics`) this proves ``|gradV|^2 > G``
        on a box where ``V > 0``, ``cond >= 0`` and ``q > gamma``: the ratio holds ``V`` on both
        sides, so the looseness of ``V``'s enclosure cancels instead of entering twice (once in
        ``lb``, once in the guard's upper bound, as with :meth:`gradient_norm_lower_bound_casadi`).
        Only for families with ``has_gradient_norm_bound``; the ratio is what the structural
        bound ``|gradV| >= lb`` becomes when ``lb`` is ``V / |x|`` times a factor that does not
        involve ``V`` (:meth:`_guard_ratio_lower_bound`).
        """
        if not self.has_gradient_norm_bound:
            return None
        return self._guard_ratio_lower_bound(x)

    def _guard_ratio_lower_bound(self, x: Any) -> tuple[Any, Any] | None:
        """The bound of :meth:`guard_ratio_lower_bound_casadi`; by default the convex one.

        Convexity and ``V(0) = 0`` give ``|gradV(x)| |x| >= gradV(x) . x >= V(x) >= 0`` (see
        :meth:`_gradient_norm_lower_bound`), so ``|gradV|^2 |x|^2 >= V^2``: ``q = 1``, for a family
        declared convex and positive definite; any other has none (``None``) unless it writes
        its own (REF).
        """
        if not (self.properties.convex and self.properties.positive_definite):
            return None
        cond = ca.DM(-1.0) if self.float64_construction_issues() else ca.DM(1.0)
        return ca.DM(1.0), cond

    def float64_construction_issues(self) -> list[str]:
        """What breaks, in the float64 numbers this energy computes with, a property it declares
        by construction; empty when nothing does. The claims are about real arithmetic on the
        family's formulas (``P = L L^T + eps I`` is positive definite for every ``L``), but the
        energy and its CasADi twin use the float64 rounding of ``P``, which can be singular or
        indefinite (``L`` of size ``1e8`` makes ``eps = 1e-3`` vanish in ``L L^T``). Families
        whose claims rest on such a matrix override this (:func:`definiteness_issue`); a
        verifier reports a "by construction" property as proved only when this is empty."""
        return []

    def _energy_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(V, gradV)`` in closed form; only for families with ``has_closed_form_grad``."""
        raise MissingCapabilityError(f"{type(self).__name__} has no closed-form gradient")

    def extra_repr(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self._config.items())
        return f"dim={self.dim}" + (f", {opts}" if opts else "")


#: The global arguments a family may declare (``global_argument``): ``"convex"`` (convex and
#: ``V(0) = 0`` give ``gradV . x >= V``), ``"ref_rotation"`` (REF's structural gradient bound
#: and its rotation networks), ``"neum_rays"`` (NEUM along rays).
GLOBAL_ARGUMENTS = ("convex", "ref_rotation", "neum_rays")


def check_declarations(cls: type[Energy]) -> None:
    """Raise ``TypeError`` unless a family's declarations agree with what it implements.

    It must declare ``properties``; its options must not shadow an attribute of
    :class:`Energy`; ``has_closed_form_grad`` must hold exactly when it writes
    ``_energy_and_grad``, ``"convex"`` must be in ``fit_methods`` exactly when it writes the
    Gram-form pair ``gram_features`` / ``set_gram_matrix``; and ``has_gradient_norm_bound``
    must hold exactly when it writes its own bound or is convex and positive definite (where
    the default bound holds).
    """
    if not isinstance(getattr(cls, "properties", None), EnergyProperties):
        raise TypeError(f"{cls.__name__} must declare class-level `properties`")
    _check_global_argument(cls)
    names = [opt.name for opt in cls.option_spec]
    clash = sorted(n for n in names if hasattr(Energy, n) or n in ("dim", "dtype") or names.count(n) > 1)
    if clash:
        raise TypeError(f"{cls.__name__} declares option(s) {clash} twice or over an attribute of Energy")

    def writes(*hooks: str) -> bool:
        return all(getattr(cls, h) is not getattr(Energy, h) for h in hooks)

    convex_pd = cls.properties.convex and cls.properties.positive_definite
    checks = {
        "has_closed_form_grad": (cls.has_closed_form_grad, writes("_energy_and_grad")),
        "'convex' in fit_methods": ("convex" in cls.fit_methods, writes("gram_features", "set_gram_matrix")),
        "has_gradient_norm_bound": (cls.has_gradient_norm_bound, writes("_gradient_norm_lower_bound") or convex_pd),
    }
    for flag, (declared, implemented) in checks.items():
        if declared != implemented:
            raise TypeError(
                f"{cls.__name__}: {flag} is {declared}, but the family "
                f"{'does not implement' if declared else 'implements'} that capability"
            )


def _check_global_argument(cls: type[Energy]) -> None:
    """``global_argument`` declared, known, and ``"convex"`` only for a convex, positive definite family."""
    if not hasattr(cls, "global_argument"):
        raise TypeError(
            f"{cls.__name__} must declare class-level `global_argument`: one of {GLOBAL_ARGUMENTS}, "
            "or None for the general search of certify_global"
        )
    arg = cls.global_argument
    if arg is not None and arg not in GLOBAL_ARGUMENTS:
        raise TypeError(f"{cls.__name__}: global_argument is {arg!r}; expected one of {GLOBAL_ARGUMENTS} or None")
    if arg == "convex" and not (cls.properties.convex and cls.properties.positive_definite):
        raise TypeError(
            f"{cls.__name__}: global_argument is 'convex', but the family does not declare itself "
            "convex and positive definite (its properties)"
        )


def numpy_weights(t: torch.Tensor) -> np.ndarray:
    """A float64 NumPy copy of a tensor, for building CasADi constants."""
    return t.detach().cpu().to(torch.float64).numpy().copy()


#: Margin of :func:`definiteness_issue` in units of ``u |M|_F`` (times ``(n + 1)^2``): far above
#: the backward error of LAPACK's symmetric eigensolver and of the symmetrisation.
DEFINITENESS_MARGIN = 8.0


def definiteness_issue(name: str, M: torch.Tensor) -> str | None:
    """``None`` if the float64 matrix ``M`` (as the CasADi twin holds it) is positive definite
    with a rounding margin, else a one-line reason. ``x^T M x`` depends only on ``S = (M +
    M^T) / 2``; ``numpy.linalg.eigvalsh(S)`` returns eigenvalues within ``p(n) u |S|_2`` of the
    exact ones (backward stability), so ``lambda_min(S) > 0`` is accepted only when the computed
    one exceeds ``DEFINITENESS_MARGIN (n + 1)^2 u |M|_F``."""
    A = numpy_weights(M)
    if not np.all(np.isfinite(A)):
        return f"{name} has non-finite entries in float64"
    n = A.shape[0]
    lam = float(np.linalg.eigvalsh(0.5 * (A + A.T))[0])
    margin = DEFINITENESS_MARGIN * (n + 1) ** 2 * 2.0**-53 * float(np.linalg.norm(A))
    if lam > margin:
        return None
    return (
        f"{name} is not positive definite in float64 (smallest eigenvalue {lam:.3g}, rounding margin "
        f"{margin:.3g}): the float64 weights lose what holds by construction in real arithmetic"
    )


def gram_factor(G: np.ndarray, eps: float, size: int) -> np.ndarray:
    """``L`` with ``L L^T + eps I = G``: the weights that realise a Gram matrix ``G``.

    Raises :class:`InvalidInputError` unless ``G`` is ``(size, size)`` with eigenvalues above
    ``eps`` (the family's floor).
    """
    G = np.asarray(G, dtype=np.float64)
    if G.shape != (size, size):
        raise DimensionError(f"expected a ({size}, {size}) Gram matrix, got {G.shape}")
    sym = 0.5 * (G + G.T)
    try:
        return np.linalg.cholesky(sym - eps * np.eye(size))
    except np.linalg.LinAlgError:
        low = float(np.linalg.eigvalsh(sym).min())
        raise InvalidInputError(
            f"the Gram matrix must have eigenvalues > eps = {eps}; its smallest is {low:.3g}"
        ) from None


def check_file_dict(obj: Any, path: Path | str) -> dict[str, Any]:
    """Validate the dict read from an energy file (:func:`lyapcert.model_files.check_energy_dict`,
    the one validator of model and energy files); returns ``obj``. The entries and their types
    are :data:`FILE_ENTRIES` (:data:`lyapcert.model_files.ENERGY_ENTRIES`)."""
    check_energy_dict(obj, path)
    return obj

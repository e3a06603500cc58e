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

import inspect
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import torch

from .atomic import atomic_path
from .energies import Energy, from_file_dict, make
from .energies import family as energy_family
from .energies import names as energy_names
from .energies import options as energy_options
from .energies.base import numpy_weights
from .errors import InvalidInputError, LyapcertError, MissingCapabilityError, UnknownNameError
from .model_files import MODEL_FORMAT as FILE_FORMAT
from .model_files import inconsistent, read_model_file
from .nets import MLP, layer_shapes
from .torch_files import state_dict_diff

RHO_MODES = ("energy", "quadratic")
GUARD_MODES = ("relative", "absolute")
GRAD_METHODS = ("auto", "autograd")
#: Floor on ``|xi|^2`` in ``V / |xi|`` of the relative guard (``V`` vanishes there faster), in
#: float64; a float32 model (the trainer's Adam stage) uses float32's smallest normal number,
#: since 1e-300 rounds to 0 there and ``0 / sqrt(0)`` is NaN at the target.
RADIUS_SQ_FLOOR = 1e-300


def _finite_real(value: Any) -> bool:
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, (bool, np.bool_))
        and math.isfinite(value)
    )


def _choice(key: str, choices: tuple[str, ...]) -> Callable[[Any], str]:
    def check(value: Any) -> str:
        if not isinstance(value, str) or value not in choices:
            raise UnknownNameError(f"unknown {key} {value!r}; expected one of {choices}")
        return value

    return check


def _positive(key: str, why: str, at_most: float = math.inf) -> Callable[[Any], float]:
    def check(value: Any) -> float:
        if not (_finite_real(value) and 0 < value <= at_most):
            span = "> 0" if at_most == math.inf else f"in (0, {at_most:g}]"
            raise InvalidInputError(f"{key} must be {span}{why}, a finite number, got {value!r}")
        return float(value)

    return check


def _flag(key: str) -> Callable[[Any], bool]:
    def check(value: Any) -> bool:
        if isinstance(value, (bool, np.bool_)) or (isinstance(value, (int, np.integer)) and value in (0, 1)):
            return bool(value)
        raise InvalidInputError(f"{key} must be True or False, got {value!r}")

    return check


#: The options of the field that its maths and the proofs about it read, each with its check
#: (which returns the value as ``config`` records it). Keys are the ``config`` keys.
FIELD_OPTIONS: dict[str, Callable[[Any], Any]] = {
    "rho": _choice("rho", RHO_MODES),
    "rho_scale": _positive("rho_scale", " (rho must be positive definite)"),
    "guard": _positive("guard", ""),
    "guard_mode": _choice("guard_mode", GUARD_MODES),
    "gamma": _positive("gamma", "", at_most=1.0),
    "center": _flag("center"),
    "grad_method": _choice("grad_method", GRAD_METHODS),
}


class _FieldOption:
    """An option of :class:`StableDynamics` kept in its ``config`` (what is saved and hashed,
    :mod:`lyapcert.fingerprint`), checked when set *and* when read: a value set after
    construction (``model.guard_mode = "Relative"``, ``model.gamma = 0``) or written into
    ``config`` directly is refused with a one-line error where the field or a proof reads it,
    never read as some other mode."""

    def __init__(self, key: str) -> None:
        self.key, self.check = key, FIELD_OPTIONS[key]

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, objtype: Any = None) -> Any:
        if obj is None:
            return self
        return self.check(obj.config[self.key])

    def __set__(self, obj: Any, value: Any) -> None:
        obj.config[self.key] = self.check(value)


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
        given = {
            "rho": rho,
            "rho_scale": rho_scale,
            "guard": guard,
            "guard_mode": guard_mode,
            "gamma": gamma,
            "center": center,
            "grad_method": grad_method,
        }
        self.energy = energy
        self.dim = energy.dim
        self.config: dict[str, Any] = {"hidden": [int(h) for h in hidden], "activation": activation}
        self.config.update({key: FIELD_OPTIONS[key](value) for key, value in given.items()})
        self.net = MLP(self.dim, self.config["hidden"], self.dim, activation, energy.dtype)

    #: ``"energy"`` or ``"quadratic"`` (``config["rho"]``); these options are validated
    #: properties (:class:`_FieldOption`): setting one checks it and updates ``config``.
    rho_mode = _FieldOption("rho")
    rho_scale = _FieldOption("rho_scale")
    guard = _FieldOption("guard")
    guard_mode = _FieldOption("guard_mode")
    gamma = _FieldOption("gamma")
    center = _FieldOption("center")
    grad_method = _FieldOption("grad_method")

    @property
    def dtype(self) -> torch.dtype:
        return self.energy.dtype

    def with_dtype(self, dtype: torch.dtype) -> StableDynamics:
        """A copy of this model (same energy family, options and weights) in ``dtype``.

        The weights are cast (``float64 -> float32`` rounds them); this model is untouched.
        Only a plain :class:`StableDynamics` around a registered energy family can be copied
        this way (a subclass may carry state its constructor does not rebuild).

        Raises:
            MissingCapabilityError: the model is a subclass of :class:`StableDynamics` or its
                energy is not a registered family.
        """
        name = getattr(self.energy, "family", None)
        if (
            type(self) is not StableDynamics
            or name not in energy_names()
            or type(self.energy) is not energy_family(name)
        ):
            raise MissingCapabilityError(
                f"with_dtype copies a plain StableDynamics around a registered energy family; got "
                f"{type(self).__name__} around {type(self.energy).__name__}"
            )
        twin = StableDynamics(make(name, self.dim, dtype=dtype, **self.energy.config), **self.config)
        twin.load_state_dict(self.state_dict())  # copy_ casts each tensor to the twin's dtype
        return twin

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
        floor = RADIUS_SQ_FLOOR if x.dtype == torch.float64 else torch.finfo(x.dtype).tiny
        q = v / torch.sqrt(torch.clamp((x * x).sum(-1), min=floor))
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
        """Save energy and field weights plus configs; ``extra`` is JSON metadata (e.g. data scale).
        Written atomically (:func:`lyapcert.atomic.atomic_path`): the old file or the whole new one."""
        path = Path(path)
        with atomic_path(path) as tmp:
            torch.save(self.to_file_dict(extra), tmp)
        return path


#: What :func:`load_model` turns into a :class:`ModelFileError` when rebuilding from a file.
_REBUILD_ERRORS = (LyapcertError, TypeError, ValueError, RuntimeError)


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` with its whitespace (newlines, tabs) collapsed."""
    return " ".join(str(exc).split())


def _energy_mismatch(entry: dict[str, Any], config: dict[str, Any], exc: BaseException) -> str:
    """Why :func:`from_file_dict` could not rebuild the energy ``entry`` (without torch's wording)."""
    name, dim = entry["family"], entry["dim"]
    try:
        fresh = make(name, dim, dtype=getattr(torch, entry["dtype"]), **config)
    except _REBUILD_ERRORS as build:
        return (
            f"its energy cannot be rebuilt as family {name!r} in dimension {dim} from its saved options: "
            f"{_one_line(build)}"
        )
    diff = state_dict_diff(fresh.state_dict(), entry["state_dict"])
    if diff:
        return (
            f"its saved energy weights do not fit family {name!r} in dimension {dim} with its saved options "
            f"{config}: {diff}"
        )
    return f"its energy (family {name!r}, dimension {dim}) cannot be restored: {_one_line(exc)}"


def _model_energy(entry: dict[str, Any], path: Path) -> Energy:
    """The energy of a model file, rebuilt by :func:`from_file_dict` after checking that its
    family exists and declares every saved option."""
    name = entry["family"]
    config = json.loads(entry["config_json"])  # checked by read_model_file
    if name not in energy_names():
        raise inconsistent(path, f"its energy family {name!r} is not a registered family {sorted(energy_names())}")
    declared = sorted(energy_options(name))
    unknown = sorted(set(config) - set(declared))
    if unknown:
        raise inconsistent(
            path,
            f"its energy is saved as family {name!r}, whose options are {declared}, but its saved options "
            f"include {unknown} (the family or its options were edited, or the family changed since the file was "
            "written)",
        )
    try:
        return from_file_dict(entry, path)
    except _REBUILD_ERRORS as exc:
        raise inconsistent(path, _energy_mismatch(entry, config, exc)) from None


def _field_size_matches(config: dict[str, Any], dim: int, net_sd: dict[str, torch.Tensor], path: Path) -> None:
    """ModelFileError unless the ``hidden`` widths of ``config`` give a network of as many
    weights as ``net_sd`` holds (checked before building it, so an edited width cannot
    allocate a huge network)."""
    hidden = config.get("hidden", list(inspect.signature(StableDynamics).parameters["hidden"].default))
    if not isinstance(hidden, list) or not all(
        isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in hidden
    ):
        raise inconsistent(path, f"its field config has hidden {hidden!r}, expected a list of positive integers")
    implied = sum(a * b + b for a, b in layer_shapes(dim, hidden, dim))
    saved = sum(t.numel() for t in net_sd.values())
    if implied != saved:
        raise inconsistent(
            path,
            f"its field config (dimension {dim}, hidden {hidden}) describes a network of {implied} weights, "
            f"but the file holds {saved}",
        )


def _model_field(energy: Energy, config: dict[str, Any], net_sd: dict[str, torch.Tensor], path: Path) -> StableDynamics:
    """The field around ``energy`` built from its saved ``config`` and weights ``net_sd``."""
    config = {"guard_mode": "absolute", **config}  # files written before the relative guard existed
    allowed = set(inspect.signature(StableDynamics).parameters) - {"energy"}
    unknown = sorted(set(config) - allowed)
    if unknown:
        raise inconsistent(
            path, f"its field config sets unknown option(s) {unknown}; the options are {sorted(allowed)}"
        )
    try:
        model = StableDynamics(energy, **config)
    except _REBUILD_ERRORS as exc:
        raise inconsistent(path, f"its field config is not valid: {_one_line(exc)}") from None
    diff = state_dict_diff(model.net.state_dict(), net_sd)
    if diff:
        raise inconsistent(
            path, f"its saved field-network weights do not fit its config (hidden {config['hidden']}): {diff}"
        )
    model.net.load_state_dict(net_sd)
    return model


def load_model(path: str | Path) -> tuple[StableDynamics, dict[str, Any]]:
    """Load a model saved with :meth:`StableDynamics.save`; returns ``(model, extra)``.

    ``path`` is the file or a run directory holding ``model.pt``. The file is read and checked
    entry by entry before anything is built by :func:`lyapcert.model_files.read_model_file`
    (``torch.load(weights_only=True)``: tensors and plain containers only, nothing else is
    unpickled); then the energy and the field are rebuilt from it.

    Raises:
        ModelFileError: no such file; a file that is not a lyapcert model (empty, truncated,
            random bytes, another zip or torch file); or one that is not consistent (missing
            or mistyped entries, an unknown energy family or options it does not declare,
            weights whose keys or shapes do not fit the saved configuration, non-finite
            weights). The one-line message says what was found.
    """
    path, (entry, config, net_sd, extra) = read_model_file(path)
    _field_size_matches(config, entry["dim"], net_sd, path)
    model = _model_field(_model_energy(entry, path), config, net_sd, path)
    return model, extra

"""REF: the reshaped energy function (paper Eqs. 12-17, Algorithm 1).

``V(xi) = z^T z`` with ``z = f_lambda(y)`` and ``y = f_R(xi)`` (Eq. 12-13): a learned rotation
first, then a radial scaling of a quadratic.

*Rotation* ``f_R`` (Eqs. 16-17, Algorithm 1). For ``i = 1, ..., n-1`` in turn, the pair
``s = (xi_i, xi_{i+1})`` of the *current* vector is replaced by ``k(theta_i, s)`` with

    k(theta, s) = [[cos theta, sin theta], [-sin theta, cos theta]] s,
    theta_i = f_theta_i(r_s),   r_s = s_1^2 + s_2^2,

each ``f_theta_i`` its own small network of one input. Every step preserves ``r_s``, so
``|f_R(xi)| = |xi|``, and it is inverted exactly by undoing the steps in reverse order
(``i = n-1, ..., 1``), rotating each pair by ``-f_theta_i(r_s)`` (the angle is recomputed
from the rotated pair, which has the same ``r_s``). That inverse is :meth:`inverse_rotation`.

*Scaling* ``f_lambda(y) = lambda(y) y`` (Eqs. 14-15) with ``r = |y|``, ``d = y / r`` and

    lambda(y) = omega(d)^T tanh(alpha(d) r + beta(d)),
    omega = exp(N_1(d)),  alpha = exp(N_2(d)),  beta = N_3(d)  (paper)  or softplus(N_3(d)),

so ``V = lambda(y)^2 r^2``. Whether the order is rotation-then-scaling matters: Prop. 1 of the
paper writes ``f_R(f_lambda(xi))``, but a rotation preserves the norm, so in that order
``f_R`` would drop out of ``z^T z`` entirely. lyapcert follows Eqs. 12-13.

**The paper's flaw, and the default fix.** With ``beta`` unconstrained, ``alpha r + beta < 0``
near the target, so ``lambda`` can vanish or turn negative at ``r > 0``. Where ``lambda = 0``
both ``V`` and ``gradV`` vanish away from the target (Propositions 1 and 3 fail, and the
projection of Eq. 5 divides by ~0); where ``lambda < 0`` along a ray, ``V`` can decrease
outward. The default family ``"ref"`` (:class:`ReshapedEnergy`) uses
``beta = softplus(N_3(d))``, which makes ``beta > 0``, hence ``alpha r + beta > 0``,
``tanh(.) > 0`` and ``lambda > 0`` for every ``r >= 0``, and ``d lambda / d r > 0``. Then
``dV/dr = 2 lambda lambda' r^2 + 2 lambda^2 r > 0`` (Eq. 24) for ``r > 0``, which gives
Propositions 1-3, and ``V``'s maximum on a ball ``|xi| <= r`` lies on its sphere: ``V`` does not
decrease along the rays of ``y`` and ``f_R`` is a bijection keeping norms, so ``V(xi) <=
V(f_R^{-1}(r f_R(xi) / |xi|))`` (``properties.ball_max_on_sphere``). The paper-faithful
variant is registered as ``"ref_paper"`` (:class:`PaperReshapedEnergy`) and declares none of
these properties. Both are final classes
over the abstract :class:`ReshapedEnergyBase`; they differ only in the declared
:class:`BetaMap` (``beta`` from ``N_3``, its derivative and its CasADi twin, kept together)
and in their ``properties``.

**Direction at the target.** ``d = y / |y|`` is undefined at ``y = 0``. lyapcert defines
``d := e_1`` and ``r := 0`` for ``|y| <= tiny`` (default ``1e-100``), through ``where`` on
both branches so that no NaN reaches autograd. Because ``V = lambda^2 r^2`` carries the
factor ``r^2``, ``V(0) = 0`` and ``gradV(0) = 0`` exactly whatever ``d`` is, and near the
target ``V ~ lambda(d, 0)^2 |xi|^2``: ``V`` is C1 at the target (``lambda(d, 0)`` depends on
the direction, so it is not C2 there) and, with a smooth hidden activation
(:data:`SMOOTH_ACTIVATIONS`), C-infinity elsewhere. With ``activation="relu"`` the networks are
piecewise linear, ``theta_i'`` and the direction networks' derivatives jump, and so does
``gradV``: such an energy is only C0 (continuous, piecewise smooth), and says so
(:attr:`~lyapcert.energies.Energy.smoothness`); the family's class-level declaration is C0,
what holds for every activation.

**Far from the target.** Beyond ``far_threshold`` (``max_i |x_i| > 2^(768 / (2n - 1))``, ``2^256``
for ``n = 2``) ``r^2``, the pair radii ``r_s`` and the terms ``theta' |x|^2`` that every
rotation step of the pull-back can multiply the gradient by would overflow; such rows are evaluated
in scaled arithmetic (:meth:`ReshapedEnergyBase._far_value_and_grad`): ``V = +inf`` where
``lambda^2 r^2`` exceeds the float range, ``gradV`` finite or ``+-inf``, never NaN. With an
unbounded rotation activation the angle network itself can overflow there; those points are
refused with :class:`~lyapcert.errors.InvalidInputError`.

**Defaults** (Section IV-A): direction networks with hidden layers 2 x 10; rotation networks
2 x 10; ``terms = 5``. The paper says in one sentence both "the output layer consists of 5
neurons" and "(i.e., m = 2)"; the output width *is* ``m`` by Eq. 15, so lyapcert takes
``m = 5`` (``m = 2`` is the Fig. 5 toy example). Hidden activations are ``tanh`` (the paper
does not say).
"""

from __future__ import annotations

import dataclasses
import math
from abc import abstractmethod
from collections.abc import Callable
from typing import Any, NamedTuple, cast, final

import casadi as ca
import torch

from ..errors import InvalidInputError
from ..nets import ACTIVATIONS, MLP, ParallelMLP, casadi_activation, layer_shapes, softplus
from .base import Energy, EnergyProperties
from .far import clamp_finite, mul_pow2, sum_pow2_parts
from .option_spec import Choice, Integer, Real, Size, Widths
from .registry import register


def _direction_entries(dim: int, config: Any) -> int:
    """The three direction networks ``n -> hidden -> terms`` as evaluated (stacked: their first
    layers side by side, the others block-diagonal, ``9 a b`` for an ``a x b`` layer)."""
    shapes = layer_shapes(dim, config["hidden"], config["terms"])
    return sum((3 if i == 0 else 9) * a * b + 3 * b for i, (a, b) in enumerate(shapes))


def _rotation_entries(dim: int, config: Any) -> int:
    """The ``n - 1`` rotation networks ``1 -> rotation_hidden -> 1``."""
    return (dim - 1) * sum(a * b + b for a, b in layer_shapes(1, config["rotation_hidden"], 1))


#: What ``hidden`` and ``terms`` allocate: the direction networks.
DIRECTION_SIZE = Size(_direction_entries, "the 3 direction networks n -> hidden -> terms, stacked block-diagonally")


@dataclasses.dataclass(frozen=True)
class BetaMap:
    """``beta = b(N_3(d))`` in Eq. 15: the map ``b`` in torch, its derivative ``b'`` (for the
    closed-form gradient) and its CasADi twin, declared together so that they stay in step."""

    value: Callable[[torch.Tensor], torch.Tensor]
    derivative: Callable[[torch.Tensor], torch.Tensor]
    casadi: Callable[[Any], Any]


#: ``beta = softplus(N_3) > 0``: the default REF (``lambda > 0`` for every weight).
SOFTPLUS_BETA = BetaMap(softplus, torch.sigmoid, lambda raw: casadi_activation("softplus", raw))
#: ``beta = N_3``, unconstrained: Eq. 15 as printed.
FREE_BETA = BetaMap(lambda raw: raw, torch.ones_like, lambda raw: raw)


class PairStep(NamedTuple):
    """One step of Algorithm 1: the pair ``s`` before it, ``r_s = |s|^2``, ``cos`` and ``sin``
    of the angle applied, ``theta'(r_s)`` (when the angle function gives it) and the pair
    ``t`` after it."""

    s1: Any
    s2: Any
    rs: Any
    c: Any
    s: Any
    dtheta: Any
    t1: Any
    t2: Any


def rotate_pairs(
    cols: list[Any], angle: Callable[[int, Any], tuple[Any, Any]], trig: Any, inverse: bool = False
) -> list[PairStep]:
    """Algorithm 1 on the coordinates ``cols``, replaced in place; returns the steps in order.

    For ``i = 1, ..., n-1`` the pair ``s = (cols_i, cols_{i+1})`` becomes
    ``k(theta_i, s) = [[c, s], [-s, c]] s`` with ``(theta_i, theta_i') = angle(i, r_s)``;
    ``inverse`` undoes the steps in reverse order, rotating by ``-theta_i``. ``trig`` is the
    namespace of ``cos`` and ``sin`` (``torch`` or ``casadi``), so the same loop serves the
    torch form, the closed-form gradient, the CasADi twin and the gradient bound.
    """
    order = range(len(cols) - 2, -1, -1) if inverse else range(len(cols) - 1)
    steps = []
    for i in order:
        s1, s2 = cols[i], cols[i + 1]
        rs = s1 * s1 + s2 * s2
        theta, dtheta = angle(i, rs)
        c, s = trig.cos(theta), trig.sin(theta)
        if inverse:
            s = -s
        cols[i], cols[i + 1] = c * s1 + s * s2, c * s2 - s * s1
        steps.append(PairStep(s1, s2, rs, c, s, dtheta, cols[i], cols[i + 1]))
    return steps


class ReshapedEnergyBase(Energy):
    """Reshaped energy ``V = |lambda(f_R(xi)) f_R(xi)|^2`` (Eqs. 12-17); :attr:`beta` is left
    to the two final families.

    Args:
        dim: state dimension ``n >= 2`` (``n - 1`` rotation networks).
        hidden: hidden widths of the direction networks ``omega, alpha, beta``.
        terms: ``m``, the number of ``tanh`` terms in ``lambda``.
        rotation_hidden: hidden widths of each rotation-angle network ``f_theta_i``.
        activation: hidden activation of every network.
        tiny: radius below which the direction is defined as ``e_1`` (see module docstring).
        lambda_min: a floor added to ``lambda`` (default 0: Eq. 14 as printed). For the
            default REF (``beta > 0``, so ``lambda >= lambda_min``), ``V >= lambda_min^2 |xi|^2``
            for every weight, which bounds how flat the learned energy can become in any
            direction (``f_R`` keeps the norm).
    """

    option_spec = (
        Widths("hidden", (10, 10), size=DIRECTION_SIZE),
        Integer("terms", 5, minimum=1, size=DIRECTION_SIZE),
        Widths(
            "rotation_hidden",
            (10, 10),
            size=Size(_rotation_entries, "the n-1 rotation networks 1 -> rotation_hidden -> 1"),
        ),
        Choice("activation", "tanh", choices=ACTIVATIONS),
        Real("tiny", 1e-100, above=0, below=1e-10),
        Real("lambda_min", 0.0, at_least=0),
    )
    # the options, set by Energy.__init__ from option_spec (annotated for the type checker)
    hidden: tuple[int, ...]
    terms: int
    rotation_hidden: tuple[int, ...]
    activation: str
    tiny: float
    lambda_min: float
    _e1: torch.Tensor  # a buffer
    has_closed_form_grad = True
    has_gradient_norm_bound = True

    @property
    def far_power(self) -> int:
        """``2n - 1``: each of the ``n - 1`` pull-back steps can multiply ``grad_y V ~ |x|`` by
        ``theta' r_s ~ |x|^2`` (an angle network that does not saturate)."""
        return 2 * self.dim - 1

    def _smoothness(self) -> str:
        """C-infinity away from the target with a smooth activation, C0 with ``relu``."""
        return "Cinf" if self.activation in SMOOTH_ACTIVATIONS else "C0"

    @property
    @abstractmethod
    def beta(self) -> BetaMap:
        """How ``beta`` is obtained from the raw output ``N_3(d)`` (Eq. 15)."""

    def __init__(self, dim: int, **options: Any) -> None:
        super().__init__(dim, **options)
        dim, dtype = self.dim, self.dtype
        self.rotation_nets = torch.nn.ModuleList(
            MLP(1, self.rotation_hidden, 1, self.activation, dtype) for _ in range(dim - 1)
        )
        # Three independent networks omega, alpha, beta of the direction (Eq. 15).
        self.direction_nets = ParallelMLP(3, dim, self.hidden, self.terms, self.activation, dtype)
        e1 = torch.zeros(dim, dtype=dtype)
        e1[0] = 1.0
        self.register_buffer("_e1", e1, persistent=False)

    # ----------------------------------------------------------------- rotation f_R
    def _rotation_net(self, i: int) -> MLP:
        """The angle network ``f_theta_(i+1)`` (a ModuleList is typed as holding Modules)."""
        return cast(MLP, self.rotation_nets[i])

    def rotation(self, x: torch.Tensor) -> torch.Tensor:
        """``y = f_R(x)`` (Algorithm 1) for ``x`` of shape ``(..., n)``."""
        flat, batch = self.as_points(x)
        return self._rotate(flat, inverse=False).reshape(*batch, self.dim)

    def inverse_rotation(self, y: torch.Tensor) -> torch.Tensor:
        """``x = f_R^{-1}(y)``: the steps of Algorithm 1 undone in reverse order."""
        flat, batch = self.as_points(y)
        return self._rotate(flat, inverse=True).reshape(*batch, self.dim)

    def _rotate(self, x: torch.Tensor, inverse: bool) -> torch.Tensor:
        cols = list(x.unbind(-1))
        rotate_pairs(cols, self._angle, torch, inverse)
        return torch.stack(cols, dim=-1)

    def _angle(self, i: int, rs: torch.Tensor) -> tuple[torch.Tensor, None]:
        """``theta_i(r_s)`` in torch, for :func:`rotate_pairs`."""
        return self.rotation_nets[i](rs.unsqueeze(-1)).squeeze(-1), None

    def _angle_and_derivative(self, i: int, rs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(theta_i(r_s), theta_i'(r_s))`` in torch, by forward-mode differentiation."""
        theta, dtheta = self._rotation_net(i).forward_with_derivative(rs.unsqueeze(-1))
        return theta.squeeze(-1), dtheta.squeeze(-1)

    # ----------------------------------------------------------------- scaling f_lambda
    def _polar(self, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(r^2, r, d)`` with the deliberate definition ``d = e_1``, ``r = 0`` at the target."""
        r2 = (y * y).sum(-1)
        # in float32 (the trainer's Adam stage) 1e-100 squared is 0, and powers of 1/r overflow
        # below r ~ 1e-10: there the threshold is float32's smallest normal number ** (1/4)
        tiny = self.tiny if y.dtype == torch.float64 else max(self.tiny, torch.finfo(y.dtype).tiny ** 0.25)
        away = r2 > tiny**2
        inv_r = torch.rsqrt(torch.where(away, r2, torch.ones_like(r2)))
        r = torch.where(away, r2 * inv_r, torch.zeros_like(r2))
        d = torch.where(away.unsqueeze(-1), y * inv_r.unsqueeze(-1), self._e1)
        return r2, r, d

    def scale_factor(self, y: torch.Tensor) -> torch.Tensor:
        """``lambda(y) = omega(d)^T tanh(alpha(d) r + beta(d))`` (Eq. 14), shape ``(...)``."""
        flat, batch = self.as_points(y)
        _, r, d = self._polar(flat)
        return self._lambda(r, d).reshape(batch)

    def _lambda(self, r: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        raw = self.direction_nets(d)
        omega, alpha, beta = torch.exp(raw[0]), torch.exp(raw[1]), self.beta.value(raw[2])
        return (omega * torch.tanh(alpha * r.unsqueeze(-1) + beta)).sum(-1) + self.lambda_min

    def energy_of_y(self, y: torch.Tensor) -> torch.Tensor:
        """``V`` as a function of ``y = f_R(xi)``: ``lambda(y)^2 |y|^2`` (Eq. 23), shape ``(...)``."""
        flat, batch = self.as_points(y)
        return self._energy_of_y(flat).reshape(batch)

    def _energy_of_y(self, y: torch.Tensor) -> torch.Tensor:
        r2, r, d = self._polar(y)
        lam = self._lambda(r, d)
        return lam * lam * r2

    def _energy(self, x: torch.Tensor) -> torch.Tensor:
        return self._energy_of_y(self._rotate(x, inverse=False))

    def _energy_and_grad(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(V, gradV)`` with the gradient written out (the chain rule of Eqs. 19-24).

        With ``y = f_R(x)``, ``r = |y|``, ``d = y / r``, ``u = alpha r + beta``:

            grad_y V = 2 lambda r [ r lambda_r d + g_d - (g_d . d) d ] + 2 lambda^2 y,

        where ``lambda_r = sum omega alpha sech^2(u)`` and ``g_d`` is the gradient of
        ``lambda`` with respect to the direction networks' input (a hand-written backward
        pass). ``grad_x V = J_R^T grad_y V`` is pulled back through the rotations in reverse
        order, using for a pair step ``t = k(theta(r_s), s)``

            J^T p = [[c, -s], [s, c]] p + 2 theta'(r_s) (p_1 t_2 - p_2 t_1) s.
        """
        cols = list(x.unbind(-1))
        steps = rotate_pairs(cols, self._angle_and_derivative, torch)
        y = torch.stack(cols, dim=-1)
        r2, r, d = self._polar(y)
        lam, radial, rr = self._scaling_terms(r, d)
        lam1 = lam.unsqueeze(-1)
        gy = 2 * lam1 * rr * radial + 2 * lam1 * lam1 * y
        p = list(gy.unbind(-1))
        for i in range(self.dim - 2, -1, -1):
            step = steps[i]
            p1, p2 = p[i], p[i + 1]
            w2 = 2 * step.dtheta * (p1 * step.t2 - p2 * step.t1)
            p[i] = step.c * p1 - step.s * p2 + w2 * step.s1
            p[i + 1] = step.s * p1 + step.c * p2 + w2 * step.s2
        return lam * lam * r2, torch.stack(p, dim=-1)

    def _scaling_terms(self, r: torch.Tensor, d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(lambda, radial, r[:, None])`` at radius ``r`` and direction ``d``, with
        ``radial = r lambda_r d + g_d - (g_d . d) d``, so that ``grad_y V = 2 lambda r radial +
        2 lambda^2 y`` (see :meth:`_energy_and_grad`)."""
        raw, vjp = self.direction_nets.forward_with_vjp(d)
        omega, alpha = torch.exp(raw[:2]).unbind(0)
        rr = r.unsqueeze(-1)
        th = torch.tanh(torch.addcmul(self.beta.value(raw[2]), alpha, rr))
        w = omega * (1 - th * th)
        omega_th, w_alpha = omega * th, w * alpha
        lam = omega_th.sum(-1) + self.lambda_min
        lam_r = w_alpha.sum(-1)
        g_d = vjp((omega_th, w_alpha * rr, w * self.beta.derivative(raw[2])))
        return lam, (r * lam_r).unsqueeze(-1) * d + g_d - (g_d * d).sum(-1, keepdim=True) * d, rr

    # ----------------------------------------------------------------- far from the target
    def _far_value_and_grad(self, u: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """At ``x = 2^k u``. The rotations keep norms, so ``y = 2^k yt`` with ``yt`` the steps of
        Algorithm 1 applied to ``u``, each angle taken at the true ``r_s = 2^(2k) |s_u|^2``
        (:meth:`_far_angle`). With ``rho = |yt|``, ``d = yt / rho`` and ``r = 2^k rho`` (clamped
        to the float range, where ``tanh(alpha r + beta)`` is saturated):

            V = 2^(2k) lambda^2 rho^2,    grad_y V = 2^k (2 lambda rho radial + 2 lambda^2 yt),

        pulled back through the rotations by :meth:`_far_pull_back`.
        """
        cols = list(u.unbind(-1))
        steps = rotate_pairs(cols, self._far_angle(k), torch)
        yt = torch.stack(cols, dim=-1)
        rho2 = (yt * yt).sum(-1)
        rho = torch.sqrt(rho2)
        lam, radial, _ = self._scaling_terms(clamp_finite(mul_pow2(rho, k)), yt / rho.unsqueeze(-1))
        lam1 = lam.unsqueeze(-1)
        gy = 2 * lam1 * rho.unsqueeze(-1) * radial + 2 * lam1 * lam1 * yt
        m, e = self._far_pull_back(steps, gy, k.unsqueeze(-1))
        return mul_pow2(lam * lam * rho2, 2 * k), mul_pow2(m, e)

    def _far_angle(self, k: torch.Tensor) -> Callable[[int, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]:
        """The angle function of :func:`rotate_pairs` on scaled pairs: ``(theta_i, theta_i')`` at
        ``r_s = 2^(2k) rs_u``, clamped to ``finfo.max``. A bounded activation (``tanh``,
        ``sigmoid``) saturates there; an unbounded one can overflow, and then the rotated
        direction, hence ``V``, is not defined in float: such a point is refused."""

        def angle(i: int, rs_u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            theta, dtheta = self._angle_and_derivative(i, clamp_finite(mul_pow2(rs_u, 2 * k)))
            bad = ~(torch.isfinite(theta) & torch.isfinite(dtheta))
            if bool(bad.any()):
                j = int(bad.nonzero()[0, 0])
                log_rs = math.log10(float(rs_u[j])) + 2 * int(k[j]) * math.log10(2.0)
                raise InvalidInputError(
                    f"{type(self).__name__}: the rotation network theta_{i + 1} (hidden {list(self.rotation_hidden)}, "
                    f"{self.activation}) overflows at r_s = |(y_{i + 1}, y_{i + 2})|^2 = 10^{log_rs:.1f}, so the "
                    f"rotated direction is not defined in float64; expected a point where theta_{i + 1} is finite "
                    f"(it is everywhere with a hidden layer of a bounded activation such as 'tanh'), got "
                    f"theta = {float(theta[j])}, theta' = {float(dtheta[j])}"
                )
            return theta, dtheta

        return angle

    def _far_pull_back(
        self, steps: list[PairStep], gy: torch.Tensor, k: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``grad_x V = m 2^e`` from ``grad_y V = 2^k gy`` and the scaled steps (``s = 2^k s_u``,
        ``t = 2^k t_u``): a step ``J^T p = R p + 2 theta' (p_1 t_2 - p_2 t_1) s`` becomes, for
        ``p = m 2^e``, ``2^e R m + 2^(e + 2k) 2 theta' (m_1 t_u2 - m_2 t_u1) s_u``. The vector is
        carried as a mantissa ``m`` with one exponent ``e`` per row (``k`` of shape ``(N, 1)``),
        re-normalised after every step, so no step overflows and a zero entry stays 0."""
        m, e = sum_pow2_parts([(gy, k)], rows=True)
        for i in range(self.dim - 2, -1, -1):
            step = steps[i]
            cols = list(m.unbind(-1))
            m1, m2 = cols[i], cols[i + 1]
            cross = 2 * step.dtheta * (m1 * step.t2 - m2 * step.t1)
            twist = [torch.zeros_like(m1)] * self.dim
            cols[i], cols[i + 1] = step.c * m1 - step.s * m2, step.s * m1 + step.c * m2
            twist[i], twist[i + 1] = cross * step.s1, cross * step.s2
            m, e = sum_pow2_parts([(torch.stack(cols, -1), e), (torch.stack(twist, -1), e + 2 * k)], rows=True)
        return m, e

    # ----------------------------------------------------------------- CasADi twin
    def _casadi_lambda(self, r: Any, d: Any) -> Any:
        """``lambda`` of Eq. 14 as a CasADi expression of the radius ``r`` and direction ``d``."""
        raw_omega, raw_alpha, raw_beta = self.direction_nets.casadi(d)
        beta = self.beta.casadi(raw_beta)
        return ca.dot(ca.exp(raw_omega), ca.tanh(ca.exp(raw_alpha) * r + beta)) + self.lambda_min

    def _casadi(self, x: Any) -> Any:
        cols = [x[i] for i in range(self.dim)]
        rotate_pairs(cols, lambda i, rs: (self._rotation_net(i).casadi(rs), None), ca)
        y = ca.vertcat(*cols)
        r2 = ca.dot(y, y)
        away = r2 > self.tiny**2
        r2_safe = ca.if_else(away, r2, 1.0)
        r = ca.if_else(away, ca.sqrt(r2_safe), 0.0)
        e1 = ca.DM.zeros(self.dim, 1)
        e1[0] = 1.0
        d = ca.if_else(away, y / ca.sqrt(r2_safe), e1)
        lam = self._casadi_lambda(r, d)
        return lam * lam * r2

    def _gradient_norm_lower_bound(self, x: Any) -> tuple[Any, Any]:
        """``(lb, cond)`` with ``|gradV(x)| >= lb(x)`` wherever ``cond(x) >= 0``:

            lb = 2 lambda^2 |x| / prod_i (1 + 2 |theta_i'(r_s,i)| r_s,i),   cond = lambda.

        *Derivation.* Let ``y = f_R(x)``, ``r = |y| = |x|`` (every rotation step keeps the norm),
        and ``w = J_R(x)^{-1} y``, the velocity at ``t = 1`` of the curve ``t -> f_R^{-1}(t y)``
        that ``f_R`` maps onto the ray through ``y``. Then ``gradV . w = grad_y V . y =
        r dV/dr = 2 lambda^2 r^2 + 2 lambda lambda_r r^3`` (Eq. 24), and ``lambda_r = sum omega
        alpha sech^2(u) >= 0`` for every weight, so where ``lambda >= 0`` Cauchy-Schwarz gives
        ``|gradV| >= 2 lambda^2 r^2 / |w|``. ``f_R^{-1}`` is the chain of the inverse steps,
        each rotating one pair ``s`` by ``-theta_i(|s|^2)``; the Jacobian of such a step has
        norm at most ``1 + 2 |theta_i'| r_s`` (its pair block is ``k(-theta) - 2 theta'
        k'(-theta) s s^T``), and ``r_s`` is the squared norm of the pair that forward step
        ``i`` rotates, so ``|w| <= r prod_i (1 + 2 |theta_i'| r_s,i)``. For the default
        family ``lambda > 0`` everywhere; for ``ref_paper`` ``cond`` must be checked.

        Unlike ``casadi.gradient(V)``, this holds no reverse-mode graph through the networks,
        so its interval enclosure on a box stays tight where the gradient's does not.
        """
        denominator, lam, r = self._structural_parts(x)
        return 2 * lam * lam * r / denominator, lam

    def _guard_ratio_lower_bound(self, x: Any) -> tuple[Any, Any]:
        """``(q, cond) = (4 / D^2, lambda)``, ``D = prod_i (1 + 2 |theta_i'| r_s,i)``: with
        ``V = lambda^2 r^2`` (``r = |x| = |f_R(x)|``) the structural bound ``|gradV| >= 2
        lambda^2 r / D`` (:meth:`_gradient_norm_lower_bound`, where ``lambda >= 0``) reads
        ``|gradV| r >= 2 V / D``, so ``|gradV|^2 |x|^2 >= (4 / D^2) V^2``. ``q`` holds only the
        rotation networks' derivatives along the pair norms, none of the direction networks
        whose enclosure makes ``lambda``'s loose (``lambda`` enters through its sign only)."""
        denominator, lam, _ = self._structural_parts(x)
        return 4 / (denominator * denominator), lam

    def _structural_parts(self, x: Any) -> tuple[Any, Any, Any]:
        """``(D, lambda, r)`` of the structural bounds, as CasADi expressions of ``x``."""
        kind = ca.MX if isinstance(x, ca.MX) else ca.SX

        def angle(i: int, rs: Any) -> tuple[Any, Any]:
            u: Any = kind.sym("rs")  # SX or MX, as x: casadi types the two apart
            theta_u = self._rotation_net(i).casadi(u)
            theta, dtheta = ca.Function("theta", [u], [theta_u, ca.jacobian(theta_u, u)])(rs)
            return theta, dtheta

        cols = [x[i] for i in range(self.dim)]
        denominator = 1
        for step in rotate_pairs(cols, angle, ca):
            denominator = denominator * (1 + 2 * ca.fabs(step.dtheta) * step.rs)
        r = ca.sqrt(ca.dot(x, x))
        lam = self._casadi_lambda(r, ca.vertcat(*cols) / r)
        return denominator, lam, r


#: The hidden activations that are C-infinity (softplus as the function ``log(1 + exp(z))``,
#: which its overflow-free formula computes); any other makes REF only C0.
SMOOTH_ACTIVATIONS = ("tanh", "softplus", "sigmoid", "silu")


@final
@register("ref")
class ReshapedEnergy(ReshapedEnergyBase):
    """REF with ``beta = softplus(N_3(d)) > 0``, hence ``lambda > 0`` by construction
    (Propositions 1-3 for every weight; see the module docstring). Options: see
    :class:`ReshapedEnergyBase`."""

    properties = EnergyProperties(
        positive_definite=True,
        radially_unbounded=True,
        unique_minimum=True,
        radially_increasing=False,  # increasing along rays of y = f_R(xi), not of xi
        convex=False,
        smoothness="C0",  # for every activation; an instance derives its own (_smoothness)
        ball_max_on_sphere=True,  # lambda > 0, lambda_r >= 0 along rays of y, and |y| = |xi| (module docstring)
    )
    global_argument = "ref_rotation"
    beta = SOFTPLUS_BETA


@final
@register("ref_paper")
class PaperReshapedEnergy(ReshapedEnergyBase):
    """The paper-faithful REF: ``beta = N_3(d)`` unconstrained (Eq. 15).

    ``lambda`` can be zero or negative at ``r > 0``; there ``V = 0`` and ``gradV = 0`` away
    from the target. Kept for reproducing the paper and for planting violations; it declares
    only what survives: ``V >= 0`` and radial unboundedness (``alpha > 0`` makes
    ``tanh(alpha r + beta) -> 1``, so ``lambda -> sum(omega) > 0`` far out).
    """

    properties = EnergyProperties(
        positive_definite=False,
        radially_unbounded=True,
        unique_minimum=False,
        radially_increasing=False,
        convex=False,
        smoothness="C0",  # for every activation; an instance derives its own (_smoothness)
    )
    global_argument = None  # not one of the families the global argument covers: the general search
    beta = FREE_BETA

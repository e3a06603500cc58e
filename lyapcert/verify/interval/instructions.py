"""The register machine that runs a compiled SX function over ``B`` boxes at once.

:class:`Registers` holds, for each CasADi work register, the interval ``[lo, hi]`` (arrays of
shape ``(B,)``, or floats for a constant), the *defined* and *continuous* flags (``None`` for
"everywhere", else boolean arrays: the IEEE 1788 decorations of the same names) and, with
affine forms, the form ``(Z, r)`` and whether it is bounded on every box. Each instruction
class says what one kind of SX instruction does to them: :meth:`Instruction.interval` in plain
interval arithmetic, :meth:`Instruction.affine` with affine forms too (it computes the
interval, then the form, then keeps their intersection). A *linear* instruction (``+ -``,
negation, doubling, scaling by a constant: :class:`LinearUnary`, :class:`AddSub`) on bounded
forms computes its plain interval from its operands' intervals (cheap: one operation on
``(B,)`` arrays) and its form, and marks the register *pending*: the form's range (a sum over
all ``1 + n_sym`` coefficients, the costly part) is intersected with the interval only by
:meth:`Registers.materialise`, when a nonlinear instruction or an output needs it.

**Never wider than plain intervals.** Every register's interval is the intersection of two
enclosures of the same real value (the plain interval operation on the operands' intervals,
and the form's range), so it is an enclosure; and since each interval operation is inclusion
isotone (a narrower operand gives a result inside the wider one's: the exact operation is, and
so is rounding to nearest followed by the monotone widenings of
:mod:`~lyapcert.verify.interval.rounding`; for the libm functions up to the libm's own
monotonicity), by induction over the program every interval, outputs included, lies inside the
plain evaluation's. (Before issue 27 a linear instruction kept only the form, whose range can
be far wider than the plain interval on wide boxes: ``V`` in ``[-1e-271, 1e189]`` against
``[1e-3, 1.4e5]``.)

Flags: an operation that may leave its domain clears *defined* on the boxes where it may; a
discontinuous one (comparisons, ``sign``, ``floor``, an undecided ``if_else_zero``) clears
*continuous*. ``c ? y : 0`` is defined where ``c`` is and ``y`` is wherever it may be taken
(a branch that is provably not taken does not count). The selections (``c ? y : 0``, ``c ? p : q``)
are in :mod:`~lyapcert.verify.interval.selections`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, cast

import numpy as np

from . import affine as af
from .ops import (
    false_where,
    flag_and,
    i_add,
    i_constpow,
    i_div,
    i_divc,
    i_fabs,
    i_fmax,
    i_fmin,
    i_mul,
    i_mulc,
    i_sq,
    i_sub,
)


class Registers:
    """The state of one evaluation: one entry per work register in each of ``lo`` ...
    ``bounded``, the inputs' bounds, and the outputs' buffers.

    ``pending`` is True for a register whose ``lo``/``hi`` (a linear instruction's plain
    interval, with affine forms) is not yet intersected with its form's range
    (:meth:`materialise`); ``form`` is None for a constant; ``stash`` keeps the
    branches of selections (see :class:`~lyapcert.verify.interval.selections.IfElseZero`). The
    outputs (``out_lo``, ``out_hi``, ``out_defined``, ``out_continuous``: one ``(numel, B)``
    array per output; ``out_forms``: ``(Z, r)`` per output, or None without affine forms) are
    as :class:`~lyapcert.verify.interval.evaluator.IntervalResult` describes.
    """

    __slots__ = (
        "lo",
        "hi",
        "defined",
        "continuous",
        "form",
        "radius",
        "bounded",
        "pending",
        "stash",
        "inputs_lo",
        "inputs_hi",
        "out_lo",
        "out_hi",
        "out_defined",
        "out_continuous",
        "out_forms",
        "boxes",
        "n_sym",
    )

    def __init__(
        self,
        n_work: int,
        n_slots: int,
        inputs_lo: list,
        inputs_hi: list,
        boxes: int,
        out_numel: list[int],
        n_sym: int,
        affine: bool,
    ) -> None:
        self.lo: list = [0.0] * n_work
        self.hi: list = [0.0] * n_work
        self.defined: list = [None] * n_work
        self.continuous: list = [None] * n_work
        self.form: list = [None] * n_work  # Z of shape (1 + n_sym, B)
        self.radius: list = [0.0] * n_work  # r of shape (B,)
        self.bounded: list = [True] * n_work  # the form is bounded on every box
        self.pending: list = [False] * n_work  # lo/hi not yet intersected with the form's range
        self.stash: list = [None] * n_slots
        self.inputs_lo, self.inputs_hi = inputs_lo, inputs_hi
        self.out_lo = [np.zeros((m, boxes)) for m in out_numel]
        self.out_hi = [np.zeros((m, boxes)) for m in out_numel]
        self.out_defined = [np.ones((m, boxes), dtype=bool) for m in out_numel]
        self.out_continuous = [np.ones((m, boxes), dtype=bool) for m in out_numel]
        self.out_forms: list[tuple[np.ndarray, np.ndarray]] | None = None
        if affine:
            self.out_forms = [(np.zeros((m, n_sym + 1, boxes)), np.zeros((m, boxes))) for m in out_numel]
        self.boxes, self.n_sym = boxes, n_sym

    def materialise(self, regs: tuple) -> None:
        """Intersect the interval of each *pending* register of ``regs`` (a linear
        instruction's plain interval) with its form's range: both enclose the register's value,
        so their intersection does."""
        for j in regs:
            if self.pending[j]:
                lo_a, hi_a = af.form_range(self.form[j], self.radius[j])
                self.lo[j], self.hi[j] = np.maximum(self.lo[j], lo_a), np.minimum(self.hi[j], hi_a)
                self.pending[j] = False

    def operand_intervals(self, regs: tuple) -> tuple:
        """``(lo_a, hi_a, lo_b, hi_b, ...)`` of the registers ``regs`` (materialised)."""
        self.materialise(regs)
        return tuple(v for j in regs for v in (self.lo[j], self.hi[j]))

    def form_or_constant(self, j: int, value) -> tuple[Any, Any]:
        """``(Z, r)`` of register ``j``; a constant (``value``) becomes a form with no noise terms."""
        if self.form[j] is not None:
            return self.form[j], self.radius[j]
        return af.constant_form(value, self.n_sym, self.boxes)

    def set_constant(self, o: int) -> None:
        """Register ``o`` holds a constant: no form."""
        self.form[o], self.radius[o], self.bounded[o], self.pending[o] = None, 0.0, True, False

    def set_form(self, o: int, Z, r, intersect: bool = True) -> None:
        """Store the form ``(Z, r)`` of register ``o``; with ``intersect``, also narrow its
        interval to the form's range. Where ``r`` is not finite (overflow or an unbounded
        interval) the form carries no information: it becomes ``0 +- inf`` there, and the
        register is not ``bounded``."""
        bad = ~np.isfinite(r)
        if bad.any():
            Z, r = np.where(bad, 0.0, Z), np.where(bad, np.inf, r)
            self.bounded[o] = False
        else:
            self.bounded[o] = True
        if intersect:
            lo_a, hi_a = af.form_range(Z, r)
            self.lo[o] = np.maximum(self.lo[o], lo_a)
            self.hi[o] = np.minimum(self.hi[o], hi_a)
        self.pending[o] = not intersect
        self.form[o], self.radius[o] = Z, r

    def set_interval_form(self, o: int) -> None:
        """The form of register ``o`` is its interval (no noise terms)."""
        self.set_form(o, *af.interval_form(self.lo[o], self.hi[o], self.n_sym, self.boxes))

    def broadcast(self, v) -> np.ndarray:
        return np.broadcast_to(v, (self.boxes,))


class Instruction(ABC):
    """One SX instruction writing register ``out`` from the registers ``inputs``."""

    __slots__ = ("out", "inputs")
    out: int  # typed here (slots carry no types); an Output writes no register: its out is None, never read
    inputs: tuple[int, ...]

    @abstractmethod
    def interval(self, regs: Registers) -> None:
        """Write the interval and the flags of ``out``."""

    def affine(self, regs: Registers) -> None:
        """The interval, then the affine form (intersected with it)."""
        pre = regs.operand_intervals(self.inputs)  # before: out may be one of the inputs
        self.interval(regs)
        self.form(regs, pre)

    def form(self, regs: Registers, pre: tuple) -> None:
        """Store the affine form of ``out`` after :meth:`interval`; ``pre`` holds the inputs'
        intervals ``(lo_a, hi_a[, lo_b, hi_b])`` from before. Default: the interval itself."""
        regs.set_interval_form(self.out)


# ---------------------------------------------------------------------------- leaves
class Input(Instruction):
    """Entry ``p`` of input ``k``; its noise symbol is row ``symbol`` of a form (``None``: a
    *parameter*, given as a point per box, whose form is that point with no noise term and no
    remainder: exact, as the evaluator checks ``lo == hi`` for parameters)."""

    __slots__ = ("k", "p", "symbol")

    def __init__(self, out: int, k: int, p: int, symbol: int | None) -> None:
        self.out, self.inputs, self.k, self.p, self.symbol = out, (), k, p, symbol

    def interval(self, regs: Registers) -> None:
        o = self.out
        regs.lo[o], regs.hi[o] = regs.inputs_lo[self.k][self.p], regs.inputs_hi[self.k][self.p]
        regs.defined[o] = regs.continuous[o] = None

    def form(self, regs: Registers, pre: tuple) -> None:
        o = self.out
        if self.symbol is None:
            regs.form[o], regs.radius[o] = af.constant_form(regs.lo[o], regs.n_sym, regs.boxes)
        else:
            regs.form[o], regs.radius[o] = af.input_form(regs.lo[o], regs.hi[o], self.symbol, regs.n_sym, regs.boxes)
        regs.bounded[o], regs.pending[o] = True, False


class Constant(Instruction):
    __slots__ = ("value",)

    def __init__(self, out: int, value: float) -> None:
        self.out, self.inputs, self.value = out, (), value

    def interval(self, regs: Registers) -> None:
        o = self.out
        v = self.value
        regs.lo[o] = v
        regs.hi[o] = v
        regs.defined[o] = None
        regs.continuous[o] = None

    def form(self, regs: Registers, pre: tuple) -> None:
        regs.set_constant(self.out)


class NonFiniteConstant(Instruction):
    """A constant that is not a real number (e.g. ``1/0`` folded by CasADi): the interval
    ``[lo, hi]`` around it, and no box is defined."""

    __slots__ = ("lo", "hi")

    def __init__(self, out: int, lo: float, hi: float) -> None:
        self.out, self.inputs, self.lo, self.hi = out, (), lo, hi

    def interval(self, regs: Registers) -> None:
        o, B = self.out, regs.boxes
        regs.lo[o], regs.hi[o] = np.full(B, self.lo), np.full(B, self.hi)
        regs.defined[o], regs.continuous[o] = np.zeros(B, dtype=bool), None

    def form(self, regs: Registers, pre: tuple) -> None:
        o = self.out
        regs.form[o], regs.radius[o] = af.interval_form(regs.lo[o], regs.hi[o], regs.n_sym, regs.boxes)
        regs.bounded[o], regs.pending[o] = False, False


class Copy(Instruction):
    __slots__ = ()

    def __init__(self, out: int, a: int) -> None:
        self.out, self.inputs = out, (a,)

    def interval(self, regs: Registers) -> None:
        o, a = self.out, self.inputs[0]
        regs.lo[o], regs.hi[o] = regs.lo[a], regs.hi[a]
        regs.defined[o], regs.continuous[o] = regs.defined[a], regs.continuous[a]

    def affine(self, regs: Registers) -> None:
        regs.materialise(self.inputs)
        self.interval(regs)
        o, a = self.out, self.inputs[0]
        regs.form[o], regs.radius[o] = regs.form[a], regs.radius[a]
        regs.bounded[o], regs.pending[o] = bool(np.all(np.isfinite(regs.radius[o]))), False


class ZeroOf(Instruction):
    """``a - a``: 0 wherever ``a`` is a real number, so the interval ``[0, 0]`` with ``a``'s
    *defined* and *continuous* flags (IEEE gives NaN for ``a`` NaN or infinite: not a
    constant 0 with no condition, which would prove a function undefined on the box)."""

    __slots__ = ()

    def __init__(self, out: int, a: int) -> None:
        self.out, self.inputs = out, (a,)

    def interval(self, regs: Registers) -> None:
        o, a = self.out, self.inputs[0]
        regs.lo[o], regs.hi[o] = 0.0, 0.0
        regs.defined[o], regs.continuous[o] = regs.defined[a], regs.continuous[a]

    def form(self, regs: Registers, pre: tuple) -> None:
        regs.set_constant(self.out)


class Output(Instruction):
    """Entry ``p`` of output ``k`` is register ``inputs[0]``."""

    __slots__ = ("k", "p")

    def __init__(self, a: int, k: int, p: int) -> None:
        self.out, self.inputs, self.k, self.p = None, (a,), k, p  # type: ignore[assignment]  # no register written: out is never read

    def interval(self, regs: Registers) -> None:
        a, k, p = self.inputs[0], self.k, self.p
        regs.out_lo[k][p], regs.out_hi[k][p] = regs.lo[a], regs.hi[a]
        if regs.defined[a] is not None:
            regs.out_defined[k][p] = regs.defined[a]
        if regs.continuous[a] is not None:
            regs.out_continuous[k][p] = regs.continuous[a]

    def affine(self, regs: Registers) -> None:
        regs.materialise(self.inputs)
        self.interval(regs)
        a, (Z, r) = (
            self.inputs[0],
            cast("list", regs.out_forms)[self.k],
        )  # a list: affine() runs on Registers(affine=True)
        if regs.form[a] is None:
            Z[self.p, 0] = regs.lo[a]
        else:
            Z[self.p], r[self.p] = regs.form[a], regs.radius[a]


# ---------------------------------------------------------------------------- arithmetic
class Arithmetic(Instruction):
    """An operation whose result is a constant (no form) when its operands are."""

    __slots__ = ()

    def affine(self, regs: Registers) -> None:
        pre = regs.operand_intervals(self.inputs)  # before: out may be one of the inputs
        self.interval(regs)
        if not all(regs.form[j] is None for j in self.inputs):
            self.form(regs, pre)
        elif np.all(regs.lo[self.out] == regs.hi[self.out]):
            regs.set_constant(self.out)  # an exact float: constants' forms use it as it is
        else:  # constants that were not folded, rounded to an interval: not an exact constant
            regs.set_interval_form(self.out)


class Unary(Arithmetic):
    """``f(a)`` for an interval operation ``f``; ``has_flag``: ``f`` returns a flag, of
    definedness, or of continuity if ``discontinuous``. Its form: the square's, the chord
    relaxation of ``|t|``, the mean-value form of a smooth ``f`` (one of
    :data:`~lyapcert.verify.interval.affine.DERIVATIVES`), else (``sign``, ``floor``, ``ceil``,
    ``not``) its interval."""

    __slots__ = ("a", "f", "has_flag", "discontinuous")

    def __init__(self, out: int, a: int, f: Callable, has_flag: bool, discontinuous: bool) -> None:
        self.out = out
        self.inputs = (a,)
        self.a = a
        self.f = f
        self.has_flag = has_flag
        self.discontinuous = discontinuous

    def interval(self, regs: Registers) -> None:
        o, a, L, H = self.out, self.a, regs.lo, regs.hi
        D, C = regs.defined, regs.continuous
        if self.has_flag:
            lo, hi, d = self.f(L[a], H[a])
            if self.discontinuous:
                D[o], C[o] = D[a], flag_and(C[a], d)
            else:
                D[o], C[o] = flag_and(D[a], d), C[a]
        else:
            lo, hi = self.f(L[a], H[a])
            D[o] = D[a]
            C[o] = flag_and(C[a], false_where(lo != hi)) if self.discontinuous else C[a]
        L[o], H[o] = lo, hi

    def form(self, regs: Registers, pre: tuple) -> None:
        f, Z, r = self.f, regs.form[self.a], regs.radius[self.a]
        if f is i_sq:
            regs.set_form(self.out, *af.square_form(Z, r))
        elif f is i_fabs:
            regs.set_form(self.out, *af.abs_form(Z, r, regs.broadcast(pre[0]), regs.broadcast(pre[1])))
        elif f in af.DERIVATIVES:
            regs.set_form(self.out, *af.smooth_form(f, Z, r, regs.broadcast(pre[0]), regs.broadcast(pre[1])))
        else:
            regs.set_interval_form(self.out)


class LinearUnary(Unary):
    """A linear map of one operand: while the operand's form is bounded, its plain interval
    (from the operand's interval, pending or not) and its form are kept, the register
    *pending* (:meth:`Registers.materialise` intersects the two when needed)."""

    __slots__ = ()

    def affine(self, regs: Registers) -> None:
        o, a = self.out, self.a
        if regs.form[a] is None or not regs.bounded[a]:
            super().affine(regs)
            return
        Z, r = self.linear_map(regs.form[a], regs.radius[a])  # before: out may be the operand
        self.interval(regs)
        regs.set_form(o, Z, r, intersect=False)

    def form(self, regs: Registers, pre: tuple) -> None:
        a = self.a
        regs.set_form(self.out, *self.linear_map(regs.form[a], regs.radius[a]))

    @abstractmethod
    def linear_map(self, Z, r) -> tuple[Any, Any]:
        """The operand's affine form ``(Z, r)`` mapped by this instruction's linear function."""


class Scale(LinearUnary):
    """``c a`` (or ``a / c`` with ``divide``) for a constant ``c``."""

    __slots__ = ("c", "divide")

    def __init__(self, out: int, a: int, c: float, divide: bool) -> None:
        Unary.__init__(self, out, a, i_divc if divide else i_mulc, False, False)
        self.c = c
        self.divide = divide

    def interval(self, regs: Registers) -> None:
        o, a, L, H = self.out, self.a, regs.lo, regs.hi
        L[o], H[o] = self.f(L[a], H[a], self.c)
        D = regs.defined
        D[o] = D[a]
        C = regs.continuous
        C[o] = C[a]

    def linear_map(self, Z, r) -> tuple[Any, Any]:
        return af.divided_form(Z, r, self.c) if self.divide else af.scaled_form(Z, r, self.c)


class Negate(LinearUnary):
    """``-a`` (or ``2 a`` with ``double``)."""

    __slots__ = ("double",)

    def __init__(self, out: int, a: int, f: Callable, double: bool) -> None:
        super().__init__(out, a, f, False, False)
        self.double = double

    def linear_map(self, Z, r) -> tuple[Any, Any]:
        return (2.0 * Z, 2.0 * r) if self.double else (-Z, r)


class Power(Unary):
    """``a ** c`` for a constant exponent ``c``."""

    __slots__ = ("c",)

    def __init__(self, out: int, a: int, c: float) -> None:
        super().__init__(out, a, i_constpow, True, False)
        self.c = c

    def interval(self, regs: Registers) -> None:
        o, a = self.out, self.a
        lo, hi, d = i_constpow(regs.lo[a], regs.hi[a], self.c)
        regs.lo[o], regs.hi[o] = lo, hi
        regs.defined[o], regs.continuous[o] = flag_and(regs.defined[a], d), regs.continuous[a]

    def form(self, regs: Registers, pre: tuple) -> None:
        a = self.a
        Z, r = af.power_form(regs.form[a], regs.radius[a], regs.broadcast(pre[0]), regs.broadcast(pre[1]), self.c)
        regs.set_form(self.out, Z, r)


class Binary(Arithmetic):
    """``f(a, b)`` for an interval operation ``f`` (flags as :class:`Unary`). Its form: the
    product's, the quotient's (``a (1 / b)``), ``fmax`` / ``fmin`` through ``max(a - b, 0)``,
    else (comparisons, ``pow``, ``hypot``, ``and``, ``or``) its interval."""

    __slots__ = ("a", "b", "f", "has_flag", "discontinuous")

    def __init__(self, out: int, a: int, b: int, f: Callable, has_flag: bool, discontinuous: bool) -> None:
        self.out = out
        self.inputs = (a, b)
        self.a = a
        self.b = b
        self.f = f
        self.has_flag = has_flag
        self.discontinuous = discontinuous

    def interval(self, regs: Registers) -> None:
        o = self.out
        a = self.a
        b = self.b
        L = regs.lo
        H = regs.hi
        D = regs.defined
        C = regs.continuous
        if self.has_flag:
            lo, hi, d = self.f(L[a], H[a], L[b], H[b])
            if self.discontinuous:
                D[o] = flag_and(D[a], D[b])
                C[o] = flag_and(flag_and(C[a], C[b]), d)
            else:
                D[o] = flag_and(flag_and(D[a], D[b]), d)
                C[o] = flag_and(C[a], C[b])
            L[o], H[o] = lo, hi
            return
        # the hot path (+ - * fmax fmin): flag_and written out, as a call costs more than the test
        L[o], H[o] = self.f(L[a], H[a], L[b], H[b])
        u, v = D[a], D[b]
        D[o] = v if u is None else u if v is None else u & v
        u, v = C[a], C[b]
        C[o] = v if u is None else u if v is None else u & v

    def operands(self, regs: Registers, pre: tuple) -> tuple[Any, Any, Any, Any]:
        """``(Za, ra, Zb, rb)``; a constant operand as a form with no noise terms."""
        return (*regs.form_or_constant(self.a, pre[0]), *regs.form_or_constant(self.b, pre[2]))

    def form(self, regs: Registers, pre: tuple) -> None:
        f = self.f
        if f is i_mul:
            regs.set_form(self.out, *af.product_form(*self.operands(regs, pre)))
        elif f is i_div:
            Z, r = af.quotient_form(*self.operands(regs, pre), regs.broadcast(pre[2]), regs.broadcast(pre[3]))
            regs.set_form(self.out, Z, r)
        elif f is i_fmax or f is i_fmin:
            dl, dh = i_sub(*pre)
            regs.set_form(self.out, *af.extremum_form(*self.operands(regs, pre), dl, dh, maximum=f is i_fmax))
        else:
            regs.set_interval_form(self.out)


class AddSub(Binary):
    """``a + b`` (or ``a - b`` if ``f`` is ``i_sub``): while the operands' forms are bounded
    (one may be a constant) the plain interval and the form are kept, the register pending,
    as for :class:`LinearUnary`."""

    __slots__ = ()

    def affine(self, regs: Registers) -> None:
        o, a, b, A = self.out, self.a, self.b, regs.form
        if (A[a] is None and A[b] is None) or not (regs.bounded[a] and regs.bounded[b]):
            super().affine(regs)
            return
        R, subtract = regs.radius, self.f is i_sub
        if A[a] is None:
            Z, r = af.shifted_form(A[b], R[b], regs.lo[a], subtract, constant_first=True)
        elif A[b] is None:
            Z, r = af.shifted_form(A[a], R[a], regs.lo[b], subtract, constant_first=False)
        else:
            Z, r = af.sum_form(A[a], R[a], A[b], R[b], subtract)
        self.interval(regs)  # the plain interval, from the operands' (pending or not)
        regs.set_form(o, Z, r, intersect=False)

    def form(self, regs: Registers, pre: tuple) -> None:
        regs.set_form(self.out, *af.sum_form(*self.operands(regs, pre), self.f is i_sub))


class LePair(Instruction):
    """``(a <= b) + (b <= a)``, which CasADi writes in the derivative of ``fmax`` / ``fmin``:
    one of the two always holds, so the sum lies in ``[1, 2]``. Its form is its interval."""

    __slots__ = ()

    def __init__(self, out: int, a: int, b: int) -> None:
        self.out, self.inputs = out, (a, b)

    def interval(self, regs: Registers) -> None:
        o, (a, b) = self.out, self.inputs
        lo, hi = i_add(regs.lo[a], regs.hi[a], regs.lo[b], regs.hi[b])
        regs.lo[o], regs.hi[o] = np.maximum(lo, 1.0), np.minimum(hi, 2.0)
        D, C = regs.defined, regs.continuous
        D[o], C[o] = flag_and(D[a], D[b]), flag_and(C[a], C[b])

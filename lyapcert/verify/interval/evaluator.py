"""Sound interval bounds of a CasADi SX function over many boxes at once.

:class:`IntervalFunction` compiles the instructions of a ``casadi.Function``
(``n_instructions``, ``instruction_id``, ``instruction_input``, ``instruction_output``,
``instruction_constant``) into a program of :mod:`~lyapcert.verify.interval.instructions`
and runs it on a lower and an upper bound per work register, for ``B`` boxes at once: each
register holds two NumPy arrays of shape ``(B,)`` (or two floats for a constant). MX
functions are expanded to SX first (``Function.expand()``)::

    import casadi as ca, numpy as np
    from lyapcert.verify import IntervalFunction
    x = ca.SX.sym("x", 2)
    F = IntervalFunction(ca.Function("V", [x], [ca.dot(x, x) * ca.exp(-x[0])]))
    res = F(np.array([[0.0, 1.0], [0.5, 2.0]]).T, np.array([[0.5, 1.5], [1.0, 3.0]]).T)  # 2 boxes
    res.lo[0], res.hi[0]            # (1, 2) arrays: enclosures of V on each box

**What is enclosed.** For every box and every point ``x`` of it at which the function is
defined, the value of the function *in real arithmetic* (the SX graph with its constants as
the float64 numbers they are) lies in ``[lo, hi]``. Where an operation is undefined on part
of its input range (``sqrt`` or ``log`` of a negative number, a division by an interval
holding 0), the result encloses it where it is defined -- and division by an interval holding
0 gives ``[-inf, inf]`` -- and the box is flagged: :attr:`IntervalResult.defined` is False
for every output that depends on such an operation (a branch that an ``if_else`` provably does
not take does not count). :attr:`IntervalResult.continuous` is False where a discontinuous
operation (a comparison, ``sign``, ``floor``, an ``if_else`` whose condition is undecided on
the box) feeds the output; a mean-value form is only sound where it is True (this is the
"defined and continuous" decoration of IEEE 1788, for two of its flags). No bound is ever NaN.
Bounds are rounded outward as :mod:`~lyapcert.verify.interval.rounding` states.

Ops not listed in :data:`COVERED_OPS` raise :class:`UnsupportedOpError` naming the op
(``OP_...``) when the function is compiled, never silently.

**Refinements beyond plain interval arithmetic** (all found in lyapcert's graphs), recognised
by the compiler. Each replaces an operation by another enclosure of the same real-arithmetic
value, and each keeps the *defined* and *continuous* flags of every operand it reads (so a box
where an operand is undefined stays flagged). The identity, and when it holds:

* ``a * a`` -> ``a^2`` (``>= 0``): the same real number for every real ``a``; IEEE agrees
  (NaN in, NaN out; ``inf * inf = inf^2``). Flags: ``a``'s.
* ``a + a`` -> ``2 a``: exact for real ``a``; IEEE agrees (``2 inf = inf + inf``). Flags: ``a``'s.
* ``a - a`` -> ``0``: exact for every *real* ``a``, but IEEE gives NaN for ``a`` NaN or
  infinite, so the result is ``[0, 0]`` only where ``a`` is defined: it carries ``a``'s
  flags (:class:`~lyapcert.verify.interval.instructions.ZeroOf`; issue 25: a constant 0 with
  no flag proved ``|x|^2 + (log(x0 + 0.5) - log(x0 + 0.5)) > 0`` where the log is NaN).
* ``c * a`` and ``a / c`` for a finite constant ``c`` (``c != 0`` for the division):
  scaling, rounded outward; ``0 * a = 0`` for real ``a`` (IEEE: NaN for ``a`` infinite or
  NaN, hence again ``a``'s flags). Non-finite constants are never folded (they are
  :class:`~lyapcert.verify.interval.instructions.NonFiniteConstant`, undefined).
* ``(a <= b) + (b <= a)`` -> ``[1, 2]``: for real ``a, b`` at least one comparison holds
  (IEEE: both are false for a NaN operand, which the operands' flags mark). Flags: the
  comparisons' (``continuous`` is cleared where either is undecided). The pattern needs the
  same two value ids, swapped.
* ``(c ? p : 0) + (!c ? q : 0)`` -> ``c ? p : q``: for a decided ``c`` one term is exactly
  0 (``if_else_zero`` returns 0, not ``0 * q``, so an untaken NaN or inf branch does not leak:
  CasADi's and the model's ``where`` agree), hence ``p`` or ``q``; undecided, their hull.
  Defined where ``c`` is and each branch is wherever it may be taken; continuous only where
  ``c`` is decided. The pattern needs ``!c`` to be ``OP_NOT`` of the same value id ``c``.
* a copy (``OP_ASSIGN``) is the same value id, so the patterns above see through copies.
* with ``affine=True``, first-order affine forms (see :class:`IntervalFunction`);
* :func:`~lyapcert.verify.interval.smooth_softplus` rewrites lyapcert's stable softplus so
  that CasADi's derivative of it is smooth (justified there), to be applied before
  ``casadi.gradient``.

Patterns match on register or value identity, never on equal-looking expressions, so two
different values are never merged. ``tests/cross/test_soundness_round3.py`` plants each with an
undefined operand.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ...errors import DimensionError, InvalidInputError
from .instructions import (
    AddSub,
    Binary,
    Constant,
    Copy,
    Input,
    Instruction,
    LePair,
    Negate,
    NonFiniteConstant,
    Output,
    Power,
    Registers,
    Scale,
    Unary,
    ZeroOf,
)
from .ops import (
    i_acos,
    i_acosh,
    i_add,
    i_and,
    i_asin,
    i_asinh,
    i_atan,
    i_atanh,
    i_ceil,
    i_cos,
    i_cosh,
    i_div,
    i_eq,
    i_exp,
    i_expm1,
    i_fabs,
    i_floor,
    i_fmax,
    i_fmin,
    i_hypot,
    i_inv,
    i_le,
    i_log,
    i_log1p,
    i_lt,
    i_mul,
    i_ne,
    i_neg,
    i_not,
    i_or,
    i_pow,
    i_sign,
    i_sin,
    i_sinh,
    i_sq,
    i_sqrt,
    i_sub,
    i_tanh,
    i_twice,
)
from .rounding import MAX, fpu_check
from .selections import IfElseZero, Select

#: CasADi's operation codes -> their names (``OP_ADD``, ...).
OP_NAMES: dict[int, str] = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}

#: name -> (arity, interval function, returns a flag, is discontinuous)
_OPS: dict[str, tuple[int, Callable, bool, bool]] = {
    "OP_ADD": (2, i_add, False, False),
    "OP_SUB": (2, i_sub, False, False),
    "OP_MUL": (2, i_mul, False, False),
    "OP_DIV": (2, i_div, True, False),
    "OP_FMAX": (2, i_fmax, False, False),
    "OP_FMIN": (2, i_fmin, False, False),
    "OP_POW": (2, i_pow, True, False),
    "OP_HYPOT": (2, i_hypot, False, False),
    "OP_LT": (2, i_lt, True, True),
    "OP_LE": (2, i_le, True, True),
    "OP_EQ": (2, i_eq, True, True),
    "OP_NE": (2, i_ne, True, True),
    "OP_AND": (2, i_and, True, True),
    "OP_OR": (2, i_or, True, True),
    "OP_NEG": (1, i_neg, False, False),
    "OP_TWICE": (1, i_twice, False, False),
    "OP_SQ": (1, i_sq, False, False),
    "OP_SQRT": (1, i_sqrt, True, False),
    "OP_INV": (1, i_inv, True, False),
    "OP_FABS": (1, i_fabs, False, False),
    "OP_SIGN": (1, i_sign, False, True),
    "OP_FLOOR": (1, i_floor, False, True),
    "OP_CEIL": (1, i_ceil, False, True),
    "OP_NOT": (1, i_not, True, True),
    "OP_EXP": (1, i_exp, False, False),
    "OP_EXPM1": (1, i_expm1, False, False),
    "OP_LOG": (1, i_log, True, False),
    "OP_LOG1P": (1, i_log1p, True, False),
    "OP_TANH": (1, i_tanh, False, False),
    "OP_SINH": (1, i_sinh, False, False),
    "OP_COSH": (1, i_cosh, False, False),
    "OP_SIN": (1, i_sin, False, False),
    "OP_COS": (1, i_cos, False, False),
    "OP_ATAN": (1, i_atan, False, False),
    "OP_ASINH": (1, i_asinh, False, False),
    "OP_ASIN": (1, i_asin, True, False),
    "OP_ACOS": (1, i_acos, True, False),
    "OP_ATANH": (1, i_atanh, True, False),
    "OP_ACOSH": (1, i_acosh, True, False),
}

#: The CasADi operations the evaluator covers (plus OP_CONSTPOW with any exponent).
COVERED_OPS: tuple[str, ...] = tuple(
    sorted(set(_OPS) | {"OP_INPUT", "OP_OUTPUT", "OP_CONST", "OP_ASSIGN", "OP_CONSTPOW", "OP_IF_ELSE_ZERO"})
)


class UnsupportedOpError(InvalidInputError):
    """The function uses a CasADi operation that the interval evaluator does not cover."""


# ---------------------------------------------------------------------------- compilation
def _non_finite_bounds(c: float) -> tuple[float, float]:
    """An interval around a constant that is not a real number (``+-inf`` or NaN)."""
    if math.isnan(c):
        return -np.inf, np.inf
    return (MAX, np.inf) if c > 0 else (-np.inf, -MAX)


def _is_le_pair(origin: dict[int, tuple], in_vids: tuple) -> bool:
    """Whether the sum is ``(a <= b) + (b <= a)`` (CasADi's derivative of fmax / fmin)."""
    if len(in_vids) != 2:
        return False
    u, v = origin.get(in_vids[0]), origin.get(in_vids[1])
    if u is None or v is None or u[0] != "OP_LE" or v[0] != "OP_LE":
        return False
    return u[1] == (v[1][1], v[1][0]) and -1 not in u[1]


def _select_branches(origin: dict[int, tuple], in_vids: tuple):
    """``(t, f)`` value ids when the sum is ``(c ? p : 0) + (!c ? q : 0)``, else None."""
    if len(in_vids) != 2:
        return None
    u, v = origin.get(in_vids[0]), origin.get(in_vids[1])
    if u is None or v is None or u[0] != "OP_IF_ELSE_ZERO" or v[0] != "OP_IF_ELSE_ZERO":
        return None
    for (t, ot), (f, of) in (((in_vids[0], u), (in_vids[1], v)), ((in_vids[1], v), (in_vids[0], u))):
        neg = origin.get(of[1][0])
        if neg is not None and neg[0] == "OP_NOT" and neg[1][0] == ot[1][0] and ot[1][0] != -1:
            return t, f
    return None


class Program:
    """A compiled function: its instructions, how many work registers and selection slots
    they use, and how many instructions of each CasADi operation the function has."""

    def __init__(self, instructions: list[Instruction], n_work: int, n_slots: int, op_counts: dict[str, int]) -> None:
        self.instructions, self.n_work, self.n_slots, self.op_counts = instructions, n_work, n_slots, op_counts

    def run(self, regs: Registers, affine: bool) -> None:
        """Every instruction in turn, with affine forms or without."""
        if affine:
            for ins in self.instructions:
                ins.affine(regs)
        else:
            for ins in self.instructions:
                ins.interval(regs)


class _Compiler:
    """One pass over the SX instructions of ``fn``. Each instruction's result gets a value id
    (its index; a copy keeps its source's); ``origin`` records, per value id, the op and its
    operands' value ids, from which the patterns of the module docstring are recognised."""

    def __init__(
        self, fn: Any, in_pos: list[np.ndarray], out_pos: list[np.ndarray], in_numel: list[int], parameters: tuple
    ) -> None:
        self.fn, self.in_pos, self.out_pos, self.parameters = fn, in_pos, out_pos, parameters
        # noise symbols: one per entry of the inputs that are not parameters, in input order
        self.offsets = np.cumsum([0] + [0 if k in parameters else m for k, m in enumerate(in_numel)])[:-1]
        self.prog: list[Instruction] = []
        self.held: dict[int, float] = {}  # register -> constant written to it and not yet read
        self.const_of: dict[int, float] = {}  # register -> constant it currently holds
        self.vid_of: dict[int, int] = {}  # register -> value id of its current content
        self.origin: dict[int, tuple] = {}  # value id -> (op name, input value ids)
        self.ifz_of: dict[int, IfElseZero] = {}  # value id of an if_else_zero -> its instruction
        self.n_slots = 0
        self.op_counts: dict[str, int] = {}
        self.unsupported: dict[str, int] = {}

    def compile(self) -> Program:
        fn, prog, held, vid_of, origin, const_of = (
            self.fn,
            self.prog,
            self.held,
            self.vid_of,
            self.origin,
            self.const_of,
        )
        op_id, op_inputs, op_outputs, counts = (
            fn.instruction_id,
            fn.instruction_input,
            fn.instruction_output,
            self.op_counts,
        )
        instr: Instruction | None
        o: int | None
        in_vids: tuple[int, ...]
        value: float | None
        for k in range(fn.n_instructions()):
            op = op_id(k)
            name = OP_NAMES.get(op) or f"OP_<{op}>"
            counts[name] = counts.get(name, 0) + 1
            ins, outs = op_inputs(k), op_outputs(k)
            if name == "OP_OUTPUT":
                instr, o, in_vids, value = Output(ins[0], outs[0], int(self.out_pos[outs[0]][outs[1]])), None, (), None
            else:
                o = outs[0]
                in_vids = tuple([vid_of.get(i, -1) for i in ins]) if name != "OP_INPUT" else ()
                value = float(fn.instruction_constant(k)) if name == "OP_CONST" else None
                instr = self._emit(name, o, ins, in_vids, value)
            if instr is not None:  # after the held constants it reads (see _hold)
                for j in instr.inputs:
                    if j in held:
                        prog.append(Constant(j, held.pop(j)))
                if o is not None:  # (None, an output, is never a key of held)
                    held.pop(o, None)
                prog.append(instr)
            if o is None:
                continue
            # the value now in register o: its value id, origin and constant
            if name == "OP_ASSIGN":
                new_const = const_of.get(ins[0])
            else:
                new_const = value if name == "OP_CONST" and value is not None and math.isfinite(value) else None
            vid = k
            if name == "OP_ASSIGN" and in_vids and in_vids[0] in origin:
                vid = in_vids[0]  # a copy is the same value
            else:
                origin[vid] = (name, (value,) if name == "OP_CONST" else in_vids)
                if name == "OP_IF_ELSE_ZERO":
                    assert isinstance(instr, IfElseZero)  # what _emit makes of OP_IF_ELSE_ZERO
                    self.ifz_of[vid] = instr
            vid_of[o] = vid
            if new_const is None:
                const_of.pop(o, None)
            else:
                const_of[o] = new_const
        if self.unsupported:
            listed = ", ".join(f"{n} (x{c})" for n, c in sorted(self.unsupported.items()))
            raise UnsupportedOpError(
                f"the interval evaluator does not cover {listed} used by {fn.name()!r}; "
                f"covered operations: {', '.join(COVERED_OPS)}"
            )
        return Program(prog, int(fn.sz_w()), self.n_slots, counts)

    def _emit(self, name: str, o: int, ins: list[int], in_vids: tuple, c: float | None) -> Instruction | None:
        """The instruction ``name`` writing register ``o`` (``c``: the value of a constant);
        None for a constant, which is held (:meth:`_hold`), and for an uncovered op."""
        if name == "OP_INPUT":
            p = int(self.in_pos[ins[0]][ins[1]])
            return Input(o, ins[0], p, None if ins[0] in self.parameters else int(1 + self.offsets[ins[0]] + p))
        if name == "OP_CONST":
            assert c is not None  # compile() passes the constant of every OP_CONST
            if math.isfinite(c):
                self._hold(o, c)
                return None
            # e.g. 1/0 folded by casadi: not a real number; the box is flagged undefined
            return NonFiniteConstant(o, *_non_finite_bounds(c))
        if name == "OP_ASSIGN":
            return Copy(o, ins[0])
        if name == "OP_IF_ELSE_ZERO":
            return IfElseZero(o, ins[0], ins[1])
        if name == "OP_CONSTPOW":
            if ins[1] in self.const_of:
                return Power(o, ins[0], self.const_of[ins[1]])
            return Binary(o, ins[0], ins[1], i_pow, True, False)
        if name in _OPS:
            arity, f, has_flag, disc = _OPS[name]
            if arity == 1 and (f is i_neg or f is i_twice):
                return Negate(o, ins[0], f, double=f is i_twice)
            if arity == 1:
                return Unary(o, ins[0], f, has_flag, disc)
            return self._binary_op(name, o, ins[0], ins[1], in_vids)
        self.unsupported[name] = self.unsupported.get(name, 0) + 1
        return None

    def _binary_op(self, name: str, o: int, a: int, b: int, in_vids: tuple) -> Instruction | None:
        """A two-operand op, with the refinements of the module docstring."""
        ca_, cb = self.const_of.get(a), self.const_of.get(b)
        if name == "OP_MUL" and a == b:
            return Unary(o, a, i_sq, False, False)
        if name == "OP_ADD" and a == b:
            return Negate(o, a, i_twice, double=True)
        if name == "OP_SUB" and a == b:
            return ZeroOf(o, a)
        if name == "OP_MUL" and (ca_ is not None) != (cb is not None):
            c, x = (ca_, b) if ca_ is not None else (cb, a)
            assert c is not None  # exactly one operand is a constant
            return Scale(o, x, c, divide=False)
        if name == "OP_DIV" and cb is not None and ca_ is None and cb != 0.0:
            return Scale(o, a, cb, divide=True)
        if name == "OP_ADD" and _is_le_pair(self.origin, in_vids):
            return LePair(o, a, b)
        branches = _select_branches(self.origin, in_vids) if name == "OP_ADD" else None
        if branches is not None:
            return Select(o, *(self._slot(v) for v in branches))
        _, f, has_flag, disc = _OPS[name]
        return (AddSub if f is i_add or f is i_sub else Binary)(o, a, b, f, has_flag, disc)

    def _hold(self, o: int, c: float) -> None:
        """Register ``o`` now holds the constant ``c``. Its :class:`Constant` instruction is
        written just before the first instruction that reads ``o``, and never if ``o`` is
        written first: most constants are folded into a :class:`Scale` or :class:`Power` and
        never read as registers."""
        self.held[o] = c

    def _slot(self, vid: int) -> int:
        """The stash slot of the if_else_zero with value id ``vid`` (given one if needed)."""
        ifz = self.ifz_of[vid]
        if ifz.slot is None:
            ifz.slot = self.n_slots
            self.n_slots += 1
        return ifz.slot


# ---------------------------------------------------------------------------- evaluation
@dataclasses.dataclass
class IntervalResult:
    """Enclosures of every output over ``B`` boxes.

    Attributes:
        lo, hi: one array per output, shape ``(numel_out, B)`` (column-major entries, as
            ``casadi.DM.full().ravel(order="F")``).
        defined: one boolean array per output, same shape: no operation feeding that entry
            left its domain on the box (see the module docstring).
        continuous: one boolean array per output: no discontinuous operation feeding that
            entry is undecided on the box (the entry is a continuous function on the box).
        forms: with affine forms, one ``(Z, r)`` per output: ``Z`` of shape ``(numel_out,
            1 + n_sym, B)`` (centre, then one coefficient per input entry but the
            parameters', whose noise symbol spans the box's half-width), ``r`` of shape
            ``(numel_out, B)`` the remainder: each entry lies in ``Z[:, 0] + sum_j Z[:, j]
            eps_j +- r`` for some ``eps`` in ``[-1, 1]^n_sym`` shared by all entries of all outputs; ``None`` otherwise.
    """

    lo: list[np.ndarray]
    hi: list[np.ndarray]
    defined: list[np.ndarray]
    continuous: list[np.ndarray]
    forms: list[tuple[np.ndarray, np.ndarray]] | None = None


class IntervalFunction:
    """Interval evaluator of a ``casadi.Function`` (SX, or MX expanded to SX).

    Args:
        fn: the function; any number of dense or sparse inputs and outputs.
        affine: besides the interval, propagate through every operation a first-order
            affine form ``z0 + sum_j z_j eps_j +- r`` in one noise symbol ``eps_j in [-1, 1]``
            per input entry (reduced affine arithmetic: each nonlinear operation's error goes
            into the remainder ``r``, rounding errors of the coefficients too; see
            :mod:`~lyapcert.verify.interval.affine`), and keep the intersection of the two
            enclosures. This removes the dependency problem to first order (the bound of ``x
            - x`` is 0, of a network's output its linearisation's range plus a second-order
            remainder). Linear operations (``+ -``, negation, scaling by a constant) keep
            their plain interval and their form, intersected when a nonlinear operation or an
            output needs the interval (:class:`~lyapcert.verify.interval.instructions.
            Registers`), so every interval, outputs included, lies inside the plain
            evaluation's (the interval operations are inclusion isotone). Remainders add up
            in absolute value through every layer of a network (the "wrapping effect"), so
            the forms loosen faster than linearly with the box width; the intervals do not
            loosen with them.

        parameters: indices of inputs given as a point per box (``lo == hi``, checked): with
            affine forms they get no noise symbol (their form is the point itself, exact), so
            e.g. a direction ``u`` of ``casadi.jtimes(V, x, u)`` costs no width in the forms.

    Attributes:
        op_counts: how many instructions of each CasADi operation (``OP_...``) ``fn`` has.

    Raises:
        UnsupportedOpError: the function uses an operation outside :data:`COVERED_OPS`; the
            message names it (``OP_...``) and lists the covered ones.
    """

    def __init__(self, fn: Any, affine: bool = False, parameters: tuple[int, ...] = ()) -> None:
        self.affine = bool(affine)
        self.parameters = tuple(int(k) for k in parameters)
        if not isinstance(fn, ca.Function):
            raise InvalidInputError(f"IntervalFunction needs a casadi.Function, got {type(fn).__name__}")
        if not fn.is_a("SXFunction"):
            try:
                fn = fn.expand()
            except Exception as exc:  # pragma: no cover - casadi's message is specific
                raise InvalidInputError(f"cannot expand {fn.name()!r} to an SX function: {exc}") from exc
        self.fn = fn
        self.n_in, self.n_out = fn.n_in(), fn.n_out()
        self._in_numel = [int(fn.numel_in(k)) for k in range(self.n_in)]
        self._out_numel = [int(fn.numel_out(k)) for k in range(self.n_out)]
        if not all(0 <= k < self.n_in for k in self.parameters):
            raise InvalidInputError(
                f"parameters of {fn.name()!r} must be input indices in 0..{self.n_in - 1}; got {self.parameters}"
            )
        self._n_sym = int(sum(m for k, m in enumerate(self._in_numel) if k not in self.parameters))
        in_pos = [np.asarray(fn.sparsity_in(k).find(), dtype=int) for k in range(self.n_in)]
        out_pos = [np.asarray(fn.sparsity_out(k).find(), dtype=int) for k in range(self.n_out)]
        self._program = _Compiler(fn, in_pos, out_pos, self._in_numel, self.parameters).compile()
        self.op_counts: dict[str, int] = self._program.op_counts

    def _input_bounds(self, k: int, l: Any, h: Any, B: int | None) -> tuple[np.ndarray, np.ndarray]:
        """The bounds of input ``k`` as ``(numel_in, B)`` arrays, checked (``B`` None: any)."""
        l = np.asarray(l, dtype=np.float64)
        h = np.asarray(h, dtype=np.float64)
        if l.ndim == 1:
            l, h = l[:, None], h[:, None]
        if l.shape != h.shape or l.ndim != 2 or l.shape[0] != self._in_numel[k]:
            raise DimensionError(
                f"input {k} of {self.fn.name()!r} needs bounds of shape ({self._in_numel[k]}, B); "
                f"got {l.shape} and {h.shape}"
            )
        if B is not None and l.shape[1] != B:
            raise DimensionError(f"every input needs the same number of boxes; got {B} and {l.shape[1]}")
        if not (np.all(np.isfinite(l)) and np.all(np.isfinite(h))):
            raise InvalidInputError("box bounds must be finite")
        if np.any(l > h):
            raise InvalidInputError("every box needs lo <= hi")
        if k in self.parameters and np.any(l != h):
            raise InvalidInputError(
                f"input {k} of {self.fn.name()!r} is a parameter: it needs lo == hi (a point per box), "
                f"got widths up to {float(np.max(h - l)):.3g}; pass it as a point, or not as a parameter"
            )
        return l, h

    def _inputs(self, lo: Any, hi: Any) -> tuple[list[np.ndarray], list[np.ndarray], int]:
        if self.n_in == 1 and not isinstance(lo, (list, tuple)):
            lo, hi = [lo], [hi]
        if len(lo) != self.n_in or len(hi) != self.n_in:
            raise DimensionError(
                f"{self.fn.name()!r} has {self.n_in} inputs; got {len(lo)} lower and {len(hi)} upper bounds"
            )
        L, H, B = [], [], None
        for k, (l, h) in enumerate(zip(lo, hi)):
            l, h = self._input_bounds(k, l, h, B)
            B = l.shape[1]
            L.append(l)
            H.append(h)
        return L, H, int(B or 0)

    def __call__(self, lo: Any, hi: Any, affine: bool | None = None) -> IntervalResult:
        """Enclosures on ``B`` boxes.

        Args:
            lo, hi: for a one-input function, arrays of shape ``(numel_in, B)`` (or
                ``(numel_in,)`` for one box); otherwise a list of such arrays, one per input.
            affine: also propagate first-order affine forms (see the class docstring);
                default: the ``affine`` given to the constructor.
        """
        Lin, Hin, B = self._inputs(lo, hi)
        fpu_check()
        aff = self.affine if affine is None else bool(affine)
        prog = self._program
        regs = Registers(prog.n_work, prog.n_slots, Lin, Hin, B, self._out_numel, self._n_sym, aff)
        with np.errstate(all="ignore"):
            prog.run(regs, aff)
        return IntervalResult(regs.out_lo, regs.out_hi, regs.out_defined, regs.out_continuous, regs.out_forms)

    def point(self, X: np.ndarray) -> IntervalResult:
        """Enclosures at points: ``X`` of shape ``(numel_in, B)`` (one-input functions)."""
        return self(X, X)


def interval_eval(fn: Any, lo: Any, hi: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """``[(lo_k, hi_k) for each output k]`` of ``fn`` on the boxes ``[lo, hi]`` (see
    :class:`IntervalFunction`; compile once with it when evaluating repeatedly)."""
    res = IntervalFunction(fn)(lo, hi)
    return list(zip(res.lo, res.hi))

"""Rewrites of CasADi SX graphs that give the interval evaluator tighter bounds of the same
function.

Each rewrite states its identity and when it holds, in real arithmetic (what the interval
evaluator encloses), in IEEE float64 and for undefined (NaN) or infinite inputs; a rewrite
must keep every operand it reads, so that the evaluator's *defined* flags of the rebuilt
graph are those of the original. The rebuilt graph is built with CasADi's on-the-fly
simplification off (:func:`~lyapcert.verify.interval.graph.faithful_sx`), whatever the caller's
setting: with it on, rebuilding ``l - l`` gives the constant 0 and ``l * 0`` gives 0, and the
rebuilt function would be defined where the original is NaN. (The compiler's own pattern
refinements are justified in :mod:`lyapcert.verify.interval.evaluator`.)
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from ...errors import InvalidInputError
from .evaluator import OP_NAMES
from .graph import faithful_sx


def smooth_softplus(fn: Any) -> tuple[Any, int]:
    """Rebuild ``fn`` with lyapcert's stable softplus ``fmax(z, 0) + log1p(exp(-|z|))``
    written as ``log1p(exp(z))``; returns ``(function, number of rewrites)``.

    The two are the same function in real arithmetic, but CasADi differentiates the first
    piece by piece: ``d/dz = [z >= 0] - sign(z) exp(-|z|) / (1 + exp(-|z|))``, two jumps that
    cancel only in exact arithmetic, so the interval of the derivative on any box where
    ``z`` changes sign is ``[-0.5, 1.5]`` instead of ``[0.5 +- ...]``, however small the box --
    and the gradient of a REF energy (softplus of its ``beta`` network) is then loose along
    whole curves. The rewritten graph's derivative is the smooth ``exp(z) / (1 + exp(z))``.
    Everything else is rebuilt as it was, instruction by instruction, with simplification off.

    *Justification.* For every real ``z``, ``max(z, 0) + log(1 + e^-|z|) = log(1 + e^z)``
    (``z >= 0``: ``z + log(1 + e^-z) = log(e^z + 1)``; ``z < 0``: both sides are ``log(1 +
    e^z)``). Both sides read only ``z`` and are defined wherever it is (``1 + e^t > 0``), so the
    rewritten node has the original's *defined* and *continuous* flags; a NaN ``z`` stays NaN
    on both sides. In float64 ``exp(z)`` overflows for ``z > 709.78`` where the stable form does
    not: the interval of ``exp`` is then ``[.., inf]``, sound but loose (the evaluator encloses
    the real number, which is finite). The pattern matches on value identity: the same value
    ``z`` in ``fmax(z, 0)`` and in ``fabs(z)``, the constant exactly ``0.0``, and ``exp`` of
    ``-fabs(z)``; any other graph is left alone.
    """
    if not isinstance(fn, ca.Function):
        raise InvalidInputError(f"smooth_softplus needs a casadi.Function, got {type(fn).__name__}")
    if not fn.is_a("SXFunction"):
        fn = fn.expand()
    with faithful_sx():
        return _rebuild_smooth(fn)


def _rebuild_smooth(fn: Any) -> tuple[Any, int]:
    """:func:`smooth_softplus` on an SX function, under ``faithful_sx``."""
    ins_sym = [ca.SX.sym(fn.name_in(k), fn.sparsity_in(k)) for k in range(fn.n_in())]
    outs_nz: list[list[Any]] = [[ca.SX(0)] * fn.nnz_out(k) for k in range(fn.n_out())]
    w: dict[int, Any] = {}
    vid_of: dict[int, int] = {}
    node: dict[int, Any] = {}
    origin: dict[int, tuple] = {}
    rewrites = 0
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        name = OP_NAMES.get(op, "")
        i = list(fn.instruction_input(k))
        o = list(fn.instruction_output(k))
        if name == "OP_OUTPUT":
            outs_nz[o[0]][o[1]] = w[i[0]]
            continue
        if name == "OP_INPUT":
            e = ins_sym[i[0]].nz[i[1]]
            org: tuple[str, tuple] = (name, ())
        elif name == "OP_CONST":
            c = float(fn.instruction_constant(k))
            e = ca.SX(c)
            org = (name, (c,))
        elif name == "OP_ASSIGN":
            w[o[0]], vid_of[o[0]] = w[i[0]], vid_of[i[0]]
            continue
        else:
            vids = tuple(vid_of[j] for j in i)
            org = (name, vids)
            e = None
            if name == "OP_ADD":
                z = _softplus_argument(origin, vids)
                if z is not None:
                    e = ca.log1p(ca.exp(node[z]))
                    rewrites += 1
            if e is None:
                e = ca.SX.binary(op, w[i[0]], w[i[1]]) if len(i) == 2 else ca.SX.unary(op, w[i[0]])
        vid = k
        w[o[0]], vid_of[o[0]], node[vid], origin[vid] = e, vid, e, org
    outs = [
        ca.SX(fn.sparsity_out(k), ca.vertcat(*outs_nz[k]) if outs_nz[k] else ca.SX(0, 1)) for k in range(fn.n_out())
    ]
    new = ca.Function(fn.name() + "_smooth", ins_sym, outs, fn.name_in(), fn.name_out())
    return new, rewrites


def _softplus_argument(origin: dict[int, tuple], vids: tuple):
    """The value id of ``z`` when ``vids`` are ``fmax(z, 0)`` and ``log1p(exp(-|z|))``."""
    for a, b in ((vids[0], vids[1]), (vids[1], vids[0])):
        u, v = origin.get(a), origin.get(b)
        if u is None or v is None or u[0] != "OP_FMAX" or v[0] != "OP_LOG1P":
            continue
        args = u[1]
        zero = [j for j in args if origin.get(j, ("",))[0] == "OP_CONST" and origin[j][1][0] == 0.0]
        if not zero:
            continue
        z = args[1] if args[0] == zero[0] else args[0]
        e = origin.get(v[1][0])
        if e is None or e[0] != "OP_EXP":
            continue
        n = origin.get(e[1][0])
        if n is None or n[0] != "OP_NEG":
            continue
        f = origin.get(n[1][0])
        if f is not None and f[0] == "OP_FABS" and f[1][0] == z:
            return z
    return None

"""The selections of the register machine (:mod:`~lyapcert.verify.interval.instructions`):
``c ? y : 0`` (:class:`IfElseZero`) and ``c ? p : q`` (:class:`Select`, which CasADi writes as
two of them added), with the state a selection keeps of each branch (:class:`Branch`).

Flags: ``c ? y : 0`` is defined where ``c`` is and ``y`` is wherever it may be taken (a branch
that is provably not taken does not count); an undecided condition clears *continuous*.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import affine as af
from .instructions import Instruction, Registers
from .ops import false_where, flag_and, flag_or_mask, i_if_else_zero, surely_nonzero, surely_zero


class Branch(NamedTuple):
    """What a selection needs of one ``c ? y : 0``: the condition's and ``y``'s state."""

    cond_lo: object
    cond_hi: object
    cond_defined: object
    cond_continuous: object
    lo: object
    hi: object
    defined: object
    continuous: object
    form: object
    radius: object


class IfElseZero(Instruction):
    """``c ? y : 0``; a branch of a :class:`Select` when ``slot`` is set (it then stashes
    what the selection needs)."""

    __slots__ = ("slot",)
    slot: int | None

    def __init__(self, out: int, c: int, y: int) -> None:
        self.out, self.inputs, self.slot = out, (c, y), None

    def interval(self, regs: Registers) -> None:
        o, (c, y) = self.out, self.inputs
        L, H, D, C = regs.lo, regs.hi, regs.defined, regs.continuous
        if self.slot is not None:
            regs.stash[self.slot] = Branch(L[c], H[c], D[c], C[c], L[y], H[y], D[y], C[y], regs.form[y], regs.radius[y])
        lo, hi, nz, z = i_if_else_zero(L[c], H[c], L[y], H[y])
        dy, cy = D[y], C[y]
        # defined: the condition is, and y is wherever it may be taken
        dd = None if dy is None else (dy | z)
        # continuous: the condition is decided, and y is where it is taken
        decided = nz | z
        cc = flag_and(false_where(~decided), None if cy is None else (cy | z))
        D[o] = flag_and(D[c], dd)
        C[o] = flag_and(C[c], cc)
        L[o], H[o] = lo, hi

    def form(self, regs: Registers, pre: tuple) -> None:
        o, y = self.out, self.inputs[1]
        nz = surely_nonzero(pre[0], pre[1])
        Zf, rf = af.interval_form(regs.lo[o], regs.hi[o], regs.n_sym, regs.boxes)
        if regs.form[y] is None:
            regs.set_form(o, Zf, rf)
        else:
            nzb = regs.broadcast(nz)
            regs.set_form(o, np.where(nzb, regs.form[y], Zf), np.where(nzb, regs.radius[y], rf))


class Select(Instruction):
    """``c ? p : q``, which CasADi writes as ``(c ? p : 0) + (!c ? q : 0)``: ``p`` or ``q``
    where ``c`` is decided, their hull where not (the branches are stashed in the slots
    ``taken`` and ``not_taken`` by their :class:`IfElseZero`)."""

    __slots__ = ("taken", "not_taken")

    def __init__(self, out: int, taken: int, not_taken: int) -> None:
        self.out, self.inputs, self.taken, self.not_taken = out, (), taken, not_taken

    def _select(self, regs: Registers) -> tuple:
        o, p, q = self.out, regs.stash[self.taken], regs.stash[self.not_taken]
        nz, z = surely_nonzero(p.cond_lo, p.cond_hi), surely_zero(p.cond_lo, p.cond_hi)
        regs.lo[o] = np.where(nz, p.lo, np.where(z, q.lo, np.minimum(p.lo, q.lo)))
        regs.hi[o] = np.where(nz, p.hi, np.where(z, q.hi, np.maximum(p.hi, q.hi)))
        regs.defined[o] = flag_and(p.cond_defined, flag_and(flag_or_mask(p.defined, z), flag_or_mask(q.defined, nz)))
        regs.continuous[o] = flag_and(
            flag_and(p.cond_continuous, false_where(~(nz | z))),
            flag_and(flag_or_mask(p.continuous, z), flag_or_mask(q.continuous, nz)),
        )
        return nz, z, p, q

    def interval(self, regs: Registers) -> None:
        self._select(regs)

    def affine(self, regs: Registers) -> None:
        nz, z, p, q = self._select(regs)
        Zp, rp = (p.form, p.radius) if p.form is not None else af.constant_form(p.lo, regs.n_sym, regs.boxes)
        Zq, rq = (q.form, q.radius) if q.form is not None else af.constant_form(q.lo, regs.n_sym, regs.boxes)
        regs.set_form(self.out, *af.select_form(nz, z, Zp, rp, Zq, rq, regs.boxes))

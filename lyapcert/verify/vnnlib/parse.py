"""A strict reader of VNN-LIB 1.0 property files, as VNN-COMP writes them.

A property file declares the network's inputs ``X_0 .. X_{n-1}`` and outputs ``Y_0 .. Y_{m-1}``
(``(declare-const X_0 Real)``) and asserts the *unsafe* set: the inputs' box and a condition on
the outputs, possibly a disjunction (``(assert (or (and (<= Y_0 Y_1) (>= Y_0 0.5)) (and ...)))``).
A verifier answers ``sat`` when some input of the box gives outputs in that set (a
counterexample), ``unsat`` when none does.

What is read (everything else is refused by name, with its line, in one
:class:`~lyapcert.errors.VnnlibError`):

* commands ``declare-const`` (sort ``Real``, names ``X_i`` / ``Y_j`` numbered from 0 without
  gaps) and ``assert``; comments ``;`` to the end of the line;
* formulas ``and``, ``or`` (nested freely; expanded to a disjunction of conjunctions, at most
  :data:`MAX_TERMS` of them) and the comparisons ``<= >= < >`` of two terms;
* terms: numerals and decimals (``-0.5``, ``1.5e-3``: read *exactly*, as rationals), variables,
  ``(+ t ...)``, ``(- t)``, ``(- t t ...)``, ``(* c t)`` (at most one factor that is not a
  number), ``(/ t c)`` (``c`` a nonzero number): linear forms;
* per disjunct, a comparison of inputs must bound one input by a number, and a comparison of
  outputs may be any linear form of the outputs; one comparing inputs with outputs is refused.
  Every input needs a lower and an upper bound in every disjunct.

Numbers stay exact (:class:`fractions.Fraction`): a decimal such as ``0.1`` is no float64
number, and the verifier rounds it outward where it proves and checks it exactly where it
shows a counterexample (:mod:`.proof`).
"""

from __future__ import annotations

import dataclasses
import math
import re
from fractions import Fraction
from itertools import product
from pathlib import Path
from typing import Any

from ...errors import VnnlibError

#: The most disjuncts that the expansion of the assertions into a disjunction of conjunctions
#: may produce (each is a branch and bound of its own).
MAX_TERMS = 10_000
#: The largest decimal exponent a number may have (``1e400`` is no float64 number, and
#: ``1e99999999`` would be a rational of a hundred million digits).
MAX_EXPONENT = 400
#: The commands, connectives, comparisons and arithmetic that are read.
COMMANDS = ("declare-const", "assert")
CONNECTIVES = ("and", "or")
COMPARISONS = ("<=", ">=", "<", ">")
ARITHMETIC = ("+", "-", "*", "/")

_TOKEN = re.compile(r"\s+|;[^\n]*|\(|\)|[^\s();]+")
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")
_NAME = re.compile(r"([XY])_(0|[1-9]\d*)")


@dataclasses.dataclass(frozen=True)
class Row:
    """One output constraint ``sum_j coeffs[j] Y_j + const <= 0`` (``< 0`` when ``strict``)."""

    coeffs: tuple[Fraction, ...]
    const: Fraction
    strict: bool

    def holds(self, y: Any) -> bool:
        """Whether the constraint holds at outputs ``y`` (floats, taken exactly; a NaN or
        infinite output satisfies nothing)."""
        if not all(math.isfinite(float(v)) for v in y):
            return False
        s = self.const + sum((c * Fraction(float(v)) for c, v in zip(self.coeffs, y) if c), Fraction(0))
        return s < 0 if self.strict else s <= 0


@dataclasses.dataclass(frozen=True)
class Disjunct:
    """One conjunction of the unsafe set: ``lo <= x <= hi`` (a side strict where marked) and
    every row of ``rows`` (an empty ``rows``: every output of the box is unsafe)."""

    lo: tuple[Fraction, ...]
    hi: tuple[Fraction, ...]
    lo_strict: tuple[bool, ...]
    hi_strict: tuple[bool, ...]
    rows: tuple[Row, ...]

    def contains(self, x: Any) -> bool:
        """Whether the float input ``x`` lies in the box (exactly, strict sides included)."""
        for v, lo, hi, ls, hs in zip(x, self.lo, self.hi, self.lo_strict, self.hi_strict):
            q = Fraction(float(v))
            if q < lo or q > hi or (ls and q == lo) or (hs and q == hi):
                return False
        return True

    def empty(self) -> bool:
        """Whether the box holds no real point."""
        return any(
            lo > hi or (lo == hi and (ls or hs))
            for lo, hi, ls, hs in zip(self.lo, self.hi, self.lo_strict, self.hi_strict)
        )


@dataclasses.dataclass(frozen=True)
class Property:
    """A VNN-LIB property: the unsafe set is the union of ``disjuncts`` (empty ones dropped)."""

    n_inputs: int
    n_outputs: int
    disjuncts: tuple[Disjunct, ...]


def read_property(path: str | Path) -> Property:
    """The property in the file ``path`` (see the module docstring).

    Raises:
        VnnlibError: the file is missing or unreadable, or uses what is not read (named, with
            its line).
    """
    p = Path(path)
    if not p.is_file():
        raise VnnlibError(f"VNN-LIB: no such file {str(p)!r}")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise VnnlibError(f"VNN-LIB: cannot read {str(p)!r} as UTF-8 text ({type(exc).__name__})") from exc
    return parse_property(text)


def parse_property(text: str) -> Property:
    """The property written in ``text`` (see :func:`read_property`)."""
    declared: dict[str, int] = {}
    formulas = []
    for expr in _expressions(text):
        if not isinstance(expr, list) or not expr or not isinstance(expr[0], _Atom):
            raise VnnlibError(f"VNN-LIB line {_line(expr)}: expected a command such as (assert ...), got {_show(expr)}")
        head = expr[0].text
        if head == "declare-const":
            _declare(expr, declared)
        elif head == "assert":
            if len(expr) != 2:
                raise VnnlibError(f"VNN-LIB line {_line(expr)}: assert takes one formula, got {len(expr) - 1}")
            formulas.append(_formula(expr[1], declared))
        else:
            raise VnnlibError(
                f"VNN-LIB line {_line(expr)}: the command {head!r} is not covered; covered: {', '.join(COMMANDS)}"
            )
    n_in, n_out = _count(declared, "X"), _count(declared, "Y")
    terms = [[]] if not formulas else _conjoin(formulas)
    disjuncts = [_disjunct(t, n_in, n_out, k) for k, t in enumerate(terms)]
    return Property(n_in, n_out, tuple(d for d in disjuncts if not d.empty()))


# ---------------------------------------------------------------------------- S-expressions
@dataclasses.dataclass(frozen=True)
class _Atom:
    text: str
    line: int


class _List(list):
    line: int = 0


def _expressions(text: str) -> list[Any]:
    """The top-level S-expressions of ``text`` (atoms as :class:`_Atom`, lists as :class:`_List`)."""
    stack: list[_List] = [_List()]
    line = 1
    for m in _TOKEN.finditer(text):
        tok = m.group()
        if tok == "(":
            new = _List()
            new.line = line
            stack[-1].append(new)
            stack.append(new)
        elif tok == ")":
            if len(stack) == 1:
                raise VnnlibError(f"VNN-LIB line {line}: a ')' closes nothing")
            stack.pop()
        elif not tok[0].isspace() and tok[0] != ";":
            if tok[0] in '|"#' or tok[0] == ":":
                raise VnnlibError(
                    f"VNN-LIB line {line}: the token {tok[:40]!r} is not covered (quoted symbols, "
                    "strings, #x/#b numerals and keywords are not read)"
                )
            stack[-1].append(_Atom(tok, line))
        line += tok.count("\n")
    if len(stack) > 1:
        raise VnnlibError(f"VNN-LIB: the '(' of line {stack[-1].line} is never closed")
    return stack[0]


def _line(expr: Any) -> int:
    return expr.line if isinstance(expr, (_Atom, _List)) else 0


def _show(expr: Any) -> str:
    if isinstance(expr, _Atom):
        return repr(expr.text)
    return "(" + " ".join(_show(e).strip("'") for e in expr)[:60] + ")"


def _declare(expr: list, declared: dict[str, int]) -> None:
    line = _line(expr)
    if len(expr) != 3 or not all(isinstance(e, _Atom) for e in expr[1:]):
        raise VnnlibError(f"VNN-LIB line {line}: expected (declare-const NAME Real), got {_show(expr)}")
    name, sort = expr[1].text, expr[2].text
    if sort != "Real":
        raise VnnlibError(f"VNN-LIB line {line}: {name} is declared {sort!r}; only Real is covered")
    if not _NAME.fullmatch(name):
        raise VnnlibError(
            f"VNN-LIB line {line}: the name {name!r} is not covered; inputs are X_0, X_1, ... and outputs Y_0, Y_1, ..."
        )
    if name in declared:
        raise VnnlibError(f"VNN-LIB line {line}: {name} is declared twice")
    declared[name] = line


def _count(declared: dict[str, int], letter: str) -> int:
    idx = sorted(int(n[2:]) for n in declared if n[0] == letter)
    if idx != list(range(len(idx))):
        missing = min(set(range(len(idx) + 1)) - set(idx))
        raise VnnlibError(
            f"VNN-LIB: {letter}_{missing} is not declared, but {letter}_{idx[-1]} is "
            f"(the {'inputs' if letter == 'X' else 'outputs'} are numbered from 0 without gaps)"
        )
    if not idx:
        raise VnnlibError(f"VNN-LIB: no {'input X_0' if letter == 'X' else 'output Y_0'} is declared")
    return len(idx)


# ---------------------------------------------------------------------------- formulas
#: A comparison in normal form: (linear form {name: coefficient}, constant, strict), meaning
#: ``sum coefficient * name + constant <= 0`` (``< 0`` when strict).
Atom = tuple[dict[str, Fraction], Fraction, bool]


def _formula(expr: Any, declared: dict[str, int]) -> list[list[Atom]]:
    """The formula as a disjunction (outer list) of conjunctions of comparisons."""
    line = _line(expr)
    if not isinstance(expr, list) or not expr or not isinstance(expr[0], _Atom):
        raise VnnlibError(f"VNN-LIB line {line}: expected a formula such as (<= Y_0 0.5), got {_show(expr)}")
    head, args = expr[0].text, expr[1:]
    if head == "and":
        return _conjoin([_formula(a, declared) for a in args])
    if head == "or":
        out = [t for a in args for t in _formula(a, declared)]
        if len(out) > MAX_TERMS:
            raise VnnlibError(f"VNN-LIB line {line}: more than {MAX_TERMS} disjuncts ({len(out)})")
        return out
    if head in COMPARISONS:
        if len(args) != 2:
            raise VnnlibError(f"VNN-LIB line {line}: {head} of {len(args)} terms is not covered; compare two terms")
        (la, ca), (lb, cb) = _term(args[0], declared), _term(args[1], declared)
        if head in ("<=", "<"):
            form, const = _sub(la, lb), ca - cb
        else:
            form, const = _sub(lb, la), cb - ca
        return [[(form, const, head in ("<", ">"))]]
    raise VnnlibError(
        f"VNN-LIB line {line}: the formula {head!r} is not covered; covered: {', '.join(CONNECTIVES + COMPARISONS)}"
    )


def _conjoin(parts: list[list[list[Atom]]]) -> list[list[Atom]]:
    size = 1
    for p in parts:
        size *= len(p)
        if size > MAX_TERMS:
            raise VnnlibError(f"VNN-LIB: the assertions expand to more than {MAX_TERMS} disjuncts of conjunctions")
    return [[a for conj in combo for a in conj] for combo in product(*parts)]


def _sub(a: dict[str, Fraction], b: dict[str, Fraction]) -> dict[str, Fraction]:
    out = dict(a)
    for k, v in b.items():
        out[k] = out.get(k, Fraction(0)) - v
    return {k: v for k, v in out.items() if v}


def _term(expr: Any, declared: dict[str, int]) -> tuple[dict[str, Fraction], Fraction]:
    """A term as a linear form ``({name: coefficient}, constant)``."""
    line = _line(expr)
    if isinstance(expr, _Atom):
        if _NUMBER.fullmatch(expr.text):
            return {}, _number(expr)
        if expr.text not in declared:
            raise VnnlibError(f"VNN-LIB line {line}: {expr.text!r} is neither a declared name nor a number")
        return {expr.text: Fraction(1)}, Fraction(0)
    if not expr or not isinstance(expr[0], _Atom) or expr[0].text not in ARITHMETIC:
        head = _show(expr[0]) if expr else "()"
        raise VnnlibError(f"VNN-LIB line {line}: the term {head} is not covered; covered: {', '.join(ARITHMETIC)}")
    op, args = expr[0].text, [_term(a, declared) for a in expr[1:]]
    if not args or (op == "/" and len(args) != 2):
        raise VnnlibError(f"VNN-LIB line {line}: ({op} ...) of {len(args)} terms is not covered")
    if op == "+" or (op == "-" and len(args) > 1):
        form, const = dict(args[0][0]), args[0][1]
        for f, c in args[1:]:
            form = _sub(form, {k: -v for k, v in f.items()}) if op == "+" else _sub(form, f)
            const = const + c if op == "+" else const - c
        return form, const
    if op == "-":
        return {k: -v for k, v in args[0][0].items()}, -args[0][1]
    if op == "/":
        if args[1][0] or not args[1][1]:
            raise VnnlibError(f"VNN-LIB line {line}: (/ t c) needs a nonzero number c")
        return {k: v / args[1][1] for k, v in args[0][0].items()}, args[0][1] / args[1][1]
    variable = [a for a in args if a[0]]
    if len(variable) > 1:
        raise VnnlibError(f"VNN-LIB line {line}: a product of two variables is not linear, not covered")
    scale = Fraction(1)
    for f, c in args:
        if not f:
            scale *= c
    if not variable:
        return {}, scale
    f, c = variable[0]
    return {k: v * scale for k, v in f.items() if v * scale}, c * scale


def _number(atom: _Atom) -> Fraction:
    m = _NUMBER.fullmatch(atom.text)
    assert m is not None  # the caller matched it
    if m.group(2) and abs(int(m.group(2)[1:])) > MAX_EXPONENT:
        raise VnnlibError(f"VNN-LIB line {atom.line}: the number {atom.text!r} is beyond float64's range, not covered")
    return Fraction(atom.text)


# ---------------------------------------------------------------------------- disjuncts
def _disjunct(atoms: list[Atom], n_in: int, n_out: int, k: int) -> Disjunct:
    lo: list[Fraction | None] = [None] * n_in
    hi: list[Fraction | None] = [None] * n_in
    lo_s, hi_s = [False] * n_in, [False] * n_in
    rows = []
    for form, const, strict in atoms:
        kinds = {name[0] for name in form}
        if kinds == {"X", "Y"}:
            raise VnnlibError(f"VNN-LIB: a comparison of inputs with outputs ({_form_text(form)}) is not covered")
        if not kinds:  # a comparison of numbers: true (dropped) or false (the disjunct is empty)
            if const < 0 or (const == 0 and not strict):
                continue
            return Disjunct((Fraction(1),) * n_in, (Fraction(0),) * n_in, (False,) * n_in, (False,) * n_in, ())
        if kinds == {"Y"}:
            coeffs = tuple(form.get(f"Y_{j}", Fraction(0)) for j in range(n_out))
            rows.append(Row(coeffs, const, strict))
            continue
        if len(form) != 1:
            raise VnnlibError(
                f"VNN-LIB: a constraint between inputs ({_form_text(form)}) is not covered; "
                "only bounds of one input by a number"
            )
        ((name, a),) = form.items()
        i, bound = int(name[2:]), -const / a
        if a > 0 and (hi[i] is None or bound < hi[i] or (bound == hi[i] and strict)):  # type: ignore[operator]
            hi[i], hi_s[i] = bound, strict
        elif a < 0 and (lo[i] is None or bound > lo[i] or (bound == lo[i] and strict)):  # type: ignore[operator]
            lo[i], lo_s[i] = bound, strict
    for i in range(n_in):
        if lo[i] is None or hi[i] is None:
            side = "lower" if lo[i] is None else "upper"
            raise VnnlibError(
                f"VNN-LIB: X_{i} has no {side} bound in disjunct {k} of the assertions; every input needs both"
            )
    return Disjunct(tuple(lo), tuple(hi), tuple(lo_s), tuple(hi_s), tuple(rows))  # type: ignore[arg-type]


def _form_text(form: dict[str, Fraction]) -> str:
    return " + ".join(f"{v} {k}" for k, v in sorted(form.items()))

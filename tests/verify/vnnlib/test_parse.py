"""lyapcert.verify.vnnlib.parse: the strict VNN-LIB reader.

Generated property files (boxes, disjunctions of conjunctions of linear output constraints,
numbers in every notation VNN-COMP files use) read back exactly as generated; everything the
reader does not cover is refused by name, with its line.
"""

from __future__ import annotations

import math
from fractions import Fraction

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from lyapcert.errors import VnnlibError
from lyapcert.verify.vnnlib.parse import MAX_TERMS, Row, parse_property, read_property


def header(n_in, n_out):
    return "".join(f"(declare-const X_{i} Real)\n" for i in range(n_in)) + "".join(
        f"(declare-const Y_{j} Real)\n" for j in range(n_out)
    )


def box(lo, hi):
    return "".join(f"(assert (>= X_{i} {a}))\n(assert (<= X_{i} {b}))\n" for i, (a, b) in enumerate(zip(lo, hi)))


decimals = st.fractions(min_value=-1000, max_value=1000, max_denominator=1).flatmap(
    lambda whole: st.integers(0, 10**6).map(lambda frac: whole + Fraction(frac, 10**6))
)


def written(q: Fraction, style: int) -> str:
    """``q`` (a multiple of 1e-6) written as VNN-COMP files write numbers."""
    if style == 0:
        return f"{float(q)!r}" if Fraction(float(q)) == q else _decimal(q)
    if style == 1:
        return _decimal(q)
    if style == 2:  # scientific
        mantissa = q * 10**6
        return f"{mantissa.numerator}e-6"
    return f"(- {_decimal(-q)})"  # SMT-LIB's negation


def _decimal(q: Fraction) -> str:
    sign = "-" if q < 0 else ""
    q = abs(q)
    whole, frac = divmod(q * 10**6, 10**6)
    return f"{sign}{int(whole)}.{int(frac):06d}"


@st.composite
def properties(draw):
    n_in, n_out = draw(st.integers(1, 4)), draw(st.integers(1, 3))
    lo = [draw(decimals) for _ in range(n_in)]
    hi = [a + draw(decimals).__abs__() for a in lo]
    disjuncts = []
    for _ in range(draw(st.integers(1, 3))):
        rows = []
        for _ in range(draw(st.integers(1, 3))):
            coeffs = [Fraction(draw(st.integers(-3, 3))) for _ in range(n_out)]
            rows.append((coeffs, draw(decimals), draw(st.sampled_from(["<=", "<", ">=", ">"]))))
        disjuncts.append(rows)
    styles = draw(st.lists(st.integers(0, 3), min_size=64, max_size=64))
    return n_in, n_out, lo, hi, disjuncts, styles


def number_comparison_holds(op, c):
    """Whether ``0 op c`` holds: a row whose coefficients are all zero compares numbers only."""
    return {"<=": 0 <= c, "<": 0 < c, ">=": 0 >= c, ">": 0 > c}[op]


def render(n_in, n_out, lo, hi, disjuncts, styles):
    """The file, and the rows the reader must produce for each disjunct that is not empty (one
    with a false comparison of numbers, ``0 < 0`` say, is empty, and the reader drops it)."""
    s = iter(styles * 10)
    text = header(n_in, n_out) + "; a comment\n"
    text += "".join(
        f"(assert (<= {written(a, next(s))} X_{i}))\n(assert (>= {written(b, next(s))} X_{i}))\n"
        for i, (a, b) in enumerate(zip(lo, hi))
    )
    conj, expected = [], []
    for rows in disjuncts:
        parts, want = [], []
        for coeffs, c, op in rows:
            terms = " ".join(f"(* {int(a)} Y_{j})" for j, a in enumerate(coeffs) if a) or "0"
            parts.append(f"({op} (+ {terms}) {written(c, next(s))})")
            sign = 1 if op in ("<=", "<") else -1
            want.append(Row(tuple(sign * a for a in coeffs), -sign * c, op in ("<", ">")))
        conj.append("(and " + " ".join(parts) + ")")
        if all(any(coeffs) or number_comparison_holds(op, c) for coeffs, c, op in rows):
            expected.append(want)
    return text + "(assert (or " + "\n  ".join(conj) + "))\n", expected


@given(properties())
@example((1, 1, [Fraction(0)], [Fraction(0)], [[([Fraction(0)], Fraction(0), "<")]], [0] * 64))  # 0 < 0: empty
@example((1, 2, [Fraction(0)], [Fraction(1)], [[([Fraction(0)] * 2, Fraction(0), "<=")], [([Fraction(1), Fraction(0)], Fraction(1), ">")]], [1] * 64))  # fmt: skip
def test_generated_properties_read_back_exactly(p):
    n_in, n_out, lo, hi, disjuncts, styles = p
    text, expected = render(*p)
    prop = parse_property(text)
    assert (prop.n_inputs, prop.n_outputs) == (n_in, n_out)
    assert len(prop.disjuncts) == len(expected)
    for d, want in zip(prop.disjuncts, expected, strict=True):
        assert list(d.lo) == lo and list(d.hi) == hi
        assert not any(d.lo_strict) and not any(d.hi_strict)
        for row, w in zip(d.rows, want):
            if not any(w.coeffs):  # a comparison of numbers: dropped when true, the disjunct empty when false
                continue
            assert row == w


def test_numbers_are_exact_and_strict_bounds_are_kept():
    prop = parse_property(header(1, 1) + "(assert (> X_0 0.1)) (assert (<= X_0 1e-1))")
    assert prop.disjuncts == ()  # 0.1 < x <= 0.1: empty, exactly (no float rounding made it a point)
    prop = parse_property(header(1, 1) + "(assert (> X_0 0.1)) (assert (<= X_0 .3)) (assert (<= Y_0 (/ 1 3)))")
    (d,) = prop.disjuncts
    assert d.lo == (Fraction(1, 10),) and d.lo_strict == (True,) and d.hi == (Fraction(3, 10),)
    assert d.rows == (Row((Fraction(1),), Fraction(-1, 3), False),)
    assert d.contains([0.3]) is (Fraction(0.3) <= Fraction(3, 10))
    assert d.contains([0.1]) and not d.contains([math.nextafter(0.1, 0)])  # float 0.1 > 1/10 > the float below


def test_a_disjunction_of_input_boxes_gives_one_disjunct_each():
    text = header(1, 1) + "(assert (or (and (>= X_0 0) (<= X_0 1)) (and (>= X_0 2) (<= X_0 3))))(assert (<= Y_0 0))"
    prop = parse_property(text)
    assert [(d.lo, d.hi) for d in prop.disjuncts] == [((0,), (1,)), ((2,), (3,))]


BOX = box([0], [1])
REFUSED = [
    ("(check-sat)", r"line \d+: the command 'check-sat' is not covered"),
    ("(declare-const X_1 Int)", r"X_1 is declared 'Int'; only Real"),
    ("(declare-const Z_0 Real)", r"the name 'Z_0' is not covered"),
    ("(declare-const X_0 Real)", r"X_0 is declared twice"),
    ("(declare-const X_2 Real)", r"X_1 is not declared, but X_2 is"),
    ("(assert (= Y_0 1))", r"the formula '=' is not covered"),
    ("(assert (not (<= Y_0 1)))", r"the formula 'not' is not covered"),
    ("(assert (=> (<= Y_0 1) (<= Y_0 2)))", r"the formula '=>' is not covered"),
    ("(assert (<= (* Y_0 Y_0) 1))", r"a product of two variables is not linear"),
    ("(assert (<= (exp Y_0) 1))", r"the term 'exp' is not covered"),
    ("(assert (<= X_0 Y_0))", r"a comparison of inputs with outputs"),
    ("(declare-const X_1 Real)(assert (<= (+ X_0 X_1) 1))", r"a constraint between inputs \(1 X_0 \+ 1 X_1\)"),
    ("(assert (<= Y_0 1 2))", r"<= of 3 terms is not covered"),
    ("(assert (<= Y_0 1e999))", r"beyond float64's range"),
    ("(assert (<= Y_0 |odd name|))", r"quoted symbols"),
    ("(assert (<= Y_0 #x10))", r"#x/#b numerals"),
    ("(assert (<= Y_0 W))", r"'W' is neither a declared name nor a number"),
    ("(assert (<= Y_0 (/ 1 0)))", r"\(/ t c\) needs a nonzero number"),
    ("(assert (<= Y_0 1)", r"the '\(' of line \d+ is never closed"),
    ("(assert (<= Y_0 1)))", r"a '\)' closes nothing"),
    ("(assert)", r"assert takes one formula, got 0"),
]


@pytest.mark.parametrize("extra, match", REFUSED)
def test_what_is_not_covered_is_refused_by_name(extra, match):
    with pytest.raises(VnnlibError, match=match) as err:
        parse_property(header(1, 1) + BOX + extra)
    assert "\n" not in str(err.value)


def test_every_input_needs_both_bounds_in_every_disjunct():
    with pytest.raises(VnnlibError, match=r"X_0 has no upper bound in disjunct 1"):
        parse_property(header(1, 1) + "(assert (>= X_0 0))(assert (or (<= X_0 1) (<= Y_0 0)))")
    with pytest.raises(VnnlibError, match=r"no output Y_0 is declared"):
        parse_property(header(1, 0) + BOX)


def test_an_expansion_past_max_terms_is_refused():
    ors = "".join(f"(assert (or (<= Y_0 {k}) (>= Y_0 {k + 1})))" for k in range(14))  # 2^14 > MAX_TERMS
    assert 2**14 > MAX_TERMS
    with pytest.raises(VnnlibError, match=rf"more than {MAX_TERMS} disjuncts"):
        parse_property(header(1, 1) + BOX + ors)


def test_files(tmp_path):
    with pytest.raises(VnnlibError, match=r"no such file"):
        read_property(tmp_path / "missing.vnnlib")
    (tmp_path / "bad.vnnlib").write_bytes(b"\xff\xfe(")
    with pytest.raises(VnnlibError, match=r"cannot read .* as UTF-8"):
        read_property(tmp_path / "bad.vnnlib")
    (tmp_path / "ok.vnnlib").write_text(header(1, 1) + BOX + "(assert (<= Y_0 0))")
    assert read_property(tmp_path / "ok.vnnlib").n_inputs == 1

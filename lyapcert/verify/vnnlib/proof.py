"""``verify_onnx(model, property)``: a VNN-LIB property of an ONNX network, proved or refuted.

The answer is VNN-COMP's: ``unsat`` (no input of the property's box gives outputs in its unsafe
set: proved), ``sat`` (a counterexample, with its inputs ``X_i`` and outputs ``Y_j``),
``unknown`` (neither, with the reason) or ``timeout``.

**What ``unsat`` proves.** The network read by :func:`~lyapcert.verify.from_onnx` is the
graph's function *in real arithmetic* of its weights cast exactly to float64 (the same
function :func:`~lyapcert.verify.certify` proves things about). ``unsat`` says: for every real
input of each disjunct's box, some output constraint of the disjunct fails for that real
function. Decimal constants are taken exactly (:mod:`.parse`) and rounded outward where they
enter float64 (the boxes outward, the constants and coefficients as :mod:`.bounds` states).
It says nothing about float32 inference: ONNX Runtime rounds every operation of a float32
network, and near a constraint's boundary its outputs can fall on the other side.

**What ``sat`` shows.** A counterexample is an input in the box, representable in the
network's input type (a float32 network is given float32 numbers), at which the outputs
satisfy every constraint of one disjunct three times over: as ONNX Runtime computes them, as
the CasADi twin computes them in float64, and for the real-arithmetic function (its outward
rounded enclosure at that point lies in the unsafe set). The outputs reported are ONNX
Runtime's, as VNN-COMP's checker recomputes them. A candidate that passes one test but not all
is not reported; the search goes on, and may end ``unknown``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import DimensionError, VnnlibError
from ...options import Integer, Option, Real, seed_option, validate
from ..convert.from_onnx import from_onnx, onnx_runtime
from ..interval import IntervalFunction
from .bounds import RowBounds, float_down, float_up
from .parse import Disjunct, Property, Row, read_property
from .search import SAT, Search

#: The options of :func:`verify_onnx`, each declared once (:mod:`lyapcert.options`).
VERIFY_ONNX_OPTIONS: tuple[Option, ...] = (
    Real(
        "timeout",
        300.0,
        above=0,
        help="wall-time budget in seconds, reading the files included; then the answer is timeout",
    ),
    Integer("batch", 1024, minimum=1, maximum=10**5, why="memory", help="boxes bounded together (one vectorised pass)"),
    Integer("max_depth", 200, minimum=0, help="bisections of one box before it is left open"),
    Integer("max_frontier", 2_000_000, minimum=1, maximum=10**7, why="memory", help="boxes waiting before giving up"),
    Integer("attack_points", 256, minimum=0, maximum=10**5, why="memory", help="random starts of the descent"),
    seed_option("of the descent's random starts"),
)


@dataclasses.dataclass(frozen=True)
class VnnlibResult:
    """The answer to one property.

    Attributes:
        status: ``"unsat"``, ``"sat"``, ``"unknown"`` or ``"timeout"``.
        x, y: the counterexample's inputs and (ONNX Runtime's) outputs for ``sat``, else None.
        disjunct: which disjunct of the unsafe set the counterexample lies in (``sat``).
        seconds: the wall time from the call (reading the files and the ONNX Runtime check
            included), as ``timeout`` counts it.
        boxes: boxes bounded; open_boxes: boxes left undecided.
        reason: why the answer is what it is, in one line.
    """

    status: str
    x: tuple[float, ...] | None
    y: tuple[float, ...] | None
    disjunct: int | None
    seconds: float
    boxes: int
    open_boxes: int
    reason: str

    def to_vnncomp(self) -> str:
        """The result as VNN-COMP writes it: the status on the first line, then for ``sat``
        ``((X_0 v) (X_1 v) ... (Y_0 v) ...)``, one pair a line, every number its float64's
        shortest exact decimal."""
        if self.status != SAT or self.x is None or self.y is None:
            return self.status + "\n"
        pairs = [f"(X_{i} {v!r})" for i, v in enumerate(self.x)] + [f"(Y_{j} {v!r})" for j, v in enumerate(self.y)]
        return "sat\n(" + "\n ".join(pairs) + ")\n"


def verify_onnx(model: Any, prop: Any, **options: Any) -> VnnlibResult:
    """Prove or refute the VNN-LIB property ``prop`` of the ONNX network ``model``.

    Args:
        model: the path of an ``.onnx`` file (or an ``onnx.ModelProto``): one input
            ``(batch, n)``, one output of ``m`` numbers (:func:`~lyapcert.verify.from_onnx`).
        prop: the path of a ``.vnnlib`` file, or a :class:`~.parse.Property`.
        **options: :data:`VERIFY_ONNX_OPTIONS` (``timeout`` 300 s, ``batch``, ``max_depth``,
            ``max_frontier``, ``attack_points``, ``seed``).

    Returns:
        The :class:`VnnlibResult` (see the module docstring for what each status proves).

    Raises:
        VnnlibError: the property uses what is not covered, or a bound is beyond float64.
        DimensionError: the property's inputs or outputs do not match the network's.
        UnsupportedOnnxError, InvalidInputError, MissingDependencyError: from
            :func:`~lyapcert.verify.from_onnx` (reading and checking the network).
    """
    start = time.monotonic()
    opt = validate(VERIFY_ONNX_OPTIONS, options, "verify_onnx")
    if isinstance(prop, (str, Path)):
        prop = read_property(prop)
    if not isinstance(prop, Property):
        raise VnnlibError(f"verify_onnx needs a .vnnlib path or a Property; got {type(prop).__name__}")
    boxes = [_outward_box(d) for d in prop.disjuncts]
    hull = (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)) if boxes else None
    fn = from_onnx(model, dim=prop.n_inputs, check_box=hull)
    if int(fn.numel_out()) != prop.n_outputs:
        raise DimensionError(
            f"verify_onnx: the property declares {prop.n_outputs} outputs Y_j, the network computes "
            f"{int(fn.numel_out())}"
        )
    if not prop.disjuncts:
        return VnnlibResult("unsat", None, None, None, 0.0, 0, 0, "the unsafe set is empty (its boxes hold no point)")
    rows: list[Row] = sorted({r for d in prop.disjuncts for r in d.rows}, key=repr)
    index = {r: k for k, r in enumerate(rows)}
    members = [[index[r] for r in d.rows] for d in prop.disjuncts]
    bounds = RowBounds(fn, rows)
    witness = _Witness(model, fn, prop)
    out = Search(bounds, boxes, members, witness, opt, start=start).run()
    x = y = None
    if out.witness is not None:
        x, y = tuple(float(v) for v in out.witness[1]), tuple(float(v) for v in out.witness[2])
    return VnnlibResult(
        out.status,
        x,
        y,
        None if out.witness is None else out.witness[0],
        out.seconds,
        out.boxes,
        out.open_boxes,
        out.reason or "a counterexample checked by ONNX Runtime, CasADi and its enclosure",
    )


def _outward_box(d: Disjunct) -> tuple[np.ndarray, np.ndarray]:
    """The smallest float64 box that holds the disjunct's real box."""
    lo = np.array([float_down(q, f"the lower bound of X_{i}") for i, q in enumerate(d.lo)])
    hi = np.array([float_up(q, f"the upper bound of X_{i}") for i, q in enumerate(d.hi)])
    return lo, hi


class _Witness:
    """The test of a candidate counterexample (see the module docstring): ``(x, y)`` or None."""

    def __init__(self, model: Any, fn: Any, prop: Property) -> None:
        self.session, self.x_name, self.y_name, self.dtype = onnx_runtime(model)
        self.fn, self.prop = fn, prop
        self.F = IntervalFunction(fn)
        self.inward = [_inward_box(d, self.dtype) for d in prop.disjuncts]

    def __call__(self, d: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        disjunct, box = self.prop.disjuncts[d], self.inward[d]
        if box is None:
            return None
        xr = np.clip(np.asarray(x, dtype=np.float64), box[0], box[1]).astype(self.dtype)
        x64 = xr.astype(np.float64)
        if not disjunct.contains(x64):
            return None
        y_cas = np.asarray(self.fn(x64), dtype=float).ravel()
        if not all(r.holds(y_cas) for r in disjunct.rows):
            return None
        y_ort = np.asarray(self.session.run([self.y_name], {self.x_name: xr[None, :]})[0], dtype=np.float64).ravel()
        if y_ort.shape != y_cas.shape or not all(r.holds(y_ort) for r in disjunct.rows):
            return None
        res = self.F.point(x64[:, None])
        lo, hi, ok = res.lo[0][:, 0], res.hi[0][:, 0], res.defined[0][:, 0]
        if not (ok.all() and np.isfinite(lo).all() and np.isfinite(hi).all()):
            return None
        if not all(_row_certain(r, lo, hi) for r in disjunct.rows):
            return None
        return x64, y_ort


def _row_certain(row: Row, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether the row holds for every ``y`` in ``[lo, hi]`` (exact rational arithmetic)."""
    top = row.const + sum(
        (a * Fraction(float(hi[j] if a > 0 else lo[j])) for j, a in enumerate(row.coeffs) if a), Fraction(0)
    )
    return top < 0 if row.strict else top <= 0


def _inward_box(d: Disjunct, dtype: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """The box of the disjunct's points representable in ``dtype`` (None: there is none)."""
    lo, hi = [], []
    for q, s, q2, s2 in zip(d.lo, d.lo_strict, d.hi, d.hi_strict):
        a, b = _inward(q, s, dtype, up=True), _inward(q2, s2, dtype, up=False)
        if a is None or b is None or a > b:
            return None
        lo.append(a)
        hi.append(b)
    return np.array(lo), np.array(hi)


def _inward(q: Fraction, strict: bool, dtype: Any, up: bool) -> float | None:
    """The ``dtype`` number nearest the bound ``q`` on its inner side (``up``: the smallest one
    ``>= q``, or ``> q`` when ``strict``; else the largest ``<= q`` / ``< q``); None: none is finite."""
    with np.errstate(over="ignore"):
        v = dtype(float(q)) if abs(q) < 10**308 else dtype(np.inf if q > 0 else -np.inf)
    target = dtype(np.inf if up else -np.inf)
    for _ in range(4):  # the float64 nearest q, then cast: a few steps at most
        if not math.isfinite(float(v)):
            return None
        f = Fraction(float(v))
        if not ((f < q or (strict and f == q)) if up else (f > q or (strict and f == q))):
            return float(v)
        v = np.nextafter(v, target)
    return None

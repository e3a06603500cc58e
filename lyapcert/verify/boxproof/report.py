"""What :func:`lyapcert.verify.certify` returns: which boxes were proved, which stay open.

The verdict is exactly one of

* ``"certified on D minus B(r_min)"`` -- every box of the domain ``D`` that is not entirely
  inside the open ball ``B(r_min)`` around the target was proved for every condition;
* ``"not certified: N counterexamples"`` -- sampled points (outside the ball) where a condition
  fails, re-checked in float64 with the original model;
* ``"undecided: K boxes open (volume fraction f)"`` -- the budget (boxes, depth or time) ran
  out before every box was decided; open boxes are listed, never counted as proved.

**Files.** :meth:`CertificateReport.save` writes ``certificate.json``. Its leaf boxes (kept for
the figure and :meth:`~CertificateReport.proved_boxes_containing`) are written inline up to
:data:`INLINE_LEAVES` of them; beyond that into the binary sidecar ``certificate.leaves.npz``
(``lo``/``hi`` as the leaves' bisection paths from the domain, one or two bytes per axis, or as
float64 where a leaf is not a bisection of it; int8 ``status``, int16 ``depth``, bool ``proved``;
compressed), whose SHA-256 the JSON records and :meth:`~CertificateReport.load` checks: a sidecar that is not the
one the JSON was written with is refused. (Every leaf in JSON made a 4-D certificate 20 MB.)
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ... import atomic
from ...errors import InvalidInputError, ModelFileError, UnknownNameError
from ..core.boxes import boxes_from_paths, path_codes
from ..core.critical import ProvedCriticalPoint
from ..core.plot import plot_certificate
from ..core.report_base import Record, Report, box_text, not_stored, numbers, record, records

VERDICT_CERTIFIED = "certified on D minus B(r_min)"
#: Leaf status codes of :attr:`CertificateReport.leaves` ``["status"]``.
STATUS = ("proved", "excluded", "undecided", "refuted")
#: Leaf boxes written inline into the JSON by default at most; more go to the sidecar
#: (see :meth:`CertificateReport.save_json`).
INLINE_LEAVES = 2_000
#: The sidecar of ``<stem>.json``: ``<stem>.leaves.npz``.
SIDECAR_SUFFIX = ".leaves.npz"
#: The arrays of :attr:`CertificateReport.leaves` and their dtypes in the sidecar.
LEAF_ARRAYS = {"lo": np.float64, "hi": np.float64, "status": np.int8, "depth": np.int16, "proved": np.bool_}


def sidecar_path(json_path: str | Path) -> Path:
    """``certificate.leaves.npz`` beside ``certificate.json``."""
    json_path = Path(json_path)
    return json_path.with_name(json_path.stem + SIDECAR_SUFFIX)


def sidecar_arrays(leaves: dict[str, Any], domain: tuple[Any, Any] | None = None) -> dict[str, np.ndarray]:
    """What the sidecar stores of ``leaves``: :data:`LEAF_ARRAYS`, except that with the ``domain``
    ``(lo, hi)`` the corners are stored as ``paths``, their bisection codes
    (:func:`~lyapcert.verify.core.boxes.path_codes`: 1 or 2 bytes per axis instead of 16, exact),
    when every leaf is a box the bisections of the domain make."""
    arrays: dict[str, np.ndarray] = {k: np.ascontiguousarray(leaves[k], dtype=t) for k, t in LEAF_ARRAYS.items()}
    if domain is not None:
        codes = path_codes(arrays["lo"], arrays["hi"], np.asarray(domain[0], float), np.asarray(domain[1], float))
        if codes is not None:
            del arrays["lo"], arrays["hi"]
            arrays["paths"] = codes
    return arrays


def leaves_npz(leaves: dict[str, Any], domain: tuple[Any, Any] | None = None) -> bytes:
    """The sidecar's bytes: :func:`sidecar_arrays` of ``leaves``, compressed ``.npz``."""
    return npz_bytes(sidecar_arrays(leaves, domain))


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """``arrays`` as the bytes of a compressed ``.npz``."""
    buffer = io.BytesIO()
    # dict[str, Any]: np.savez_compressed types its **arrays as it types its allow_pickle: bool
    kept: dict[str, Any] = arrays
    np.savez_compressed(buffer, **kept)
    return buffer.getvalue()


def read_sidecar(path: Path, sha256: str, fix: str, domain: tuple[Any, Any] | None = None) -> dict[str, np.ndarray]:
    """The leaves stored in the sidecar ``path``, refused unless its bytes hash to ``sha256``.

    Raises:
        ModelFileError: missing, unreadable, another file than the JSON names (hash), or not
            the arrays of :data:`LEAF_ARRAYS`; one line with ``fix``.
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ModelFileError(f"the certificate's leaves {path} cannot be read ({exc.strerror or exc}); {fix}") from None
    got = hashlib.sha256(raw).hexdigest()
    if got != sha256:
        raise ModelFileError(
            f"{path} is not the sidecar its certificate was written with (sha256 {got[:12]}, the JSON "
            f"records {str(sha256)[:12]}); {fix}"
        )
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            corners = ("lo", "hi") if "paths" in z.files else ()  # stored as bisection paths of the domain
            leaves: dict[str, np.ndarray] = {
                k: np.asarray(z[k], dtype=t) for k, t in LEAF_ARRAYS.items() if k not in corners
            }
            if corners:
                if domain is None:
                    raise ValueError("the domain is needed to read leaves stored as paths")
                leaves["lo"], leaves["hi"] = boxes_from_paths(
                    np.asarray(z["paths"]), np.asarray(domain[0], float), np.asarray(domain[1], float)
                )
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise ModelFileError(
            f"{path} does not hold the certificate's leaf arrays ({type(exc).__name__}); {fix}"
        ) from None
    return leaves


@record
class OpenBox(Record):
    """A box left undecided.

    Attributes:
        lo, hi: its corners.
        depth: bisections from the domain.
        failed: the conditions not proved on it.
        bounds: the last interval bounds of those conditions (``"V >="``: a lower bound of
            ``V``; ``"|gradV|^2 >="``; ``"Vdot <="``), from the box itself or, for a box the
            budget left unevaluated, from its parent.
        reason: ``"depth"`` (``max_depth`` reached), ``"boxes"`` or ``"time"`` (the budget ran
            out while it waited).
    """

    lo: list[float] = numbers()
    hi: list[float] = numbers()
    depth: int
    failed: list[str]
    bounds: dict[str, float] = numbers()
    reason: str


@record
class BoxCounterexample(Record):
    """A sampled point outside the ball where a condition fails (float64, original model).

    Attributes:
        condition: ``"positivity"`` (``V <= 0`` or not finite) or ``"decrease"`` (``Vdot >= 0``
            or not finite).
        point: the state; ``V``, ``Vdot``: the re-checked values there (``Vdot`` is ``None``
            without a field).
        box_lo, box_hi, depth: the box it was sampled in (never proved).
    """

    condition: str
    point: list[float] = numbers()
    V: float = numbers()
    Vdot: float | None = numbers()
    box_lo: list[float] = numbers()
    box_hi: list[float] = numbers()
    depth: int


@record
class CertificateReport(Report):
    """The result of :func:`lyapcert.verify.certify`.

    Attributes:
        verdict: see the module docstring; ``certified``: whether it is the first one.
        conditions: the conditions proved box by box (``"positivity"``: ``V > 0``;
            ``"decrease"``: ``Vdot < 0``).
        routes: how each condition is proved (text).
        dim, lo, hi: the domain box ``D``; ``r_min``, ``r_min_rule``: the excluded open ball.
        fractions: volume fractions of ``D`` in ``proved`` / ``excluded`` (boxes inside the
            ball) / ``undecided`` / ``refuted`` (boxes holding a counterexample) leaves; they sum
            to 1. A leaf partly inside the ball counts with its whole volume.
        proved_fraction: per condition, the volume fraction of ``D`` where it was proved
            (including leaves where another condition stayed open).
        boxes: counts: ``evaluated`` (interval evaluations of a box), ``leaves``, one count per
            status, ``max_depth`` reached, ``samples`` re-checked.
        route_counts: per condition, how many leaves each route proved (``"naive"``: plain
            interval bound, ``"mean_value"``: the centred form was the tighter,
            ``"eq9"``: Eq. 9 via ``V > 0`` and ``|gradV|^2 > guard``, ``"direct"``: a bound of
            ``Vdot``).
        open_boxes: the undecided boxes (at most ``max_report``; ``n_open`` counts all).
        counterexamples: at most ``max_report``; ``n_counterexamples`` counts all (one per box).
        critical_points: zeros of ``gradV`` proved in tiny boxes of ``D`` minus the ball, where
            ``Vdot = 0`` (:mod:`~lyapcert.verify.core.critical`): each refutes the decrease.
        proof_route: what proved the verdict's conditions: ``"engine"`` (the branch and bound
            over ``D``) or ``"global"`` (a proved :class:`~lyapcert.verify.GlobalCertificate` of
            the same weights, whose obligations imply the box statement:
            :mod:`lyapcert.verify.boxproof.route`); reports written before the route read ``"engine"``.
        global_route: what the global route found: ``taken``, ``reason`` and, when a global
            certificate was made or given, its ``verdict``, ``model_sha256``, ``obligations``
            (name, status, method), ``obligations_sha256``, ``reused``, ``seconds``; empty in
            reports written before the route.
        trace: the search's progress, ``[seconds from the start, fraction of D's volume in leaves
            proved for every condition]`` after each batch (at most 512 points, thinned evenly;
            for plots of proved volume against time); empty on the global route and in reports
            written before it.
        energy, field: what was certified; ``seconds``, ``timings``; ``settings``; ``notes``.
        leaves: every leaf box (``lo``, ``hi`` arrays ``(L, n)``, ``status`` codes into
            :data:`STATUS`, ``depth``, ``proved`` ``(L, len(conditions))``: which conditions
            were proved on it), for plots; ``None`` when not kept.
    """

    FORMAT = "lyapcert-certificate/1"
    FILE_STEM = "certificate"
    TITLE = "lyapcert certify: interval branch-and-bound over the CasADi graph (a proof where it succeeds)"

    verdict: str
    certified: bool
    conditions: list[str]
    routes: dict[str, str]
    dim: int
    lo: list[float]
    hi: list[float]
    r_min: float
    r_min_rule: str
    fractions: dict[str, float] = numbers()
    proved_fraction: dict[str, float] = numbers()
    boxes: dict[str, int] = numbers()
    route_counts: dict[str, dict[str, int]] = numbers()
    open_boxes: list[OpenBox] = records(OpenBox)
    n_open: int
    counterexamples: list[BoxCounterexample] = records(BoxCounterexample)
    n_counterexamples: int
    proof_route: str = "engine"
    critical_points: list[ProvedCriticalPoint] = records(ProvedCriticalPoint, default_factory=list)
    global_route: dict[str, Any] = numbers(default_factory=dict)
    trace: list[list[float]] = numbers(default_factory=list)
    leaves: dict[str, np.ndarray] | None = not_stored(default=None, repr=False)

    # ------------------------------------------------------------------ text
    def text_body(self) -> list[str]:
        lines = [
            f"domain: D = box {box_text(self.lo, self.hi)} (dim {self.dim}) minus the open ball "
            f"|x| < r_min = {self.r_min:.4g} ({self.r_min_rule})"
        ]
        lines += [f"  {c}: {self.routes.get(c, '')}" for c in self.conditions]
        lines.append(self.route_line())
        b = self.boxes
        lines.append(
            f"boxes:  {b.get('evaluated', 0)} evaluated, {b.get('leaves', 0)} leaves: {b.get('proved', 0)} proved, "
            f"{b.get('excluded', 0)} inside the ball, {b.get('undecided', 0)} undecided, {b.get('refuted', 0)} with a "
            f"counterexample; depth up to {b.get('max_depth', 0)}; {b.get('samples', 0)} points re-checked"
        )
        lines.append("volume of D: " + ", ".join(f"{k} {self.fractions.get(k, 0.0):.6g}" for k in STATUS))
        lines.append(
            "proved volume fraction per condition: "
            + ", ".join(f"{k} {v:.6g}" for k, v in self.proved_fraction.items())
        )
        rc = "; ".join(
            f"{c}: " + ", ".join(f"{r} {n}" for r, n in d.items()) for c, d in self.route_counts.items() if d
        )
        if rc:
            lines.append(f"leaves proved by route: {rc}")
        return lines + self._counterexample_lines() + self._open_box_lines()

    def route_line(self) -> str:
        """One line: which route proved what (``proof_route``, ``global_route``)."""
        g = self.global_route
        if self.proof_route == "global":
            return (
                f"route: global -- V > 0 and Vdot < 0 on D minus B(r_min) follow from the global certificate "
                f"({g.get('verdict', '')}; obligations sha256 {str(g.get('obligations_sha256', ''))[:12]}"
                f"{', reused' if g.get('reused') else ''}); the box search did not run"
            )
        why = f" (global route not taken: {g['reason']})" if g.get("reason") else ""
        return f"route: engine -- the box branch and bound decided every condition{why}"

    def _counterexample_lines(self) -> list[str]:
        lines = ["", "proved critical points of V (Vdot = 0 there):"] if self.critical_points else []
        lines += [f"  {c.describe()}" for c in self.critical_points]
        return lines + self._sampled_counterexample_lines()

    def _sampled_counterexample_lines(self) -> list[str]:
        if not self.counterexamples:
            return []
        lines = [
            "",
            f"counterexamples ({self.n_counterexamples}, one per box, re-checked in float64 with the original model):",
        ]
        for c in self.counterexamples:
            pt = ", ".join(f"{p:.6g}" for p in c.point)
            vd = "" if c.Vdot is None else f"  Vdot = {c.Vdot:.6g}"
            lines.append(f"  {c.condition:<10}  x = ({pt})  V = {c.V:.6g}{vd}  (box depth {c.depth})")
        if self.n_counterexamples > len(self.counterexamples):
            lines.append(f"  ... {self.n_counterexamples - len(self.counterexamples)} more")
        return lines

    def _open_box_lines(self) -> list[str]:
        if not self.open_boxes:
            return []
        lines = ["", f"open boxes ({self.n_open}; not proved, not refuted):"]
        for ob in self.open_boxes:
            bd = ", ".join(f"{k} {v:.4g}" for k, v in ob.bounds.items())
            lines.append(
                f"  {box_text(ob.lo, ob.hi, '.5g')}  depth {ob.depth}  open: {', '.join(ob.failed)}  "
                f"({bd})  [{ob.reason}]"
            )
        if self.n_open > len(self.open_boxes):
            lines.append(f"  ... {self.n_open - len(self.open_boxes)} more")
        return lines

    # ------------------------------------------------------------------ json
    def to_json(self, leaves: bool = True) -> dict[str, Any]:
        """A JSON-serialisable dict; ``leaves=False`` leaves out the leaf boxes (large)."""
        d = super().to_json()
        if leaves and self.leaves is not None:
            d["leaves"] = {
                "lo": np.asarray(self.leaves["lo"]).tolist(),
                "hi": np.asarray(self.leaves["hi"]).tolist(),
                **{k: np.asarray(self.leaves[k]).astype(int).tolist() for k in ("status", "depth", "proved")},
            }
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any] | str, folder: str | Path | None = None) -> CertificateReport:
        """Rebuild a report from :meth:`to_json` output or a saved file's JSON; leaves kept in a
        sidecar are read from ``folder`` (the JSON file's), their hash checked (module docstring).

        Raises:
            InvalidInputError: the JSON names a sidecar and no ``folder`` is given.
            ModelFileError: the sidecar is missing, unreadable or not the one the JSON names.
        """
        report = super().from_json(d)
        if report.leaves is None and isinstance(d, (dict, str)):
            d = d if isinstance(d, dict) else json.loads(d)
            ref = d.get("leaves")
            if isinstance(ref, dict) and "sidecar" in ref:
                if folder is None:
                    raise InvalidInputError(
                        f"this certificate keeps its leaves in {ref['sidecar']}; read it with "
                        "CertificateReport.load(path), which reads both files"
                    )
                path = Path(folder) / Path(str(ref["sidecar"])).name
                report.leaves = read_sidecar(
                    path, ref.get("sha256", ""), "re-run lyapcert audit RUN_DIR --certify", (report.lo, report.hi)
                )
                n, c = report.dim, len(report.conditions)
                report.leaves["lo"] = report.leaves["lo"].reshape(-1, n)
                report.leaves["hi"] = report.leaves["hi"].reshape(-1, n)
                report.leaves["proved"] = report.leaves["proved"].reshape(-1, c)
        return report

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CertificateReport:
        report = super().from_dict({k: v for k, v in d.items() if k != "leaves"})
        if "leaves" in d and "sidecar" not in d["leaves"]:
            n, L = report.dim, d["leaves"]
            report.leaves = {
                "lo": np.asarray(L["lo"], dtype=float).reshape(-1, n),
                "hi": np.asarray(L["hi"], dtype=float).reshape(-1, n),
                "status": np.asarray(L["status"], dtype=np.int8),
                "depth": np.asarray(L["depth"], dtype=np.int16),
                "proved": np.asarray(L["proved"], dtype=bool).reshape(-1, len(report.conditions)),
            }
        return report

    def save_json(self, path: str | Path, leaves: bool | str | None = None, **json_options: Any) -> Path:
        """Write :meth:`to_json` to ``path`` atomically. ``leaves``: ``None`` (default) writes the
        leaf boxes inline when there are at most :data:`INLINE_LEAVES`, else into the sidecar
        ``<stem>.leaves.npz`` (module docstring); ``"sidecar"`` always there, ``True`` always
        inline, ``False`` not at all. A sidecar left by an earlier certificate is removed
        when none is written (after the JSON, so a reader never meets a JSON without its sidecar).
        ``json_options``: passed on to :meth:`to_json` (it takes none besides ``leaves``)."""
        path, sidecar = Path(path), sidecar_path(path)
        kept = self.leaves
        if kept is None or leaves is False:
            leaves = False
        elif leaves is None:
            leaves = "sidecar" if len(kept["status"]) > INLINE_LEAVES else True
        if kept is None or leaves != "sidecar":
            written = super().save_json(path, leaves=bool(leaves), **json_options)
            sidecar.unlink(missing_ok=True)
            return written
        arrays = sidecar_arrays(kept, (self.lo, self.hi))
        data = npz_bytes(arrays)
        atomic.write_bytes(sidecar, data)  # first: the JSON below names its hash
        d = self.to_json(leaves=False, **json_options)
        d["leaves"] = {
            "sidecar": sidecar.name,
            "sha256": hashlib.sha256(data).hexdigest(),
            "count": int(len(kept["status"])),
            "arrays": {k: a.dtype.name for k, a in arrays.items()},
        }
        return atomic.write_json(path, d, indent=self.JSON_INDENT)

    def save(self, out_dir: str | Path, figure: bool = True, **options: Any) -> dict[str, Path]:
        """:meth:`Report.save`; the paths also name the sidecar (``"leaves"``) when one was written."""
        paths = super().save(out_dir, figure, **options)
        if sidecar_path(paths["json"]).is_file():
            paths["leaves"] = sidecar_path(paths["json"])
        return paths

    # ------------------------------------------------------------------ queries
    def proved_boxes_containing(self, points: Any, condition: str | None = None) -> np.ndarray:
        """Indices of leaves proved (for ``condition``, default: for all) that hold any of
        ``points`` (``(m, n)``; closed boxes). A sound certificate returns none for a point
        where the condition fails."""
        if self.leaves is None:
            raise InvalidInputError("this report kept no leaves (certify(..., keep_leaves=False))")
        P = np.atleast_2d(np.asarray(points, dtype=float))
        proved = np.asarray(self.leaves["proved"], dtype=bool)
        if condition is None:
            sel = np.asarray(self.leaves["status"]) == STATUS.index("proved")
        else:
            if condition not in self.conditions:
                raise UnknownNameError(f"unknown condition {condition!r}; this report has {self.conditions}")
            sel = proved[:, self.conditions.index(condition)]
        L, H = np.asarray(self.leaves["lo"])[sel], np.asarray(self.leaves["hi"])[sel]
        idx = np.flatnonzero(sel)
        inside = np.zeros(idx.size, dtype=bool)
        for p in P:
            inside |= np.all((L <= p) & (p <= H), axis=1)
        return idx[inside]

    # ------------------------------------------------------------------ figure
    def plot(self, ax: Any = None, demos: Any = None) -> Any:
        """2-D figure of the leaves: proved (green), undecided (orange), with a
        counterexample (red), inside the ball (grey); counterexamples as crosses.

        With ``demos`` (the model's :class:`~lyapcert.data.Demonstrations`) drawn in the
        data's units with the demonstrations, else in the training coordinates the proof ran
        in; returns the axes (:func:`lyapcert.plotting.certificate_figure`: the Figure)."""
        return plot_certificate(self, STATUS, ax=ax, demos=demos)

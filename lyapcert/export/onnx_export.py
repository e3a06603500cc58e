"""The learned field as ONNX (float64), for ONNX Runtime and the tools that read ONNX.

The graph takes ``x`` of shape ``(N, n)`` in the data's units and returns ``f (N, n)``,
``V (N,)``, ``gradV (N, n)`` and ``Vdot (N,)`` with the scaling of
:mod:`lyapcert.export.casadi_export` folded in. It is the torch model itself, traced:
:class:`DataUnitsField` around :meth:`~lyapcert.dynamics.StableDynamics.terms_points`, with
``gradV`` by the energy's closed form (no autograd in the graph).

**Exporter.** torch's TorchScript exporter (``torch.onnx.export(..., dynamo=False)``, opset 17).
The ``torch.export``-based one cannot export the energies: they test at run time whether a row
lies beyond ``far_threshold`` (``bool(far.any())``, a data-dependent branch). The tracer records
the branch taken by the example input, the ordinary formulas, which is the documented valid
input of every export (``valid_input`` in the metadata); the check against the model
(:mod:`lyapcert.export.check`) guards the trace. Two operators get lyapcert's own ONNX
translation, registered only for the duration of the export:

* ``aten::block_diag`` (the direction networks of REF, :class:`~lyapcert.nets.ParallelMLP`): ``Pad``
  each block into its columns, ``Concat`` the rows;
* ``aten::softplus``: ONNX Runtime has no float64 ``Softplus`` and ONNX's differs from torch's
  (torch returns ``x`` above ``threshold``); written as torch computes it,
  ``x > threshold ? x : log1p(exp(beta x)) / beta``, with ``log1p(u) = log(1 + u) u / ((1 + u) - 1)``
  (exact to a few ulps; ``u`` where ``1 + u == 1``).

The metadata (:mod:`lyapcert.export.metadata`) is in the model's ``metadata_props``: the whole
object as JSON under ``"lyapcert"`` and its main entries flat (``energy``, ``dim``, ``target``,
``scale``, ``weights_sha256``, ``valid_max_abs_offset``, ``audit``, ``certify``, ``global``).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..atomic import atomic_path
from ..dynamics import StableDynamics
from ..errors import MissingCapabilityError
from ..optional import require
from .casadi_export import OUTPUTS
from .metadata import verdict_text

OPSET = 17


def closed_form_twin(model: StableDynamics) -> StableDynamics:
    """``model`` itself when it computes ``gradV`` in closed form, else a copy that does.

    Raises:
        MissingCapabilityError: the energy has no closed-form gradient, or the model is a
            subclass of :class:`StableDynamics` (which a copy might not reproduce).
    """
    if not model.energy.has_closed_form_grad:
        raise MissingCapabilityError(
            f"the ONNX export needs a closed-form gradient; {type(model.energy).__name__} "
            "has none (has_closed_form_grad is False)"
        )
    if model.grad_method == "auto":
        return model
    if type(model) is not StableDynamics:
        raise MissingCapabilityError(
            f"the ONNX export copies a plain StableDynamics with grad_method='auto'; got "
            f"{type(model).__name__} with grad_method={model.grad_method!r}"
        )
    twin = StableDynamics(model.energy, **{**model.config, "grad_method": "auto"})
    twin.net.load_state_dict(model.net.state_dict())
    return twin


class DataUnitsField(torch.nn.Module):
    """``x -> (f, V, gradV, Vdot)`` in the data's units around a model in scaled coordinates."""

    target: torch.Tensor  # the registered buffer (annotated for the type checker)

    def __init__(self, model: StableDynamics, target: Any, scale: float) -> None:
        super().__init__()
        self.model = closed_form_twin(model)
        self.register_buffer("target", torch.as_tensor(np.asarray(target, dtype=float), dtype=model.dtype))
        self.scale = float(scale)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        terms = self.model.terms_points((x - self.target) / self.scale, create_graph=False)
        return self.scale * terms["f"], terms["V"], terms["gradV"] / self.scale, terms["Vdot"]


def _block_diag_symbolic(g: Any, tensors: Any) -> Any:
    """``aten::block_diag`` of 2-D blocks: each ``Pad``-ded into its columns, then ``Concat``."""
    blocks = list(tensors.node().inputs())
    sizes = [b.type().sizes() for b in blocks]
    total, left, rows = sum(s[1] for s in sizes), 0, []
    for block, (_, cols) in zip(blocks, sizes):
        pads = g.op("Constant", value_t=torch.tensor([0, left, 0, total - left - cols], dtype=torch.int64))
        rows.append(g.op("Pad", block, pads))
        left += cols
    return g.op("Concat", *rows, axis_i=0)


def _softplus_symbolic(g: Any, x: Any, beta: Any, threshold: Any) -> Any:
    """torch's ``softplus(x, beta, threshold)`` in ONNX operators (module docstring)."""
    b, t = float(beta.node().t("value").item()), float(threshold.node().t("value").item())

    def const(v: float) -> Any:
        return g.op("Constant", value_t=torch.tensor(v, dtype=torch.float64))

    bx = g.op("Mul", x, const(b))
    u = g.op("Exp", bx)
    w = g.op("Add", u, const(1.0))
    log1p = g.op(
        "Where",
        g.op("Equal", w, const(1.0)),
        u,
        g.op("Div", g.op("Mul", g.op("Log", w), u), g.op("Sub", w, const(1.0))),
    )
    return g.op("Where", g.op("Greater", bx, const(t)), x, g.op("Div", log1p, const(b)))


_SYMBOLICS: dict[str, Callable[..., Any]] = {
    "aten::block_diag": _block_diag_symbolic,
    "aten::softplus": _softplus_symbolic,
}


def _trace(module: DataUnitsField, example: torch.Tensor, path: Path) -> None:
    """``torch.onnx.export`` of ``module`` with lyapcert's operator translations registered."""
    for op, fn in _SYMBOLICS.items():
        torch.onnx.register_custom_op_symbolic(op, fn, OPSET)
    try:
        with warnings.catch_warnings():
            # the tracer's note on bool(far.any()) (module docstring) and the legacy exporter's deprecation notes
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.simplefilter("ignore", FutureWarning)
            torch.onnx.export(
                module,
                (example,),
                str(path),
                input_names=["x"],
                output_names=list(OUTPUTS),
                dynamic_axes={name: {0: "N"} for name in ("x", *OUTPUTS)},
                opset_version=OPSET,
                dynamo=False,
            )
    finally:
        for op in _SYMBOLICS:
            torch.onnx.unregister_custom_op_symbolic(op, OPSET)


def metadata_props(meta: dict[str, Any]) -> dict[str, str]:
    """The ``metadata_props`` of the ONNX model: all of ``meta`` and its main entries flat."""
    verdicts = meta["verdicts"]
    return {
        "lyapcert": json.dumps(meta, sort_keys=True),
        "energy": meta["energy"]["family"],
        "dim": str(meta["dim"]),
        "target": json.dumps(meta["target"]),
        "scale": repr(meta["scale"]),
        "weights_sha256": meta["weights_sha256"],
        "valid_max_abs_offset": repr(meta["valid_input"]["max_abs_offset"]),
        "model_sha256": str(meta.get("model_sha256")),
        **{key: verdict_text(v) for key, v in verdicts.items()},
    }


def export_onnx(model: StableDynamics, meta: dict[str, Any], out_dir: Path) -> tuple[dict[str, Path], dict[str, Any]]:
    """Write ``<name>.onnx`` into ``out_dir`` (metadata in its ``metadata_props``); returns its
    path and the metadata it carries.

    Raises:
        MissingDependencyError: ``onnx`` is not installed.
    """
    (onnx,) = require("onnx", purpose="the ONNX export")
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{meta['name']}.onnx"
    target = np.asarray(meta["target"], dtype=float)
    module = DataUnitsField(model, target, meta["scale"]).eval()
    offsets = np.linspace(0.1, 0.3, 2 * model.dim).reshape(2, model.dim) * meta["scale"]
    _trace(module, torch.as_tensor(target + offsets, dtype=model.dtype), path)
    proto = onnx.load(str(path))
    meta = {
        **meta,
        "files": {"model": path.name},
        "onnx": {"opset": OPSET, "dtype": str(model.dtype).removeprefix("torch.")},
    }
    onnx.helper.set_model_props(proto, metadata_props(meta))
    proto.doc_string = (
        f"lyapcert export {meta['name']!r}: f, V, gradV, Vdot of a learned stable field, in the data's units"
    )
    with atomic_path(path) as tmp:
        onnx.save(proto, str(tmp))
    return {"model": path}, meta


def onnx_evaluator(path: Path) -> Any:
    """A function ``x (N, n) -> {f, V, gradV, Vdot}`` running the ONNX model in ONNX Runtime.

    Raises:
        MissingDependencyError: ``onnxruntime`` is not installed.
    """
    (ort,) = require("onnxruntime", purpose="running the ONNX export")
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])

    def evaluate(points: np.ndarray) -> dict[str, np.ndarray]:
        outs = session.run(list(OUTPUTS), {"x": np.ascontiguousarray(points, dtype=np.float64)})
        return dict(zip(OUTPUTS, outs))

    return evaluate


def read_metadata(path: Path) -> dict[str, Any]:
    """The lyapcert metadata stored in an exported ONNX file."""
    (onnx,) = require("onnx", purpose="reading an ONNX export")
    props = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
    return json.loads(props["lyapcert"])

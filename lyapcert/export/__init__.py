"""The learned policy outside Python: C source, ONNX and CasADi files, checked against the model.

* :func:`export_run` / :func:`export_model` (:mod:`.exporter`) -- write one format of
  :data:`FORMATS` and check it against the torch model; ``lyapcert export RUN --format c``;
* :mod:`.casadi_export` -- :func:`data_units_function`: the field, ``V``, ``gradV`` and ``Vdot``
  in the data's units as one CasADi Function (the maths of the scaling is there);
* :mod:`.c_code` -- :func:`generate_c`: CasADi's code generator plus lyapcert's entry point
  ``<name>_eval`` and comment block; :mod:`.c_build` -- :func:`compile_shared`, :class:`CExport`
  (the compiled export through ``ctypes``);
* :mod:`.onnx_export` -- :func:`export_onnx`, :func:`onnx_evaluator` (needs ``lyapcert[export]``);
* :mod:`.metadata` -- what every artefact carries: :func:`export_metadata`, :func:`weights_sha256`;
* :mod:`.check` -- :func:`check_export`: the artefact against the model on points in and
  around the data.
"""

from .c_build import CExport, compile_shared, find_compiler
from .c_code import generate_c
from .casadi_export import casadi_evaluator, data_units_function
from .check import TOLERANCES, check_export, check_points, reference_terms, relative_errors
from .exporter import DEFAULT_NAME, FORMATS, ExportResult, export_model, export_run
from .metadata import export_metadata, weights_sha256
from .onnx_export import export_onnx, onnx_evaluator

__all__ = [
    "CExport",
    "DEFAULT_NAME",
    "ExportResult",
    "FORMATS",
    "TOLERANCES",
    "casadi_evaluator",
    "check_export",
    "check_points",
    "compile_shared",
    "data_units_function",
    "export_metadata",
    "export_model",
    "export_onnx",
    "export_run",
    "find_compiler",
    "generate_c",
    "onnx_evaluator",
    "reference_terms",
    "relative_errors",
    "weights_sha256",
]

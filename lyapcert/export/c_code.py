"""The learned field as C: one self-contained ``<name>.c`` and its ``<name>.h``.

CasADi's code generator (``casadi.CodeGenerator``) writes the data-units Function of
:func:`~lyapcert.export.casadi_export.data_units_function` (MX graph: the weights as
``static const`` arrays, one dense product a layer). lyapcert then adds to the file:

* a comment block at the top of both files: the maths, the units, the model, the valid input,
  the weights' hash and the run's verdicts (:func:`comment_block`);
* the entry point ``int <name>_eval(const double *x, double *f, double *V, double *gradV,
  double *Vdot)``: ``x`` in the data's units, any output pointer may be ``NULL``; it returns
  0, or 1 (writing nothing) when ``x`` holds a NaN or an infinity or lies outside the valid input box. Its
  work arrays are on the stack (``<name>_SZ_W`` doubles), so it is re-entrant;
* ``const char *<name>_metadata(void)``: the export's metadata as JSON text;
* ``<name>_DIM``, the state dimension, in the header.

**The dense product.** CasADi's reference kernel ``casadi_mtimes_dense`` sums each output
entry in an inner loop (``z[j] += x[j + k*n] * y[k]`` over ``k``): one long chain of
dependent additions per entry, which no optimising compiler may reorder. :func:`reorder_dense_kernel`
swaps the two inner loops (``k`` outside, ``j`` inside, with ``restrict`` pointers): each
entry still receives the same additions in the same order, so the results are bit for bit
those of the reference kernel, and the inner loop is a vectorisable ``axpy``. For the default
2 x 200 field it is what brings a call under 20 us (see ``benchmarks/bench_export.py``).
If CasADi's template ever changes, the file is left as CasADi wrote it and the metadata says so.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import casadi as ca

from .. import atomic
from ..errors import InvalidInputError
from .metadata import verdict_text

#: The C names lyapcert accepts for an export (a C identifier, not one of CasADi's own prefixes).
NAME_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,62}")
#: Compiler flags the comment block recommends.
RECOMMENDED_FLAGS = "-O3 (and -march=native where the binary runs on the machine that builds it)"

_REFERENCE_KERNEL = """  } else {
    for (i=0; i<ncol_y; ++i) {
      for (j=0; j<nrow_x; ++j) {
        for (k=0; k<ncol_x; ++k) {
          z[j + i*nrow_x] += x[j + k*nrow_x] * y[k + i*ncol_x];
        }
      }
    }
  }"""
_REORDERED_KERNEL = """  } else {
    /* lyapcert: k outside, j inside; every z entry receives the same additions in the same order */
    for (i=0; i<ncol_y; ++i) {
      casadi_real* LYAPCERT_RESTRICT zi = z + i*nrow_x;
      for (k=0; k<ncol_x; ++k) {
        const casadi_real* LYAPCERT_RESTRICT xk = x + k*nrow_x;
        casadi_real yk = y[k + i*ncol_x];
        for (j=0; j<nrow_x; ++j) zi[j] += xk[j] * yk;
      }
    }
  }"""
_RESTRICT_MACRO = """#ifndef LYAPCERT_RESTRICT
#if defined(__STDC_VERSION__) && __STDC_VERSION__ >= 199901L
#define LYAPCERT_RESTRICT restrict
#else
#define LYAPCERT_RESTRICT
#endif
#endif
"""
_HEADER_END = '#ifdef __cplusplus\n} /* extern "C" */\n#endif'


def check_name(name: str) -> str:
    """``name`` if it can name the C functions of an export, else :class:`InvalidInputError`."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name) or name.lower().startswith("casadi"):
        raise InvalidInputError(
            f"an export name must be a C identifier of at most 63 characters not starting with "
            f"'casadi' (letters, digits, '_'), got {name!r}"
        )
    return name


def reorder_dense_kernel(source: str) -> tuple[str, bool]:
    """``(source, True)`` with CasADi's dense product kernel reordered (module docstring), or
    ``(source, False)`` unchanged when the file holds no such kernel or another version of it."""
    if source.count(_REFERENCE_KERNEL) != 1:
        return source, False
    source = source.replace(_REFERENCE_KERNEL, _REORDERED_KERNEL)
    return source.replace("#include <math.h>\n", "#include <math.h>\n\n" + _RESTRICT_MACRO, 1), True


def restore_dense_kernel(source: str) -> str:
    """``source`` with CasADi's reference dense kernel put back where :func:`reorder_dense_kernel`
    reordered it (for comparisons: ``benchmarks/bench_export.py``)."""
    return source.replace(_REORDERED_KERNEL, _REFERENCE_KERNEL)


def _c_comment(lines: list[str]) -> str:
    """``lines`` as one C block comment (a ``*/`` inside them is broken up)."""
    body = "\n".join((" * " + line.replace("*/", "* /")).rstrip() for line in lines)
    return "/*\n" + body + "\n */\n"


def comment_block(meta: dict[str, Any]) -> str:
    """The comment at the top of ``<name>.c`` and ``<name>.h``."""
    name, n = meta["name"], meta["dim"]
    valid = meta["valid_input"]
    lines = [
        f"lyapcert export {name!r}: the learned stable field of a lyapcert model, in the data's units.",
        "",
        f"  int {name}_eval(const double x[{n}], double f[{n}], double *V, double gradV[{n}], double *Vdot);",
        "",
        "  returns 0; or 1, writing nothing, when x holds a NaN or an infinity or lies outside the valid input box.",
        "  Any output pointer may be NULL. Work arrays are on the stack: re-entrant, no allocation.",
        f"  const char *{name}_metadata(void) returns the metadata below as JSON.",
        "",
        "with x_s = (x - target) / scale (the model's coordinates):",
        "  f(x)     = scale * f_s(x_s)            velocity, data units per second",
        "  V(x)     = V_s(x_s)                    dimensionless, V(target) = 0",
        "  gradV(x) = gradV_s(x_s) / scale        per data unit",
        "  Vdot(x)  = gradV(x) . f(x) = gradV_s(x_s) . f_s(x_s)   per second",
        "",
        f"energy: {meta['energy']['family']} {json.dumps(meta['energy']['options'], sort_keys=True)}",
        f"field: {json.dumps(meta['field'], sort_keys=True)}",
        f"dimension: {n}",
        f"target: {json.dumps(meta['target'])}",
        f"scale: {meta['scale']!r}" + ("" if meta["scaling_recorded"] else " (the run records no scaling)"),
        f"valid input: max_i |x_i - target_i| <= {valid['max_abs_offset']!r} (the energy's far_threshold "
        f"{valid['far_threshold_scaled']!r} in scaled units, times scale)",
        f"weights sha256: {meta['weights_sha256']}",
        f"  ({meta['weights_sha256_recipe']})",
    ]
    lines.append(f"model sha256: {meta.get('model_sha256')} (weights and configuration; the reports' binding)")
    lines += [f"{key}: {verdict_text(v)}" for key, v in meta["verdicts"].items()]
    versions = meta["versions"]
    lines += [
        "",
        f"generated by lyapcert {versions['lyapcert']} with CasADi {versions['casadi']} (torch {versions['torch']});",
        f"compile with {RECOMMENDED_FLAGS}, link with -lm. Dense product kernel: {meta.get('dense_kernel', 'casadi')}.",
    ]
    return _c_comment(lines)


def _c_string(text: str) -> str:
    """``text`` (ASCII) as adjacent C string literals of at most 80 characters of ``text`` each."""
    chunks = [text[i : i + 80] for i in range(0, len(text), 80)] or [""]
    return "\n".join('  "' + c.replace("\\", "\\\\").replace('"', '\\"').replace("?", "\\?") + '"' for c in chunks)


def _work_sizes(header: str, name: str) -> dict[str, int]:
    """``{"ARG": ..., "RES": ..., "IW": ..., "W": ...}`` from the ``#define <name>_SZ_*`` of the header."""
    sizes = {}
    for key in ("ARG", "RES", "IW", "W"):
        found = re.search(rf"#define {re.escape(name)}_SZ_{key} (\d+)", header)
        if found is None:
            raise InvalidInputError(f"CasADi's header for {name!r} has no {name}_SZ_{key}; expected CasADi >= 3.6")
        sizes[key] = int(found.group(1))
    return sizes


def _wrapper(name: str, meta: dict[str, Any], sizes: dict[str, int]) -> str:
    """The C source of ``<name>_eval`` and ``<name>_metadata``."""
    n = meta["dim"]
    target = ", ".join(repr(float(t)) for t in meta["target"])
    limit = repr(float(meta["valid_input"]["max_abs_offset"]))
    text = json.dumps(meta, sort_keys=True, ensure_ascii=True)
    size = {k: max(v, 1) for k, v in sizes.items()}
    return f"""
/* ------------------------------------------------------------------ lyapcert entry points */
static const casadi_real {name}_target[{n}] = {{{target}}};
static const char {name}_metadata_text[] =
{_c_string(text)};

CASADI_SYMBOL_EXPORT const char* {name}_metadata(void) {{ return {name}_metadata_text; }}

CASADI_SYMBOL_EXPORT int {name}_eval(const casadi_real* x, casadi_real* f, casadi_real* V,
                                casadi_real* gradV, casadi_real* Vdot) {{
  const casadi_real* arg[{size["ARG"]}];
  casadi_real* res[{size["RES"]}];
  casadi_int iw[{size["IW"]}];
  casadi_real w[{size["W"]}];
  int i;
  for (i = 0; i < {n}; ++i) {{
    casadi_real d = x[i] - {name}_target[i];
    if (!(d >= -{limit} && d <= {limit})) return 1; /* NaN fails both */
  }}
  for (i = 0; i < {size["ARG"]}; ++i) arg[i] = 0;
  for (i = 0; i < {size["RES"]}; ++i) res[i] = 0;
  arg[0] = x;
  res[0] = f; res[1] = V; res[2] = gradV; res[3] = Vdot;
  return {name}(arg, res, iw, w, 0);
}}
"""


def _header_additions(name: str, n: int) -> str:
    return f"""/* lyapcert entry points (see {name}.c) */
#define {name}_DIM {n}
int {name}_eval(const casadi_real* x, casadi_real* f, casadi_real* V, casadi_real* gradV, casadi_real* Vdot);
const char* {name}_metadata(void);
"""


def generate_c(function: Any, meta: dict[str, Any], out_dir: Path) -> tuple[dict[str, Path], dict[str, Any]]:
    """Write ``<name>.c``, ``<name>.h`` and ``<name>_metadata.json`` into ``out_dir`` for the
    data-units ``function`` (named ``meta["name"]``); returns their paths and the metadata the
    files carry (``meta`` plus ``dense_kernel`` and ``files``)."""
    name = check_name(meta["name"])
    if function.name() != name:
        raise InvalidInputError(f"the function is named {function.name()!r}, the export {name!r}; expected the same")
    out_dir.mkdir(parents=True, exist_ok=True)
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": "double"})
    generator.add(function)
    generator.generate(str(out_dir) + "/")
    c_path, h_path = out_dir / f"{name}.c", out_dir / f"{name}.h"
    header = h_path.read_text()
    source, reordered = reorder_dense_kernel(c_path.read_text())
    meta = {
        **meta,
        "dense_kernel": "lyapcert reordered (bit-identical to CasADi's)" if reordered else "casadi reference",
        "files": {"source": c_path.name, "header": h_path.name},
    }
    if header.count(_HEADER_END) != 1:
        raise InvalidInputError(f'CasADi\'s header {h_path} does not end its extern "C" block as expected')
    comment = comment_block(meta)
    atomic.write_text(c_path, comment + source + _wrapper(name, meta, _work_sizes(header, name)))
    atomic.write_text(h_path, comment + header.replace(_HEADER_END, _header_additions(name, meta["dim"]) + _HEADER_END))
    meta_path = atomic.write_text(out_dir / f"{name}_metadata.json", json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return {"source": c_path, "header": h_path, "metadata": meta_path}, meta

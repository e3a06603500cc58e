"""MkDocs hook: the declared options of a verification or export function, read from the code
at build time (:mod:`lyapcert.options`), as ``energy_facts.py`` renders the energies' options.

A page holding the marker ``<!-- lyapcert-options NAME -->`` gets, in its place, a table of the
options ``NAME`` declares (one of :data:`DECLARATIONS`): name, default, what is accepted (type
and range, from the declaration that validates it) and the declaration's one-line help. The
table is the code's declaration, so a page cannot document a default or a range the function
does not have. An unknown ``NAME`` fails the build.
"""

from __future__ import annotations

import re

MARKER = re.compile(r"<!-- lyapcert-options ([a-z_]+) -->")
#: A code span (single or double backticks) or a pipe outside one.
CODE_OR_PIPE = re.compile(r"(`+).*?\1|\|")
#: Marker name -> (module, attribute) of the declarations.
DECLARATIONS = {
    "audit": ("lyapcert.verify.falsify.options", "AUDIT_OPTIONS"),
    "certify": ("lyapcert.verify.boxproof.options", "CERTIFY_OPTIONS"),
    "sublevel": ("lyapcert.verify.sublevel.proof", "SUBLEVEL_OPTIONS"),
    "certify_global": ("lyapcert.verify.globally.proof", "GLOBAL_OPTIONS"),
    "export_model": ("lyapcert.export.exporter", "EXPORT_OPTIONS"),
}


def _cell(text: str) -> str:
    """Markdown table cell text: pipes outside code spans escaped."""
    return CODE_OR_PIPE.sub(lambda m: m.group(0) if m.group(1) else "\\|", text)


def _default(value) -> str:
    """The default as Python writes it (``True``, ``'auto'``, ``None``)."""
    return repr(value)


def options_markdown(name: str) -> str:
    import importlib

    if name not in DECLARATIONS:
        raise KeyError(f"unknown options table {name!r}; expected one of {sorted(DECLARATIONS)}")
    module, attr = DECLARATIONS[name]
    declarations = getattr(importlib.import_module(module), attr)
    rows = ["| option | type | default | accepts | meaning |", "|---|---|---|---|---|"]
    for opt in declarations:
        rows.append(f"| `{opt.name}` | {opt.kind} | `{_cell(_default(opt.default))}` | {_cell(opt.expects)} | "
                    f"{_cell(opt.help)} |")
    rows.append("")
    return "\n".join(rows)


def on_page_markdown(markdown: str, page, config, files) -> str:
    return MARKER.sub(lambda m: options_markdown(m.group(1)), markdown)

"""MkDocs hook: API-reference entries for public functions that share their module's name.

``lyapcert.verify`` exports ``audit``, ``certify``, ``certify_global``, ``from_torch``, ... and
``lyapcert`` exports ``rollout``: each is a function defined in a module of the same name
(``lyapcert/verify/audit.py``), and the package's ``from .audit import audit`` binds the
name to the function. griffe, which reads the source statically, sees the submodule under
that name instead, so ``::: lyapcert.verify`` leaves these functions out.

A page holding the marker ``<!-- lyapcert-shadowed PACKAGE -->`` gets, in its place, one
``::: module.function`` entry for each such name of ``PACKAGE.__all__``, found at build time
by importing the package: a name added later is documented without editing the page.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import types

MARKER = re.compile(r"<!-- lyapcert-shadowed ([\w.]+) -->")


def shadowed(package: str) -> list[str]:
    """Full paths (``module.qualname``) of the names of ``package.__all__`` that are
    objects defined in a submodule of the same name."""
    pkg = importlib.import_module(package)
    out = []
    for name in getattr(pkg, "__all__", ()):
        obj = getattr(pkg, name)
        if isinstance(obj, types.ModuleType) or importlib.util.find_spec(f"{package}.{name}") is None:
            continue
        if getattr(obj, "__module__", None) == f"{package}.{name}":
            out.append(f"{obj.__module__}.{obj.__qualname__}")
    return out


def _entries(package: str) -> str:
    paths = shadowed(package)
    if not paths:
        return ""
    lines = ["The functions below share their name with the module that defines them "
             f"(`{package}.NAME` is the function; its module is documented by its path).", ""]
    for path in paths:
        lines += [f"::: {path}", "    options:", "      heading_level: 3", ""]
    return "\n".join(lines)


def on_page_markdown(markdown: str, page, config, files) -> str:
    return MARKER.sub(lambda m: _entries(m.group(1)), markdown)

"""A griffe extension for lyapcert's docstrings, used by mkdocstrings (see ``mkdocs.yml``).

lyapcert's docstrings are Google style with two habits from Sphinx that Markdown does not know:

* ``#:`` comments above a module or class attribute document it (``#: The export formats.``
  above ``FORMATS = ...``); griffe reads only string literals after an assignment, so this
  extension turns the comment into the attribute's docstring;
* reST's ``::`` before a literal block becomes ``:`` (the indented block is Markdown code);
* reST roles, ``:func:`fit_model```, ``:class:`~lyapcert.errors.LyapcertError```,
  ``:mod:`.fit```: each becomes a cross-reference (an ``autoref`` element, marked optional so
  that a target the reference does not render stays plain code instead of failing the
  strict build), shown as code, with ``~`` keeping the last component only as in Sphinx.

Nothing in ``lyapcert/`` is changed or imported: griffe reads the source statically.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:func|class|meth|mod|data|attr|exc|obj|const):`(~?)([^`]+)`")


def _comment_docstring(obj: griffe.Object) -> str | None:
    """The ``#:`` comment lines just above ``obj``'s first line, joined, or None."""
    if obj.lineno is None:
        return None
    try:
        lines = obj.lines_collection[obj.filepath]  # type: ignore[index]
    except (KeyError, TypeError):
        return None
    found: list[str] = []
    i = obj.lineno - 2
    while i >= 0 and lines[i].strip().startswith("#:"):
        found.insert(0, lines[i].strip()[2:].strip())
        i -= 1
    return " ".join(found) or None


def _module_of(obj: griffe.Object) -> griffe.Object:
    return obj if obj.is_module else obj.module


def _resolve(obj: griffe.Object, target: str) -> str | None:
    """The full path ``target`` names in ``obj``'s scope, or None when it cannot be told."""
    target = target.strip().rstrip("()")
    if target.startswith("."):
        module = _module_of(obj)
        level = len(target) - len(target.lstrip("."))
        parts = module.path.split(".")
        if not module.is_package:
            parts = parts[:-1]
        parts = parts[: len(parts) - (level - 1)] if level > 1 else parts
        rest = target.lstrip(".")
        return ".".join([*parts, rest]) if rest else ".".join(parts)
    if target.split(".")[0] == obj.package.name:
        return target
    first, _, rest = target.partition(".")
    scope: griffe.Object | None = obj
    while scope is not None:
        try:
            found = scope.resolve(first)
        except Exception:  # griffe's NameResolutionError, or a member it cannot follow
            found = None
        if found:
            return f"{found}.{rest}" if rest else found
        scope = scope.parent
    return None


def convert_roles(text: str, obj: griffe.Object) -> str:
    """``text`` with every reST role turned into an optional cross-reference shown as code."""

    def replace(match: re.Match[str]) -> str:
        tilde, target = match.group(1), re.sub(r"\s+", "", match.group(2))
        shown = target.strip().lstrip(".")
        if tilde:
            shown = shown.split(".")[-1]
        code = f"<code>{html.escape(shown)}</code>"
        path = _resolve(obj, target)
        if path is None:
            return code
        return f'<autoref identifier="{html.escape(path)}" optional>{code}</autoref>'

    return ROLE.sub(replace, text)


def convert_literal_markers(text: str) -> str:
    """reST's ``text::`` before an indented block as Markdown: ``text:`` (the indented block
    is already a code block in Markdown); a line holding only ``::`` is dropped."""
    text = re.sub(r"^[ \t]*::[ \t]*$\n?", "", text, flags=re.M)
    return re.sub(r"(\S)::[ \t]*$", r"\1:", text, flags=re.M)


def _walk(obj: griffe.Object, seen: set[int]) -> Any:
    if id(obj) in seen:
        return
    seen.add(id(obj))
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _walk(member, seen)  # type: ignore[arg-type]


class LyapcertDocstrings(griffe.Extension):
    """``#:`` comments as attribute docstrings; reST roles as cross-references; ``::`` as ``:``."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        for obj in _walk(pkg, set()):
            if obj.is_attribute and obj.docstring is None:
                text = _comment_docstring(obj)
                if text:
                    obj.docstring = griffe.Docstring(text, lineno=obj.lineno, parent=obj)
            if obj.docstring is not None:
                obj.docstring.value = convert_literal_markers(convert_roles(obj.docstring.value, obj))

"""MkDocs hook: each energy family's declared facts, read from the registry at build time.

A page holding the marker ``<!-- lyapcert-energy NAME -->`` gets, in its place, two tables
about the family registered as ``NAME`` (``lyapcert.energies.family(NAME)``):

* what the class declares to hold by construction (``properties``: positive definite,
  radially unbounded, unique minimum, radially increasing, convex, smoothness) and its
  capabilities (``fit_methods``, ``has_closed_form_grad``, ``has_gradient_norm_bound``);
* its keyword options (``option_spec``): name, default, what is accepted, and the meaning
  from the ``Args:`` section of the class docstring.

The tables are the code's declarations, so a family page cannot claim what the class does
not declare. An unknown ``NAME`` fails the build.
"""

from __future__ import annotations

import inspect
import json
import re

MARKER = re.compile(r"<!-- lyapcert-energy ([a-z_]+) -->")
#: A code span (single or double backticks) or a pipe outside one.
CODE_OR_PIPE = re.compile(r"(`+).*?\1|\|")

PROPERTY_ROWS = (
    ("positive_definite", "positive definite: `V(0) = 0 < V(x)` for `x != 0`"),
    ("radially_unbounded", "radially unbounded: `V(x) -> inf` as `|x| -> inf`"),
    ("unique_minimum", "unique minimum: no critical point but the target"),
    ("radially_increasing", "radially increasing along straight rays from the target"),
    ("convex", "convex"),
)


def _args_section(cls: type) -> dict[str, str]:
    """Option name -> its description, from the ``Args:`` and ``Keyword Args:`` sections of the
    class docstrings along the MRO (the first class that describes an option wins)."""
    out: dict[str, str] = {}
    for klass in cls.__mro__:
        doc = inspect.cleandoc(klass.__dict__.get("__doc__") or "")
        for section in re.split(r"^(?:Args|Keyword Args):[ ]*$", doc, flags=re.M)[1:]:
            current = None
            for line in section.splitlines()[1:]:
                if line and not line.startswith(" "):
                    break  # a section ends at the first unindented line
                m = re.match(r"^ {4}(\*{0,2}\w+)(?: \([^)]*\))?: ?(.*)$", line)
                if m:
                    current = m.group(1) if m.group(1) not in out else None
                    if current:
                        out[current] = m.group(2).strip()
                elif current and line.strip():
                    out[current] += " " + line.strip()
    return out


def _cell(text: str) -> str:
    """Markdown table cell text: pipes outside code spans escaped (Python-Markdown keeps a pipe
    inside backticks in its cell, and would show the backslash of an escaped one there)."""
    return CODE_OR_PIPE.sub(lambda m: m.group(0) if m.group(1) else "\\|", text)


def family_markdown(name: str) -> str:
    from lyapcert import energies

    cls = energies.family(name)
    props = cls.properties
    rows = ["| declared by construction, for every weight | |", "|---|---|"]
    for attr, label in PROPERTY_ROWS:
        rows.append(f"| {_cell(label)} | {'yes' if getattr(props, attr) else 'no'} |")
    default = energies.make(name, 2).smoothness  # an instance derives its own from its options
    rows.append(f"| smoothness away from the target | {props.smoothness}"
                + (f" for every option; {default} with the defaults (`V.smoothness`)" if default != props.smoothness else "")
                + " |")
    rows += [
        "",
        "| capability | |",
        "|---|---|",
        f"| fit methods (`fit_methods`) | {', '.join(f'`{m}`' for m in cls.fit_methods)} |",
        f"| closed-form `gradV` (`has_closed_form_grad`) | {'yes' if cls.has_closed_form_grad else 'no'} |",
        f"| structural lower bound of `|gradV|` (`has_gradient_norm_bound`) | "
        f"{'yes' if cls.has_gradient_norm_bound else 'no'} |",
        f"| class | [`{cls.__name__}`](../api/energies.md#lyapcert.energies.{cls.__name__}) |",
        "",
    ]
    meanings = _args_section(cls)
    if cls.option_spec:
        rows += ["| option | default | accepts | meaning |", "|---|---|---|---|"]
        for opt in cls.option_spec:
            default = json.dumps(energies.options(name)[opt.name])
            meaning = " ".join(meanings.get(opt.name, "").split())
            rows.append(f"| `{opt.name}` | `{_cell(default)}` | {_cell(opt.expects)} | {_cell(meaning)} |")
        rows.append("")
    return "\n".join(rows)


def on_page_markdown(markdown: str, page, config, files) -> str:
    return MARKER.sub(lambda m: family_markdown(m.group(1)), markdown)

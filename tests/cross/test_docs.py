"""The documentation site builds strictly, and its API reference lists every public name.

``mkdocs build --strict`` (``mkdocs.yml``, pages under ``docs/``) turns every warning into a
failure: a docstring griffe cannot parse, a link to a page or anchor that does not exist, a
hook that cannot import the command-line parsers. The built API reference must then hold an
entry (the anchor id mkdocstrings gives each documented object) for every name of every
``__all__`` in lyapcert, found by scanning the source, so that a name added to an
``__all__`` and left out of the reference fails here. Skipped without the ``docs`` extra
(``pip install -e ".[docs]"``).
"""

from __future__ import annotations

import argparse
import ast
import importlib
import os
import re
import subprocess
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "lyapcert"
DOCS_EXTRA = "the docs extra is not installed (pip install -e \".[docs]\")"


def modules_with_all(root: Path = PACKAGE) -> list[str]:
    """Dotted names of the modules under ``root`` whose source assigns ``__all__`` at top level."""
    out = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in tree.body:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
            if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
                parts = list(path.relative_to(root.parent).with_suffix("").parts)
                out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
                break
    return out


def public_names() -> dict[str, list[str]]:
    """Module -> the names of its ``__all__``, for every lyapcert module that defines one."""
    return {name: list(importlib.import_module(name).__all__) for name in modules_with_all()}


def accepted_ids(module: str, name: str) -> set[str]:
    """The anchor ids that document ``module.name``: that path, or the object's own path where
    it is defined (a function named like its module, ``lyapcert.verify.audit``, is documented
    at ``lyapcert.verify.audit.audit``; a re-exported submodule at its own name)."""
    ids = {f"{module}.{name}"}
    obj = getattr(importlib.import_module(module), name)
    if isinstance(obj, types.ModuleType):
        ids.add(obj.__name__)
    elif isinstance(getattr(obj, "__module__", None), str) and isinstance(getattr(obj, "__qualname__", None), str):
        ids.add(f"{obj.__module__}.{obj.__qualname__}")
    return ids


def anchor_ids(api_dir: Path) -> set[str]:
    """Every ``id="..."`` of the built HTML pages under ``api_dir``."""
    ids: set[str] = set()
    for page in api_dir.rglob("*.html"):
        ids.update(re.findall(r'\bid="([^"]+)"', page.read_text()))
    return ids


def missing_names(names: dict[str, list[str]], ids: set[str], accepted=accepted_ids) -> list[str]:
    """``module.name`` of every public name that none of ``ids`` documents."""
    return [f"{m}.{n}" for m, ns in names.items() for n in ns if not (accepted(m, n) & ids)]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    for module in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python", "mkdocs_jupyter"):
        pytest.importorskip(module, reason=DOCS_EXTRA)
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}  # Material's banner about MkDocs 2.0 (not a warning)
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    return out


def test_every_public_name_is_in_the_built_api_reference(site):
    names = public_names()
    assert {"lyapcert", "lyapcert.fit", "lyapcert.verify", "lyapcert.energies"} <= set(names)
    assert missing_names(names, anchor_ids(site / "api")) == []


def test_a_missing_name_would_be_caught(site):
    ids = anchor_ids(site / "api")
    planted = {"lyapcert": ["fit_model"], "lyapcert.verify": ["certify"]}
    assert missing_names(planted, ids) == []
    assert missing_names(planted, ids - {"lyapcert.fit_model", "lyapcert.fit.pipeline.fit_model"}) == ["lyapcert.fit_model"]
    fake = {"lyapcert.fit": ["not_a_public_name"]}
    assert missing_names(fake, ids, accepted=lambda m, n: {f"{m}.{n}"}) == ["lyapcert.fit.not_a_public_name"]


def test_the_source_scan_finds_every_all():
    found = modules_with_all()
    assert "lyapcert" in found and "lyapcert.verify.interval" in found
    for name in found:
        assert isinstance(importlib.import_module(name).__all__, (list, tuple)), name


def test_the_cli_reference_lists_every_command_and_option(site):
    from lyapcert.cli import build_parser

    page = (site / "cli" / "index.html").read_text()
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, command in sub.choices.items():
        assert f'id="lyapcert-{name}"' in page, name
        for action in command._actions:
            for option in action.option_strings:
                assert option in page, f"lyapcert {name} {option}"


def test_the_getting_started_page_shows_its_figure_and_the_notebooks_their_outputs(site):
    page = (site / "getting-started" / "index.html").read_text()
    figure = re.search(r'<img[^>]+src="([^"]+quickstart-field\.png)"', page)
    assert figure, "the getting-started page has no <img> of the quick start's figure"
    assert (site / "getting-started" / figure.group(1)).resolve().is_file()
    for notebook in sorted((ROOT / "notebooks").glob("*.ipynb")):
        html = (site / "notebooks" / notebook.stem / "index.html").read_text()
        assert "data:image/png;base64" in html, f"{notebook.name}: no committed figure output rendered"

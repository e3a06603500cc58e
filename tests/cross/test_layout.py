"""The package's layout rules, checked on the source tree (issues #12, #26).

* no file over 600 lines and no function over 80 lines in ``lyapcert/``;
* no import cycle between modules (package ``__init__`` re-exports excluded: they only
  gather names);
* imports run down the floors of :data:`FLOORS` (``cli`` -> ``bench`` -> ``fit`` / ``export`` ->
  ``run`` -> ``verify`` -> the models floor -> the tools -> ``errors``), lazy imports inside
  functions included, and the rooms of ``verify`` in the order of :data:`VERIFY_ROOMS`;
* no module imports a private (``_name``) of another module, and no code reaches another
  object's private attribute (``obj._name`` with ``obj`` not ``self``/``cls``), except
  PyTorch's own fused-kernel entry points.

Each rule is also run on a small planted tree, so that a checker that never fires fails.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "lyapcert"
MAX_FILE_LINES = 600
MAX_FUNCTION_LINES = 80
#: ``torch._fused_adam_`` / ``torch._foreach_add_``: PyTorch's kernels behind ``torch.optim``,
#: called directly by ``lyapcert.fit.adam`` (see its docstring).
#: ``m._forward_hooks`` and friends: torch has no public way to see which hooks a module holds,
#: and :mod:`lyapcert.verify.core.binding` must see them (a hook changes what the model computes).
#: ``os._exit``: the standard library's documented exit without clean-up, which
#: :mod:`lyapcert.cli` needs on Ctrl-C during start-up (see ``_exit_on_interrupt``).
ALLOWED_PRIVATE_ATTRIBUTES = {
    ("os", "_exit"),
    ("torch", "_fused_adam_"), ("torch", "_foreach_add_"),
    ("m", "_forward_hooks"), ("m", "_forward_pre_hooks"),
    ("torch_module", "_global_forward_hooks"), ("torch_module", "_global_forward_pre_hooks"),
}


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file under the package ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imported_modules(name: str, path: Path, known: dict[str, Path]) -> tuple[set[str], list[str]]:
    """The package modules ``name`` imports, and the private names it imports from others."""
    tree = ast.parse(path.read_text())
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    root = next(iter(known)).split(".")[0]
    deps: set[str] = set()
    private: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            source = ".".join(base + ([node.module] if node.module else []))
            if not source.split(".")[0] == root:
                continue
            for alias in node.names:
                full = f"{source}.{alias.name}"
                deps.add(full if full in known else source)
                if full not in known and alias.name.startswith("_"):
                    private.append(f"{name} imports {alias.name} from {source}")
        elif isinstance(node, ast.Import):
            deps.update(a.name for a in node.names if a.name.split(".")[0] == root)
    deps.discard(name)
    return {d for d in deps if d in known}, private


def import_cycles(root: Path) -> list[list[str]]:
    """Strongly connected components (size > 1) of the import graph between non-package modules."""
    known = modules(root)
    files = {m for m, p in known.items() if p.name != "__init__.py"}
    graph = {m: imported_modules(m, known[m], known)[0] & files for m in files}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def private_imports(root: Path) -> list[str]:
    known = modules(root)
    return [p for m, path in known.items() for p in imported_modules(m, path, known)[1]]


def private_attribute_uses(root: Path) -> list[str]:
    out = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")):
                continue
            owner = node.value
            if isinstance(owner, ast.Name) and owner.id in ("self", "cls"):
                continue
            if isinstance(owner, ast.Call) and isinstance(owner.func, ast.Name) and owner.func.id == "super":
                continue
            if isinstance(owner, ast.Name) and (owner.id, node.attr) in ALLOWED_PRIVATE_ATTRIBUTES:
                continue
            out.append(f"{path.relative_to(root.parent)}:{node.lineno}: {ast.unparse(node)}")
    return out


def long_functions(root: Path, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    out = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > limit:
                    out.append(f"{path.relative_to(root.parent)}:{node.lineno} {node.name}: {length} lines")
    return out


#: The rooms of ``lyapcert.verify`` and the sibling rooms each may import (docs/development.md):
#: ``interval`` (outward-rounded arithmetic) <- ``core`` (what the verifiers share) <- the five
#: activities, which import no activity but themselves. ``verify/__init__.py`` gathers them.
VERIFY_ROOMS: dict[str, set[str]] = {
    "interval": set(),
    "core": {"interval"},
    "falsify": {"core", "interval"},
    "boxproof": {"core", "interval", "globally"},  # the global route (boxproof/route.py)
    "sublevel": {"core", "interval", "globally"},  # the global route of the sublevel sets
    "globally": {"core", "interval"},
    "convert": {"core", "interval"},
    "vnnlib": {"core", "interval", "convert"},
}


def room_violations(root: Path, house: str = "verify", rooms: dict[str, set[str]] = VERIFY_ROOMS) -> list[str]:
    """Imports between the rooms of ``root.house`` that the room order does not allow, and
    modules of ``house`` that live in no room (its ``__init__`` excepted)."""
    known = modules(root)
    prefix = f"{root.name}.{house}"
    out = []
    for name, path in known.items():
        if not name.startswith(prefix + ".") :
            continue
        room = name[len(prefix) + 1:].split(".")[0]
        if room not in rooms:
            out.append(f"{name} is in no room of {prefix} ({sorted(rooms)})")
            continue
        for dep in sorted(imported_modules(name, path, known)[0]):
            if dep.startswith(prefix + "."):
                other = dep[len(prefix) + 1:].split(".")[0]
                if other != room and other not in rooms[room]:
                    out.append(f"{name} imports {dep}: {room} may import only {sorted(rooms[room]) or 'nothing'}")
    return out


#: The floors of ``lyapcert`` (docs/development.md, "Rooms and floors"), bottom first: each unit (a
#: subpackage or a top-level module) imports units of lower floors only, and units of its own floor
#: only where the floor says so (``True``: its rooms share, the import-cycle test keeps that
#: acyclic). Measured from the imports (issue 26); a new module fails
#: :func:`test_every_module_imports_only_its_floor_or_below` until it is given a floor here.
#: ``lyapcert/__init__.py`` is the lazy namespace of every public name: it is above every floor.
FLOORS: list[tuple[str, set[str], bool]] = [
    ("errors", {"errors"}, False),
    ("tools", {"options", "atomic", "fingerprint", "progress", "nets", "optional", "rollout", "torch_files"}, False),
    ("models", {"model_files", "data", "energies", "dynamics", "analysis", "datasets", "plotting"}, True),
    ("verify", {"verify"}, False),
    ("run", {"run"}, False),
    ("workflows", {"fit", "export", "given"}, False),
    ("bench", {"bench"}, False),
    ("cli", {"cli"}, False),
]
#: Upward imports the lead has accepted for now, ``(importing module, imported module)``, each with
#: its reason. Empty: the code keeps the order above.
ALLOWED_UPWARD: set[tuple[str, str]] = set()


def floor_violations(
    root: Path, floors: list[tuple[str, set[str], bool]] = FLOORS, allowed: set[tuple[str, str]] = ALLOWED_UPWARD
) -> list[str]:
    """Every import of a module of ``root`` that goes up the floors (or sideways on a floor whose
    rooms do not share), naming the file and the import; and every unit in no floor."""
    known = modules(root)
    level = {unit: (i, name, peers) for i, (name, units, peers) in enumerate(floors) for unit in units}
    out = []
    for module, path in known.items():
        if module == root.name:
            continue
        unit = module.split(".")[1]
        if unit not in level:
            out.append(f"{path.relative_to(root.parent)}: {root.name}.{unit} is on no floor ({[f[0] for f in floors]})")
            continue
        here, floor, peers = level[unit]
        for dep in sorted(imported_modules(module, path, known)[0]):
            other = dep.split(".")[1] if "." in dep else None
            if other is None or other == unit or other not in level or (module, dep) in allowed:
                continue
            there = level[other][0]
            if there > here or (there == here and not peers):
                below = [f[0] for f in floors[:here]] + ([floor] if peers else [])
                out.append(
                    f"{path.relative_to(root.parent)} imports {dep}: {unit} (floor {floor}) may import only "
                    f"{below or 'nothing'}, and {other} is on floor {floors[there][0]}"
                )
    return out


def long_files(root: Path, limit: int = MAX_FILE_LINES) -> list[str]:
    return [
        f"{p.relative_to(root.parent)}: {n} lines"
        for p in sorted(root.rglob("*.py"))
        if (n := len(p.read_text().splitlines())) > limit
    ]


# ----------------------------------------------------------------------------- the package


def test_no_file_over_600_lines():
    assert long_files(PACKAGE) == []


def test_no_function_over_80_lines():
    assert long_functions(PACKAGE) == []


def test_no_import_cycle_between_modules():
    assert import_cycles(PACKAGE) == []


def test_no_module_imports_a_private_name_of_another():
    assert private_imports(PACKAGE) == []


def test_no_code_reaches_another_objects_private_attribute():
    assert private_attribute_uses(PACKAGE) == []


def test_the_rooms_of_verify_import_in_the_documented_order():
    assert room_violations(PACKAGE) == []
    assert set(VERIFY_ROOMS) == {p.name for p in (PACKAGE / "verify").iterdir() if (p / "__init__.py").is_file()}


def test_every_module_imports_only_its_floor_or_below():
    assert floor_violations(PACKAGE) == []
    units = {p.stem for p in PACKAGE.glob("*.py") if p.name != "__init__.py"} | {
        p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()
    }
    assert units == {u for _, floor, _ in FLOORS for u in floor}, "every unit on exactly one floor"
    assert sum(len(floor) for _, floor, _ in FLOORS) == len(units)


# ----------------------------------------------------------------------------- the checkers fire


@pytest.fixture
def planted(tmp_path: Path) -> Path:
    root = tmp_path / "pkg"
    (root / "sub").mkdir(parents=True)
    (root / "__init__.py").write_text("from .a import f\n")
    (root / "a.py").write_text("from .b import g\n\ndef f():\n    return g()\n")
    (root / "b.py").write_text("from . import a\nfrom .sub.c import _hidden\n\ndef g():\n    return a\n")
    (root / "sub" / "__init__.py").write_text("")
    body = "\n".join(f"    x{i} = {i}" for i in range(85))
    (root / "sub" / "c.py").write_text(
        f"_hidden = 1\n\ndef long():\n{body}\n    return x0\n\ndef peek(obj):\n    return obj._secret, super().__init__\n"
        + "# pad\n" * 600
    )
    return root


def test_the_checkers_find_what_is_planted(planted: Path):
    assert import_cycles(planted) == [["pkg.a", "pkg.b"]]
    assert private_imports(planted) == ["pkg.b imports _hidden from pkg.sub.c"]
    uses = private_attribute_uses(planted)
    assert len(uses) == 1 and uses[0].endswith("obj._secret")
    assert [s.split(" ")[1] for s in long_functions(planted)] == ["long:"]
    assert long_files(planted) == [f"pkg/sub/c.py: {len((planted / 'sub' / 'c.py').read_text().splitlines())} lines"]


def test_the_room_rule_finds_what_is_planted(tmp_path: Path):
    root = tmp_path / "pkg"
    for room in ("core", "certify", "sublevel"):
        (root / "verify" / room).mkdir(parents=True)
        (root / "verify" / room / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "verify" / "__init__.py").write_text("from .certify.proof import certify\n")
    (root / "verify" / "loose.py").write_text("")
    (root / "verify" / "core" / "problem.py").write_text("from ..sublevel.proof import level\n")  # core upwards
    (root / "verify" / "certify" / "proof.py").write_text("from ..core.problem import x\nfrom ..sublevel import proof\n")
    (root / "verify" / "sublevel" / "proof.py").write_text("from ..core import problem\n")
    rooms = {"core": set(), "certify": {"core"}, "sublevel": {"core"}}
    assert room_violations(root, "verify", rooms) == [
        "pkg.verify.certify.proof imports pkg.verify.sublevel.proof: certify may import only ['core']",
        "pkg.verify.core.problem imports pkg.verify.sublevel.proof: core may import only nothing",
        "pkg.verify.loose is in no room of pkg.verify (['certify', 'core', 'sublevel'])",
    ]


def test_the_floor_rule_finds_what_is_planted(tmp_path: Path):
    root = tmp_path / "pkg"
    (root / "low").mkdir(parents=True)
    (root / "__init__.py").write_text("from .top import main\n")  # the namespace: above every floor
    (root / "errors.py").write_text("")
    (root / "tool.py").write_text("from .errors import E\nfrom .other_tool import t\n")  # sideways, no peers
    (root / "other_tool.py").write_text("")
    (root / "low" / "__init__.py").write_text("")
    (root / "low" / "a.py").write_text("from ..errors import E\n\ndef f():\n    from ..top import main\n")
    (root / "low" / "b.py").write_text("from . import a\nfrom .. import tool\n")
    (root / "mid.py").write_text("from .low.b import g\nimport pkg.top\n")
    (root / "top.py").write_text("from .mid import h\nfrom .low import a\n")
    (root / "stray.py").write_text("")
    floors = [("errors", {"errors"}, False), ("tools", {"tool", "other_tool"}, False), ("low", {"low"}, True),
              ("mid", {"mid"}, True), ("top", {"top"}, False)]
    assert floor_violations(root, floors, allowed=set()) == [
        "pkg/low/a.py imports pkg.top: low (floor low) may import only ['errors', 'tools', 'low'], "
        "and top is on floor top",
        "pkg/mid.py imports pkg.top: mid (floor mid) may import only ['errors', 'tools', 'low', 'mid'], "
        "and top is on floor top",
        "pkg/stray.py: pkg.stray is on no floor (['errors', 'tools', 'low', 'mid', 'top'])",
        "pkg/tool.py imports pkg.other_tool: tool (floor tools) may import only ['errors'], and other_tool is on "
        "floor tools",
    ]
    assert floor_violations(root, floors, allowed={("pkg.low.a", "pkg.top"), ("pkg.mid", "pkg.top")})[0].startswith(
        "pkg/stray.py"
    )

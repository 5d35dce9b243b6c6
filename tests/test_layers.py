"""The layering of thbcad's modules: no import cycles, no import that goes up the layers.

Every module under ``thbcad/`` is parsed with :mod:`ast` (never imported), and every ``import`` /
``from ... import`` naming a thbcad module is collected -- at module level, inside functions (lazy imports) and
under ``if TYPE_CHECKING:`` -- with relative imports resolved. ``from P import name`` where ``P.name`` is a
submodule counts as importing that submodule; otherwise it imports the package ``P`` (its ``__init__``).
``importlib.import_module("thbcad.x")`` with a literal name counts as well.

Rules checked (a violation names the file, the line and the rule):

1. every thbcad module has a layer in :data:`LAYERS` (a new module must be added there);
2. every imported thbcad module exists;
3. a module imports only modules of its own layer or lower (a package ``__init__`` is in its package's layer);
4. no import cycle among thbcad modules, lazy imports included.  Imports under ``if TYPE_CHECKING:`` never run,
   so they cannot make a cycle; they are checked by rule 3 only (a type naming a higher layer is still an
   upward dependency);
5. the numerical core (layers 0-8) never imports the CAD / plotting / mesh-file stacks in
   :data:`HEAVY`, not even lazily.  The one exception: :mod:`thbcad.export.mesh` writes mesh files with trimesh
   and meshio and may import those two *lazily* (inside a function), never at module level.

Allowed by design: ``thbcad/__init__.py`` is the top of everything (its ``_LAZY`` table may name any module),
and the ``_LAZY`` table of ``thbcad/cad/__init__.py`` maps names to modules it may import (checked by rule 3
like any other import, not part of the cycle graph, since it is resolved on attribute access).
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path


PACKAGE_DIR = Path(__file__).resolve().parents[1] / "thbcad"

# bottom to top; a module name belongs to the entry that is its longest dotted prefix
LAYERS: list[tuple[str, ...]] = [
    ("thbcad.errors", "thbcad.tolerances", "thbcad.atomic", "thbcad.frozen", "thbcad.caching",
     "thbcad.collector"),  # 0
    ("thbcad.geometry",),  # 1
    ("thbcad.splines",),  # 2
    ("thbcad.io",),  # 3: G+Smo files, point files
    ("thbcad.boundary",),  # 4
    ("thbcad.quality", "thbcad.quality_boundary", "thbcad.quality_scaled", "thbcad.quality_bilinear"),  # 5
    ("thbcad.methods", "thbcad.methods.improve"),  # 6, thbcad.methods.bem and the quality stage included
    ("thbcad.layout",),  # 7: splitting a face into four-sided patches
    ("thbcad.export", "thbcad.iga", "thbcad.iga_multipatch"),  # 8
    ("thbcad.cad",),  # 9
    ("thbcad.plot", "thbcad.domains"),  # 10
    ("thbcad.outputs",),  # 11
    ("thbcad.api", "thbcad.multipatch"),  # 12
    ("thbcad.convert",),  # 13
    ("thbcad.cli", "thbcad.demo", "thbcad.pytest_plugin", "thbcad.__main__", "thbcad"),  # 14: the top
]

CORE_TOP = 8  # layers 0..CORE_TOP are the numerical core
HEAVY = ("OCP", "build123d", "cadquery", "trimesh", "meshio", "matplotlib")
# (module, third-party package) pairs a core module may import lazily (inside a function) only
LAZY_HEAVY_ALLOWED = {("thbcad.export.mesh", "trimesh"), ("thbcad.export.mesh", "meshio")}
# modules whose module-level _LAZY dict names modules resolved on attribute access
LAZY_TABLE_EXEMPT = {"thbcad"}  # the package's own table may name anything


@dataclass(frozen=True)
class Source:
    """One module to check: where it is (for messages), its text, and whether it is a package ``__init__``."""

    path: str
    text: str
    is_package: bool = False
    namespace: bool = False  # a folder of modules without __init__.py


@dataclass(frozen=True)
class Import:
    importer: str
    target: str
    path: str
    line: int
    kind: str  # "top", "lazy", "type" (under TYPE_CHECKING) or "table" (a _LAZY entry)
    statement: str
    names: tuple[str, ...] = ()  # the names a ``from target import ...`` takes that are not submodules

    @property
    def where(self) -> str:
        return f"{self.path}:{self.line}"


def package_modules(package_dir: Path = PACKAGE_DIR) -> dict[str, Source]:
    """Every module of the package: ``thbcad.x.y`` -> its source (a folder without ``__init__`` is a
    namespace package: a module with no text)."""
    root = package_dir.parent
    modules: dict[str, Source] = {}
    for path in sorted(package_dir.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        rel = path.relative_to(root)
        parts = list(rel.with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts.pop()
        modules[".".join(parts)] = Source(str(rel), path.read_text(encoding="utf-8"), is_package)
    for folder in sorted(p for p in package_dir.rglob("*") if p.is_dir() and "__pycache__" not in p.parts):
        if any(folder.rglob("*.py")):
            name = ".".join(folder.relative_to(root).parts)
            modules.setdefault(name, Source(str(folder.relative_to(root)) + "/", "", True, True))
    return modules


def layer_of(module: str, layers=LAYERS) -> int | None:
    best, best_len = None, -1
    for index, names in enumerate(layers):
        for name in names:
            # a top-level name ("thbcad": the package's own __init__) is only itself, not all its modules
            prefix = "." in name and module.startswith(name + ".")
            if (module == name or prefix) and len(name) > best_len:
                best, best_len = index, len(name)
    return best


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _resolve_base(module: str, source: Source, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    package = module if source.is_package else module.rpartition(".")[0]
    parts = package.split(".")
    if node.level - 1 > len(parts) - 1:
        return "<beyond top-level package>"
    if node.level > 1:
        parts = parts[: len(parts) - (node.level - 1)]
    base = ".".join(parts)
    return f"{base}.{node.module}" if node.module else base


def imports_of(module: str, source: Source, modules: dict[str, Source], top: str = "thbcad"):
    """(thbcad imports, third-party heavy imports) of one module, each as :class:`Import`."""
    tree = ast.parse(source.text, filename=source.path)
    own: list[Import] = []
    heavy: list[Import] = []
    lines = source.text.splitlines()

    def add(target: str, node: ast.AST, kind: str, names: tuple[str, ...] = ()):
        statement = lines[node.lineno - 1].strip() if node.lineno <= len(lines) else ""
        item = Import(module, target, source.path, node.lineno, kind, statement, names)
        head = target.split(".")[0]
        if head == top:
            own.append(item)
        elif head in HEAVY:
            heavy.append(item)

    def visit(node: ast.AST, kind: str):
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.body:
                visit(child, "type")
            for child in node.orelse:
                visit(child, kind)
            return
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            for child in ast.iter_child_nodes(node):
                visit(child, "lazy" if kind == "top" else kind)
            return
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, node, kind)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve_base(module, source, node)
            if node.level and base.startswith("<"):
                own.append(Import(module, base, source.path, node.lineno, kind, lines[node.lineno - 1].strip()))
                return
            plain = [a.name for a in node.names if f"{base}.{a.name}" not in modules]
            for alias in node.names:
                if f"{base}.{alias.name}" in modules:
                    add(f"{base}.{alias.name}", node, kind)
            if plain:
                add(base, node, kind, tuple(plain))
        elif isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if name in {"import_module", "__import__"} and node.args:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str) and not arg.value.startswith("."):
                    add(arg.value, node, kind)
        elif (
            isinstance(node, (ast.Assign, ast.AnnAssign))
            and kind == "top"
            and module not in LAZY_TABLE_EXEMPT
            and any(isinstance(t, ast.Name) and t.id == "_LAZY"
                    for t in (node.targets if isinstance(node, ast.Assign) else [node.target]))
            and isinstance(node.value, ast.Dict)
        ):
            for value in node.value.values:
                if isinstance(value, ast.Constant) and isinstance(value.value, str):
                    add(value.value, value, "table")
        for child in ast.iter_child_nodes(node):
            visit(child, kind)

    for node in tree.body:
        visit(node, "top")
    return own, heavy


def _find_cycles(edges: dict[str, dict[str, Import]]) -> list[list[str]]:
    """Strongly connected components with more than one module (or a self-import), Tarjan's algorithm."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    counter = [0]

    def strong(v: str):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in edges.get(v, {}):
                components.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    for v in sorted(edges):
        if v not in index:
            strong(v)
    return components


def _cycle_path(component: list[str], edges: dict[str, dict[str, Import]]) -> list[Import]:
    """One closed path through a strongly connected component (shortest cycle from its first module)."""
    members = set(component)
    start = component[0]
    previous: dict[str, Import] = {}
    queue = [start]
    seen = {start}
    while queue:
        v = queue.pop(0)
        for w, imp in sorted(edges.get(v, {}).items()):
            if w not in members:
                continue
            if w == start:
                path = [imp]
                while v != start:
                    path.append(previous[v])
                    v = previous[v].importer
                return path[::-1]
            if w not in seen:
                seen.add(w)
                previous[w] = imp
                queue.append(w)
    return []


def check(modules: dict[str, Source], layers=LAYERS, top: str = "thbcad") -> list[str]:
    """All violations of the rules in the module docstring, one message each."""
    problems: list[str] = []
    cycle_edges: dict[str, dict[str, Import]] = {}

    for module, source in sorted(modules.items()):
        layer = layer_of(module, layers)
        if layer is None:
            problems.append(
                f"{source.path}: module {module} has no layer: add it to LAYERS in tests/test_layers.py "
                f"(bottom to top: errors/tolerances/atomic, geometry, splines, io, boundary, quality, methods, "
                f"layout, export/iga, cad, plot/domains, outputs, api, convert, cli/demo/pytest_plugin)"
            )
        if source.namespace:
            continue
        own, heavy = imports_of(module, source, modules, top)
        for imp in own:
            target = imp.target
            if target not in modules:
                problems.append(
                    f"{imp.where}: {module} imports {target}, which is not a module of the package "
                    f"({imp.statement!r})"
                )
                continue
            if imp.names and modules[target].namespace:
                problems.append(
                    f"{imp.where}: {module} imports {', '.join(imp.names)} from {target}, a folder without "
                    f"__init__.py (a namespace package defines no names) ({imp.statement!r})"
                )
            target_layer = layer_of(target, layers)
            if layer is not None and target_layer is not None and target_layer > layer:
                problems.append(
                    f"{imp.where}: upward import ({imp.kind}): {module} (layer {layer}) imports {target} "
                    f"(layer {target_layer}) -- a module may import only its own layer or lower "
                    f"({imp.statement!r})"
                )
            if imp.kind in {"top", "lazy"}:
                cycle_edges.setdefault(module, {}).setdefault(target, imp)
        if layer is not None and layer <= CORE_TOP:
            for imp in heavy:
                package = imp.target.split(".")[0]
                if imp.kind == "lazy" and (module, package) in LAZY_HEAVY_ALLOWED:
                    continue
                allowed = [p for m, p in LAZY_HEAVY_ALLOWED if m == module]
                note = f" ({module} may import {', '.join(sorted(allowed))} only lazily)" if allowed else ""
                problems.append(
                    f"{imp.where}: numerical core module {module} (layer {layer}) imports {imp.target} "
                    f"({imp.kind}); layers 0-{CORE_TOP} never import {', '.join(HEAVY)}{note} "
                    f"({imp.statement!r})"
                )

    for component in _find_cycles(cycle_edges):
        path = _cycle_path(component, cycle_edges)
        chain = " -> ".join([path[0].importer] + [imp.target for imp in path]) if path else ", ".join(component)
        steps = "; ".join(f"{imp.where} ({imp.kind}) {imp.statement!r}" for imp in path)
        problems.append(f"import cycle: {chain}: {steps} [modules in the cycle: {', '.join(component)}]")
    return problems


# --------------------------------------------------------------------------------------------------- the tests


def test_package_has_no_cycles_and_no_upward_imports():
    modules = package_modules()
    assert "thbcad.splines.thb" in modules and len(modules) > 30, "the package was not found"
    problems = check(modules)
    assert not problems, f"{len(problems)} layering violation(s):\n" + "\n".join(problems)


def test_import_thbcad_stays_cheap():
    """``import thbcad`` loads no CAD, plotting, mesh-file or SciPy stack (numpy is not loaded either today,
    but that is not promised)."""
    code = (
        "import sys, thbcad\n"
        "heavy = ('build123d', 'OCP', 'cadquery', 'matplotlib', 'trimesh', 'meshio', 'scipy')\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules} & set(heavy))))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == [], f"import thbcad loaded {run.stdout.split()}"


def test_numerical_core_imports_no_cad_stack():
    """Importing the numerical core (up to thbcad.export, thbcad.iga) loads no CAD or plotting stack."""
    code = (
        "import sys, importlib\n"
        "for name in ('thbcad.splines', 'thbcad.io.gismo', 'thbcad.boundary', 'thbcad.quality',\n"
        "             'thbcad.methods.linear', 'thbcad.methods.nonlinear', 'thbcad.methods.indirect',\n"
        "             'thbcad.export.mesh', 'thbcad.export.patches', 'thbcad.iga'):\n"
        "    importlib.import_module(name)\n"
        "heavy = ('build123d', 'OCP', 'cadquery', 'matplotlib', 'trimesh', 'meshio')\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules} & set(heavy))))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == [], f"the numerical core loaded {run.stdout.split()}"


# ------------------------------------------------------------------------------ the checker checks itself

FAKE_LAYERS = [("pkg.low",), ("pkg.mid",), ("pkg.high", "pkg")]


def _fake(**files: str) -> dict[str, Source]:
    modules = {}
    for dotted, text in files.items():
        name = dotted.replace("__", ".")
        is_package = name.endswith(".init") or name == "pkg"
        if name.endswith(".init"):
            name = name[: -len(".init")]
        path = name.replace(".", "/") + ("/__init__.py" if is_package else ".py")
        modules[name] = Source(path, textwrap.dedent(text), is_package)
    return modules


def _check_fake(modules):
    return check(modules, layers=FAKE_LAYERS, top="pkg")


def test_checker_accepts_clean_layers():
    modules = _fake(
        pkg="",
        pkg__low="import math\n",
        pkg__mid="from .low import x\nfrom . import low\n",
        pkg__high="from pkg.mid import y\n",
    )
    assert _check_fake(modules) == []


def test_checker_catches_upward_import():
    modules = _fake(pkg="", pkg__low="def f():\n    from .high import z\n", pkg__mid="", pkg__high="")
    problems = _check_fake(modules)
    assert len(problems) == 1, problems
    assert "pkg/low.py:2" in problems[0] and "upward import (lazy)" in problems[0]
    assert "pkg.low (layer 0) imports pkg.high (layer 2)" in problems[0]


def test_checker_catches_cycle_through_lazy_import():
    modules = _fake(
        pkg="",
        pkg__low="",
        pkg__mid__init="",
        pkg__mid__a="from . import b\n",
        pkg__mid__b="import os\n\n\ndef g():\n    import pkg.mid.c\n",
        pkg__mid__c="from .a import thing\n",
        pkg__high="",
    )
    problems = _check_fake(modules)
    assert len(problems) == 1, problems
    assert problems[0].startswith("import cycle: pkg.mid.a -> pkg.mid.b -> pkg.mid.c -> pkg.mid.a")
    assert "pkg/mid/a.py:1" in problems[0] and "pkg/mid/b.py:5 (lazy)" in problems[0]
    assert "pkg/mid/c.py:1" in problems[0]


def test_checker_catches_cycle_through_package_init():
    modules = _fake(
        pkg="",
        pkg__low="",
        pkg__mid__init="from .core import X\n",
        pkg__mid__core="from ..mid import helper\n",
        pkg__high="",
    )
    problems = _check_fake(modules)
    assert len(problems) == 1 and "import cycle: pkg.mid -> pkg.mid.core -> pkg.mid" in problems[0], problems


def test_checker_ignores_type_checking_cycles_but_not_their_direction():
    modules = _fake(
        pkg="",
        pkg__low="from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .high import T\n",
        pkg__mid__init="",
        pkg__mid__a="from .b import f\n",
        pkg__mid__b="from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import A\n",
        pkg__high="",
    )
    problems = _check_fake(modules)
    assert len(problems) == 1 and "pkg/low.py:3: upward import (type)" in problems[0], problems


def test_checker_catches_unassigned_and_missing_modules_and_heavy_imports():
    modules = _fake(
        pkg="",
        pkg__low="import matplotlib.pyplot as plt\n",
        pkg__mid="from .nothere import q\n",
        pkg__high="",
        pkg__extra="",
    )
    problems = _check_fake(modules)
    joined = "\n".join(problems)
    assert "pkg/extra.py: module pkg.extra has no layer: add it to LAYERS" in joined
    assert "pkg/mid.py:1: pkg.mid imports pkg.nothere, which is not a module" in joined
    assert "pkg/low.py:1: numerical core module pkg.low (layer 0) imports matplotlib.pyplot (top)" in joined
    assert len(problems) == 3, problems


def test_checker_catches_names_from_a_folder_without_init():
    modules = _fake(pkg="", pkg__low="", pkg__mid="from .high import f\nfrom .high import sub\n", pkg__high__sub="")
    modules["pkg.high"] = Source("pkg/high/", "", True, namespace=True)  # a folder holding modules, no __init__.py
    problems = _check_fake(modules)
    assert len(problems) == 3, problems  # the name f, and both imports going up
    assert any("pkg/mid.py:1: pkg.mid imports f from pkg.high, a folder without __init__.py" in p for p in problems)


def test_checker_allows_only_lazy_mesh_writers_in_export_mesh():
    source = Source("thbcad/export/mesh.py", "import trimesh\n\n\ndef write():\n    import meshio\n")
    modules = {"thbcad": Source("thbcad/__init__.py", "", True),
               "thbcad.export": Source("thbcad/export/__init__.py", "", True),
               "thbcad.export.mesh": source}
    problems = check(modules)
    assert len(problems) == 1, problems
    assert "thbcad/export/mesh.py:1" in problems[0] and "may import meshio, trimesh only lazily" in problems[0]


def test_checker_sees_import_module_and_lazy_tables():
    modules = _fake(
        pkg="_LAZY = {'x': 'pkg.high'}\n",
        pkg__low="import importlib\n\n\ndef f():\n    return importlib.import_module('pkg.mid')\n",
        pkg__mid__init="_LAZY = {'Y': 'pkg.high'}\n",
        pkg__high="",
    )
    modules["pkg"] = Source("pkg/__init__.py", "_LAZY = {'x': 'pkg.low'}\n", True)
    problems = check(modules, layers=FAKE_LAYERS, top="pkg")
    # the root package's table is exempt only under the real name thbcad; here pkg's table points down (fine)
    assert len(problems) == 2, problems
    assert any("pkg/low.py:5: upward import (lazy)" in p for p in problems)
    assert any("pkg/mid/__init__.py:1: upward import (table)" in p for p in problems)

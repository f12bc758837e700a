"""No import cycle between the modules of avr_nodes, avr_interfaces and avr_sim, counting every import.

Every package module is parsed (no module is imported): module-level imports and the imports inside functions and
classes alike (an import inside a function hides a cycle only until the function runs), relative imports resolved
against the module's package, ``from pkg import name`` taken as the module ``pkg.name`` when it is one. Importing
``a.b.c`` runs ``a/__init__`` and ``a/b/__init__`` too, so an import depends on the packages above its module as
well. Imports under ``if TYPE_CHECKING:`` are left out: they never run. A cycle fails the test, named module by
module; ``KNOWN_CYCLES`` is the allow-list of cycles not fixed yet (each must still exist, so the list shrinks).
Package level: the same imports between the three ROS packages, with their package.xml dependencies, form no cycle,
and each import between them is declared; avr_nodes names the simulation package nowhere (it finds it by entry
point, ``avr_nodes.simulation``): sim/package.xml's dependency on avr_nodes is the only edge between the two.
"""
from __future__ import annotations

import ast
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = {"avr_nodes": ROOT / "avr_nodes" / "avr_nodes", "avr_interfaces": ROOT / "avr_interfaces" / "avr_interfaces",
            "avr_sim": ROOT / "sim" / "avr_sim"}

#: each package's package.xml
PACKAGE_XML = {"avr_nodes": ROOT / "avr_nodes" / "package.xml",
               "avr_interfaces": ROOT / "avr_interfaces" / "package.xml", "avr_sim": ROOT / "sim" / "package.xml"}
#: the dependency tags of package.xml format 3 that put a package before another
DEPEND_TAGS = ("depend", "build_depend", "exec_depend", "build_export_depend", "test_depend")

#: module cycles known and not fixed yet: each the sorted modules of one strongly connected component, with why.
#: Empty: every module cycle is fixed (the last, nodes.common -> nodes.consistency -> nodes.common, by moving
#: ready_line into nodes.common).
KNOWN_CYCLES: dict[tuple[str, ...], str] = {}


def package_modules(packages: Mapping[str, Path] = PACKAGES) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file of the packages (a package is its ``__init__``)."""
    out: dict[str, Path] = {}
    for name, folder in packages.items():
        for path in sorted(folder.rglob("*.py")):
            parts = [name, *path.relative_to(folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _type_checking_only(tree: ast.Module) -> set[int]:
    """The ids of the nodes under ``if TYPE_CHECKING:`` (never run)."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
            out.update(id(inner) for stmt in node.body for inner in ast.walk(stmt))
    return out


def imported_names(module: str, path: Path, is_package: bool) -> Iterator[str]:
    """Every dotted name ``module`` imports (``from pkg import name`` as ``pkg.name``; relative ones resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    skip = _type_checking_only(tree)
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                source = ".".join([*base, *([node.module] if node.module else [])])
            else:
                source = node.module or ""
            yield source
            yield from (f"{source}.{alias.name}" for alias in node.names)


def import_graph(modules: Mapping[str, Path]) -> dict[str, set[str]]:
    """Module -> the package modules its import statements run (the module named and the packages above it)."""
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        for name in imported_names(module, path, path.name == "__init__.py"):
            parts = name.split(".")
            for n in range(1, len(parts) + 1):  # a.b.c runs a, a.b and a.b.c
                target = ".".join(parts[:n])
                # a module's own packages are already running when it imports (no edge to them)
                if target in modules and target != module and not module.startswith(target + "."):
                    graph[module].add(target)
    return graph


def cycles(graph: Mapping[str, set[str]]) -> list[tuple[str, ...]]:
    """The strongly connected components of more than one module (each sorted), by Tarjan's algorithm."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[tuple[str, ...]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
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
            if len(component) > 1:
                found.append(tuple(sorted(component)))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def one_cycle(graph: Mapping[str, set[str]], component: tuple[str, ...]) -> list[str]:
    """A closed path through the component's first module (``a -> b -> a``), for the message."""
    members, start = set(component), component[0]
    paths: dict[str, list[str]] = {start: [start]}
    todo = [start]
    while todo:  # breadth first: the shortest way back to start
        v = todo.pop(0)
        for w in sorted(graph[v] & members):
            if w == start:
                return [*paths[v], start]
            if w not in paths:
                paths[w] = [*paths[v], w]
                todo.append(w)
    raise AssertionError(f"no cycle through {start}")  # a component always has one


def test_no_module_import_cycle():
    graph = import_graph(package_modules())
    found = cycles(graph)
    new = [" -> ".join(one_cycle(graph, c)) for c in found if c not in KNOWN_CYCLES]
    assert not new, "import cycle(s), counting imports inside functions:\n" + "\n".join(new)
    gone = [c for c in KNOWN_CYCLES if c not in found]
    assert not gone, f"fixed, remove from KNOWN_CYCLES: {gone}"


def _source(node: ast.Import | ast.ImportFrom, package: str) -> set[str]:
    """The modules an import statement names (relative ones resolved against ``package``)."""
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names}
    base = package.split(".")[: len(package.split(".")) - (node.level - 1)] if node.level else []
    return {".".join([*base, *([node.module] if node.module else [])])}


def imports_again_inside_functions(modules: Mapping[str, Path]) -> list[str]:
    """``file:line: import`` for each import inside a function of a module the file imports at its top already."""
    out = []
    for module, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        top = {m for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom)) for m in _source(n, package)}
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out += [f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}:{n.lineno}: {ast.unparse(n)}"
                        for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom)) and _source(n, package) & top]
    return sorted(set(out))


def test_no_import_inside_a_function_of_a_module_imported_at_the_top():
    again = imports_again_inside_functions(package_modules())
    assert not again, "import it at the top only:\n" + "\n".join(again)


def test_the_graph_sees_imports_inside_functions_relative_imports_and_packages(tmp_path):
    """A cycle closed only inside a function is found, through a relative import and a package's __init__; a
    TYPE_CHECKING import is not counted."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from .b import B\n")
    (pkg / "a.py").write_text("from .sub.c import C\n")
    (pkg / "sub" / "b.py").write_text("B = 1\n")
    (pkg / "sub" / "c.py").write_text("def f():\n    from ..a import x\n")
    (pkg / "d.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .e import E\n")
    (pkg / "e.py").write_text("from . import d\n")
    graph = import_graph(package_modules({"pkg": pkg}))
    assert graph["pkg.a"] == {"pkg.sub", "pkg.sub.c"} and graph["pkg.sub"] == {"pkg.sub.b"}
    assert cycles(graph) == [("pkg.a", "pkg.sub.c")]
    assert one_cycle(graph, ("pkg.a", "pkg.sub.c")) == ["pkg.a", "pkg.sub.c", "pkg.a"]
    (pkg / "sub" / "b.py").write_text("import pkg.a\n")  # through the package: a -> sub -> sub.b -> a
    assert cycles(import_graph(package_modules({"pkg": pkg}))) == [("pkg.a", "pkg.sub", "pkg.sub.b", "pkg.sub.c")]
    (pkg / "e.py").write_text("from . import d\nfrom .sub import b\n\ndef f():\n    from .sub import c\n")
    assert imports_again_inside_functions(package_modules({"pkg": pkg})) == [
        f"{pkg / 'e.py'}:5: from .sub import c"]


def package_graph(graph: Mapping[str, set[str]]) -> dict[str, set[str]]:
    """Top-level package -> the other top-level packages its modules import (imports inside functions too)."""
    out: dict[str, set[str]] = {m.split(".")[0]: set() for m in graph}
    for module, targets in graph.items():
        top = module.split(".")[0]
        out[top] |= {t.split(".")[0] for t in targets} - {top}
    return out


def declared_dependencies(xml_files: Mapping[str, Path] = PACKAGE_XML) -> dict[str, set[str]]:
    """Package -> the packages among ``xml_files`` its package.xml depends on (any dependency tag)."""
    out: dict[str, set[str]] = {}
    for name, path in xml_files.items():
        root = ET.parse(path).getroot()
        out[name] = {(e.text or "").strip() for tag in DEPEND_TAGS for e in root.iter(tag)} & set(xml_files)
    return out


def test_no_package_cycle_and_every_package_import_declared():
    imports = package_graph(import_graph(package_modules()))
    declared = declared_dependencies()
    assert "avr_nodes" in imports["avr_sim"], "the check sees no import between the packages"
    hidden = [f"{a} imports {b}, which {PACKAGE_XML[a].relative_to(ROOT)} does not declare"
              for a in sorted(imports) for b in sorted(imports[a] - declared[a])]
    assert not hidden, "\n".join(hidden)
    both = {p: imports[p] | declared[p] for p in PACKAGES}
    found = [" -> ".join(one_cycle(both, c)) for c in cycles(both)]
    assert not found, "package cycle(s), imports and package.xml dependencies:\n" + "\n".join(found)
    assert "avr_sim" not in both["avr_nodes"] | both["avr_interfaces"], both


def test_the_package_check_sees_an_import_inside_a_function(tmp_path):
    """Two packages whose modules import each other, one of them only inside a function: a package cycle."""
    for name, text in (("p", "def f():\n    from q import b\n"), ("q", "import p.c\n")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text("")
        (tmp_path / name / ("a.py" if name == "p" else "b.py")).write_text(text)
    (tmp_path / "p" / "c.py").write_text("")
    graph = package_graph(import_graph(package_modules({"p": tmp_path / "p", "q": tmp_path / "q"})))
    assert graph == {"p": {"q"}, "q": {"p"}} and cycles(graph) == [("p", "q")]
    (tmp_path / "p.xml").write_text('<package format="3"><name>p</name><exec_depend>q</exec_depend>'
                                    "<exec_depend>numpy</exec_depend></package>")
    (tmp_path / "q.xml").write_text('<package format="3"><name>q</name></package>')
    assert declared_dependencies({"p": tmp_path / "p.xml", "q": tmp_path / "q.xml"}) == {"p": {"q"}, "q": set()}


def files_naming(folder: Path, name: str) -> list[str]:
    """``file:line`` of every line naming ``name`` in the text files under ``folder`` (no docs, no caches)."""
    return [f"{p.relative_to(ROOT) if p.is_relative_to(ROOT) else p}:{i}"
            for p in sorted(folder.rglob("*")) if p.is_file() and "__pycache__" not in p.parts
            and p.suffix not in (".md", ".pyc")
            for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1) if name in line]


def test_avr_nodes_names_the_simulation_package_nowhere(tmp_path):
    """Code, configuration and package files of avr_nodes say "the simulation package" (avr_nodes.simulation)."""
    found = files_naming(ROOT / "avr_nodes", "avr_sim")
    assert not found, "avr_nodes names avr_sim (find it by entry point, avr_nodes.simulation):\n" + "\n".join(found)
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "x.yaml").write_text("a: 1\n# see avr_sim.scene\n")
    (tmp_path / "README.md").write_text("avr_sim\n")
    assert files_naming(tmp_path, "avr_sim") == [f"{tmp_path / 'config' / 'x.yaml'}:2"]

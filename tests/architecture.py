"""Static checks of the project's shape, shared by tests/test_architecture.py.

Imports are read from the source (every `import` and `from ... import`, at any depth, lazy ones
included), so a check never depends on what happens to be imported at run time.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

#: Which project packages each layer may import (itself included); imports go only downward.
LAYERS: dict[str, frozenset[str]] = {
    "pasture": frozenset({"pasture"}),
    "adapters": frozenset({"pasture", "adapters"}),
    "stages": frozenset({"pasture", "adapters"}),
    "flows": frozenset({"pasture", "adapters", "flows"}),
}
#: Tools the pure domain must not touch: paths and side effects live in the adapters.
DOMAIN_FORBIDDEN = frozenset({"prefect", "mlflow", "dvc", "matplotlib", "yaml", "pydantic",
                              "laspy", "sqlite3"})


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules(root: Path) -> dict[str, Path]:
    """Every module of the four layers, by dotted name."""
    return {module_name(root, path): path for package in LAYERS
            for path in sorted((root / package).rglob("*.py"))}


def _is_type_checking(node: ast.AST) -> bool:
    """`if TYPE_CHECKING:` (or `typing.TYPE_CHECKING`): imports for annotations, never run."""
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _run_time_nodes(tree: ast.AST) -> Iterable[ast.AST]:
    """Every node of `tree` outside `if TYPE_CHECKING:` blocks."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        if _is_type_checking(node):
            todo.extend(node.orelse)
        else:
            todo.extend(ast.iter_child_nodes(node))


def imported_names(path: Path, name: str) -> set[str]:
    """Dotted names `path` imports when it runs: `import a.b` gives a.b; `from a import b` gives
    a and a.b (b may be a submodule); relative imports are resolved against `name`. Imports
    under `if TYPE_CHECKING:` are left out (annotations only)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in _run_time_nodes(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return found


REGISTRY_MODULE = "pasture.registry"


def registry_getters(root: Path) -> dict[str, frozenset[str]]:
    """`pasture.registry.get_<family>` -> the modules that family's names point to, read from
    the registry's source: a module that imports a getter runs those modules."""
    path = root / "pasture" / "registry.py"
    if not path.exists():
        return {}
    tree = ast.parse(path.read_text(), filename=str(path))
    targets: dict[str, frozenset[str]] = {}
    for node in tree.body:
        value = node.value if isinstance(node, (ast.Assign, ast.AnnAssign)) else None
        if (isinstance(value, ast.Call) and isinstance(value.func, ast.Name)
                and value.func.id == "Registry"):
            table = next(arg for arg in value.args if isinstance(arg, ast.Dict))
            variable = node.targets[0] if isinstance(node, ast.Assign) else node.target
            targets[variable.id] = frozenset(str(item.value).split(":")[0]
                                             for item in table.values)
    getters = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name.startswith("get_"):
            used = {inner.value.id for inner in ast.walk(node)
                    if isinstance(inner, ast.Attribute) and inner.attr == "get"
                    and isinstance(inner.value, ast.Name) and inner.value.id in targets}
            getters[f"{REGISTRY_MODULE}.{node.name}"] = frozenset().union(
                *(targets[table] for table in used))
    return getters


def run_time_imports(root: Path, path: Path, name: str,
                     getters: Mapping[str, frozenset[str]]) -> set[str]:
    """What `name` imports when it runs, the modules behind each registry getter it imports
    included."""
    found = imported_names(path, name)
    return found | {module for getter in found & set(getters) for module in getters[getter]}


@dataclass(frozen=True)
class Violation:
    module: str
    imported: str
    rule: str

    def __str__(self) -> str:
        return f"{self.module} imports {self.imported}: {self.rule}"


def layer_violations(root: Path) -> list[Violation]:
    """Imports that go up or sideways: a lower layer importing a higher one, a stage importing
    another stage, the domain importing a tool it must not."""
    violations = []
    for name, path in project_modules(root).items():
        layer = name.split(".")[0]
        for imported in sorted(imported_names(path, name)):
            top = imported.split(".")[0]
            if top in LAYERS and top not in LAYERS[layer]:
                violations.append(Violation(name, imported, f"{layer} may import only "
                                            f"{sorted(LAYERS[layer])}"))
            if layer == "pasture" and top in DOMAIN_FORBIDDEN:
                violations.append(Violation(name, imported, "the domain uses no tool state"))
            if (layer == "stages" and top == "stages" and imported != "stages"
                    and imported != name):
                violations.append(Violation(name, imported, "a stage imports no other stage"))
    return violations


def transitive_modules(root: Path, entry: str) -> set[str]:
    """The project modules `entry` runs: itself, what it imports (through the registry getters
    too), and so on, with the `__init__` of every package on the way."""
    modules = project_modules(root)
    getters = registry_getters(root)
    seen: set[str] = set()
    todo = [entry]
    while todo:
        name = todo.pop()
        parts = name.split(".")
        for depth in range(1, len(parts) + 1):
            candidate = ".".join(parts[:depth])
            if candidate in modules and candidate not in seen:
                seen.add(candidate)
                todo.extend(run_time_imports(root, modules[candidate], candidate, getters))
    return seen


def uncovered(paths: Iterable[str], deps: Iterable[str]) -> list[str]:
    """The `paths` that no dep names, as a file or as a folder above it."""
    declared = [dep.rstrip("/") for dep in deps]
    return sorted(path for path in paths
                  if not any(path == dep or path.startswith(dep + "/") for dep in declared))


def code_files(root: Path, modules: Iterable[str]) -> list[str]:
    all_modules = project_modules(root)
    return sorted(str(all_modules[name].relative_to(root)) for name in modules)


def catalog_references(path: Path) -> set[str]:
    """Names `X` of every `catalog.X` in a module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    return {node.attr for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
            and node.value.id == "catalog"}


def as_dvc_path(value: object, item_fields: Mapping[str, str]) -> str:
    """A catalog entry as dvc.yaml writes it: templates' `{model}` as `${item.model}`."""
    text = getattr(value, "template", str(value))
    for field, dvc_name in item_fields.items():
        text = text.replace("{" + field + "}", "${item." + dvc_name + "}")
    return text


def _owner(modules: Mapping[str, Path], name: str) -> str | None:
    """The project module an imported dotted name lives in (`a.b.f` -> `a.b`)."""
    parts = name.split(".")
    for depth in range(len(parts), 0, -1):
        candidate = ".".join(parts[:depth])
        if candidate in modules:
            return candidate
    return None


def import_graph(root: Path, package: str = "pasture") -> dict[str, set[str]]:
    """module -> the modules of `package` it imports when it runs (registry getters included)."""
    modules = project_modules(root)
    getters = registry_getters(root)
    graph = {}
    for name, path in modules.items():
        if name.split(".")[0] != package:
            continue
        owners = {_owner(modules, imported)
                  for imported in run_time_imports(root, path, name, getters)}
        graph[name] = {owner for owner in owners
                       if owner and owner != name and owner.split(".")[0] == package}
    return graph


def import_cycles(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """The module sets that import each other in a circle (strongly connected components of
    more than one module), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for following in sorted(graph.get(node, ())):
            if following not in index:
                visit(following)
                low[node] = min(low[node], low[following])
            elif following in on_stack:
                low[node] = min(low[node], index[following])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(cycles)


def subpackage_of(root: Path, name: str) -> str | None:
    """The domain sub-package a module belongs to (`pasture.planning.greedy` -> planning);
    None for the domain's top-level modules (registry, days, grid, errors) and the package."""
    parts = name.split(".")
    if len(parts) >= 2 and (root / "pasture" / parts[1]).is_dir():
        return parts[1]
    return None


def subpackage_arrows(root: Path, graph: Mapping[str, set[str]]) -> set[tuple[str, str]]:
    """(a, b) for every import from domain sub-package `a` into another, `b`."""
    arrows = set()
    for name, imports in graph.items():
        for imported in imports:
            source, target = subpackage_of(root, name), subpackage_of(root, imported)
            if source and target and source != target:
                arrows.add((source, target))
    return arrows


def top_level_imports(root: Path, graph: Mapping[str, set[str]]) -> set[tuple[str, str]]:
    """Imports of a sub-package by one of the domain's top-level modules: every sub-package
    may import those, so they import none."""
    return {(name, imported) for name, imports in graph.items()
            if name != "pasture" and subpackage_of(root, name) is None
            for imported in imports if subpackage_of(root, imported)}


CODE_ROOTS = tuple(LAYERS)


def is_code_dep(dep: str) -> bool:
    """A dvc.yaml dep that is project code (rather than data or a folder params choose)."""
    return dep.split("/")[0] in CODE_ROOTS


def code_deps(root: Path, entry: str) -> list[str]:
    """The code deps a stage whose command runs `entry` declares: exactly the files it runs."""
    return code_files(root, transitive_modules(root, entry))

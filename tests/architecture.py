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


def imported_names(path: Path, name: str) -> set[str]:
    """Dotted names `path` imports: `import a.b` gives a.b; `from a import b` gives a and a.b
    (b may be a submodule); relative imports are resolved against `name`."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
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
    """The project modules `entry` runs: itself, what it imports, and so on, with the
    `__init__` of every package on the way."""
    modules = project_modules(root)
    seen: set[str] = set()
    todo = [entry]
    while todo:
        name = todo.pop()
        parts = name.split(".")
        for depth in range(1, len(parts) + 1):
            candidate = ".".join(parts[:depth])
            if candidate in modules and candidate not in seen:
                seen.add(candidate)
                todo.extend(imported_names(modules[candidate], candidate))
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

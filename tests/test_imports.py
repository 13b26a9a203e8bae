"""Function-local imports of maup_mj modules are there for a reason: each one defers a heavy
dependency that its module does not import at import time anyway, avoids an import cycle, or
keeps an import contract (``import maup_mj`` imports no environment module; the training
layer imports no command-line code at import time). Everything else is imported at module
level, and no import cycle exists at import time.

Pure AST: the files are parsed, never imported. A module's import-time imports are the
statements that run when it is imported (module body, class bodies, ``if`` / ``try`` /
``with`` blocks, not ``if TYPE_CHECKING:``); importing ``a.b.c`` also runs the packages ``a``
and ``a.b``."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = {"maup_mj": ROOT / "maup_mj", "maup_mj.controllers": ROOT / "controllers",
                "maup_mj.train": ROOT / "train"}  # fmt: skip
"""Import name -> folder (the installed package maps controllers/ and train/ into maup_mj)."""

HEAVY_ROOTS = frozenset({
    "mujoco", "dm_control", "OpenGL", "torch", "tensorboard", "numba", "matplotlib", "cv2",
    "imageio", "imageio_ffmpeg", "ray", "onnx", "onnxruntime", "onnxscript",
})  # fmt: skip
"""Third-party top-level packages worth deferring (numba: the modules that import it define
compiled kernels)."""

ENVIRONMENT_MODULES = frozenset({
    "maup_mj.env", "maup_mj.gym_env", "maup_mj.rendering", "maup_mj.env_render",
})  # fmt: skip
"""What ``import maup_mj`` leaves for later (it registers the ids, nothing else)."""

CLI_MODULES = frozenset({"maup_mj.cli", "maup_mj.cli_common"})


def _module_paths() -> dict[str, Path]:
    modules = {}
    for package, folder in PACKAGE_DIRS.items():
        for path in sorted(folder.rglob("*.py")):
            parts = path.relative_to(folder).with_suffix("").parts
            if package == "maup_mj" and parts[0] in ("controllers", "train"):
                continue  # installed from the top-level folders
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join((package, *parts))] = path
    return modules


MODULES = _module_paths()


def _ancestors(name: str) -> list[str]:
    """``a.b.c`` -> ``["a", "a.b"]``: the packages that run before the module."""
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def _package_of(name: str) -> str:
    return name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]


def _absolute(node: ast.ImportFrom, importer: str) -> str:
    if node.level == 0:
        return node.module or ""
    base = _package_of(importer).split(".")
    base = base[: len(base) - node.level + 1]
    return ".".join([*base, node.module] if node.module else base)


def _defined_names(name: str) -> set[str]:
    """The names a module's body defines itself (functions, classes, assignments)."""
    defined = set()
    for statement in _import_time_statements(_tree(name).body):
        if isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defined.add(statement.name)
        elif isinstance(statement, (ast.Assign, ast.AnnAssign)):
            targets = statement.targets if isinstance(statement, ast.Assign) else [statement.target]
            defined.update(t.id for t in targets if isinstance(t, ast.Name))
    return defined


@cache
def _lazy_export(package: str, attribute: str) -> str | None:
    """The submodule a package's module ``__getattr__`` imports to give ``attribute``."""
    if attribute in _defined_names(package) or "__getattr__" not in _defined_names(package):
        return None
    submodules = sorted(m for m in MODULES if m.rpartition(".")[0] == package)
    return next((m for m in submodules if attribute in _defined_names(m)), None)


def _imported_names(node: ast.Import | ast.ImportFrom, importer: str) -> set[str]:
    """Every dotted name the statement imports (a ``from`` import counts ``x`` and ``x.y``,
    and the submodule that a package's ``__getattr__`` imports for ``y``)."""
    if isinstance(node, ast.Import):
        names = {alias.name for alias in node.names}
    else:
        source = _absolute(node, importer)
        names = {source, *(f"{source}.{alias.name}" for alias in node.names)}
        if source in MODULES:
            attributes = [a.name for a in node.names if f"{source}.{a.name}" not in MODULES]
            lazy = (_lazy_export(source, attribute) for attribute in attributes)
            names.update(module for module in lazy if module)
    return names | {parent for name in names for parent in _ancestors(name)}


def _targets(node: ast.Import | ast.ImportFrom, importer: str) -> frozenset[str]:
    """The maup_mj modules (and the packages above them) the statement imports."""
    return frozenset(name for name in _imported_names(node, importer) if name in MODULES)


def _cycle_targets(node: ast.Import | ast.ImportFrom, importer: str) -> frozenset[str]:
    """The targets that could lead back to the importer: its own packages only where the
    statement reads a name their ``__init__`` defines (a submodule import is always safe)."""
    own = set(_ancestors(importer))
    if isinstance(node, ast.ImportFrom):
        source = _absolute(node, importer)
        if any(f"{source}.{alias.name}" not in MODULES for alias in node.names):
            own.discard(source)
    return _targets(node, importer) - own - {importer}


def _heavy(node: ast.Import | ast.ImportFrom, importer: str) -> frozenset[str]:
    names = _imported_names(node, importer)
    return frozenset(name for name in names if name in HEAVY_ROOTS)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_time_statements(body: list[ast.stmt]) -> Iterator[ast.stmt]:
    """The statements of ``body`` that run when the module is imported, nested ones included."""
    for statement in body:
        yield statement
        if isinstance(statement, ast.If):
            if not _is_type_checking(statement.test):
                yield from _import_time_statements(statement.body)
            yield from _import_time_statements(statement.orelse)
        elif isinstance(statement, ast.Try):
            for block in (statement.body, statement.orelse, statement.finalbody):
                yield from _import_time_statements(block)
            for handler in statement.handlers:
                yield from _import_time_statements(handler.body)
        elif isinstance(statement, (ast.With, ast.ClassDef)):
            yield from _import_time_statements(statement.body)


@dataclass(frozen=True)
class ModuleImports:
    """What importing one module runs: the maup_mj modules and the heavy packages it names."""

    modules: frozenset[str]
    heavy: frozenset[str]


@cache
def _tree(name: str) -> ast.Module:
    return ast.parse(MODULES[name].read_text(), filename=str(MODULES[name]))


@cache
def _module_imports(name: str) -> ModuleImports:
    modules: set[str] = set()
    heavy: set[str] = set()
    for statement in _import_time_statements(_tree(name).body):
        if isinstance(statement, (ast.Import, ast.ImportFrom)):
            modules |= _targets(statement, name)
            heavy |= _heavy(statement, name)
    return ModuleImports(frozenset(modules - {name}), frozenset(heavy))


def _edges(name: str) -> frozenset[str]:
    """Import-time edges of the cycle graph; a module's own packages are left out (they are
    already being imported when the module runs)."""
    return frozenset(t for t in _module_imports(name).modules if not name.startswith(t + "."))


@cache
def _closure(name: str) -> frozenset[str]:
    """Every maup_mj module importing ``name`` runs, ``name`` and its packages included."""
    seen = {name, *_ancestors(name)}
    todo = list(seen)
    while todo:
        for target in _module_imports(todo.pop()).modules - seen:
            seen.add(target)
            todo.append(target)
    return frozenset(seen)


def _heavy_closure(names: frozenset[str]) -> frozenset[str]:
    closure = frozenset().union(*(_closure(name) for name in names))
    return frozenset().union(*(_module_imports(name).heavy for name in closure))


def _reaches(start: str, goal: str) -> bool:
    """Whether importing ``start`` at import time leads back to ``goal`` (cycle edges)."""
    seen, todo = {start}, [start]
    while todo:
        node = todo.pop()
        if node == goal:
            return True
        for target in _edges(node) - seen:
            seen.add(target)
            todo.append(target)
    return False


@dataclass(frozen=True)
class LocalImport:
    """One import statement of maup_mj modules inside a function body."""

    module: str
    line: int
    function: str
    statement: str
    targets: frozenset[str]
    cycle_targets: frozenset[str]

    @property
    def site(self) -> str:
        path = MODULES[self.module].relative_to(ROOT)
        return f"{path}:{self.line} ({self.function}: {self.statement})"


def _local_imports_of(name: str) -> Iterator[LocalImport]:
    def visit(node: ast.AST, function: str | None) -> Iterator[LocalImport]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield from visit(child, child.name)
                continue
            if function is not None and isinstance(child, (ast.Import, ast.ImportFrom)):
                targets = _targets(child, name) - {name}
                if targets:
                    statement = ast.unparse(child)
                    cycle_targets = _cycle_targets(child, name)
                    yield LocalImport(
                        name, child.lineno, function, statement, targets, cycle_targets
                    )
            yield from visit(child, function)

    yield from visit(_tree(name), None)


LOCAL_IMPORTS = [site for name in MODULES for site in _local_imports_of(name)]


def deferred_heavy(site: LocalImport) -> frozenset[str]:
    """The heavy packages the import would add to its module's import time."""
    return _heavy_closure(site.targets) - _heavy_closure(frozenset({site.module}))


def cycle_through(site: LocalImport) -> str | None:
    """A target that would import the module back (an import cycle), if any."""
    return next((t for t in sorted(site.cycle_targets) if _reaches(t, site.module)), None)


def layer_rule(site: LocalImport) -> str | None:
    """The import contract the import would break at module level, if any."""
    if site.module == "maup_mj" and site.targets & ENVIRONMENT_MODULES:
        return "import maup_mj imports no environment module (tests/test_env_conventions.py)"
    if site.module.startswith("maup_mj.train") and site.targets & CLI_MODULES:
        return "train imports no command-line code at import time (tests/test_layers.py)"
    return None


def _site(module: str, *targets: str) -> LocalImport:
    """A made-up local import of ``targets`` (modules, packages added) in ``module``."""
    names = frozenset(targets) | {p for t in targets for p in _ancestors(t)}
    return LocalImport(module, 0, "f", "import " + ", ".join(targets), names, frozenset(targets))


def test_the_scan_sees_the_package_and_its_local_imports() -> None:
    assert {"maup_mj", "maup_mj.controllers.cascade", "maup_mj.train.trainer"} <= set(MODULES)
    assert "numba" in _heavy_closure(frozenset({"maup_mj.controllers.cascade"}))
    assert "mujoco" in _heavy_closure(frozenset({"maup_mj.mujoco_backend"}))
    # a package's lazy __getattr__ export counts as the submodule it imports
    lazy = ast.parse("from maup_mj.distributed import make_trial").body[0]
    assert isinstance(lazy, ast.ImportFrom)
    assert "maup_mj.distributed.kinds" in _targets(lazy, "maup_mj.reproduce.plan")
    parallel_env = [s for s in LOCAL_IMPORTS if s.function == "parallel_env"]
    assert [s.targets for s in parallel_env] == [frozenset({"maup_mj.env"})]
    assert layer_rule(parallel_env[0])


def test_the_check_tells_heavy_cyclic_and_movable_imports_apart() -> None:
    heavy = _site("maup_mj.task", "maup_mj.mujoco_backend")
    assert {"mujoco", "numba"} <= deferred_heavy(heavy) and not cycle_through(heavy)
    cyclic = _site("maup_mj.params", "maup_mj.task")
    assert cycle_through(cyclic) == "maup_mj.task" and not deferred_heavy(cyclic)
    movable = _site("maup_mj.cli", "maup_mj.params")
    assert not deferred_heavy(movable) and not cycle_through(movable)
    assert not layer_rule(movable)


@pytest.mark.parametrize("name", ["maup_mj", "maup_mj.cli"])
def test_the_package_and_the_command_line_import_nothing_heavy(name: str) -> None:
    assert not _heavy_closure(frozenset({name})), f"{name} imports heavy packages at import time"


@pytest.mark.parametrize("site", LOCAL_IMPORTS, ids=lambda site: f"{site.module}:{site.line}")
def test_a_function_local_import_has_a_reason(
    site: LocalImport,
) -> None:
    if deferred_heavy(site) or cycle_through(site) or layer_rule(site):
        return
    pytest.fail(
        f"{site.site} adds no heavy dependency to {site.module}, no import cycle and breaks "
        "no import contract: import it at module level"
    )


def test_no_import_cycle_counting_packages_and_relative_imports() -> None:
    # Stricter than tests/test_layers.py: a package's __init__ runs before its modules, and
    # relative and lazily exported imports count.
    for name in MODULES:
        back = sorted(target for target in _edges(name) if _reaches(target, name))
        assert not back, f"import cycle: {name} -> {back[0]} -> ... -> {name}"

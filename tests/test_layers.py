"""The package's layering rules, checked on the source.

Only ``drake_hoop.app`` parses argv, prints progress or writes files. The library layers (model,
planning, control, rig, juggler, viz) never import the app layer; the model, planning, control, rig
and juggler layers never import the visualisers, argparse, or ``matplotlib.pyplot`` at import time;
the juggler never imports the hoop. There are no import cycles among top-level imports, no module
over 850 lines and no function over 80 lines of code; every module has a docstring and
``__all__``.
"""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "drake_hoop"
MODULES = sorted(p for p in PACKAGE.rglob("*.py"))
MAX_MODULE_LINES = 850
MAX_FUNCTION_CODE_LINES = 80


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: pathlib.Path) -> list[tuple[str, bool]]:
    """Every module ``path`` imports, absolute, with whether the import is at module level."""
    tree = ast.parse(path.read_text())
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    top_level = {id(node) for node in tree.body}
    for node in tree.body:  # imports under a module-level `if`/`try` still run at import time
        if isinstance(node, (ast.If, ast.Try)):
            top_level.update(id(n) for n in ast.walk(node))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, id(node) in top_level) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            found.append((module, id(node) in top_level))
            found += [(f"{module}.{alias.name}", id(node) in top_level) for alias in node.names]
    return found


def _is(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


#: ``python -m drake_hoop`` is the command line's entry point: part of the app layer.
APP_ENTRY = "drake_hoop.__main__"
LIBRARY = [p for p in MODULES
           if not _is(_module_name(p), "drake_hoop.app") and _module_name(p) != APP_ENTRY]
CORE = [p for p in LIBRARY if not _is(_module_name(p), "drake_hoop.viz")]


@pytest.mark.parametrize("path", LIBRARY, ids=_module_name)
def test_library_never_imports_the_app_layer(path):
    bad = [m for m, _ in _imports(path) if _is(m, "drake_hoop.app")]
    assert not bad, f"{_module_name(path)} imports the app layer: {bad}"


@pytest.mark.parametrize("path", CORE, ids=_module_name)
def test_core_never_imports_viz_argparse_or_pyplot_at_import_time(path):
    bad = [m for m, top in _imports(path) if _is(m, "drake_hoop.viz")]
    bad += [m for m, top in _imports(path)
            if top and (_is(m, "argparse") or _is(m, "matplotlib.pyplot"))]
    assert not bad, f"{_module_name(path)} imports {bad}"


@pytest.mark.parametrize("path", [p for p in MODULES if _is(_module_name(p), "drake_hoop.juggler")],
                         ids=_module_name)
def test_juggler_never_imports_the_hoop(path):
    bad = [m for m, _ in _imports(path) if _is(m, "drake_hoop.hoop")]
    assert not bad, f"{_module_name(path)} imports {bad}"


@pytest.mark.parametrize("path", MODULES, ids=_module_name)
def test_library_figures_never_switch_the_backend(path):
    if _is(_module_name(path), "drake_hoop.app"):
        return  # the command line may choose a backend
    source = path.read_text()
    assert "matplotlib.use(" not in source, f"{_module_name(path)} switches the matplotlib backend"


def test_no_import_cycles():
    names = {_module_name(p): p for p in MODULES}
    graph = {}
    for name, path in names.items():
        deps = set()
        for module, top in _imports(path):
            if not top:
                continue
            # `from pkg import sub` may name a submodule; otherwise the module itself
            target = module if module in names else module.rpartition(".")[0]
            if target in names and target != name and not name.startswith(target + "."):
                deps.add(target)
        graph[name] = deps
    state, cycle = {}, []

    def visit(node, stack):
        state[node] = "open"
        for dep in sorted(graph[node]):
            if state.get(dep) == "open":
                cycle.extend(stack[stack.index(dep):] + [dep] if dep in stack else [node, dep])
                return True
            if dep not in state and visit(dep, stack + [dep]):
                return True
        state[node] = "done"
        return False

    for node in sorted(graph):
        if node not in state and visit(node, [node]):
            break
    assert not cycle, f"import cycle: {' -> '.join(cycle)}"


@pytest.mark.parametrize("path", MODULES, ids=_module_name)
def test_module_size_docstring_and_all(path):
    source = path.read_text()
    tree = ast.parse(source)
    assert len(source.splitlines()) <= MAX_MODULE_LINES, f"{_module_name(path)} is over {MAX_MODULE_LINES} lines"
    assert ast.get_docstring(tree), f"{_module_name(path)} has no module docstring"
    if path.name != "__main__.py":
        assigned = {t.id for node in tree.body if isinstance(node, ast.Assign)
                    for t in node.targets if isinstance(t, ast.Name)}
        assigned |= {node.target.id for node in tree.body if isinstance(node, ast.AnnAssign)
                     and isinstance(node.target, ast.Name)}
        assert "__all__" in assigned, f"{_module_name(path)} has no __all__"


def _code_lines(node, source_lines) -> int:
    """Lines of a function that hold code: not blank, not comments, not its docstring."""
    skip = set()
    doc = ast.get_docstring(node, clean=False)
    if doc is not None:
        first = node.body[0]
        skip.update(range(first.lineno, first.end_lineno + 1))
    count = 0
    for number in range(node.lineno, node.end_lineno + 1):
        text = source_lines[number - 1].strip()
        if number in skip or not text or text.startswith("#"):
            continue
        count += 1
    return count


@pytest.mark.parametrize("path", MODULES, ids=_module_name)
def test_functions_are_short(path):
    source = path.read_text()
    lines = source.splitlines()
    long = [f"{node.name} ({_code_lines(node, lines)} lines)"
            for node in ast.walk(ast.parse(source))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and _code_lines(node, lines) > MAX_FUNCTION_CODE_LINES]
    assert not long, f"{_module_name(path)}: functions over {MAX_FUNCTION_CODE_LINES} lines of code: {long}"


# argparse is not in these lists: scipy.optimize and scipy.signal import it themselves; that no
# module of ours imports it outside the app layer is checked on the source above.
@pytest.mark.parametrize("package, forbidden", [
    ("drake_hoop", ["drake_hoop.hoop", "drake_hoop.juggler", "drake_hoop.app"]),
    ("drake_hoop.hoop", ["drake_hoop.app", "drake_hoop.viz", "drake_hoop.juggler",
                         "matplotlib.pyplot"]),
    ("drake_hoop.juggler", ["drake_hoop.hoop", "drake_hoop.app", "drake_hoop.viz",
                            "matplotlib.pyplot"]),
])
def test_importing_a_package_loads_only_its_layer(package, forbidden):
    code = (f"import sys, {package}\n"
            f"print(' '.join(m for m in {forbidden!r} if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "", f"import {package} loads {run.stdout.strip()}"

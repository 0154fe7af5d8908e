"""The package's layering rules, checked on the source.

The layers, bottom up: ``checks`` and ``interpolation`` < ``recording`` < ``hybrid`` < ``hoop``,
``juggler`` < ``campaign``, ``viz`` < ``envs`` < ``app``. A module imports only modules of the
layers below its own, or of its own package; ``hoop`` and ``juggler`` never import each other, nor
``campaign`` and ``viz``. Inside the hoop the parts are ordered too: ``model`` < ``planning`` <
``control`` < ``rig`` < ``analysis``. Every import counts, at module level or inside a function,
and there are no import cycles among them.

Only ``drake_hoop.app`` parses argv, prints, reads input or writes files (no ``print``, ``input``,
``open`` for writing, ``write_text``/``write_bytes``, ``savefig`` or ``np.savez`` elsewhere); the
layers below the visualisers never import argparse or ``matplotlib.pyplot`` at import time. No
module is over 600 lines and no function over 80 lines of code; every module has a docstring and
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
MAX_MODULE_LINES = 600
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


LIBRARY = [p for p in MODULES if not _is(_module_name(p), "drake_hoop.app")]
CORE = [p for p in LIBRARY if not any(_is(_module_name(p), f"drake_hoop.{top}")
                                      for top in ("viz", "envs"))]

#: Rank of each layer: a module may import a module of a lower rank, or of its own package.
LAYERS = [
    (("drake_hoop.checks", "drake_hoop.interpolation"), 0),
    (("drake_hoop.recording",), 1),
    (("drake_hoop.hybrid",), 2),
    (("drake_hoop.hoop", "drake_hoop.juggler"), 3),
    (("drake_hoop.campaign", "drake_hoop.viz"), 4),
    (("drake_hoop.envs",), 5),
    (("drake_hoop.app",), 6),
]
#: The hoop's parts in order; its package ``__init__`` sits above them all.
HOOP_PARTS = ["model", "planning", "control", "rig", "analysis"]


def _layer(module: str):
    """(rank, package) of a module of ours; the root package sits just above ``hybrid``."""
    if module == "drake_hoop":
        return 2.5, "drake_hoop"
    for names, rank in LAYERS:
        for name in names:
            if _is(module, name):
                return rank, name
    raise AssertionError(f"{module} is in no layer: add it to LAYERS")


def _hoop_part(module: str) -> float:
    parts = module.split(".")
    return HOOP_PARTS.index(parts[2]) if len(parts) > 2 and parts[2] in HOOP_PARTS else len(HOOP_PARTS)


def _own(module: str, names) -> str | None:
    """The module of ours that ``module`` (an import target) names, or None."""
    while module:
        if module in names:
            return module
        module = module.rpartition(".")[0]
    return None


def _violations(name: str, imported) -> list[str]:
    """The imports of ``name`` that break the layer order."""
    rank, package = _layer(name)
    bad = []
    for target in imported:
        target_rank, target_package = _layer(target)
        if target_package == package:
            if package == "drake_hoop.hoop" and _hoop_part(target) > _hoop_part(name):
                bad.append(target)
        elif not target_rank < rank:
            bad.append(target)
    return bad


MODULE_NAMES = {_module_name(p): p for p in MODULES}


def _our_imports(path) -> set[str]:
    name = _module_name(path)
    found = {_own(m, MODULE_NAMES) for m, _ in _imports(path) if m}
    return {m for m in found if m and m != name and not name.startswith(m + ".")}


@pytest.mark.parametrize("path", MODULES, ids=_module_name)
def test_every_import_keeps_the_layer_order(path):
    bad = _violations(_module_name(path), _our_imports(path))
    assert not bad, f"{_module_name(path)} imports layers above it: {sorted(bad)}"


@pytest.mark.parametrize("name, target, allowed", [
    ("drake_hoop.hoop.rig.perturbation", "drake_hoop.campaign.runner", False),
    ("drake_hoop.hoop.model.plant", "drake_hoop.hoop.control.lqr", False),
    ("drake_hoop.juggler.loop", "drake_hoop.hoop.model.plant", False),
    ("drake_hoop.viz.scenes", "drake_hoop.campaign.report", False),
    ("drake_hoop.campaign.trials", "drake_hoop.hoop.rig.loop", True),
    ("drake_hoop.hoop.control.loops", "drake_hoop.hoop.model.plant", True),
    ("drake_hoop.app.cli", "drake_hoop.viz.replay", True),
])
def test_the_layer_rule_itself(name, target, allowed):
    # The rule catches the circle that a rig module importing the campaign layer makes.
    assert (not _violations(name, [target])) == allowed


_WRITERS = {"savefig", "savez", "savez_compressed", "write_text", "write_bytes", "tofile"}


def _writes(path) -> list[str]:
    """Calls in ``path`` that print, read input or write a file."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        if isinstance(func, ast.Name) and func.id in ("print", "input"):
            found.append(f"{func.id}() at line {node.lineno}")
        elif isinstance(func, ast.Attribute) and func.attr in _WRITERS:
            found.append(f".{func.attr}() at line {node.lineno}")
        elif isinstance(func, ast.Attribute) and func.attr == "save" and isinstance(
                func.value, ast.Name) and func.value.id == "np":
            found.append(f"np.save() at line {node.lineno}")
        elif isinstance(func, ast.Name) and func.id == "open":
            mode = node.args[1] if len(node.args) > 1 else next(
                (k.value for k in node.keywords if k.arg == "mode"), None)
            text = mode.value if isinstance(mode, ast.Constant) else "r"
            if not isinstance(mode, (ast.Constant, type(None))) or set(str(text)) & set("wax+"):
                found.append(f"open(..., {ast.unparse(mode) if mode else ''}) at line {node.lineno}")
    return found


@pytest.mark.parametrize("path", LIBRARY, ids=_module_name)
def test_only_the_app_layer_prints_or_writes_files(path):
    found = _writes(path)
    assert not found, f"{_module_name(path)} prints or writes: {found}"


def test_the_write_rule_itself(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("import numpy as np\nprint(1)\nfig.savefig('a.png')\nnp.savez('a', x=1)\n"
                      "open('a', 'w')\nopen('a')\npath.read_text()\n")
    assert [w.split("(")[0] for w in _writes(sample)] == ["print", ".savefig", ".savez", "open"]


@pytest.mark.parametrize("path", CORE, ids=_module_name)
def test_core_never_imports_viz_argparse_or_pyplot_at_import_time(path):
    bad = [m for m, top in _imports(path) if _is(m, "drake_hoop.viz")]
    bad += [m for m, top in _imports(path)
            if top and (_is(m, "argparse") or _is(m, "matplotlib.pyplot"))]
    assert not bad, f"{_module_name(path)} imports {bad}"


@pytest.mark.parametrize("path", [p for p in MODULES if _is(_module_name(p), "drake_hoop.envs")],
                         ids=_module_name)
def test_envs_never_import_argparse_viz_or_pyplot_at_import_time(path):
    # Meshcat and matplotlib load only when an environment renders.
    bad = [m for m, top in _imports(path) if top and any(
        _is(m, name) for name in ("argparse", "matplotlib.pyplot", "drake_hoop.viz"))]
    assert not bad, f"{_module_name(path)} imports {bad}"


@pytest.mark.parametrize("path", MODULES, ids=_module_name)
def test_library_figures_never_switch_the_backend(path):
    if _is(_module_name(path), "drake_hoop.app"):
        return  # the command line may choose a backend
    source = path.read_text()
    assert "matplotlib.use(" not in source, f"{_module_name(path)} switches the matplotlib backend"


def test_no_import_cycles():
    # Every import counts, also those inside functions: a circle there is a circle all the same.
    graph = {name: _our_imports(path) for name, path in MODULE_NAMES.items()}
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
    ("drake_hoop", ["drake_hoop.hoop", "drake_hoop.juggler", "drake_hoop.app", "drake_hoop.envs",
                    "gymnasium"]),
    # registering the environments loads none of them
    ("drake_hoop.envs", ["drake_hoop.hoop", "drake_hoop.juggler", "drake_hoop.app",
                         "drake_hoop.viz", "matplotlib.pyplot"]),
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

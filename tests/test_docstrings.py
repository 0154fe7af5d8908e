"""Docstrings in the numpydoc style: every public function or class with two or more parameters
has a Parameters section that names each of them.

Public means named in its module's ``__all__``; a class's parameters are those of its
``__init__`` (or its dataclass fields), documented in the class docstring. Parameters may be
documented together (``t, state : array_like``), and ``*args`` / ``**kwargs`` as ``*args`` /
``**kwargs`` or by their bare names.
"""

from __future__ import annotations

import ast
import pathlib
import re

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "drake_hoop"
MODULES = sorted(PACKAGE.rglob("*.py"))


def _exported(tree) -> set[str]:
    for node in tree.body:
        if isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets) and node.value:
                try:
                    return set(ast.literal_eval(node.value))
                except ValueError:
                    return set()
    return set()


def _parameters(node) -> list[str]:
    """The parameters a caller passes, without self/cls."""
    if isinstance(node, ast.ClassDef):
        init = next((n for n in node.body if isinstance(n, ast.FunctionDef) and n.name == "__init__"),
                    None)
        if init is not None:
            return _parameters(init)
        if any(isinstance(d, (ast.Name, ast.Call, ast.Attribute)) and "dataclass" in ast.unparse(d)
               for d in node.decorator_list):
            return [n.target.id for n in node.body if isinstance(n, ast.AnnAssign)
                    and isinstance(n.target, ast.Name) and "ClassVar" not in ast.unparse(n.annotation)]
        return []
    args = node.args
    names = [a.arg for a in args.posonlyargs + args.args + args.kwonlyargs]
    if args.vararg:
        names.append("*" + args.vararg.arg)
    if args.kwarg:
        names.append("**" + args.kwarg.arg)
    return [n for n in names if n not in ("self", "cls")]


def documented(docstring: str) -> set[str]:
    """The names a numpydoc Parameters section documents (empty without one)."""
    match = re.search(r"^\s*Parameters\s*\n\s*-{3,}\s*\n(.*?)(?=^\s*\w[\w ]*\n\s*-{3,}\s*$|\Z)",
                      docstring, re.S | re.M)
    if not match:
        return set()
    names = set()
    for line in match.group(1).splitlines():
        entry = re.match(r"^ {0,4}(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?::|$)", line)
        if entry and not line.startswith("     "):
            for name in entry.group(1).split(","):
                name = name.strip()
                names |= {name, name.lstrip("*")}
    return names


def _public_callables():
    for path in MODULES:
        tree = ast.parse(path.read_text())
        exported = _exported(tree)
        module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name in exported:
                yield f"{module}.{node.name}", node


CALLABLES = [(name, node) for name, node in _public_callables() if len(_parameters(node)) >= 2]


@pytest.mark.parametrize("name, node", CALLABLES, ids=[name for name, _ in CALLABLES])
def test_public_callables_document_every_parameter(name, node):
    missing = [p for p in _parameters(node)
               if p not in documented(ast.get_docstring(node) or "")]
    assert not missing, f"{name}: no Parameters entry for {missing}"


@pytest.mark.parametrize("docstring, names", [
    ("Do it.\n\nParameters\n----------\nx : float\n    The x.\ny, z : int\n**options\n    More.\n\n"
     "Returns\n-------\nfloat\n", {"x", "y", "z", "**options", "options"}),
    ("Do it.\n\nReturns\n-------\nx : float\n", set()),
])
def test_the_parameters_section_is_read(docstring, names):
    assert documented(docstring) == names

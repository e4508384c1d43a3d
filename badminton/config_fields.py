"""The fields of a configuration dataclass read from its source: name, type, default, ``#:`` doc.

Controller options (:mod:`badminton_twin.controllers.registry`) and ``train``'s hyperparameter
flags (:mod:`badminton_twin.learners`) are the fields of their config dataclasses; their help
is the field's ``#:`` comment (the Sphinx convention: on the field's line, or on the lines just
above it) and its default. The class is read with :mod:`ast` from the module's file, found
without importing the module, so ``badminton --help`` imports no solver or learner to print
them. Standard library only.
"""

from __future__ import annotations

import ast
import importlib.machinery
import importlib.util
import inspect
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

#: A default that is not a literal (``field(default_factory=...)``, a call, a name).
NOT_LITERAL = object()


@dataclass(frozen=True)
class ConfigField:
    """One field of a config dataclass, as written in its source."""

    name: str
    annotation: str  #: the annotation's source text, e.g. ``float`` or ``tuple[int, ...]``
    default: Any  #: the literal default, or :data:`NOT_LITERAL`
    doc: str  #: the ``#:`` comment ("" when there is none)

    @property
    def default_text(self) -> str:
        return "" if self.default is NOT_LITERAL else _show(self.default)


def _show(value: Any) -> str:
    if isinstance(value, tuple) and value and all(isinstance(v, int) for v in value):
        return "x".join(str(v) for v in value)  # an RBF grid, as its flag takes it: 9x17
    if isinstance(value, tuple) and all(isinstance(v, tuple) for v in value):  # triples: a,b,c;d,e,f
        return ";".join(",".join(str(x) for x in v) for v in value)
    return str(value)


def split_target(target: str) -> tuple[str, str]:
    """``"module:attr"`` as (module, attr); ValueError when it is not of that form."""
    module, sep, attr = target.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"{target!r} is not of the form 'module:attr'")
    return module, attr


def _module_file(module: str) -> Path:
    """The source file of ``module``, found by the import system's finders, importing nothing."""
    if module in sys.modules and getattr(sys.modules[module], "__file__", None):
        return Path(str(sys.modules[module].__file__))
    parent, _, _ = module.rpartition(".")
    path = None
    if parent:
        parent_file = _module_file(parent)
        path = [str(parent_file.parent)] if parent_file.name == "__init__.py" else None
    for finder in sys.meta_path:  # the editable install's finder maps names to folders itself
        find = getattr(finder, "find_spec", None)
        spec = find(module, path) if find is not None else None
        if spec is not None and spec.origin not in (None, "built-in", "frozen"):
            return Path(spec.origin)
    spec = importlib.machinery.PathFinder.find_spec(module, path)
    if spec is None or spec.origin is None:
        raise ModuleNotFoundError(f"no module named {module!r}", name=module)
    return Path(spec.origin)


def config_fields(config: str | type) -> dict[str, ConfigField]:
    """The fields of the dataclass ``config`` (a class, or ``"module:Class"``), in order."""
    if isinstance(config, type):
        return dict(_fields_of(Path(inspect.getfile(config)), config.__qualname__))
    module, attr = split_target(config)
    return dict(_fields_of(_module_file(module), attr))


@cache
def _fields_of(path: Path, name: str) -> tuple[tuple[str, ConfigField], ...]:
    source = path.read_text(encoding="utf-8")
    lines = source.splitlines()
    tree = ast.parse(source)
    node = next((n for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and n.name == name), None)
    if node is None:
        raise LookupError(f"{path}: no class {name}")
    out = [f for base in node.bases if isinstance(base, ast.Name) for f in _base_fields(tree, path, base.id)]
    for stmt in node.body:
        if not isinstance(stmt, ast.AnnAssign) or not isinstance(stmt.target, ast.Name):
            continue
        if ast.unparse(stmt.annotation).startswith("ClassVar"):
            continue
        try:
            default = NOT_LITERAL if stmt.value is None else ast.literal_eval(stmt.value)
        except ValueError:
            default = NOT_LITERAL
        field = ConfigField(stmt.target.id, ast.unparse(stmt.annotation), default, _doc(lines, stmt))
        out = [f for f in out if f[0] != field.name]
        out.append((field.name, field))
    return tuple(out)


def _base_fields(tree: ast.Module, path: Path, base: str) -> tuple[tuple[str, ConfigField], ...]:
    """The fields a class inherits from ``base``: a class of the same file, or one it imports."""
    if any(isinstance(n, ast.ClassDef) and n.name == base for n in tree.body):
        return _fields_of(path, base)
    for n in tree.body:
        if isinstance(n, ast.ImportFrom) and n.module and not n.level:
            for alias in n.names:
                if (alias.asname or alias.name) == base:
                    return _fields_of(_module_file(n.module), alias.name)
    return ()


def choices(annotation: str) -> tuple[Any, ...]:
    """The values of a ``Literal[...]`` annotation (empty for any other)."""
    node = ast.parse(annotation, mode="eval").body
    if not (isinstance(node, ast.Subscript) and ast.unparse(node.value) in ("Literal", "typing.Literal")):
        return ()
    elts = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
    return tuple(ast.literal_eval(e) for e in elts)


def _doc(lines: list[str], stmt: ast.AnnAssign) -> str:
    """The ``#:`` comment on the field's lines, else the ``#:`` lines just above it."""
    for line in lines[stmt.lineno - 1 : stmt.end_lineno or stmt.lineno]:  # a formatter may wrap it
        if "#:" in line:
            return line.split("#:", 1)[1].strip()
    above: list[str] = []
    i = stmt.lineno - 2
    while i >= 0 and lines[i].strip().startswith("#:"):
        above.insert(0, lines[i].strip()[2:].strip())
        i -= 1
    return " ".join(above)

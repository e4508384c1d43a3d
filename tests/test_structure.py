"""The shape of the code base: import directions, module sizes, complexity, one namespace.

Read from the source (AST), so a later change that breaks a rule fails here:

* ``twin`` imports nothing of ours (but ``badminton_twin.atomic``, the stdlib-only writer);
* ``learn`` imports neither ``twin`` nor MuJoCo;
* ``control`` imports only ``twin``;
* nothing imports ``badminton_twin.commands`` but ``badminton_twin.cli``;
* no ``_private`` name is imported from another of our modules;
* no import circle, counting imports inside functions and under ``TYPE_CHECKING``;
* no module is over 450 lines, no function over cyclomatic complexity 15 (ruff's C901);
* the edge's rooms stand on floors (:data:`EDGE_FLOORS`) and no import runs up them:
  ``reports/`` are leaves (the layers and the base only), ``controllers/`` stand below
  ``study/`` and ``validation/``, and nothing below the commands imports the commands;
* own-module imports inside functions in the edge outside ``commands/`` are the few listed
  in :data:`INNER_IMPORTS`, each with its reason.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: Source folder -> the package it installs as (pyproject.toml's package-dir).
FOLDERS = {
    "badminton": "badminton_twin",
    "twin": "badminton_twin.twin",
    "control": "badminton_twin.control",
    "learn": "badminton_twin.learn",
}
MAX_LINES = 450
MAX_COMPLEXITY = 15
LEAF = "badminton_twin.atomic"


def _modules() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for folder, package in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out[".".join([package, *parts])] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, list[str], int]]:
    """(imported module, names imported from it, line) for every import of ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            found.append((base, [a.name for a in node.names], node.lineno))
    return found


def _layer(module: str) -> str:
    parts = module.split(".")
    if parts[0] != "badminton_twin":
        return "external"
    if len(parts) > 1 and parts[1] in ("twin", "control", "learn"):
        return parts[1]
    if module == LEAF:
        return "leaf"
    return "edge"


ALLOWED = {
    "twin": {"twin", "leaf"},
    "control": {"control", "twin", "leaf"},
    "learn": {"learn", "leaf"},
    "leaf": set(),
}


def test_every_module_is_found() -> None:
    assert "badminton_twin.twin.model" in MODULES
    assert "badminton_twin.cli" in MODULES
    assert len(MODULES) > 30


@pytest.mark.parametrize("name", sorted(MODULES))
def test_import_directions(name: str) -> None:
    layer = _layer(name)
    bad = []
    for target, names, line in _imports(name, MODULES[name]):
        tl = _layer(target)
        if layer in ALLOWED and tl != "external" and tl not in ALLOWED[layer]:
            bad.append(f"line {line}: {layer} imports {target}")
        if layer == "learn" and target.split(".")[0] == "mujoco":
            bad.append(f"line {line}: learn imports mujoco")
        if layer == "leaf" and target.split(".")[0] not in sys.stdlib_module_names and target != "__future__":
            bad.append(f"line {line}: the leaf imports a non-stdlib module {target}")
        commands = target.startswith("badminton_twin.commands") or (
            target == "badminton_twin" and "commands" in names
        )
        if commands and not name.startswith("badminton_twin.commands") and name != "badminton_twin.cli":
            bad.append(f"line {line}: imports the commands package")
    assert not bad, f"{name}: " + "; ".join(bad)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_private_names_across_modules(name: str) -> None:
    bad = []
    for target, names, line in _imports(name, MODULES[name]):
        if not target.startswith("badminton_twin") or target == name:
            continue
        bad += [
            f"line {line}: {n} from {target}" for n in names if n.startswith("_") and not n.startswith("__")
        ]
        if target.rpartition(".")[2].startswith("_") and not target.endswith("__"):
            bad.append(f"line {line}: imports the private module {target}")
    # twin's own: _assets resolves the package data, _shuttle_aero is the compiled library
    own_private = {"badminton_twin.twin._assets", "badminton_twin.twin.step._shuttle_aero"}
    bad = [
        b for b in bad if not any(p in b for p in own_private) or not name.startswith("badminton_twin.twin")
    ]
    assert not bad, f"{name}: " + "; ".join(bad)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_module_size(name: str) -> None:
    lines = MODULES[name].read_text(encoding="utf-8").count("\n")
    assert lines <= MAX_LINES, f"{MODULES[name]} has {lines} lines (limit {MAX_LINES}): split it by job"


def test_complexity() -> None:
    ruff = pytest.importorskip("ruff")
    exe = ruff.find_ruff_bin()
    folders = [str(ROOT / f) for f in (*FOLDERS, "scripts")]
    proc = subprocess.run(
        [
            exe,
            "check",
            "--isolated",
            "--select",
            "C901",
            "--config",
            f"lint.mccabe.max-complexity={MAX_COMPLEXITY}",
            *folders,
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-3000:]


#: Private attributes of other libraries' objects that their public APIs make us name.
#: ``_address``: the mjModel / mjData pointer, which MuJoCo's bindings expose only so (and
#: test in their bindings_test.py), passed to the compiled step (twin/step/native.py).
#: ``_fields_``: ctypes' declaration of a Structure's fields (its documented API).
FOREIGN_PRIVATE = (
    "argparse._SubParsersAction",
    "ctypes._CFuncPtr",
    "model._address",
    "data._address",
    "struct._fields_",
)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_private_attributes_of_other_objects(name: str) -> None:
    """``obj._x`` only on ``self`` / ``cls``: other objects are used through their public API."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    bad = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute) or not node.attr.startswith("_") or node.attr.startswith("__"):
            continue
        if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
            continue
        text = ast.unparse(node)
        if text not in FOREIGN_PRIVATE:
            bad.append(f"line {node.lineno}: {text}")
    assert not bad, f"{name}: " + "; ".join(bad)


#: The edge's rooms, lowest floor first: a module imports its own room, the floors below it
#: and the layers (twin, control, learn), never a floor above. Modules of the package root
#: are rooms of their own.
EDGE_FLOORS = (
    ("atomic", "config_fields", "outputs", "cli_types"),  # the base: stdlib-only helpers
    ("reports",),  # leaves: figures, recordings, videos, tables
    ("controllers", "learners"),  # every controller kind and every learner, one row each
    ("study",),  # the study engine
    ("validation",),  # validation (runs through the study engine) and the export folder
    ("training", "background", "variation_args"),  # a training run; compare's worker processes; --variation
    ("open_question", "compare", "errors"),  # compare's report; the CLI's catalog of bad-input errors
    ("commands", "cli"),
)
FLOOR = {room: i for i, rooms in enumerate(EDGE_FLOORS) for room in rooms}


def _room(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "badminton_twin" or len(parts) < 2 or parts[1] in ("twin", "control", "learn"):
        return None
    return parts[1]


def test_every_edge_room_has_a_floor() -> None:
    rooms = {_room(m) for m in MODULES} - {None}
    assert rooms - set(FLOOR) == set(), "give the new room a floor in EDGE_FLOORS"


@pytest.mark.parametrize("name", sorted(m for m in MODULES if _room(m) is not None))
def test_no_edge_import_runs_up(name: str) -> None:
    room = _room(name)
    assert room is not None
    bad = []
    for target, names, line in _imports(name, MODULES[name]):
        # from badminton_twin import <room>
        targets = [f"badminton_twin.{n}" for n in names] if target == "badminton_twin" else [target]
        for t in targets:
            other = _room(t)
            if other is None or other == room or other not in FLOOR:
                continue
            if FLOOR[other] > FLOOR[room]:
                bad.append(f"line {line}: {room} (floor {FLOOR[room]}) imports {t} (floor {FLOOR[other]})")
    assert not bad, f"{name}: " + "; ".join(bad)


#: Own-module imports inside functions in the edge outside ``commands/`` (where they keep
#: ``--help`` fast): (module, imported module) -> why it is not at the top. At most 15 statements.
INNER_IMPORTS: dict[tuple[str, str], str] = {
    ("badminton_twin.cli", "badminton_twin.twin.errors"): "--help must not load MuJoCo (the twin package)",
    (
        "badminton_twin.cli",
        "badminton_twin.errors",
    ): "the layers' errors load MuJoCo: only when a command runs",
    ("badminton_twin.controllers.registry", "badminton_twin.twin.errors"): (
        "the rows are read by --help: the twin (MuJoCo) loads only to report an error"
    ),
    ("badminton_twin.controllers.registry", "badminton_twin.twin"): "MuJoCo loads only when a serve runs",
    ("badminton_twin.training", "badminton_twin.twin"): "a run on another environment does not load MuJoCo",
    ("badminton_twin.variation_args", "badminton_twin.study.parameters"): "identify --help reads its flag",
    ("badminton_twin.variation_args", "badminton_twin.twin"): "identify --help must not load MuJoCo",
    ("badminton_twin.study.schema", "badminton_twin.study.file_model"): (
        "pydantic loads only when a study file is parsed (serve imports the study package)"
    ),
    ("badminton_twin.open_question", "badminton_twin.control.reward_optimum"): (
        "scipy (signal, stats, optimize) loads in compare's worker process only"
    ),
    ("badminton_twin.open_question", "badminton_twin.validation.calibrated"): (
        "scipy.stats loads only when compare's verdicts run on a calibration"
    ),
    ("badminton_twin.study.schema", "badminton_twin.control.calibration_file"): (
        "MuJoCo loads only when a study file names a calibration (serve imports the study package)"
    ),
}
MAX_INNER_IMPORTS = 15


def _inner_imports(path: Path) -> list[tuple[str, int]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = set()
    for func in ast.walk(tree):
        if not isinstance(func, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        for node in ast.walk(func):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("badminton_twin"):
                found.add((node.module or "", node.lineno))
            elif isinstance(node, ast.Import):
                found |= {(a.name, node.lineno) for a in node.names if a.name.startswith("badminton_twin")}
    return sorted(found, key=lambda t: t[1])


def test_edge_imports_its_own_modules_at_the_top() -> None:
    found: dict[tuple[str, str], list[int]] = {}
    for name, path in MODULES.items():
        if _room(name) is None or _room(name) == "commands":
            continue
        for target, line in _inner_imports(path):
            found.setdefault((name, target), []).append(line)
    unlisted = sorted(f"{m} line {ls[0]}: {t}" for (m, t), ls in found.items() if (m, t) not in INNER_IMPORTS)
    assert not unlisted, "own-module imports inside functions (move them to the top): " + "; ".join(unlisted)
    stale = sorted(f"{m}: {t}" for m, t in INNER_IMPORTS if (m, t) not in found)
    assert not stale, "listed in INNER_IMPORTS but gone: " + "; ".join(stale)
    statements = sum(len(ls) for ls in found.values())
    assert statements <= MAX_INNER_IMPORTS, f"{statements} own-module imports inside functions"


def _module_edges() -> dict[str, set[str]]:
    """Every own-module import of every module, at the top, inside functions or under
    ``TYPE_CHECKING`` alike, resolved to modules (``from package import module`` to the
    module); imports of a package's ``__init__`` (its re-exports) are left out."""
    packages = {n for n, p in MODULES.items() if p.name == "__init__.py"}
    edges: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        out = edges.setdefault(name, set())
        for target, names, _ in _imports(name, path):
            for t in [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES] or [target]:
                if t in MODULES and t not in packages and t != name:
                    out.add(t)
    return edges


def test_no_import_circles() -> None:
    """No module imports (even lazily, or for types only) one that imports it back: a circle
    ties modules into one job (the shared structure check's rule)."""
    edges = _module_edges()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                circles.append(sorted(part))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    assert not circles, "import circles: " + "; ".join(" <-> ".join(c) for c in circles)

"""Every controller kind as one row, registered by name, as Gymnasium registers environments.

A row (:class:`ControllerKind`) holds every fact about a kind that ``serve``, ``validate``,
``study`` and ``compare`` need: its name, whether it takes a file and which (:class:`FileRule`),
its options (fields of its config dataclass, their help the fields' ``#:`` docs and defaults,
read without importing the kind's module), and ``"module:attr"`` entry points that build it,
export it after validation and load it back from an export folder. The commands' flags
(``--controller``, ``--plan``, ``--margin``, ...), the study file's ``[[controllers]]`` keys and
their error messages are made from the rows, so a new kind is its own module and one
:func:`register` call (the built-in rows: :mod:`badminton_twin.controllers.builtin`)::

    register(ControllerKind(name="constant", entry_point="my_module:build", config="my_module:Config"))

A new option of a kind is one field of its config dataclass and its name in the row's
``options``.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from badminton_twin.config_fields import choices, config_fields, split_target

if TYPE_CHECKING:
    from badminton_twin.twin import Controller, ServeConfig, ServeResult, ServeTask, Twin


def _error(message: str) -> Exception:
    """A TwinError: bad input, one line (imported here: reading the rows must not load MuJoCo)."""
    from badminton_twin.twin.errors import TwinError

    return TwinError(message)


#: The error of a bad controller input (a TwinError, one line), for the command flags.
bad_input = _error


@dataclass(frozen=True)
class FileRule:
    """The file a kind is read from."""

    required: bool  #: True: the kind cannot be built without it
    what: str  #: what the file is, for help and errors: "policy file (from `badminton train`)"
    flag: str | None = None  #: the ``serve`` / ``validate`` flag giving it (None: study files only)


@dataclass(frozen=True)
class Option:
    """A controller option: a field of the kind's config dataclass."""

    name: str  #: the field, and the key in a study file's ``[[controllers]]`` table
    flag: str  #: the ``serve`` / ``validate`` flag
    type: str  #: "float", "int", "str" or "bool" (the field's annotation; a ``Literal`` of strings: "str")
    default: str  #: the field's default, as text
    doc: str  #: the field's ``#:`` comment
    choices: tuple[str, ...] = ()  #: the values a ``Literal[...]`` field allows

    def parse(self, value: Any, where: str) -> Any:
        """``value`` (a TOML value or a command-line string) as the option's type, or a TwinError."""
        if isinstance(value, str) and self.type == "bool":  # from the command line
            try:
                value = _bool(value)
            except ValueError:
                raise _error(f"{where}: bad value {value!r} (expected {self.type})") from None
        ok = {
            "float": lambda v: isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v),
            "int": lambda v: isinstance(v, int) and not isinstance(v, bool),
            "bool": lambda v: isinstance(v, bool),
            "str": lambda v: isinstance(v, str),
        }[self.type](value)
        if not ok:
            what = "a finite number" if self.type == "float" else f"a {self.type}"
            raise _error(f"{where}: expected {what}, got {value!r}")
        if self.choices and value not in self.choices:
            raise _error(f"{where}: expected one of {', '.join(self.choices)}, got {value!r}")
        return float(value) if self.type == "float" else value


def _bool(text: str) -> bool:
    low = text.strip().lower()
    if low not in ("true", "false", "1", "0", "yes", "no"):
        raise ValueError(text)
    return low in ("true", "1", "yes")


Target = str | Callable[..., Any]


@dataclass(frozen=True)
class ControllerKind:
    """One controller kind. Entry points are callables or ``"module:attr"`` strings (imported
    when first used, so the row costs nothing to read)."""

    name: str  #: ``--controller NAME``, ``kind = "NAME"`` in a study file
    #: builds the controller: ``(twin, task, file: Path | None, config) -> Controller``
    #: (``config``: an instance of :attr:`config` with the options given, or None without one)
    entry_point: Target
    summary: str = ""  #: one line for help texts
    file: FileRule | None = None  #: None: the kind takes no file
    config: str | type | None = None  #: its config dataclass ("module:Class")
    options: tuple[str, ...] = ()  #: the fields of :attr:`config` that are options
    flags: Mapping[str, str] = field(default_factory=dict)  #: option -> flag, when not ``--the-name``
    #: writes its part of an export folder: ``(folder, controller, spec) -> (controller.json keys, files)``
    export: Target | None = None
    #: the ``kind`` an export of it records in ``controller.json``, read back by :attr:`load`
    export_kind: str | None = None
    #: rebuilds it from an export folder: ``(controller.json path, its dict, twin, task) -> Controller``
    load: Target | None = None
    command: bool = True  #: offered by ``serve`` / ``validate --controller``
    slow: bool = False  #: validating it takes minutes (``compare`` gives it no verdict)

    def option_rows(self) -> dict[str, Option]:
        """The kind's options, from its config dataclass's fields."""
        if not self.options:
            return {}
        if self.config is None:
            raise _error(f"controller kind {self.name!r} lists options but has no config")
        fields = config_fields(self.config)
        out = {}
        for name in self.options:
            f = fields[name]
            flag = self.flags.get(name, "--" + name.replace("_", "-"))
            allowed = tuple(str(c) for c in choices(f.annotation))
            out[name] = Option(name, flag, "str" if allowed else f.annotation, f.default_text, f.doc, allowed)
        return out


_REGISTRY: dict[str, ControllerKind] = {}


def register(kind: ControllerKind) -> ControllerKind:
    """Add (or replace) the row of ``kind.name``; returns it."""
    if not kind.name or not kind.name.replace("_", "").isalnum():
        raise _error(f"controller kind name {kind.name!r}: letters, digits and '_' only")
    _REGISTRY[kind.name] = kind
    return kind


def unregister(name: str) -> None:
    """Remove a row (for tests that register a kind of their own)."""
    _REGISTRY.pop(name, None)


def kinds(*, command: bool = False) -> tuple[str, ...]:
    """The registered kinds in registration order (``command``: only those ``serve`` offers)."""
    return tuple(n for n, k in _REGISTRY.items() if k.command or not command)


def kind(name: str, allowed: Iterable[str] | None = None) -> ControllerKind:
    """The row of ``name``, or a one-line TwinError naming the kinds allowed."""
    allowed = kinds() if allowed is None else tuple(allowed)
    if name not in allowed:
        raise _error(f"unknown controller {name!r}: choose one of {', '.join(allowed)}")
    return _REGISTRY[name]


def resolve(target: Target) -> Callable[..., Any]:
    """An entry point as the callable it names."""
    if callable(target):
        return target
    module, attr = split_target(target)
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj  # type: ignore[no-any-return]


def all_options() -> dict[str, tuple[Option, tuple[str, ...]]]:
    """Every option of every kind: name -> (the option, the kinds that take it)."""
    out: dict[str, tuple[Option, tuple[str, ...]]] = {}
    for name in kinds():
        for opt_name, opt in _REGISTRY[name].option_rows().items():
            first, takers = out.get(opt_name, (opt, ()))
            if first.flag != opt.flag or first.type != opt.type:
                raise _error(
                    f"option {opt_name!r}: kinds {takers[0]} and {name} give it other flags or types"
                )
            out[opt_name] = (first, (*takers, name))
    return out


def check_options(name: str, options: Mapping[str, Any] | None, where: str = "") -> dict[str, Any]:
    """``options`` of kind ``name``, parsed, or a one-line TwinError (unknown option, wrong kind,
    bad value); ``where`` (a study file's table) prefixes the option's key in messages."""
    every = all_options()
    mine = kind(name).option_rows()
    out: dict[str, Any] = {}
    for opt, value in (options or {}).items():
        # a study file names the option's key, the command line its flag
        key = (
            f"{where}{opt}" if where else (every[opt][0].flag if opt in every else f"controller option {opt}")
        )
        if opt not in every:
            raise _error(f"unknown controller option {opt!r}: choose one of {', '.join(every) or 'none'}")
        if opt not in mine:
            only = ", ".join(every[opt][1])
            prefix = f"{key}: " if where else ""
            raise _error(f"{prefix}controller {name!r} takes no option {opt!r} (only {only})")
        out[opt] = mine[opt].parse(value, key)
    return out


def check_file(name: str, file: str | Path | None, where: str = "") -> Path | None:
    """The file of kind ``name`` (None when it takes none), checked against its rule and to exist."""
    rule = kind(name).file
    if file is None:
        if rule is not None and rule.required:
            how = f"{rule.flag} FILE" if rule.flag and not where else "a file"
            raise _error(f"{where}controller {name!r} needs {how}: {rule.what}")
        return None
    if rule is None:
        raise _error(f"{where}controller kind {name!r} takes no file")
    path = Path(file)
    if not path.exists():
        raise _error(f"{where}not found: {path}" if where else f"controller {name!r}: file not found: {path}")
    return path


@dataclass(frozen=True)
class ControllerSpec:
    """A controller to build: its ``kind``, the ``file`` it is read from and the ``label`` that
    names its serves and rows."""

    label: str
    kind: str
    file: str | None = None
    options: tuple[tuple[str, Any], ...] = ()  #: (name, value) of the kind's options


def build_controller(
    kind_name: str,
    twin: Twin,
    task: ServeTask,
    *,
    file: str | Path | None = None,
    options: Mapping[str, Any] | None = None,
) -> Controller:
    """The controller of ``kind_name`` for ``twin`` and ``task``, read from ``file`` where it
    takes one, with ``options`` (fields of the kind's config)."""
    row = kind(kind_name)
    opts = check_options(kind_name, options)
    path = check_file(kind_name, file)
    config = None
    if row.config is not None:
        cls = row.config if isinstance(row.config, type) else resolve(row.config)
        try:
            config = cls(**opts)
        except ValueError as exc:  # the layers' errors (ControlError, LearnError) are ValueErrors
            raise _error(f"controller {kind_name!r}: {exc}") from None
    return resolve(row.entry_point)(twin, task, path, config)  # type: ignore[no-any-return]


def build_from_spec(spec: ControllerSpec, twin: Twin, task: ServeTask) -> Controller:
    """:func:`build_controller` for a :class:`ControllerSpec`, errors prefixed with its label."""
    try:
        return build_controller(spec.kind, twin, task, file=spec.file, options=dict(spec.options))
    except ValueError as exc:
        if spec.label == spec.kind or not isinstance(exc, type(_error(""))):
            raise
        raise _error(f"controller {spec.label}: {exc}") from None


def serve_once(
    kind_name: str,
    config: ServeConfig,
    *,
    file: str | Path | None = None,
    scene: str | Path | None = None,
    seed: int = 0,
    options: Mapping[str, Any] | None = None,
    variation: Any = None,
    calibration: Any = None,
) -> tuple[Twin, Controller, ServeResult]:
    """One serve of the controller of ``kind_name`` on a fresh twin of ``scene``, sensor noise
    seeded by ``seed``: the twin, the controller and the serve's result.

    ``calibration`` (a :class:`~badminton_twin.control.calibration_file.Calibration`): the twin
    is the calibrated one. ``variation`` (a ModelVariation): the serve runs on the twin varied
    so, "the robot", while the controller is built on the (calibrated or nominal) twin."""
    import numpy as np

    from badminton_twin.twin import ServeRunner, Twin  # MuJoCo: only when a serve runs

    design = calibration.twin(scene) if calibration is not None else Twin(scene_path=scene)
    twin = Twin(scene_path=scene, variation=variation) if variation is not None else design
    runner = ServeRunner(twin, config)
    controller = build_controller(kind_name, design, config.task, file=file, options=options)
    return twin, controller, runner.run(controller, np.random.default_rng(seed))

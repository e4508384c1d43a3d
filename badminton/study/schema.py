"""The study file (TOML): its parsed form :class:`StudySpec`, and the strict parser.

Every error names the key and why (:class:`StudyError`); see ``studies/*.toml`` and docs/validation.md.
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from badminton_twin.controllers import ControllerSpec, all_options, check_file, check_options, kinds
from badminton_twin.study.criteria import Tolerances, parse_tolerances
from badminton_twin.study.errors import StudyError
from badminton_twin.study.limits import MAX_SERVES, read_toml_text
from badminton_twin.study.parameters import PARAMETERS, Distribution, Fixed, grid_values, parse_distribution
from badminton_twin.study.task import TaskSpec, check_task_parameters, parse_task


@dataclass(frozen=True)
class StudySpec:
    """A parsed study file (all paths absolute)."""

    name: str
    sampling: str  #: "grid" or "random"
    seed: int
    serves: int  #: random: scenarios drawn; grid: serves per grid point (``repeats``)
    controllers: tuple[ControllerSpec, ...]
    parameters: tuple[tuple[str, Distribution], ...]  #: every parameter, in PARAMETERS order
    tolerances: Tolerances = field(default_factory=Tolerances)
    task: TaskSpec = field(default_factory=TaskSpec)
    scene: str | None = None
    #: ``calibration = "FILE"``: its path, and the checked file (control.calibration_file.Calibration)
    calibration: str | None = None
    calibrated: Any = field(default=None, compare=False, repr=False)
    chunk_size: int = 50
    output_format: str = "csv"
    plot_x: str | None = None
    plot_y: str | None = None
    #: what the study asks, which its summary leads with: "interception" (the success rate)
    #: or "legal_serve" (legal serves, their interval, the faults, where serves land)
    criterion: str = "interception"
    description: str = ""
    source_text: str = ""  #: the TOML as read (copied next to the results)
    fingerprint: str = ""  #: what the rows depend on: the parsed settings and the controller files

    def varied(self) -> list[str]:
        return [n for n, d in self.parameters if not isinstance(d, Fixed)]

    @property
    def n_scenarios(self) -> int:
        if self.sampling == "random":
            return self.serves
        n = 1
        for name, d in self.parameters:
            n *= len(grid_values(d, PARAMETERS[name]))
        return n * self.serves

    @property
    def n_serves(self) -> int:
        return self.n_scenarios * len(self.controllers)

    def digest(self) -> str:
        """Identifies the study's rows: the same for a file that differs only in comments,
        ``description`` or ``[output]``; different when a controller's file changes."""
        return hashlib.sha256(self.fingerprint.encode()).hexdigest()[:16]


def _name(data: dict[str, Any]) -> str:
    name = str(data["name"])
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name) or ".." in name:
        raise StudyError(
            f"name: {name!r} must be a plain file name (letters, digits, '_', '-', '.'): "
            "it names the result folder"
        )
    return name


def _seed(data: dict[str, Any]) -> int:
    seed = int(data.get("seed", 0))
    if seed < 0:
        raise StudyError(f"seed: must be >= 0, got {seed}")
    return seed


def _serves(data: dict[str, Any], sampling: str) -> int:
    """Random: ``serves`` scenarios; grid: ``repeats`` serves per grid point."""
    if sampling == "random":
        if "repeats" in data:
            raise StudyError("repeats: only a grid study takes repeats (a random study takes serves)")
        if "serves" not in data:
            raise StudyError("serves: missing (required)")
        key, serves = "serves", int(data["serves"])
    else:
        if "serves" in data:
            raise StudyError("serves: a grid study runs every grid point `repeats` times; use repeats")
        key, serves = "repeats", int(data.get("repeats", 1))
    if serves < 1:
        raise StudyError(f"{key}: must be >= 1, got {serves}")
    return serves


def _chunk_and_scene(data: dict[str, Any], base_dir: Path) -> tuple[int, str | None]:
    chunk = int(data.get("chunk_size", 50))
    if not 1 <= chunk <= 100_000:
        raise StudyError(f"chunk_size: must be in [1, 100000], got {chunk}")
    scene = data.get("scene")
    if scene is not None:
        scene = str((base_dir / scene).resolve())
        if not Path(scene).is_file():
            raise StudyError(f"scene: file not found: {scene}")
    return chunk, scene


def _calibration(data: dict[str, Any], base_dir: Path) -> tuple[str | None, Any]:
    """``calibration = "FILE"`` (relative to the study file): its path and the file, checked by
    the loader every command shares (one line naming the file and the problem)."""
    raw = data.get("calibration")
    if raw is None:
        return None, None
    from badminton_twin.control.calibration_file import CalibrationFileError, load_calibration

    path = (base_dir / str(raw)).resolve()
    if path.is_dir():
        raise StudyError(f"calibration: {raw!r} names the folder {path}, not a calibration file")
    if not path.is_file():
        raise StudyError(f"calibration: file not found: {path}")
    try:
        return str(path), load_calibration(path)
    except CalibrationFileError as exc:
        raise StudyError(f"calibration: {exc}") from None


def _controller(i: int, c: str | dict[str, Any], base_dir: Path) -> ControllerSpec:
    """A ``[[controllers]]`` entry (its keys' types checked by the schema): the rules of its
    kind are the kind's row (the registry), options and file included."""
    where = f"controllers[{i}]."
    c = {"kind": c} if isinstance(c, str) else c
    allowed = ("kind", "name", "file", *all_options())
    extra = sorted(set(c) - set(allowed))
    if extra:
        raise StudyError(f"{where}{extra[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")
    kind = c["kind"]
    if kind not in kinds():
        raise StudyError(f"{where}kind: {kind!r} is not one of {', '.join(kinds())}")
    label = c.get("name", kind)
    if not label or any(ch in label for ch in ":/\\ ,\n"):
        raise StudyError(f"{where}name: {label!r} must be non-empty without spaces, ':', '/', ','")
    file = c.get("file")
    try:
        options = check_options(kind, {k: v for k, v in c.items() if k in all_options()}, where)
        path = check_file(kind, None if file is None else (base_dir / file).resolve(), f"{where}file: ")
    except ValueError as exc:  # the registry's one-line TwinError, as the study file's error
        raise StudyError(str(exc)) from None
    return ControllerSpec(label, kind, None if path is None else str(path), tuple(options.items()))


def _controllers(data: dict[str, Any], base_dir: Path) -> tuple[ControllerSpec, ...]:
    if "controllers" not in data:
        raise StudyError("controllers: missing (required)")
    if not data["controllers"]:
        raise StudyError("controllers: needs at least one controller")
    ctrls = tuple(_controller(i, c, base_dir) for i, c in enumerate(data["controllers"]))
    labels = [c.label for c in ctrls]
    dup = {x for x in labels if labels.count(x) > 1}
    if dup:
        raise StudyError(f"controllers: duplicate name {sorted(dup)[0]!r} (give each a distinct `name`)")
    return ctrls


def _parameters(data: dict[str, Any], sampling: str) -> tuple[tuple[str, Distribution], ...]:
    raw = data.get("parameters", {})
    extra = sorted(set(raw) - set(PARAMETERS))
    if extra:
        raise StudyError(f"parameters.{extra[0]}: unknown key (allowed: {', '.join(sorted(PARAMETERS))})")
    params = []
    for pname, param in PARAMETERS.items():
        if pname in raw:
            params.append((pname, parse_distribution(f"parameters.{pname}", raw[pname], param, sampling)))
        else:
            params.append((pname, Fixed(param.nominal)))
    return tuple(params)


def _output_format(raw_out: dict[str, Any]) -> str:
    fmt = str(raw_out.get("format", "csv"))
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise StudyError(
                "output.format: parquet needs pyarrow (pip install 'badminton-twin[parquet]')"
            ) from None
    return fmt


def _plot_axes(raw_out: dict[str, Any], varied: list[str], sampling: str) -> tuple[str | None, str | None]:
    px, py = raw_out.get("plot_x"), raw_out.get("plot_y")
    for key, p in (("plot_x", px), ("plot_y", py)):
        if p is not None and p not in varied:
            raise StudyError(
                f"output.{key}: {p!r} is not a varied parameter (varied: {', '.join(varied) or 'none'})"
            )
    if px is None and varied:
        px = varied[0]
        if py is None and len(varied) > 1 and sampling == "grid":
            py = varied[1]
    if py is not None and py == px:
        raise StudyError("output.plot_y: must differ from plot_x")
    return px, py


def parse_study(data: dict[str, Any], base_dir: Path, source_text: str = "") -> StudySpec:
    """Validate a study file's table strictly; every error names the key: its structure by
    the schema (:mod:`.file_model`), then the domain's checks."""
    # pydantic (the schema) here, not at the top: the CLI's error catalogue imports this package
    from badminton_twin.study.file_model import raise_first, structure_errors

    errors = structure_errors(data)
    raise_first(errors)  # unknown keys
    raise_first(errors, "name")
    name = _name(data)
    raise_first(errors, "description", "sampling", "seed")
    sampling = str(data.get("sampling", "random"))
    seed = _seed(data)
    raise_first(errors, "serves", "repeats")
    serves = _serves(data, sampling)
    raise_first(errors, "chunk_size", "scene")
    chunk, scene = _chunk_and_scene(data, base_dir)
    raise_first(errors, "calibration")
    calibration, calibrated = _calibration(data, base_dir)
    raise_first(errors, "controllers")
    ctrls = _controllers(data, base_dir)
    raise_first(errors, "parameters")
    params = _parameters(data, sampling)
    raise_first(errors, "tolerances", "task")
    tol = parse_tolerances(data.get("tolerances", {}))
    task = parse_task(data.get("task", {}))
    check_task_parameters(params, task)
    raise_first(errors, "output")
    raw_out = data.get("output", {})
    spec = StudySpec(
        name=name,
        sampling=sampling,
        seed=seed,
        serves=serves,
        controllers=ctrls,
        parameters=params,
        tolerances=tol,
        task=task,
        scene=scene,
        calibration=calibration,
        calibrated=calibrated,
        chunk_size=chunk,
        output_format=_output_format(raw_out),
        criterion=str(raw_out.get("criterion", "interception")),
        description=str(data.get("description", "")),
        source_text=source_text,
        fingerprint=_fingerprint(data, ctrls, calibration),
    )
    px, py = _plot_axes(raw_out, spec.varied(), sampling)
    if spec.n_serves > MAX_SERVES:
        raise StudyError(f"serves: the study has {spec.n_serves} serves; more than {MAX_SERVES} is refused")
    return replace(spec, plot_x=px, plot_y=py)


def _fingerprint(
    data: dict[str, Any], ctrls: Sequence[ControllerSpec], calibration: str | None = None
) -> str:
    settings = {k: v for k, v in data.items() if k not in ("description", "output")}
    files = {}
    if calibration is not None:  # the rows depend on the calibration's content, not its name
        files["calibration"] = hashlib.sha256(Path(calibration).read_bytes()).hexdigest()
    for c in ctrls:
        if c.file is None:
            continue
        p = Path(c.file)
        h = hashlib.sha256()
        for f in sorted(p.rglob("*")) if p.is_dir() else [p]:
            if f.is_file():
                h.update(f.name.encode())
                h.update(f.read_bytes())
        files[c.label] = h.hexdigest()
    return json.dumps({"settings": settings, "files": files}, sort_keys=True, default=str)


def load_study(path: str | Path, calibration: str | Path | None = None) -> StudySpec:
    """Read and validate a study file; StudyError (naming the key) for any problem.
    ``calibration`` (``study --calibration FILE``, relative to the working directory) stands
    for the file's ``calibration`` key, checked, recorded and digested alike; a file that names
    another calibration of its own is refused."""
    path = Path(path)
    if not path.is_file():
        raise StudyError(f"study file not found: {path}")
    text = read_toml_text(path, "study file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: not valid TOML: {exc}") from None
    if calibration is not None:
        given = Path(calibration).resolve()
        if given.is_dir():
            raise StudyError(f"--calibration: {calibration} is a folder, not a calibration file")
        if not given.is_file():
            raise StudyError(f"--calibration: file not found: {calibration}")
        own = data.get("calibration")
        if own is not None and (path.resolve().parent / str(own)).resolve() != given:
            raise StudyError(f"--calibration: {path} names its own calibration ({own}): give one of the two")
        data["calibration"] = str(given)
    return parse_study(data, path.resolve().parent, text)

"""Shuttle-interception studies: many serves over varied parameters, in parallel, resumable.

A study file (TOML, see ``studies/*.toml`` and the README) names the controllers, the
parameters to vary (a grid, or seeded random draws) and the number of serves. Every
serve becomes one row with every parameter and every score; rows are written
incrementally as atomic JSON parts next to a manifest, so an interrupted study resumes
without redoing finished serves, and are combined at the end into one columnar file
(CSV, or Parquet with pyarrow).

Reproducibility: scenario ``i`` of a study with seed ``s`` draws its parameters from
``SeedSequence(s, spawn_key=(i, 0))`` and its sensor noise from ``SeedSequence(s,
spawn_key=(i, 1))`` (exactly ``SeedSequence(s).spawn(n)[i].spawn(2)``), so a row does
not depend on the worker count, the backend or the order in which serves run. Every
controller of the study serves the same scenarios (paired comparison).

Controllers are built once per worker on the *nominal* twin, then run on the twin
with the scenario's mismatch: a controller designed for the nominal robot meets
hardware that differs from it, as in :mod:`badminton.validation`.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import re
import threading
import tomllib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.controllers import KINDS, ControllerSpec, build_from_spec


class StudyError(ValueError):
    """Bad study file or study request: the message names the key and why."""


# ---------------------------------------------------------------------------- parameters
#: Nominal drop-sensor latency of the twin (ServeConfig default); the scheduler assumes it.
NOMINAL_SENSOR_LATENCY_S = 0.002


@dataclass(frozen=True)
class Parameter:
    """A quantity a study or a validation can vary; ``nominal`` is the default twin's value."""

    name: str
    kind: type  #: float, int or str
    nominal: float | int | str
    doc: str
    minimum: float | None = None  #: smallest allowed value (inclusive unless ``exclusive_min``)
    exclusive_min: bool = False
    maximum: float | None = None
    choices: tuple[str, ...] | None = None
    step: float | None = None  #: values must be whole multiples of this (the physics step)

    def check(self, key: str, value: Any) -> float | int | str:
        """``value`` converted to this parameter's type, or StudyError naming ``key``."""
        if self.kind is str:
            if not isinstance(value, str):
                raise StudyError(f"{key}: expected a string, got {_tname(value)}")
            if self.choices is not None and value not in self.choices:
                raise StudyError(f"{key}: {value!r} is not one of {', '.join(self.choices)}")
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise StudyError(f"{key}: expected a number, got {_tname(value)}")
        if self.kind is int:
            if isinstance(value, float) and not value.is_integer():
                raise StudyError(f"{key}: expected an integer, got {value}")
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise StudyError(f"{key}: must be finite, got {value}")
        if self.minimum is not None:
            if self.exclusive_min and value <= self.minimum:
                raise StudyError(f"{key}: must be > {self.minimum:g}, got {value:g}")
            if not self.exclusive_min and value < self.minimum:
                raise StudyError(f"{key}: must be >= {self.minimum:g}, got {value:g}")
        if self.maximum is not None and value > self.maximum:
            raise StudyError(f"{key}: must be <= {self.maximum:g}, got {value:g}")
        if self.step is not None and abs(value / self.step - round(value / self.step)) > 1e-6:
            raise StudyError(f"{key}: must be a whole multiple of {self.step:g}, got {value:g}")
        return value


def _scale(name: str, doc: str) -> Parameter:
    return Parameter(name, float, 1.0, doc, minimum=0.0, exclusive_min=True, maximum=100.0)


PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in (
        _scale("racket_inertia_scale", "racket shaft and head mass and inertia (x nominal)"),
        _scale("rotor_inertia_scale", "hit-joint armature, the motor rotor (x nominal)"),
        _scale("drive_gain_scale", "hit-motor torque per volt (x nominal)"),
        _scale("bearing_friction_scale", "hit-joint viscous and Coulomb friction (x nominal)"),
        _scale("flex_stiffness_scale", "racket throat stiffness (x nominal)"),
        _scale("flex_damping_scale", "racket throat damping (x nominal)"),
        Parameter(
            "sensor_latency_error_s",
            float,
            0.0,
            "true drop-sensor latency minus the latency the scheduler compensates, s (the "
            "release-time jitter the controller sees)",
            minimum=-NOMINAL_SENSOR_LATENCY_S,
            maximum=0.2,
        ),
        Parameter(
            "drive_delay_s",
            float,
            0.0,
            "transport delay controller -> drive, s (1 ms steps)",
            0.0,
            maximum=0.1,
            step=0.001,
        ),
        Parameter("start_delay_s", float, 0.0, "error of the start instant t_h - T, s", -0.1, maximum=0.1),
        Parameter("release_offset_x_m", float, 0.0, "release point offset along x, m", -0.2, maximum=0.2),
        Parameter("release_offset_y_m", float, 0.0, "release point offset along y, m", -0.2, maximum=0.2),
        Parameter("release_offset_z_m", float, 0.0, "release point offset along z, m", -0.2, maximum=0.2),
        Parameter(
            "encoder_counts_per_rev", int, 0, "encoder counts per revolution (0: unquantized)", 0, maximum=1e9
        ),
        Parameter("angle_noise_std_rad", float, 0.0, "encoder angle noise (std), rad", 0.0, maximum=1.0),
        Parameter(
            "velocity_noise_std_rad_s", float, 0.0, "velocity estimate noise (std), rad/s", 0.0, maximum=10.0
        ),
        Parameter(
            "velocity_estimator",
            str,
            "ideal",
            "velocity the controller sees: ideal, or backward_difference of the encoder angle",
            choices=("ideal", "backward_difference"),
        ),
    )
}

#: The MjModel arrays ModelVariation scales (restored before each new variation).
_VARIED_ARRAYS = (
    "body_mass",
    "body_inertia",
    "dof_armature",
    "actuator_gear",
    "dof_damping",
    "dof_frictionloss",
    "jnt_stiffness",
)

_VARIATION_KEYS = (
    "racket_inertia_scale",
    "rotor_inertia_scale",
    "drive_gain_scale",
    "bearing_friction_scale",
    "flex_stiffness_scale",
    "flex_damping_scale",
)


def nominal_parameters() -> dict[str, float | int | str]:
    return {name: p.nominal for name, p in PARAMETERS.items()}


def _tname(value: Any) -> str:
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)


# ---------------------------------------------------------------------------- distributions
@dataclass(frozen=True)
class Fixed:
    value: float | int | str


@dataclass(frozen=True)
class Values:
    """Grid: each value in turn. Random: one of them, uniformly."""

    values: tuple[float | int | str, ...]


@dataclass(frozen=True)
class Range:
    """Grid: ``num`` evenly spaced values from min to max. Random: uniform in [min, max]."""

    minimum: float
    maximum: float
    num: int | None = None


@dataclass(frozen=True)
class Normal:
    """Random only: mean + std * N(0, 1), clipped to the parameter's allowed range."""

    mean: float
    std: float


Distribution = Fixed | Values | Range | Normal


def parse_distribution(key: str, raw: Any, param: Parameter, sampling: str) -> Distribution:
    """A parameter's entry in a study file: a value, or a table (values | min/max[/num] | mean/std)."""
    if not isinstance(raw, dict):
        return Fixed(param.check(key, raw))
    keys = set(raw)
    if keys == {"values"}:
        vals = raw["values"]
        if not isinstance(vals, list) or not vals:
            raise StudyError(f"{key}.values: expected a non-empty array")
        return Values(tuple(param.check(f"{key}.values[{i}]", v) for i, v in enumerate(vals)))
    if keys in ({"min", "max"}, {"min", "max", "num"}):
        if param.kind is str:
            raise StudyError(f"{key}: a string parameter takes `values`, not min/max")
        lo = param.check(f"{key}.min", raw["min"])
        hi = param.check(f"{key}.max", raw["max"])
        if lo > hi:
            raise StudyError(f"{key}: min ({lo:g}) is larger than max ({hi:g})")
        num = raw.get("num")
        if sampling == "grid":
            if num is None:
                raise StudyError(f"{key}.num: a grid range needs num (the number of grid values)")
            if isinstance(num, bool) or not isinstance(num, int) or num < 1:
                raise StudyError(f"{key}.num: expected a positive integer, got {num!r}")
            if num > 1 and lo == hi:
                raise StudyError(f"{key}: min equals max but num = {num}")
        elif num is not None:
            raise StudyError(f"{key}.num: only a grid study takes num (random sampling draws uniformly)")
        if param.kind is int and sampling == "random":
            raise StudyError(f"{key}: an integer parameter is sampled from `values`, not min/max")
        return Range(float(lo), float(hi), num)
    if keys == {"mean", "std"}:
        if sampling != "random":
            raise StudyError(
                f"{key}: mean/std (normal) only in a random study; a grid takes values or min/max/num"
            )
        if param.kind is not float:
            raise StudyError(f"{key}: mean/std only for a real-valued parameter")
        mean = param.check(f"{key}.mean", raw["mean"])
        std = raw["std"]
        if isinstance(std, bool) or not isinstance(std, int | float) or not math.isfinite(std) or std < 0:
            raise StudyError(f"{key}.std: expected a number >= 0, got {std!r}")
        return Normal(float(mean), float(std))
    unknown = sorted(keys - {"values", "min", "max", "num", "mean", "std"})
    if unknown:
        raise StudyError(f"{key}.{unknown[0]}: unknown key (use values, min/max[/num] or mean/std)")
    raise StudyError(f"{key}: give either values, min and max (and num for a grid), or mean and std")


def grid_values(dist: Distribution, param: Parameter) -> list[float | int | str]:
    if isinstance(dist, Fixed):
        return [dist.value]
    if isinstance(dist, Values):
        return list(dist.values)
    if isinstance(dist, Range):
        vals = np.linspace(dist.minimum, dist.maximum, dist.num or 1)
        return [round(float(v)) if param.kind is int else _on_step(float(v), param) for v in vals]
    raise StudyError(f"{param.name}: a grid cannot use a normal distribution")  # pragma: no cover


def draw(dist: Distribution, param: Parameter, rng: np.random.Generator) -> float | int | str:
    if isinstance(dist, Fixed):
        return dist.value
    if isinstance(dist, Values):
        return dist.values[int(rng.integers(len(dist.values)))]
    if isinstance(dist, Range):
        return _on_step(float(rng.uniform(dist.minimum, dist.maximum)), param)
    v = dist.mean + dist.std * float(rng.standard_normal())
    lo = param.minimum if param.minimum is not None else -math.inf
    hi = param.maximum if param.maximum is not None else math.inf
    if param.exclusive_min:
        lo = math.nextafter(lo, math.inf)
    return _on_step(float(min(max(v, lo), hi)), param)


def _on_step(value: float, param: Parameter) -> float:
    """A drawn value rounded to the parameter's step (what the twin can apply), else as is."""
    if param.step is None:
        return value
    return round(value / param.step) * param.step


# ---------------------------------------------------------------------------- tolerances
@dataclass(frozen=True)
class Tolerances:
    """When a serve counts as a success (and what `validate` calls "good enough").

    A serve succeeds when the shuttle is intercepted, no buffer region of eq. (8) is
    entered, and the three errors below are within their bounds. Whether the commanded
    voltage stayed within the drive limit (``drive_limit_rel_tol``) is recorded as its
    own check (``check_drive_bound``): the drive clips the command, so it is a safety
    matter that `validate` requires of every serve, not part of the success rate.
    Defaults: the string bed is 0.17 m tall, so 0.05 m keeps the contact well inside the
    sweet area; 0.3 rad/s is 10 % of the hit velocity; 0.015 s of timing error moves the
    contact ~6 cm on a shuttle falling at ~4.3 m/s.
    """

    max_contact_offset_m: float = 0.05
    max_abs_hit_velocity_error_rad_s: float = 0.3
    max_abs_contact_time_error_s: float = 0.015
    drive_limit_rel_tol: float = 1e-9  #: |u| <= limit * (1 + tol): float round-off only

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise StudyError(f"tolerances.{f.name}: expected a number >= 0, got {v!r}")


#: (check name, score key, tolerance attribute): the error checks, in report order.
ERROR_CHECKS: tuple[tuple[str, str, str], ...] = (
    ("contact_offset", "contact_offset_m", "max_contact_offset_m"),
    ("hit_velocity_error", "hit_velocity_error_rad_s", "max_abs_hit_velocity_error_rad_s"),
    ("contact_time_error", "contact_time_error_s", "max_abs_contact_time_error_s"),
)


def serve_checks(score: dict[str, Any], tol: Tolerances) -> dict[str, tuple[bool, float]]:
    """Each check of one serve: name -> (passed, margin). A margin >= 0 passes; the error
    checks' margins are normalized by their tolerance (1 = perfect, 0 = at the limit)."""
    out: dict[str, tuple[bool, float]] = {}
    out["intercepted"] = (bool(score["intercepted"]), 1.0 if score["intercepted"] else -1.0)
    out["no_buffer"] = (not score["buffer_entered"], -1.0 if score["buffer_entered"] else 1.0)
    limit = float(score["drive_limit_v"])
    peak = float(score["peak_abs_u_v"])
    m = (limit * (1.0 + tol.drive_limit_rel_tol) - peak) / limit
    out["drive_bound"] = (m >= 0.0, m)
    for name, key, attr in ERROR_CHECKS:
        bound = getattr(tol, attr)
        v = score.get(key)
        if v is None or not math.isfinite(float(v)):
            out[name] = (False, -math.inf)
        else:
            m = (bound - abs(float(v))) / bound if bound > 0 else (0.0 if v == 0 else -math.inf)
            out[name] = (m >= 0.0, m)
    return out


# ---------------------------------------------------------------------------- controllers
CONTROLLER_KINDS = KINDS


def _preflight(spec: Any, factories: dict[str, Any]) -> None:
    """Each controller of the study serves once on the nominal twin before anything runs.

    A controller that can never serve (a file that does not load, a motion time longer than
    the drop) is refused up front instead of filling the study with error rows.
    """
    from badminton_twin.errors import user_error_types
    from badminton_twin.twin import ServeConfig, ServeRunner, Twin

    twin = Twin(scene_path=spec.scene)
    task = spec.task.build()
    runner = ServeRunner(twin, ServeConfig(task=task))
    for c in spec.controllers:
        if c.label in factories:
            continue
        try:
            runner.run(build_from_spec(c, twin, task))
        except user_error_types() as exc:
            raise StudyError(f"controllers.{c.label}: cannot serve on the nominal twin: {exc}") from None


# ---------------------------------------------------------------------------- the study
@dataclass(frozen=True)
class TaskSpec:
    start_angle_rad: float | None = None
    hit_angle_rad: float | None = None
    hit_velocity_rad_s: float | None = None

    def build(self) -> Any:
        from badminton_twin.twin import ServeTask

        kw = {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}
        return ServeTask(**kw)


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
    chunk_size: int = 50
    output_format: str = "csv"
    plot_x: str | None = None
    plot_y: str | None = None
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


_TOP_KEYS = {
    "name",
    "description",
    "sampling",
    "seed",
    "serves",
    "repeats",
    "chunk_size",
    "scene",
    "controllers",
    "parameters",
    "tolerances",
    "task",
    "output",
}


def _get(
    table: dict, key: str, where: str, types: tuple[type, ...], default: Any = None, required: bool = False
):
    if key not in table:
        if required:
            raise StudyError(f"{where}{key}: missing (required)")
        return default
    v = table[key]
    if isinstance(v, bool) and bool not in types:
        raise StudyError(f"{where}{key}: expected {_tname(types[0]())}, got a boolean")
    if not isinstance(v, types):
        raise StudyError(f"{where}{key}: expected {_tname(types[0]())}, got {_tname(v)}")
    return v


def _unknown(table: dict, allowed: Iterable[str], where: str) -> None:
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise StudyError(f"{where}{extra[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")


def parse_study(data: dict[str, Any], base_dir: Path, source_text: str = "") -> StudySpec:
    """Validate a study file's table strictly; every error names the key."""
    _unknown(data, _TOP_KEYS, "")
    name = _get(data, "name", "", (str,), required=True)
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name) or ".." in name:
        raise StudyError(
            f"name: {name!r} must be a plain file name (letters, digits, '_', '-', '.'): "
            "it names the result folder"
        )
    description = _get(data, "description", "", (str,), default="")
    sampling = _get(data, "sampling", "", (str,), default="random")
    if sampling not in ("grid", "random"):
        raise StudyError(f"sampling: {sampling!r} is not one of grid, random")
    seed = _get(data, "seed", "", (int,), default=0)
    if seed < 0:
        raise StudyError(f"seed: must be >= 0, got {seed}")
    if sampling == "random":
        if "repeats" in data:
            raise StudyError("repeats: only a grid study takes repeats (a random study takes serves)")
        serves = _get(data, "serves", "", (int,), required=True)
        if serves < 1:
            raise StudyError(f"serves: must be >= 1, got {serves}")
    else:
        if "serves" in data:
            raise StudyError("serves: a grid study runs every grid point `repeats` times; use repeats")
        serves = _get(data, "repeats", "", (int,), default=1)
        if serves < 1:
            raise StudyError(f"repeats: must be >= 1, got {serves}")
    chunk = _get(data, "chunk_size", "", (int,), default=50)
    if not 1 <= chunk <= 100_000:
        raise StudyError(f"chunk_size: must be in [1, 100000], got {chunk}")
    scene = _get(data, "scene", "", (str,))
    if scene is not None:
        scene = str((base_dir / scene).resolve())
        if not Path(scene).is_file():
            raise StudyError(f"scene: file not found: {scene}")

    raw_ctrl = _get(data, "controllers", "", (list,), required=True)
    if not raw_ctrl:
        raise StudyError("controllers: needs at least one controller")
    ctrls: list[ControllerSpec] = []
    for i, c in enumerate(raw_ctrl):
        where = f"controllers[{i}]."
        if isinstance(c, str):
            c = {"kind": c}
        if not isinstance(c, dict):
            raise StudyError(f"controllers[{i}]: expected a string or a table, got {_tname(c)}")
        _unknown(c, ("kind", "name", "file"), where)
        kind = _get(c, "kind", where, (str,), required=True)
        if kind not in CONTROLLER_KINDS:
            raise StudyError(f"{where}kind: {kind!r} is not one of {', '.join(CONTROLLER_KINDS)}")
        label = _get(c, "name", where, (str,), default=kind)
        if not label or any(ch in label for ch in ":/\\ ,\n"):
            raise StudyError(f"{where}name: {label!r} must be non-empty without spaces, ':', '/', ','")
        file = _get(c, "file", where, (str,))
        if kind in ("policy", "exported") and file is None:
            raise StudyError(f"{where}file: controller kind {kind!r} needs a file")
        if kind == "bangbang" and file is not None:
            raise StudyError(f"{where}file: controller kind 'bangbang' takes no file")
        if file is not None:
            file = str((base_dir / file).resolve())
            if not Path(file).exists():
                raise StudyError(f"{where}file: not found: {file}")
        ctrls.append(ControllerSpec(label, kind, file))
    labels = [c.label for c in ctrls]
    dup = {x for x in labels if labels.count(x) > 1}
    if dup:
        raise StudyError(f"controllers: duplicate name {sorted(dup)[0]!r} (give each a distinct `name`)")

    raw_par = _get(data, "parameters", "", (dict,), default={})
    _unknown(raw_par, PARAMETERS, "parameters.")
    params = []
    for pname, param in PARAMETERS.items():
        if pname in raw_par:
            params.append((pname, parse_distribution(f"parameters.{pname}", raw_par[pname], param, sampling)))
        else:
            params.append((pname, Fixed(param.nominal)))

    raw_tol = _get(data, "tolerances", "", (dict,), default={})
    tol_names = [f.name for f in fields(Tolerances)]
    _unknown(raw_tol, tol_names, "tolerances.")
    for k, v in raw_tol.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise StudyError(f"tolerances.{k}: expected a number >= 0, got {v!r}")
    tol = Tolerances(**{k: float(v) for k, v in raw_tol.items()})

    raw_task = _get(data, "task", "", (dict,), default={})
    task_names = [f.name for f in fields(TaskSpec)]
    _unknown(raw_task, task_names, "task.")
    for k, v in raw_task.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise StudyError(f"task.{k}: expected a finite number, got {v!r}")
    task = TaskSpec(**{k: float(v) for k, v in raw_task.items()})
    try:
        task.build()
    except ValueError as exc:
        raise StudyError(f"task: {exc}") from None

    raw_out = _get(data, "output", "", (dict,), default={})
    _unknown(raw_out, ("format", "plot_x", "plot_y"), "output.")
    fmt = _get(raw_out, "format", "output.", (str,), default="csv")
    if fmt not in ("csv", "parquet"):
        raise StudyError(f"output.format: {fmt!r} is not one of csv, parquet")
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise StudyError(
                "output.format: parquet needs pyarrow (pip install 'badminton-twin[parquet]')"
            ) from None
    spec = StudySpec(
        name=name,
        sampling=sampling,
        seed=seed,
        serves=serves,
        controllers=tuple(ctrls),
        parameters=tuple(params),
        tolerances=tol,
        task=task,
        scene=scene,
        chunk_size=chunk,
        output_format=fmt,
        description=description,
        source_text=source_text,
        fingerprint=_fingerprint(data, ctrls),
    )
    varied = spec.varied()
    px = _get(raw_out, "plot_x", "output.", (str,))
    py = _get(raw_out, "plot_y", "output.", (str,))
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
    if spec.n_serves > 10_000_000:
        raise StudyError(f"serves: the study has {spec.n_serves} serves; more than 10 million is refused")
    return replace(spec, plot_x=px, plot_y=py)


def _fingerprint(data: dict[str, Any], ctrls: Sequence[ControllerSpec]) -> str:
    settings = {k: v for k, v in data.items() if k not in ("description", "output")}
    files = {}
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


def load_study(path: str | Path) -> StudySpec:
    """Read and validate a study file; StudyError (naming the key) for any problem."""
    path = Path(path)
    if not path.is_file():
        raise StudyError(f"study file not found: {path}")
    text = path.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: not valid TOML: {exc}") from None
    return parse_study(data, path.resolve().parent, text)


# ---------------------------------------------------------------------------- jobs
@dataclass(frozen=True)
class ServeJob:
    """One serve to run: scenario ``index`` of the study (its parameters), one controller."""

    index: int
    controller: str
    params: tuple[tuple[str, float | int | str], ...]
    seed: int  #: the study seed; the noise comes from SeedSequence(seed, spawn_key=(index, 1))

    @property
    def serve_id(self) -> str:
        return f"{self.index}:{self.controller}"


def scenario_generator(seed: int, index: int, stream: int) -> np.random.Generator:
    """Stream 0: the scenario's parameter draws; stream 1: its sensor noise."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, stream)))


def scenarios(spec: StudySpec) -> list[dict[str, float | int | str]]:
    """Every scenario's parameter values, in order (grid: last parameter fastest)."""
    out: list[dict[str, float | int | str]] = []
    if spec.sampling == "random":
        for i in range(spec.serves):
            rng = scenario_generator(spec.seed, i, 0)
            out.append({n: draw(d, PARAMETERS[n], rng) for n, d in spec.parameters})
        return out
    names = [n for n, _ in spec.parameters]
    axes = [grid_values(d, PARAMETERS[n]) for n, d in spec.parameters]
    for combo in _product(axes):
        point = dict(zip(names, combo, strict=True))
        out.extend(dict(point) for _ in range(spec.serves))
    return out


def _product(axes: list[list[Any]]) -> Iterable[tuple[Any, ...]]:
    import itertools

    return itertools.product(*axes)


def make_jobs(spec: StudySpec) -> list[ServeJob]:
    """Scenario-major: each scenario with every controller."""
    jobs = []
    for i, sc in enumerate(scenarios(spec)):
        items = tuple(sc.items())
        for c in spec.controllers:
            jobs.append(ServeJob(i, c.label, items, spec.seed))
    return jobs


# ---------------------------------------------------------------------------- running one serve
#: A factory for a controller not nameable in a file (tests, scripts): (nominal twin, task) -> Controller.
ControllerFactory = Callable[[Any, Any], Any]


@dataclass(frozen=True)
class RunContext:
    """What a worker needs besides the jobs (picklable, shipped with every chunk)."""

    controllers: tuple[ControllerSpec, ...]
    task: TaskSpec
    tolerances: Tolerances
    scene: str | None = None
    factories: tuple[tuple[str, ControllerFactory], ...] = ()  #: label -> factory (Python API only)


class _WorkerState:
    """Per process (per thread for threaded dask workers): the base model, the nominal
    twin and the controllers built on it, and a small cache of mismatched twins."""

    def __init__(self, ctx: RunContext, reuse: _WorkerState | None = None) -> None:
        from badminton_twin.twin import Twin
        from badminton_twin.twin.model import load_model

        self.ctx = ctx
        self.base_model = load_model(ctx.scene)
        self.task = ctx.task.build()
        self.nominal = Twin(_copy(self.base_model))
        self.controllers: dict[str, Any] = {}
        self.controller_errors: dict[str, str] = {}
        factories = dict(ctx.factories)
        if reuse is not None and reuse.ctx == ctx:  # the same controllers, a fresh twin
            self.controllers = dict(reuse.controllers)
            self.controller_errors = dict(reuse.controller_errors)
        for c in ctx.controllers:
            if c.label in self.controllers or c.label in self.controller_errors:
                continue
            try:
                if c.label in factories:
                    self.controllers[c.label] = factories[c.label](self.nominal, self.task)
                else:
                    self.controllers[c.label] = build_from_spec(c, self.nominal, self.task)
            except Exception as exc:  # recorded in every row of this controller
                self.controller_errors[c.label] = _one_line(exc)
        # One twin for every mismatch: its model's varied arrays are restored to the base
        # values and scaled again per serve (what Twin(variation=...) does to a fresh copy,
        # without reloading). T_drop is the nominal one, as the robot's scheduler knows it.
        self.twin = Twin(_copy(self.base_model))
        self._runner: Any = None
        self._base = {name: getattr(self.twin.model, name).copy() for name in _VARIED_ARRAYS}
        self._vkey: tuple[float, ...] | None = None

    def runner(self, params: dict[str, Any]) -> Any:
        from badminton_twin.twin import EncoderConfig, ModelVariation, ServeConfig, ServeRunner

        vkey = tuple(float(params[k]) for k in _VARIATION_KEYS)
        if vkey != self._vkey:
            model = self.twin.model
            for name, base in self._base.items():
                np.copyto(getattr(model, name), base)
            self._vkey = None
            ModelVariation(**dict(zip(_VARIATION_KEYS, vkey, strict=True))).apply(model)
            self._vkey = vkey
        counts = int(params["encoder_counts_per_rev"])
        config = ServeConfig(
            task=self.task,
            release_sensor_latency_s=NOMINAL_SENSOR_LATENCY_S + float(params["sensor_latency_error_s"]),
            assumed_sensor_latency_s=NOMINAL_SENSOR_LATENCY_S,
            start_delay_s=float(params["start_delay_s"]),
            drive_delay_s=float(params["drive_delay_s"]),
            release_offset_m=(
                float(params["release_offset_x_m"]),
                float(params["release_offset_y_m"]),
                float(params["release_offset_z_m"]),
            ),
            encoder=EncoderConfig(
                counts_per_rev=counts if counts > 0 else None,
                angle_noise_std_rad=float(params["angle_noise_std_rad"]),
                velocity_noise_std_rad_s=float(params["velocity_noise_std_rad_s"]),
                velocity_estimator=str(params["velocity_estimator"]),
            ),
        )
        if self._runner is None:
            self._runner = ServeRunner(self.twin, config)
        else:
            self._runner.config = config
        return self._runner


def _copy(model: Any) -> Any:
    import copy

    return copy.deepcopy(model)


_local = threading.local()


def _state(ctx: RunContext) -> _WorkerState:
    st = getattr(_local, "state", None)
    if st is None or st.ctx != ctx:
        st = _WorkerState(ctx)
        _local.state = st
    return st


def _one_line(exc: BaseException) -> str:
    msg = " ".join(str(exc).split()) or type(exc).__name__
    return f"{type(exc).__name__}: {msg}"[:300]


#: Columns every row has before the parameters and the scores.
ID_COLUMNS = ("serve_id", "scenario", "controller", "seed", "status", "error", "success")
#: Score keys (ServeScore) that are not scalar and are flattened or dropped.
_SCORE_SKIP = ("controller", "shuttle_velocity_after_hit_m_s", "mujoco_warnings")


def score_columns() -> list[str]:
    from badminton_twin.twin import ServeScore

    cols = [f.name for f in fields(ServeScore) if f.name not in _SCORE_SKIP]
    cols += [
        "shuttle_vx_after_hit_m_s",
        "shuttle_vy_after_hit_m_s",
        "shuttle_vz_after_hit_m_s",
        "mujoco_warnings",
    ]
    cols += [
        f"check_{name}" for name in ("intercepted", "no_buffer", "drive_bound", *(c[0] for c in ERROR_CHECKS))
    ]
    cols += ["min_margin"]  #: smallest normalized margin of the error checks (None: no contact)
    return cols


def columns() -> list[str]:
    return [*ID_COLUMNS, *PARAMETERS, *score_columns()]


def _blank_row(job: ServeJob) -> dict[str, Any]:
    row: dict[str, Any] = {c: None for c in columns()}
    row.update(serve_id=job.serve_id, scenario=job.index, controller=job.controller, seed=job.seed)
    row.update(dict(job.params))
    row["success"] = False
    return row


def run_serve(state: _WorkerState, job: ServeJob, keep_result: bool = False) -> tuple[dict[str, Any], Any]:
    """One serve -> (row, ServeResult or None). Never raises for a failing serve: a
    TwinError (bad value, non-finite voltage) is status "error", any other exception
    "crash", a score with NaN/inf "nonfinite"; the row still has every parameter."""
    params = dict(job.params)
    row = _blank_row(job)
    result = None
    try:
        from badminton_twin.twin import TwinError

        if job.controller in state.controller_errors:
            raise TwinError(f"controller could not be built: {state.controller_errors[job.controller]}")
        controller = state.controllers[job.controller]
        runner = state.runner(params)
        result = runner.run(controller, scenario_generator(job.seed, job.index, 1))
        score = result.score.to_dict()
    except Exception as exc:
        from badminton_twin.twin import TwinError

        row["status"] = "error" if isinstance(exc, TwinError) else "crash"
        row["error"] = _one_line(exc)
        return row, None
    for k, v in score.items():
        if k not in _SCORE_SKIP:
            row[k] = v
    sv = score["shuttle_velocity_after_hit_m_s"]
    if sv is not None:
        row["shuttle_vx_after_hit_m_s"], row["shuttle_vy_after_hit_m_s"], row["shuttle_vz_after_hit_m_s"] = sv
    row["mujoco_warnings"] = ";".join(f"{k}={v}" for k, v in sorted(score["mujoco_warnings"].items())) or None
    bad = [k for k, v in row.items() if isinstance(v, float) and not math.isfinite(v)]
    if bad:
        row["status"] = "nonfinite"
        row["error"] = f"non-finite score: {', '.join(bad[:5])}"
        for k in bad:
            row[k] = None  # keep the files strict JSON / plain CSV
        return row, (result if keep_result else None)
    checks = serve_checks(score, state.ctx.tolerances)
    for name, (ok, _m) in checks.items():
        row[f"check_{name}"] = ok
    margins = [checks[name][1] for name, _k, _a in ERROR_CHECKS]
    row["min_margin"] = float(min(margins)) if all(math.isfinite(m) for m in margins) else None
    # the drive bound is a safety check of its own (a command beyond the limit is clipped by
    # the drive, the serve itself may still be good): validation requires it separately
    row["success"] = all(ok for name, (ok, _m) in checks.items() if name != "drive_bound")
    row["status"] = "ok"
    if score["mujoco_warnings"]:
        row["status"] = "warning"
        row["error"] = f"MuJoCo warnings: {row['mujoco_warnings']}"
        row["success"] = False
    return row, (result if keep_result else None)


def run_chunk(ctx: RunContext, jobs: Sequence[ServeJob]) -> list[dict[str, Any]]:
    """Run a chunk of serves in this process (the unit the backends schedule)."""
    state = _state(ctx)
    return [run_serve(state, j)[0] for j in jobs]


def preflight(ctx: RunContext) -> _WorkerState:
    """Build the twin and every controller here once, so bad input fails before anything runs.

    The state is kept for this thread: serves run in this process reuse it, and forked
    pool workers inherit it instead of building the controllers again (a plan without a
    file is planned once, not once per worker)."""
    state = _WorkerState(ctx)
    for label, msg in state.controller_errors.items():
        raise StudyError(f"controller {label}: {msg}")
    _local.state = state
    return state


def rerun_serve(ctx: RunContext, job: ServeJob) -> tuple[dict[str, Any], Any, Any]:
    """Run one serve again here, keeping its trace: (row, ServeResult, the twin it ran on)."""
    state = _WorkerState(ctx, reuse=getattr(_local, "state", None))
    row, result = run_serve(state, job, keep_result=True)
    twin = state.runner(dict(job.params)).twin
    return row, result, twin


# ---------------------------------------------------------------------------- execution
def _chunks(jobs: Sequence[ServeJob], size: int) -> list[list[ServeJob]]:
    return [list(jobs[i : i + size]) for i in range(0, len(jobs), size)]


def _mp_context() -> Any:
    import multiprocessing as mp

    return mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context("spawn")


def execute(
    ctx: RunContext,
    chunks: dict[int, list[ServeJob]],
    *,
    workers: int = 1,
    backend: str = "local",
    scheduler: str | None = None,
    on_chunk: Callable[[int, list[dict[str, Any]]], None],
    progress: bool = True,
    desc: str = "serves",
    in_process: bool | None = None,
) -> None:
    """Run ``chunks`` (chunk id -> jobs) on the backend; ``on_chunk(id, rows)`` as each ends.

    local, workers == 1: in this process (``in_process=False``: a one-process pool);
    local, workers > 1: a process pool;
    dask: a distributed Client on ``scheduler`` (an address), or a LocalCluster of
    ``workers`` single-threaded worker processes when no address is given.
    """
    from tqdm import tqdm

    total = sum(len(c) for c in chunks.values())
    bar = tqdm(
        total=total, desc=desc, unit="serve", disable=not progress, dynamic_ncols=True, mininterval=0.5
    )
    try:
        if in_process is None:
            in_process = workers <= 1
        if backend == "local" and in_process:
            for cid, jobs in chunks.items():
                on_chunk(cid, run_chunk(ctx, jobs))
                bar.update(len(jobs))
        elif backend == "local":
            from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
            from concurrent.futures.process import BrokenProcessPool

            left = dict(chunks)
            try:
                with ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context()) as pool:
                    pending = {pool.submit(run_chunk, ctx, jobs): cid for cid, jobs in chunks.items()}
                    try:
                        while pending:
                            done, _ = wait(pending, return_when=FIRST_COMPLETED)
                            for fut in done:
                                cid = pending.pop(fut)
                                rows = fut.result()
                                on_chunk(cid, rows)
                                left.pop(cid)
                                bar.update(len(rows))
                    except BaseException:
                        for fut in pending:
                            fut.cancel()
                        raise
            except BrokenProcessPool:
                # a serve killed its worker process (a crash below Python): run what is left
                # one chunk at a time, and a chunk that kills its process one serve at a time
                for cid, jobs in left.items():
                    rows = _run_guarded(ctx, jobs)
                    on_chunk(cid, rows)
                    bar.update(len(rows))
        elif backend == "dask":
            _execute_dask(ctx, chunks, workers, scheduler, on_chunk, bar)
        elif backend == "ray":
            raise StudyError("--backend ray is not available in this build; use --backend dask (or local)")
        else:
            raise StudyError(f"--backend: {backend!r} is not one of local, dask")
    finally:
        bar.close()


def _run_guarded(ctx: RunContext, jobs: Sequence[ServeJob]) -> list[dict[str, Any]]:
    """``jobs`` in a fresh process; if it dies, each serve in its own, recording the killers."""
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    def one_process(js: Sequence[ServeJob]) -> list[dict[str, Any]]:
        with ProcessPoolExecutor(max_workers=1, mp_context=_mp_context()) as pool:
            return pool.submit(run_chunk, ctx, list(js)).result()

    try:
        return one_process(jobs)
    except BrokenProcessPool:
        pass
    rows = []
    for j in jobs:
        try:
            rows.extend(one_process([j]))
        except BrokenProcessPool:
            row = _blank_row(j)
            row.update(
                status="crash", error="the worker process died during this serve (a crash below Python)"
            )
            rows.append(row)
    return rows


def _execute_dask(ctx, chunks, workers, scheduler, on_chunk, bar) -> None:
    try:
        from distributed import Client, KilledWorker, LocalCluster, as_completed
    except ImportError:
        raise StudyError(
            "--backend dask needs dask.distributed (pip install 'badminton-twin[dask]')"
        ) from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=max(1, workers), threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise StudyError(f"--scheduler: cannot reach the dask scheduler at {scheduler}: {exc}") from None
    try:
        futures = {client.submit(run_chunk, ctx, jobs, pure=False): cid for cid, jobs in chunks.items()}
        for fut in as_completed(futures):
            try:
                rows = fut.result()
            except KilledWorker:  # a serve killed the workers it ran on: isolate it here
                rows = _run_guarded(ctx, chunks[futures[fut]])
            on_chunk(futures[fut], rows)
            bar.update(len(rows))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_jobs(
    ctx: RunContext,
    jobs: Sequence[ServeJob],
    *,
    workers: int = 1,
    backend: str = "local",
    scheduler: str | None = None,
    chunk_size: int = 25,
    progress: bool = True,
    desc: str = "serves",
) -> list[dict[str, Any]]:
    """Run ``jobs`` and return their rows in job order (in memory, no checkpoint)."""
    chunks = dict(enumerate(_chunks(jobs, chunk_size)))
    got: dict[int, list[dict[str, Any]]] = {}
    execute(
        ctx,
        chunks,
        workers=workers,
        backend=backend,
        scheduler=scheduler,
        on_chunk=lambda cid, rows: got.__setitem__(cid, rows),
        progress=progress,
        desc=desc,
    )
    return [r for cid in sorted(got) for r in got[cid]]


# ---------------------------------------------------------------------------- checkpointed study
@dataclass
class StudyRun:
    out_dir: Path
    rows_path: Path
    n_serves: int  #: serves in the study
    n_run: int  #: serves run by this invocation
    n_skipped: int  #: serves already done (resume)
    elapsed_s: float
    figures: list[Path]

    @property
    def serves_per_s(self) -> float:
        return self.n_run / self.elapsed_s if self.elapsed_s > 0 else float("nan")


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _part_path(out_dir: Path, cid: int) -> Path:
    return out_dir / "parts" / f"part-{cid:06d}.json"


def read_parts(out_dir: Path) -> dict[int, list[dict[str, Any]]]:
    """The finished chunks in ``out_dir/parts`` (a part exists only once complete)."""
    parts = {}
    pdir = Path(out_dir) / "parts"
    if pdir.is_dir():
        for p in sorted(pdir.glob("part-*.json")):
            try:
                parts[int(p.stem.split("-")[1])] = json.loads(p.read_text(encoding="utf-8"))["rows"]
            except (ValueError, KeyError, json.JSONDecodeError):
                continue  # unreadable part: its serves are run again
    return parts


def run_study(
    spec: StudySpec,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    backend: str = "local",
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
    figures: bool = True,
    factories: dict[str, ControllerFactory] | None = None,
    max_chunks: int | None = None,
    in_process: bool | None = None,
) -> StudyRun:
    """Run (or resume) a study into ``out_dir``; returns what was run and where the rows are.

    ``out_dir`` gets ``manifest.json``, ``study.toml`` (the file as read), ``parts/``
    (one JSON file per finished chunk, written atomically), the combined
    ``serves.csv`` / ``serves.parquet`` and the figures. ``max_chunks`` stops after that
    many chunks (as an interruption would; for tests and staged runs).
    """
    import time

    out = Path(out_dir)
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 1:
        raise StudyError(f"--workers: must be >= 1, got {workers}")
    if backend not in ("local", "dask", "ray"):
        raise StudyError(f"--backend: {backend!r} is not one of local, ray, dask")
    if backend == "ray":
        raise StudyError("--backend ray is not available in this build; use --backend dask (or local)")
    if backend == "dask":
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise StudyError(
                "--backend dask needs dask.distributed (pip install 'badminton-twin[dask]')"
            ) from None
    factories = dict(factories or {})
    unknown = sorted(set(factories) - {c.label for c in spec.controllers})
    if unknown:
        raise StudyError(f"factory for {unknown[0]!r}, which is not a controller of the study")
    _preflight(spec, factories)
    jobs = make_jobs(spec)
    all_chunks = dict(enumerate(_chunks(jobs, spec.chunk_size)))
    manifest = {
        "format": "badminton-study/1",
        "study": spec.name,
        "digest": spec.digest(),
        "n_serves": len(jobs),
        "chunk_size": spec.chunk_size,
        "n_chunks": len(all_chunks),
        "columns": columns(),
    }
    mpath = out / "manifest.json"
    done: dict[int, list[dict[str, Any]]] = {}
    if mpath.exists() and read_parts(out):  # a manifest without finished serves is overwritten
        try:
            old = json.loads(mpath.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            raise StudyError(f"{mpath}: unreadable manifest; use another --out") from None
        if not resume:
            raise StudyError(
                f"{out} already holds study results: pass --resume to continue, or another --out"
            )
        if old.get("digest") != manifest["digest"] or old.get("chunk_size") != spec.chunk_size:
            raise StudyError(f"{out} holds the results of a different study file; use another --out")
        done = {cid: rows for cid, rows in read_parts(out).items() if cid in all_chunks}
    ctx = RunContext(spec.controllers, spec.task, spec.tolerances, spec.scene, tuple(factories.items()))
    preflight(ctx)
    (out / "parts").mkdir(parents=True, exist_ok=True)
    _atomic_write(mpath, json.dumps(manifest, indent=1))
    _atomic_write(out / "study.toml", spec.source_text)

    todo = {cid: j for cid, j in all_chunks.items() if cid not in done}
    if max_chunks is not None:
        todo = dict(list(todo.items())[:max_chunks])
    n_skipped = sum(len(all_chunks[c]) for c in done)

    def on_chunk(cid: int, rows: list[dict[str, Any]]) -> None:
        _atomic_write(_part_path(out, cid), json.dumps({"chunk": cid, "rows": rows}))
        done[cid] = rows

    t0 = time.perf_counter()
    n_before = len(done)
    execute(
        ctx,
        todo,
        workers=workers,
        backend=backend,
        scheduler=scheduler,
        on_chunk=on_chunk,
        progress=progress,
        desc=spec.name,
        in_process=in_process,
    )
    elapsed = time.perf_counter() - t0
    n_run = sum(len(all_chunks[c]) for c in done) - n_skipped
    assert len(done) - n_before == len(todo)
    rows_path = out / f"serves.{spec.output_format}"
    figs: list[Path] = []
    if len(done) == len(all_chunks):
        rows = [r for cid in sorted(done) for r in done[cid]]
        write_rows(rows_path, rows)
        if figures:
            from badminton_twin.figures_study import plot_study

            figs = plot_study(rows, out, spec)
    return StudyRun(out, rows_path, len(jobs), n_run, n_skipped, elapsed, figs)


# ---------------------------------------------------------------------------- output
def write_rows(path: Path, rows: list[dict[str, Any]]) -> Path:
    """All rows to one CSV or Parquet file (by suffix), atomically."""
    cols = columns()
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in rows], schema=_arrow_schema(pa))
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        pq.write_table(table, tmp)
        os.replace(tmp, path)
        return path
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r.get(c) is None else _csv_value(r.get(c))) for c in cols})
    _atomic_write(path, buf.getvalue())
    return path


def _csv_value(v: Any) -> Any:
    return repr(v) if isinstance(v, float) else v


def _column_kinds() -> dict[str, type]:
    from badminton_twin.twin import ServeScore

    kinds: dict[str, type] = {
        "serve_id": str,
        "scenario": int,
        "controller": str,
        "seed": int,
        "status": str,
        "error": str,
        "success": bool,
        "mujoco_warnings": str,
    }
    for name, p in PARAMETERS.items():
        kinds[name] = p.kind
    for f in fields(ServeScore):
        if f.name in _SCORE_SKIP:
            continue
        t = str(f.type)
        kinds[f.name] = (
            bool
            if t.startswith("bool")
            else int
            if t.startswith("int")
            else str
            if t.startswith("str")
            else float
        )
    for c in columns():
        if c.startswith("check_"):
            kinds[c] = bool
        kinds.setdefault(c, float)
    return kinds


def _arrow_schema(pa: Any) -> Any:
    m = {str: pa.string(), int: pa.int64(), float: pa.float64(), bool: pa.bool_()}
    kinds = _column_kinds()
    return pa.schema([(c, m[kinds[c]]) for c in columns()])


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a study's CSV or Parquet file, typed (None for empty cells)."""
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pylist()
    kinds = _column_kinds()
    out = []
    with open(path, newline="", encoding="utf-8") as fh:
        for raw in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for k, v in raw.items():
                kind = kinds.get(k, str)
                if v == "":
                    row[k] = None
                elif kind is bool:
                    row[k] = v == "True"
                elif kind is int:
                    row[k] = int(v)
                elif kind is float:
                    row[k] = float(v)
                else:
                    row[k] = v
            out.append(row)
    return out


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (``(nan, nan)`` when n = 0)."""
    from scipy.stats import norm

    if n <= 0:
        return (float("nan"), float("nan"))
    z = float(norm.ppf(0.5 + confidence / 2.0))
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))

"""The structure of a study file as pydantic models: the keys, their TOML types, which are
required, the choices. :func:`check_structure` applies them and turns pydantic's first error
into the project's one line (``controllers[0].kind: expected a string, got an integer``);
the domain checks (ranges, files, names, parameter values) stay in :mod:`.schema`.
:func:`json_schema` is what ``badminton study --schema`` prints, for editors to check
study files against.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError

from badminton_twin.controllers import all_options, kinds
from badminton_twin.study.criteria import Tolerances
from badminton_twin.study.errors import StudyError, type_name
from badminton_twin.study.parameters import PARAMETERS
from badminton_twin.study.task import TaskSpec

_STRICT = ConfigDict(strict=True, extra="forbid")
#: A parameter's entry (checked by parameters.parse_distribution): its JSON Schema.
_DISTRIBUTION = {
    "anyOf": [
        {"type": ["number", "string"], "description": "a fixed value"},
        {"type": "object", "required": ["values"], "properties": {"values": {"type": "array"}}},
        {
            "type": "object",
            "required": ["min", "max"],
            "properties": {"min": {"type": "number"}, "max": {"type": "number"}, "num": {"type": "integer"}},
        },
        {
            "type": "object",
            "required": ["mean", "std"],
            "properties": {"mean": {"type": "number"}, "std": {"type": "number"}},
        },
    ]
}


def _table(properties: dict[str, Any], doc: str) -> Any:
    """A table that its own parser checks (the domain's messages); its keys in the schema."""
    extra = {"properties": properties, "additionalProperties": False}
    return Field(default_factory=dict, description=doc, json_schema_extra=extra)


class ControllerTable(BaseModel):
    """A ``[[controllers]]`` table (a plain string is its ``kind``). Its options are the
    kinds' rows (controllers/registry.py): checked by the registry, listed by the schema."""

    model_config = ConfigDict(strict=True, extra="allow")
    kind: str = Field(description="a registered controller kind")
    name: str | None = Field(None, description="its label in the rows (default: the kind)")
    file: str | None = Field(
        None, description="the kind's file (plan, policy, export folder), relative to the study"
    )


class OutputTable(BaseModel):
    """The ``[output]`` table: how the rows are written and summarized (not what they hold)."""

    model_config = _STRICT
    format: Literal["csv", "parquet"] = "csv"
    plot_x: str | None = Field(None, description="a varied parameter: the figures' x axis")
    plot_y: str | None = Field(None, description="a varied parameter: the figures' y axis (grid)")
    criterion: Literal["interception", "legal_serve"] = Field(
        "interception", description="what the study asks, which its summary leads with"
    )


def _kind_table(v: Any) -> Any:
    return {"kind": v} if isinstance(v, str) else v


#: A controller: its kind, or a table.
Controller = Annotated[
    ControllerTable, BeforeValidator(_kind_table, json_schema_input_type=str | ControllerTable)
]


class StudyFile(BaseModel):
    """A study file (TOML): see studies/*.toml."""

    model_config = _STRICT
    name: str = Field(description="a plain file name: it names the result folder")
    description: str = ""
    sampling: Literal["grid", "random"] = "random"
    seed: int = Field(0, description="seed of every draw, >= 0")
    serves: int | None = Field(None, description="random: scenarios drawn (required)")
    repeats: int | None = Field(None, description="grid: serves per grid point (default 1)")
    chunk_size: int = Field(50, description="serves per checkpointed part, in [1, 100000]")
    scene: str | None = Field(None, description="MJCF scene instead of the default twin")
    calibration: str | None = Field(
        None,
        description="calibration file (badminton calibrate --out), relative to the study file: every "
        "serve runs on the calibrated twin (its factors and dead time)",
    )
    controllers: list[Controller] = Field(description="at least one; distinct names")
    parameters: dict[str, Any] = _table(
        {name: {**_DISTRIBUTION, "description": p.doc} for name, p in PARAMETERS.items()},
        "what varies (a fixed value, values, min/max[/num] or mean/std); the rest is nominal",
    )
    tolerances: dict[str, Any] = _table(
        {n: {"type": "number", "minimum": 0} for n in sorted(Tolerances.__dataclass_fields__)},
        "when a serve counts as a success",
    )
    task: dict[str, Any] = _table(
        {n: {"type": "number"} for n in sorted(TaskSpec.__dataclass_fields__)},
        "the start and the hit target",
    )
    output: OutputTable = Field(default_factory=OutputTable)


_ORDER = list(StudyFile.model_fields)
#: pydantic's error type -> a value of the type the key expected (its name: errors.type_name).
_EXPECTED = {
    "string_type": "",
    "int_type": 0,
    "float_type": 0.0,
    "list_type": [],
    "dict_type": {},
    "model_type": {},
}


def structure_errors(data: dict[str, Any]) -> list[Any]:
    """pydantic's errors for ``data``, in the order the keys are read (unknown keys first)."""
    try:
        StudyFile.model_validate(data)
    except ValidationError as exc:
        # a missing controllers list is the domain's to report, in its place (after name, serves)
        return sorted(
            (
                e
                for e in exc.errors(include_url=False)
                if e["loc"] != ("controllers",) or e["type"] != "missing"
            ),
            key=_rank,
        )
    return []


def raise_first(errors: list[Any], *keys: str) -> None:
    """StudyError (one line, naming the key) for the first of ``errors`` about ``keys`` (none
    given: about unknown top-level keys), so structure and domain are reported key by key."""
    for e in errors:
        top = e["loc"][0] if e["loc"] else None
        if top in keys or (not keys and top not in _ORDER):
            raise StudyError(_message(e))


def _rank(err: Any) -> tuple[int, int]:
    loc = err["loc"]
    top = _ORDER.index(loc[0]) if loc and loc[0] in _ORDER else -1  # unknown top keys first
    return (top, 0 if err["type"] == "extra_forbidden" else 1)


def _where(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _message(err: Any) -> str:
    loc, kind, value = tuple(err["loc"]), err["type"], err.get("input")
    where = _where(loc)
    if kind == "missing":
        return f"{where}: missing (required)"
    if kind == "extra_forbidden":
        return f"{where}: unknown key (allowed: {', '.join(sorted(_allowed(loc[:-1])))})"
    if kind == "literal_error":
        choices = re.findall(r"'([^']*)'", str(err.get("ctx", {}).get("expected", "")))
        if isinstance(value, str):
            return f"{where}: {value!r} is not one of {', '.join(choices)}"
        kind = "string_type"
    if kind in ("model_type", "dict_type") and len(loc) == 2 and loc[0] == "controllers":
        return f"{where}: expected a string or a table, got {type_name(value)}"
    if kind in _EXPECTED:
        return f"{where}: expected {type_name(_EXPECTED[kind])}, got {type_name(value)}"
    return f"{where}: {err['msg']}"  # pragma: no cover - a type the models do not use


def _allowed(loc: tuple[Any, ...]) -> list[str]:
    model = (
        {"controllers": ControllerTable, "output": OutputTable}.get(loc[0], StudyFile) if loc else StudyFile
    )
    return list(model.model_fields)


_JSON_TYPES = {"float": "number", "int": "integer", "bool": "boolean", "str": "string"}


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a study file (TOML read as JSON), for editors; the controller kinds
    and their options are those registered now."""
    schema = StudyFile.model_json_schema()
    table = schema["$defs"]["ControllerTable"]
    table["properties"]["kind"]["enum"] = list(kinds())
    for name, (opt, takers) in all_options().items():
        prop: dict[str, Any] = {
            "type": _JSON_TYPES[opt.type],
            "description": f"{opt.doc} (kinds: {', '.join(takers)})",
        }
        if opt.choices:
            prop["enum"] = list(opt.choices)
        table["properties"][name] = prop
    table["additionalProperties"] = False
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "badminton-twin study file"
    return schema

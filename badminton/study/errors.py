"""The study engine's error: a bad study file, validation settings file or study request."""

from __future__ import annotations

from dataclasses import fields
from typing import Any


class StudyError(ValueError):
    """Bad study file or study request: the message names the key and why."""


def type_name(value: Any) -> str:
    """How an error message names the TOML type of ``value`` ("an integer", "a table", ...)."""
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)


def check_table(raw: Any, where: str, schema: type) -> dict[str, Any]:
    """``raw`` as the TOML table ``[where]`` whose keys are the fields of the dataclass ``schema``:
    not a table, or an unknown key, is refused naming the key and the allowed ones."""
    if not isinstance(raw, dict):
        raise StudyError(f"{where}: expected a table")
    names = sorted(f.name for f in fields(schema))
    extra = sorted(set(raw) - set(names))
    if extra:
        raise StudyError(f"{where}.{extra[0]}: unknown key (allowed: {', '.join(names)})")
    return raw

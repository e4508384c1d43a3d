"""The study engine's error: a bad study file, validation settings file or study request."""

from __future__ import annotations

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

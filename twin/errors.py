"""The one exception type the twin raises for bad input.

Every user-facing entry point (CLI, environment constructor, scenario builders) turns a
wrong argument, a missing or malformed file, or a non-finite value into a
:class:`TwinError` with a one-line message naming the problem; the CLI prints it and
exits with status 2.
"""

from __future__ import annotations

import math
from collections.abc import Iterable


class TwinError(ValueError):
    """Bad input to the twin: the message names the offending value and why."""


class TwinWarning(UserWarning):
    """Something the user should know that does not stop the work (a file made on a twin of
    other physics, ...). Raised with :func:`warnings.warn`; the CLI prints it as one line
    ``badminton: warning: ...``."""


def require_finite(name: str, value: float, error: type[ValueError] = TwinError) -> float:
    """Return ``value`` as a float, or raise ``error`` if it is not a finite number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise error(f"{name} must be finite, got {v}")
    return v


def require_non_negative(name: str, value: float, error: type[ValueError] = TwinError) -> float:
    v = require_finite(name, value, error)
    if v < 0.0:
        raise error(f"{name} must be >= 0, got {v}")
    return v


def require_positive(name: str, value: float, error: type[ValueError] = TwinError) -> float:
    v = require_finite(name, value, error)
    if v <= 0.0:
        raise error(f"{name} must be > 0, got {v}")
    return v


def require_all_finite(name: str, values: Iterable[float]) -> None:
    for i, v in enumerate(values):
        if not math.isfinite(float(v)):
            raise TwinError(f"{name}[{i}] must be finite, got {v}")

"""The one exception type the control package raises for bad input."""

from __future__ import annotations

import numpy as np

from badminton_twin.twin import errors as twin_errors


class ControlError(ValueError):
    """Bad input to identification or planning: the message names the value and why."""


def require_finite(name: str, value: float) -> float:
    """``value`` as a float, or ControlError if it is not a finite number."""
    return twin_errors.require_finite(name, value, ControlError)


def require_positive(name: str, value: float) -> float:
    """``value`` as a float, or ControlError if it is not a finite number > 0."""
    return twin_errors.require_positive(name, value, ControlError)


def require_finite_array(name: str, value: object, ndim: int | None = None) -> np.ndarray:
    """``value`` as a float array of finite numbers (and ``ndim`` dimensions), or ControlError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ControlError(f"{name} must be an array of numbers (lists of rows)") from None
    if ndim is not None and arr.ndim != ndim:
        raise ControlError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ControlError(f"{name} holds non-finite values")
    return arr

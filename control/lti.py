"""The continuous-time LTI model of the hit axis, and its JSON model file.

The model is ``xdot = A x + B u``, ``(q, qdot) = C x + D u`` (eqs. 3d-3e): one input (the
drive voltage u, V) and two outputs, the hit angle q (rad) and its rate qdot (rad/s).
The file format is documented in ``docs/model_format.md``; in short, a JSON object with
the top-level keys ``"A"``, ``"B"``, ``"C"``, ``"D"`` (lists of rows, SI units, time in
seconds) and optional metadata (input, outputs, fit, experiment, frf). Identification on
the twin writes such a file; a model identified on hardware in the same format plans the
same way.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.atomic import JsonFileError, read_json, write_text_atomic
from badminton_twin.control.errors import ControlError, require_finite_array

FORMAT_NAME = "badminton-twin/lti-model"
FORMAT_VERSION = 1
OUTPUT_NAMES = ("q", "qdot")
OUTPUT_UNITS = ("rad", "rad/s")
MAX_STATES = 64
MAX_MODEL_FILE_BYTES = 64 * 1024 * 1024


@dataclass(frozen=True)
class FrictionTerms:
    """The optional ``"friction"`` block: bearing friction in drive volts.

    Holding the axis at constant velocity v takes ``u = coulomb_v sign(v) + viscous_v_s_rad v``.
    ``frf_model`` is (A, B, C, D) as the FRF fit gave them, before the friction pole was
    replaced by the viscous one (``None`` when the file does not record it).
    """

    coulomb_v: float
    viscous_v_s_rad: float | None = None
    coulomb_std_v: float | None = None
    viscous_std_v_s_rad: float | None = None
    details: dict[str, Any] = field(default_factory=dict)  #: method, data, pole correction
    frf_model: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.coulomb_v, (int, float)) and math.isfinite(self.coulomb_v)):
            raise ControlError("friction coulomb_v must be a finite number (V)")
        if self.coulomb_v < 0.0:
            raise ControlError(f"friction coulomb_v must be >= 0 V, got {self.coulomb_v}")
        for name in ("viscous_v_s_rad", "coulomb_std_v", "viscous_std_v_s_rad"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ControlError(f"friction {name} must be a finite number >= 0, got {v!r}")
        if self.frf_model is not None:
            check_matrices(*self.frf_model)

    def to_json_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"coulomb_v": self.coulomb_v}
        for name in ("viscous_v_s_rad", "coulomb_std_v", "viscous_std_v_s_rad"):
            if getattr(self, name) is not None:
                doc[name] = getattr(self, name)
        doc.update(self.details)
        if self.frf_model is not None:
            doc["frf_model"] = dict(zip("ABCD", (m.tolist() for m in self.frf_model), strict=True))
        return doc


@dataclass(frozen=True)
class LtiModel:
    """Continuous-time state-space model with input u (V) and outputs (q, qdot)."""

    a: np.ndarray  #: (n, n), 1/s
    b: np.ndarray  #: (n, 1)
    c: np.ndarray  #: (2, n): rows q and qdot
    d: np.ndarray  #: (2, 1)
    input_name: str = "u"
    input_unit: str = "V"
    metadata: dict[str, Any] = field(default_factory=dict)  #: fit, experiment, frf, source
    friction: FrictionTerms | None = None  #: the optional "friction" block

    def __post_init__(self) -> None:
        check_matrices(self.a, self.b, self.c, self.d)
        frf = None if self.friction is None else self.friction.frf_model
        if frf is not None and frf[0].shape != self.a.shape:
            raise ControlError("friction frf_model must have as many states as the model")

    def as_fitted(self) -> LtiModel:
        """The model as the FRF fit gave it, without the friction block (the paper's model)."""
        fm = self.friction.frf_model if self.friction is not None else None
        a, b, c, d = fm if fm is not None else (self.a, self.b, self.c, self.d)
        return LtiModel(a, b, c, d, self.input_name, self.input_unit, dict(self.metadata))

    @property
    def n_states(self) -> int:
        return int(self.a.shape[0])

    def frequency_response(self, frequency_hz: np.ndarray) -> np.ndarray:
        """(2, nf) complex responses from u to (q, qdot) at ``frequency_hz``."""
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        n = self.n_states
        eye = np.eye(n)
        out = np.empty((2, f.size), dtype=complex)
        for i, fi in enumerate(f):
            s = 2j * math.pi * fi
            x = np.linalg.solve(s * eye - self.a, self.b[:, 0])
            out[:, i] = self.c @ x + self.d[:, 0]
        return out

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.a)

    def to_json_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "time_unit": "s",
            "input": {"name": self.input_name, "unit": self.input_unit},
            "outputs": [{"name": n, "unit": u} for n, u in zip(OUTPUT_NAMES, OUTPUT_UNITS, strict=True)],
            "A": self.a.tolist(),
            "B": self.b.tolist(),
            "C": self.c.tolist(),
            "D": self.d.tolist(),
        }
        doc.update(self.metadata)
        if self.friction is not None:
            doc["friction"] = self.friction.to_json_dict()
        return doc


def check_matrices(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> None:
    """ControlError unless A (n x n), B (n x 1), C (2 x n), D (2 x 1) are finite and consistent."""
    for name, m in (("A", a), ("B", b), ("C", c), ("D", d)):
        if not isinstance(m, np.ndarray) or m.ndim != 2:
            raise ControlError(f"model matrix {name} must be a list of rows (2-D)")
        if not np.all(np.isfinite(m)):
            raise ControlError(f"model matrix {name} holds non-finite values")
    n = a.shape[0]
    if n < 1 or a.shape != (n, n):
        raise ControlError(f"model matrix A must be square with at least one state, got shape {a.shape}")
    if n > MAX_STATES:
        raise ControlError(f"model has {n} states; at most {MAX_STATES} are supported")
    if b.shape != (n, 1):
        raise ControlError(f"model matrix B must be {n} x 1 (one input, the drive voltage), got {b.shape}")
    if c.shape != (2, n):
        raise ControlError(f"model matrix C must be 2 x {n} (outputs q and qdot), got {c.shape}")
    if d.shape != (2, 1):
        raise ControlError(f"model matrix D must be 2 x 1, got {d.shape}")


def model_from_json_dict(doc: Any, source: str = "model") -> LtiModel:
    """Validate a parsed model file and build the model (ControlError on any defect)."""
    if not isinstance(doc, dict):
        raise ControlError(f"{source}: a model file must hold one JSON object")
    fmt = doc.get("format", FORMAT_NAME)
    if fmt != FORMAT_NAME:
        raise ControlError(f"{source}: format {fmt!r} is not {FORMAT_NAME!r}")
    version = doc.get("version", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        raise ControlError(f"{source}: model format version {version!r} is not supported (expected 1)")
    if doc.get("time_unit", "s") != "s":
        raise ControlError(f"{source}: time_unit must be 's' (continuous-time matrices in 1/s)")
    missing = [k for k in ("A", "B", "C", "D") if k not in doc]
    if missing:
        raise ControlError(f"{source}: missing top-level key(s) {', '.join(missing)}")
    mats = {}
    for k in ("A", "B", "C", "D"):
        _require_rows_of_numbers(f"{source}: matrix {k}", doc[k])
        try:
            mats[k] = require_finite_array(f"{source}: matrix {k}", doc[k], ndim=2)
        except ControlError:
            raise
        except Exception:  # ragged lists and the like
            raise ControlError(
                f"{source}: matrix {k} must be a list of equal-length rows of numbers"
            ) from None
    inp = doc.get("input", {"name": "u", "unit": "V"})
    if not isinstance(inp, dict):
        raise ControlError(f"{source}: 'input' must be an object with 'name' and 'unit'")
    outputs = doc.get("outputs")
    if outputs is not None:
        names = (
            [o.get("name") if isinstance(o, dict) else None for o in outputs]
            if isinstance(outputs, list)
            else None
        )
        if names != list(OUTPUT_NAMES):
            raise ControlError(f"{source}: 'outputs' must be q then qdot, got {outputs!r}")
    meta = {k: v for k, v in doc.items() if k not in _CORE_KEYS}
    try:
        friction = friction_from_json(doc["friction"]) if "friction" in doc else None
        return LtiModel(
            mats["A"],
            mats["B"],
            mats["C"],
            mats["D"],
            input_name=str(inp.get("name", "u")),
            input_unit=str(inp.get("unit", "V")),
            metadata=meta,
            friction=friction,
        )
    except ControlError as exc:
        raise ControlError(f"{source}: {exc}") from None


def _require_rows_of_numbers(name: str, value: Any) -> None:
    """ControlError unless ``value`` is a list of at most MAX_STATES lists of JSON numbers
    (a string or a boolean is not a number, whatever numpy would make of it)."""
    if not isinstance(value, list) or not value or len(value) > MAX_STATES:
        raise ControlError(f"{name} must be a list of 1 to {MAX_STATES} rows")
    for row in value:
        if not isinstance(row, list) or len(row) > MAX_STATES:
            raise ControlError(f"{name} must be a list of rows (lists of at most {MAX_STATES} numbers)")
        for x in row:
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise ControlError(f"{name} holds {x!r:.40} where a number belongs")


_CORE_KEYS = ("format", "version", "time_unit", "input", "outputs", "A", "B", "C", "D", "friction")
_FRICTION_NUMBERS = ("coulomb_v", "viscous_v_s_rad", "coulomb_std_v", "viscous_std_v_s_rad")


def friction_from_json(block: Any) -> FrictionTerms:
    """Validate the ``"friction"`` block (ControlError on any defect)."""
    if not isinstance(block, dict):
        raise ControlError("'friction' must be an object with at least 'coulomb_v'")
    if "coulomb_v" not in block:
        raise ControlError("'friction' must give 'coulomb_v' (V)")
    nums: dict[str, float | None] = {}
    for k in _FRICTION_NUMBERS:
        v = block.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ControlError(f"friction {k} must be a number, got {v!r}")
        nums[k] = None if v is None else float(v)
    frf = block.get("frf_model")
    mats = None
    if frf is not None:
        if not isinstance(frf, dict) or any(k not in frf for k in "ABCD"):
            raise ControlError("friction frf_model must be an object with A, B, C, D")
        for k in "ABCD":
            _require_rows_of_numbers(f"friction frf_model {k}", frf[k])
        try:
            mats = tuple(require_finite_array(f"friction frf_model {k}", frf[k], ndim=2) for k in "ABCD")
        except ControlError:
            raise
        except Exception:
            raise ControlError("friction frf_model matrices must be lists of equal-length rows") from None
    details = {k: v for k, v in block.items() if k not in _FRICTION_NUMBERS and k != "frf_model"}
    return FrictionTerms(
        coulomb_v=nums["coulomb_v"],  # type: ignore[arg-type]
        viscous_v_s_rad=nums["viscous_v_s_rad"],
        coulomb_std_v=nums["coulomb_std_v"],
        viscous_std_v_s_rad=nums["viscous_std_v_s_rad"],
        details=details,
        frf_model=mats,  # type: ignore[arg-type]
    )


def load_model_file(path: str | Path) -> LtiModel:
    """Read and validate a JSON model file (ControlError for a missing or malformed file)."""
    p = Path(path)
    try:
        doc = read_json(p, "model file", max_bytes=MAX_MODEL_FILE_BYTES)
    except JsonFileError as exc:
        raise ControlError(str(exc)) from None
    return model_from_json_dict(doc, source=f"model file {p}")


def save_model_file(model: LtiModel, path: str | Path) -> Path:
    """Write ``model`` as JSON (strict: no NaN or Infinity), creating parent directories."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(model.to_json_dict(), indent=1, allow_nan=False)
    return write_text_atomic(p, text + "\n")


def double_integrator_model(accel_per_volt_rad_s2_v: float) -> LtiModel:
    """The ideal rigid, frictionless hit axis: qddot = k u (a reference and a test model)."""
    k = float(accel_per_volt_rad_s2_v)
    return LtiModel(
        np.array([[0.0, 1.0], [0.0, 0.0]]),
        np.array([[0.0], [k]]),
        np.eye(2),
        np.zeros((2, 1)),
        metadata={"source": f"double integrator, {k:g} rad/s^2 per V"},
    )

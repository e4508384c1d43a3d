"""Calibration files (``badminton calibrate --out``): the fitted factors, their covariance, the
base twin's fingerprint. A calibrated twin is the base twin with the factors applied and the
drive delay in its serve configuration; a file made on other physics warns when loaded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.atomic import JsonFileError, read_json, write_text_atomic
from badminton_twin.control.errors import ControlError
from badminton_twin.twin.model import Twin
from badminton_twin.twin.variation import ModelVariation

CALIBRATION_FORMAT = "badminton-twin/calibration"
CALIBRATION_VERSION = 1
#: The factors a calibration may hold (a wider factor is not a calibration of this twin).
FACTOR_RANGE = (0.01, 100.0)
MAX_DELAY_S = 0.1


class CalibrationFileError(ControlError):
    """A calibration file that cannot be used: the message names the file and the problem."""


@dataclass(frozen=True)
class Calibration:
    """What a calibration file holds (the parts other commands use)."""

    variation: ModelVariation
    drive_delay_s: float
    free_keys: tuple[str, ...]
    covariance: np.ndarray  #: of the free keys' natural logarithms
    twin_fingerprint: str | None
    path: str = ""
    document: dict[str, Any] | None = None

    def record(self) -> dict[str, Any]:
        """What an output records of the calibration it ran on."""
        return {
            "file": self.path,
            "factors": dict(zip(ModelVariation.KEYS, self.variation.as_tuple(), strict=True)),
            "drive_delay_s": self.drive_delay_s,
            "twin_fingerprint": self.twin_fingerprint,
        }

    def twin(self, scene: str | Path | None = None) -> Twin:
        """The calibrated twin (the factors applied to the base twin of ``scene``); warns when
        the base twin's physics is not the one the file was fitted on."""
        base = Twin(scene_path=scene)
        base.warn_if_other_physics(self.path, self.twin_fingerprint, made="calibrated")
        self.variation.apply(base.model)
        return base

    def check_base(self, twin: Twin) -> None:
        """Warn when ``twin`` (a base twin, before the factors) is not the fitted one."""
        twin.warn_if_other_physics(self.path, self.twin_fingerprint, made="calibrated")


def calibration_document(
    result: Any, base_fingerprint: str, logs: list[str], holdout: list[str]
) -> dict[str, Any]:
    """The JSON document of a :class:`.calibrate.CalibrationResult`."""
    worst = max(result.holdout_nrmse.values()) if result.holdout_nrmse else None
    return {
        "format": CALIBRATION_FORMAT,
        "version": CALIBRATION_VERSION,
        "twin_fingerprint": base_fingerprint,
        "parameters": result.parameters(),
        "residual_nrmse": result.residual_nrmse,
        "holdout_nrmse": worst,
        "holdout_nrmse_per_log": result.holdout_nrmse,
        "unidentifiable": result.unidentifiable,
        "warnings": result.warnings,
        "covariance": {"keys": list(result.free_keys), "log_factors": result.covariance.tolist()},
        "logs": logs,
        "holdout_logs": holdout,
        "method": (
            "output error: each log's command replayed on the twin's MuJoCo physics, scipy least_squares "
            "on log factors from an FRF start, drive delay searched on the 1 ms grid; 95 % intervals "
            "from the Jacobian with a Newey-West residual covariance; drive_gain_scale held (docs/robot_data.md)"
        ),
        "cpu_time_s": result.cpu_time_s,
        "replays": result.evaluations,
    }


def write_calibration(path: str | Path, document: dict[str, Any]) -> Path:
    import json

    return write_text_atomic(path, json.dumps(document, indent=1) + "\n")


def _fail(path: str, msg: str) -> CalibrationFileError:
    return CalibrationFileError(f"calibration file {path}: {msg}")


def _number(path: str, where: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _fail(path, f"{where} must be a finite number, got {v!r}")
    return float(v)


def _factors(path: str, params: dict[str, Any]) -> dict[str, float]:
    out = {}
    for key in ModelVariation.KEYS:
        entry = params.get(key)
        if not isinstance(entry, dict) or "value" not in entry:
            raise _fail(path, f"parameters.{key} must be an object with value, ci_low, ci_high")
        v = _number(path, f"parameters.{key}.value", entry["value"])
        lo = _number(path, f"parameters.{key}.ci_low", entry.get("ci_low", v))
        hi = _number(path, f"parameters.{key}.ci_high", entry.get("ci_high", v))
        if not FACTOR_RANGE[0] <= v <= FACTOR_RANGE[1]:
            raise _fail(
                path, f"parameters.{key}.value {v:g} is outside [{FACTOR_RANGE[0]:g}, {FACTOR_RANGE[1]:g}]"
            )
        if not lo <= v <= hi:
            raise _fail(
                path, f"parameters.{key}: the interval [{lo:g}, {hi:g}] does not hold the value {v:g}"
            )
        out[key] = v
    return out


def _covariance(path: str, raw: object, n_keys: int) -> tuple[tuple[str, ...], np.ndarray]:
    if not isinstance(raw, dict) or not isinstance(raw.get("keys"), list):
        raise _fail(path, "covariance must be an object with keys and log_factors")
    keys = tuple(raw["keys"])
    for k in keys:
        if k not in ModelVariation.KEYS:
            raise _fail(path, f"covariance key {k!r} is not a ModelVariation factor")
    if len(set(keys)) != len(keys):
        raise _fail(path, "a covariance key appears twice")
    try:
        cov = np.asarray(raw.get("log_factors"), dtype=float)
    except (TypeError, ValueError):
        raise _fail(path, "covariance.log_factors must be a square matrix of numbers") from None
    if cov.shape != (len(keys), len(keys)) or not np.all(np.isfinite(cov)):
        raise _fail(path, f"covariance.log_factors must be a finite {len(keys)} x {len(keys)} matrix")
    if not np.allclose(cov, cov.T, rtol=1e-6, atol=1e-15):
        raise _fail(path, "covariance.log_factors is not symmetric")
    if keys and np.min(np.linalg.eigvalsh(cov)) < -1e-12 * max(1.0, float(np.max(np.abs(cov)))):
        raise _fail(path, "covariance.log_factors is not positive semidefinite")
    return keys, cov


def load_calibration(path: str | Path) -> Calibration:
    """Read and check a calibration file (CalibrationFileError with one line if it is bad)."""
    name = str(path)
    try:
        doc = read_json(path, "calibration file", max_bytes=16 * 1024 * 1024)
    except JsonFileError as exc:
        raise CalibrationFileError(str(exc)) from None
    if not isinstance(doc, dict):
        raise _fail(name, "must be a JSON object")
    if doc.get("format") != CALIBRATION_FORMAT:
        raise _fail(
            name,
            f"format must be {CALIBRATION_FORMAT!r}, got {doc.get('format')!r} (not a calibration file?)",
        )
    if doc.get("version") != CALIBRATION_VERSION:
        raise _fail(name, f"unsupported version {doc.get('version')!r} (this reads {CALIBRATION_VERSION})")
    params = doc.get("parameters")
    if not isinstance(params, dict):
        raise _fail(name, "parameters must be an object")
    unknown = set(params) - {*ModelVariation.KEYS, "drive_delay_s"}
    if unknown:
        raise _fail(name, f"unknown parameter {sorted(unknown)[0]!r}")
    factors = _factors(name, params)
    d = params.get("drive_delay_s")
    if not isinstance(d, dict):
        raise _fail(name, "parameters.drive_delay_s must be an object with value, ci_low, ci_high")
    delay = _number(name, "parameters.drive_delay_s.value", d.get("value"))
    if not 0.0 <= delay <= MAX_DELAY_S or abs(round(delay / 0.001) * 0.001 - delay) > 1e-9:
        raise _fail(name, f"drive_delay_s {delay:g} must be a multiple of 1 ms in [0, {MAX_DELAY_S:g}] s")
    keys, cov = _covariance(name, doc.get("covariance"), len(factors))
    fp = doc.get("twin_fingerprint")
    if fp is not None and not isinstance(fp, str):
        raise _fail(name, "twin_fingerprint must be a string")
    return Calibration(ModelVariation(**factors), round(delay, 6), keys, cov, fp, name, doc)

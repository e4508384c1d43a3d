"""Calibration files (``badminton calibrate --out``): the fitted factors, their covariance, the
base twin's fingerprint. A calibrated twin is the base twin with the factors applied and the
drive delay in its serve configuration; a file made on other physics warns when loaded.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from badminton_twin.atomic import JsonFileError, read_json, write_text_atomic
from badminton_twin.control.errors import ControlError
from badminton_twin.twin.calibration_doc import (
    CALIBRATION_FORMAT,
    CALIBRATION_VERSION,
    FACTOR_RANGE,
    MAX_DELAY_S,
    CheckedCalibration,
    check_calibration,
)
from badminton_twin.twin.errors import TwinError
from badminton_twin.twin.model import Twin
from badminton_twin.twin.variation import ModelVariation

__all__ = [
    "CALIBRATION_FORMAT",
    "CALIBRATION_VERSION",
    "FACTOR_RANGE",
    "MAX_DELAY_S",
    "Calibration",
    "CalibrationFileError",
    "calibration_document",
    "load_calibration",
    "write_calibration",
]


class CalibrationFileError(ControlError):
    """A calibration file that cannot be used: the message names the file and the problem."""


@dataclass(frozen=True)
class Calibration(CheckedCalibration):
    """What a calibration file holds (the parts other commands use): the checked values, the
    file and its document."""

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
        """The calibrated twin (the factors applied to the base twin of ``scene``, the dead time
        known to it: :attr:`Twin.calibrated_drive_delay_s`); warns when the base twin's physics
        is not the one the file was fitted on."""
        base = Twin(scene_path=scene)
        base.warn_if_other_physics(self.path, self.twin_fingerprint, made="calibrated")
        self.variation.apply(base.model)
        base.calibrated_drive_delay_s = self.drive_delay_s  # what an open-loop plan leads by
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
            "on log factors from an FRF start, drive delay searched on the 1 ms grid, refined by the plain "
            "replay; 95 % intervals from a parametric bootstrap of the logs' sensor (plus the residual's "
            "Newey-West sandwich for what the sensor does not explain); drive_gain_scale held (docs/robot_data.md)"
        ),
        "cpu_time_s": result.cpu_time_s,
        "replays": result.evaluations,
    }


def write_calibration(path: str | Path, document: dict[str, Any]) -> Path:
    """Write ``document`` atomically, once it passes the readers' own check: a calibration every
    command would refuse (a factor the logs cannot determine, its region beyond the factor
    range) is not written; the message says which factor to hold."""
    import json

    try:
        check_calibration(document, str(path))
    except TwinError as exc:
        raise CalibrationFileError(f"not written, every reader would refuse it: {exc}") from None
    return write_text_atomic(path, json.dumps(document, indent=1) + "\n")


def load_calibration(path: str | Path) -> Calibration:
    """Read and check a calibration file (CalibrationFileError with one line if it is bad; the
    check is the twin's own, :func:`.twin.calibration_doc.check_calibration`)."""
    name = str(path)
    try:
        doc = read_json(path, "calibration file", max_bytes=16 * 1024 * 1024)
        c = check_calibration(doc, name)
    except (JsonFileError, TwinError) as exc:
        raise CalibrationFileError(str(exc)) from None
    assert isinstance(doc, dict)
    return Calibration(c.variation, c.drive_delay_s, c.free_keys, c.covariance, c.twin_fingerprint, name, doc)

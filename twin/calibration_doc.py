"""The one check of a calibration document (``badminton calibrate --out``), in the twin so that
every reader applies all of it: the environment's ``calibration`` option, and through
``control.calibration_file`` the commands' ``--calibration``.

A file edited by hand is refused with one line naming the entry when a factor is missing, not a
finite number, outside the twin's factor range, or outside its own interval; when the dead
time is off the 1 ms grid; when the covariance of the log-factors is not a finite symmetric
positive semidefinite matrix of known, distinct factors; when a factor's 95 % interval is not
the one its covariance gives (an interval edited without the covariance: ``validate
--mismatch calibration`` draws from the covariance, so an edit of the interval alone would be
silently ignored); and when the confidence region reaches outside the factor range (the
draws of ``validate --mismatch calibration`` would leave the physics the twin can integrate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from badminton_twin.twin.errors import TwinError
from badminton_twin.twin.variation import ModelVariation

CALIBRATION_FORMAT = "badminton-twin/calibration"
CALIBRATION_VERSION = 1
#: The factors a calibration may hold (the study registry's SCALE_RANGE: beyond it the twin's
#: 1 ms integration is no longer trustworthy).
FACTOR_RANGE = (0.01, 100.0)
MAX_DELAY_S = 0.1
#: The 97.5 % point of the standard normal: the 95 % interval is value * exp(+-Z95 sd).
Z95 = 1.959963984540054
#: A factor's interval may differ from its covariance's by this fraction of the half-width
#: (rounding in a hand-written file), no more.
INTERVAL_TOLERANCE = 0.1
#: The confidence region's reach checked against FACTOR_RANGE, in standard deviations: beyond
#: the 99 % ellipsoid's extent for up to eight fitted factors (sqrt(chi2_0.99(8)) = 4.48).
REGION_SD = 5.0


@dataclass(frozen=True)
class CheckedCalibration:
    variation: ModelVariation
    drive_delay_s: float
    free_keys: tuple[str, ...]
    covariance: np.ndarray  #: of the free keys' natural logarithms
    twin_fingerprint: str | None


def _fail(path: str, msg: str) -> TwinError:
    return TwinError(f"calibration file {path}: {msg}")


def _number(path: str, where: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _fail(path, f"{where} must be a finite number, got {v!r}")
    return float(v)


def _entry(path: str, params: dict[str, object], key: str) -> tuple[float, float, float]:
    entry = params.get(key)
    if not isinstance(entry, dict) or not {"value", "ci_low", "ci_high"} <= set(entry):
        raise _fail(path, f"parameters.{key} must be an object with value, ci_low, ci_high")
    v, lo, hi = (_number(path, f"parameters.{key}.{f}", entry[f]) for f in ("value", "ci_low", "ci_high"))
    if not lo <= v <= hi:
        raise _fail(path, f"parameters.{key}: the interval [{lo:g}, {hi:g}] does not hold the value {v:g}")
    return v, lo, hi


def _covariance(path: str, raw: object) -> tuple[tuple[str, ...], np.ndarray]:
    if not isinstance(raw, dict) or not isinstance(raw.get("keys"), list):
        raise _fail(path, "covariance must be an object with keys and log_factors")
    keys = tuple(raw["keys"])
    for k in keys:
        if k not in ModelVariation.KEYS:
            raise _fail(path, f"covariance key {k!r} is not a ModelVariation factor")
    if len(set(keys)) != len(keys):
        raise _fail(path, "a covariance key appears twice")
    rows = raw.get("log_factors")
    n = len(keys)
    if not (
        isinstance(rows, list)
        and len(rows) == n
        and all(isinstance(r, list) and len(r) == n for r in rows)
        and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for r in rows
            for x in r
        )
    ):
        raise _fail(path, f"covariance.log_factors must be a finite {n} x {n} matrix of numbers")
    cov = np.asarray(rows, dtype=float).reshape(n, n)
    if not np.allclose(cov, cov.T, rtol=1e-6, atol=1e-15):
        raise _fail(path, "covariance.log_factors is not symmetric")
    if keys and np.min(np.linalg.eigvalsh(cov)) < -1e-12 * max(1.0, float(np.max(np.abs(cov)))):
        raise _fail(path, "covariance.log_factors is not positive semidefinite")
    return keys, cov


def _check_region(path: str, key: str, entry: tuple[float, float, float], sd: float | None) -> None:
    """The confidence region stays in FACTOR_RANGE, and the interval is the covariance's
    (``sd``: the factor's log standard deviation; None: the factor is not in the covariance)."""
    v, lo, hi = entry
    s = 0.0 if sd is None else sd
    ln_lo, ln_hi = (math.log(b) for b in FACTOR_RANGE)
    if not ln_lo <= math.log(v) - REGION_SD * s <= math.log(v) + REGION_SD * s <= ln_hi:
        raise _fail(
            path,
            f"parameters.{key}: its confidence region ({REGION_SD:g} sd of the covariance, {s:.3g} in ln) leaves "
            f"the twin's factor range [{FACTOR_RANGE[0]:g}, {FACTOR_RANGE[1]:g}]: too uncertain to calibrate the twin (hold it: calibrate --hold KEY)",
        )
    half = Z95 * s
    tol = INTERVAL_TOLERANCE * half + 1e-9
    if abs(math.log(lo / v) + half) <= tol and abs(math.log(hi / v) - half) <= tol:
        return
    if sd is None:
        raise _fail(
            path,
            f"parameters.{key}: the interval [{lo:.6g}, {hi:.6g}] has no entry in the covariance (a held "
            "factor's interval is its value)",
        )
    a, b = v * math.exp(-half), v * math.exp(half)
    raise _fail(
        path,
        f"parameters.{key}: the interval [{lo:.6g}, {hi:.6g}] is not the covariance's 95 % interval "
        f"[{a:.6g}, {b:.6g}] (edit both, or calibrate again)",
    )


def _delay(path: str, params: dict[str, object]) -> float:
    delay, lo, hi = _entry(path, params, "drive_delay_s")
    if not 0.0 <= delay <= MAX_DELAY_S or abs(round(delay / 0.001) * 0.001 - delay) > 1e-9:
        raise _fail(path, f"drive_delay_s {delay:g} must be a multiple of 1 ms in [0, {MAX_DELAY_S:g}] s")
    if lo < 0.0 or hi > MAX_DELAY_S:
        raise _fail(
            path, f"parameters.drive_delay_s: the interval [{lo:g}, {hi:g}] leaves [0, {MAX_DELAY_S:g}] s"
        )
    return round(delay, 6)


def check_calibration(doc: object, path: str) -> CheckedCalibration:
    """The checked content of a parsed calibration document (TwinError with one line if bad)."""
    if not isinstance(doc, dict):
        raise _fail(path, "must be a JSON object")
    if doc.get("format") != CALIBRATION_FORMAT:
        raise _fail(
            path,
            f"format must be {CALIBRATION_FORMAT!r}, got {doc.get('format')!r} (not a calibration file?)",
        )
    if doc.get("version") != CALIBRATION_VERSION:
        raise _fail(path, f"unsupported version {doc.get('version')!r} (this reads {CALIBRATION_VERSION})")
    params = doc.get("parameters")
    if not isinstance(params, dict):
        raise _fail(path, "parameters must be an object")
    unknown = set(params) - {*ModelVariation.KEYS, "drive_delay_s"}
    if unknown:
        raise _fail(path, f"unknown parameter {sorted(unknown)[0]!r}")
    entries = {key: _entry(path, params, key) for key in ModelVariation.KEYS}
    for key, (v, _, _) in entries.items():
        if not FACTOR_RANGE[0] <= v <= FACTOR_RANGE[1]:
            raise _fail(
                path, f"parameters.{key}.value {v:g} is outside [{FACTOR_RANGE[0]:g}, {FACTOR_RANGE[1]:g}]"
            )
    delay = _delay(path, params)
    keys, cov = _covariance(path, doc.get("covariance"))
    for key, entry in entries.items():
        sd = math.sqrt(max(float(cov[keys.index(key), keys.index(key)]), 0.0)) if key in keys else None
        _check_region(path, key, entry, sd)
    fp = doc.get("twin_fingerprint")
    if fp is not None and not isinstance(fp, str):
        raise _fail(path, "twin_fingerprint must be a string")
    variation = ModelVariation(**{key: e[0] for key, e in entries.items()})
    return CheckedCalibration(variation, delay, keys, cov, fp)


def read_calibration(path: str) -> tuple[ModelVariation, float, str | None]:
    """(factors, drive delay in s, base twin fingerprint) of a calibration file, fully checked:
    what the environment's ``calibration`` option applies."""
    from badminton_twin.atomic import JsonFileError, read_json

    try:
        doc = read_json(path, "calibration file", max_bytes=16 * 1024 * 1024)
    except JsonFileError as exc:
        raise TwinError(str(exc)) from None
    checked = check_calibration(doc, path)
    return checked.variation, checked.drive_delay_s, checked.twin_fingerprint

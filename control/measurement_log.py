"""Measurement logs of the hit axis (docs/log_format.md): the robot's data, or the twin's stand-in.

A log is a CSV file whose first line is ``# badminton-log: {json}`` (the metadata), then the
header ``t_s,u_V,q_rad`` with the optional columns ``qdot_rad_s`` and ``ref``, then one row
per sample. :func:`load_log` refuses a bad log with one line (:class:`LogError`) and warns
of a saturated or clipped stretch, naming its time span. An *excitation* file (what to play
on the robot, ``badminton excite --out``) has the same shape with only ``t_s,ref``.
"""

from __future__ import annotations

import io
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.atomic import write_text_atomic
from badminton_twin.control.errors import ControlError
from badminton_twin.twin.experiment import LOOP_KINDS, ExperimentLoop

_log = logging.getLogger(__name__)

LOG_FORMAT = "badminton-twin/measurement-log"
LOG_VERSION = 1
META_PREFIX = "# badminton-log:"
REQUIRED = ("t_s", "u_V", "q_rad")
OPTIONAL = ("qdot_rad_s", "ref")
EXPERIMENTS = ("frf", "friction", "steps", "other")
KINDS = ("log", "excitation")
#: Fewest samples of any log; a larger file than this is refused (a 1 kHz log of 2 h).
MIN_SAMPLES = 200
MAX_BYTES = 256 * 1024 * 1024
#: |q| beyond this is not radians of a joint (degrees? counts?).
MAX_ABS_Q_RAD = 2.0 * math.pi
#: |u| beyond this many drive limits is not volts of this drive (millivolts?).
MAX_U_LIMITS = 50.0
#: A run of at least this many samples at the drive limit (or at the angle's extreme) is warned of.
MIN_RUN = 5
#: The sensor noise a log may state (std): the ranges of serve's --angle-noise and
#: --velocity-noise (the parameter registry's angle_noise_std_rad, velocity_noise_std_rad_s).
NOISE_RANGES = {"angle_noise_std_rad": 1.0, "velocity_noise_std_rad_s": 10.0}


class LogError(ControlError):
    """A measurement log that cannot be used: the message names the file and the problem."""


@dataclass(frozen=True)
class MeasurementLog:
    """One experiment's samples (SI units) and its metadata."""

    t_s: np.ndarray
    u_v: np.ndarray
    q_rad: np.ndarray
    qdot_rad_s: np.ndarray | None
    ref: np.ndarray | None
    sample_time_s: float
    experiment: str
    loop: ExperimentLoop | None  #: None: the loop is not stated (an open-loop log has kind "open")
    metadata: dict[str, Any] = field(default_factory=dict)
    path: str = ""

    @property
    def duration_s(self) -> float:
        return float(self.t_s.size * self.sample_time_s)

    @property
    def name(self) -> str:
        return self.path or "<log>"

    def require_duration(self, seconds: float, why: str) -> None:
        if self.duration_s + 1e-9 < seconds:
            raise LogError(
                f"log {self.name} is {self.duration_s:g} s long, too short for {why} (needs {seconds:g} s)"
            )


def _fail(path: str, msg: str) -> LogError:
    return LogError(f"log {path}: {msg}")


def _read_meta(path: str, first: str, kind: str) -> dict[str, Any]:
    if not first.startswith(META_PREFIX):
        raise _fail(
            path, f"the first line must be '{META_PREFIX} {{...}}' (the metadata, docs/log_format.md)"
        )
    try:
        meta = json.loads(first[len(META_PREFIX) :], parse_constant=lambda c: float("nan"))
    except json.JSONDecodeError as exc:
        raise _fail(path, f"the metadata line is not JSON ({exc.msg})") from None
    except RecursionError:
        raise _fail(path, "the metadata line is nested too deeply") from None
    if not isinstance(meta, dict):
        raise _fail(path, "the metadata must be a JSON object")
    if meta.get("format") != LOG_FORMAT:
        raise _fail(path, f"metadata format must be {LOG_FORMAT!r}, got {meta.get('format')!r}")
    if meta.get("version") != LOG_VERSION:
        raise _fail(path, f"unsupported log version {meta.get('version')!r} (this reads {LOG_VERSION})")
    if meta.get("kind", "log") != kind:
        if kind == "log":
            raise _fail(
                path,
                "this is an excitation (what to play), not a measurement log: play it on the robot, "
                "or make a log with `badminton excite --run-on-twin --log`",
            )
        raise _fail(path, f"expected an excitation file, got kind {meta.get('kind')!r}")
    dt = meta.get("sample_time_s")
    if (
        isinstance(dt, bool)
        or not isinstance(dt, int | float)
        or not math.isfinite(dt)
        or not 1e-6 <= dt <= 1.0
    ):
        raise _fail(path, f"metadata sample_time_s must be a number in [1e-6, 1] s, got {dt!r}")
    if meta.get("experiment", "other") not in EXPERIMENTS:
        raise _fail(
            path,
            f"metadata experiment must be one of {', '.join(EXPERIMENTS)}, got {meta.get('experiment')!r}",
        )
    cpr = meta.get("counts_per_rev")
    if cpr is not None and (isinstance(cpr, bool) or not isinstance(cpr, int) or cpr <= 0):
        raise _fail(path, f"metadata counts_per_rev must be a positive integer, got {cpr!r}")
    lim = meta.get("drive_limit_v")
    if lim is not None and (isinstance(lim, bool) or not isinstance(lim, int | float) or not 0 < lim < 1e4):
        raise _fail(path, f"metadata drive_limit_v must be a positive number of volts, got {lim!r}")
    for key, top in NOISE_RANGES.items():
        v = meta.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v <= top):
            raise _fail(path, f"metadata {key} must be a number in [0, {top:g}], got {v!r}")
    return meta


def _parse_loop(path: str, raw: object) -> ExperimentLoop | None:
    if raw is None:
        return None
    if not isinstance(raw, dict) or raw.get("kind") not in LOOP_KINDS:
        raise _fail(path, f"metadata loop must be an object with kind one of {', '.join(LOOP_KINDS)}")
    unknown = set(raw) - {"kind", "kp", "kd", "ki", "centre_rad"}
    if unknown:
        raise _fail(path, f"metadata loop: unknown key {sorted(unknown)[0]!r}")
    for key in ("kp", "kd", "ki", "centre_rad"):
        v = raw.get(key, 0.0)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise _fail(path, f"metadata loop {key} must be a number, got {v!r}")
    if abs(raw.get("centre_rad", 0.0)) > MAX_ABS_Q_RAD:
        raise _fail(
            path, f"metadata loop centre_rad {raw['centre_rad']:.4g} is not an angle of the hit joint"
        )
    try:
        return ExperimentLoop(**raw)
    except (TypeError, ValueError) as exc:
        raise _fail(path, f"metadata loop: {exc}") from None


def _read_table(path: str, lines: list[str], columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    header = [h.strip() for h in lines[0].split(",")]
    required = REQUIRED if "u_V" in columns else ("t_s", "ref")
    missing = [c for c in required if c not in header]
    if missing:
        raise _fail(path, f"the header lacks the column {missing[0]!r} (header: {','.join(header)[:80]})")
    allowed = set(columns)
    for h in header:
        if h not in allowed:
            raise _fail(path, f"unknown column {h!r} (allowed: {', '.join(columns)})")
    if len(set(header)) != len(header):
        raise _fail(path, "a column appears twice in the header")
    if not any(ln.strip() and not ln.lstrip().startswith("#") for ln in lines[1:]):
        raise _fail(path, "no samples after the header")
    try:
        data = np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", ndmin=2, dtype=float)
    except ValueError as exc:
        raise _fail(path, f"a row is not {len(header)} numbers ({' '.join(str(exc).split())[:80]})") from None
    if data.shape[0] == 0 or data.shape[1] != len(header):
        raise _fail(path, f"expected rows of {len(header)} numbers")
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        r, c = bad[0]
        raise _fail(path, f"column {header[c]} is {data[r, c]} at row {r + 1} (NaN/Inf are not samples)")
    return {h: data[:, i].copy() for i, h in enumerate(header)}


def _check_time(path: str, t: np.ndarray, dt: float) -> None:
    if t.size < MIN_SAMPLES:
        raise _fail(path, f"{t.size} samples; a log needs at least {MIN_SAMPLES}")
    steps = np.diff(t)
    back = np.flatnonzero(steps <= 0.0)
    if back.size:
        i = int(back[0])
        raise _fail(path, f"time is not increasing at row {i + 2} (t_s {t[i]:.6g} then {t[i + 1]:.6g})")
    off = np.flatnonzero(np.abs(steps - dt) > 1e-3 * dt + 1e-9)
    if off.size:
        i = int(off[0])
        raise _fail(
            path,
            f"irregular time at row {i + 2}: a step of {steps[i]:.6g} s where the metadata says "
            f"sample_time_s {dt:g} (resample the log onto a regular grid)",
        )


def _check_units(path: str, cols: dict[str, np.ndarray], dt: float, limit: float | None) -> None:
    q = cols["q_rad"]
    if np.max(np.abs(q)) > MAX_ABS_Q_RAD:
        raise _fail(
            path, f"q_rad reaches {np.max(np.abs(q)):.4g}: not radians of the hit joint (degrees? counts?)"
        )
    u = cols["u_V"]
    if limit is not None and np.max(np.abs(u)) > MAX_U_LIMITS * limit:
        raise _fail(
            path,
            f"u_V reaches {np.max(np.abs(u)):.4g}, more than {MAX_U_LIMITS:g} x the drive limit {limit:g} V: not volts (millivolts?)",
        )
    qd = cols.get("qdot_rad_s")
    if qd is not None:
        moved = np.cumsum(qd) * dt  # the integral of qdot against q (robust to noise in either)
        moved -= moved.mean()
        dq = q - q.mean()
        den = float(dq @ dq)
        if np.ptp(q) > 1e-2:  # the axis moves: the integral of qdot must follow q
            ratio = float(moved @ dq) / den
            if not 0.5 <= ratio <= 2.0:
                raise _fail(
                    path, f"the integral of qdot_rad_s is {ratio:.3g} x q_rad: not rad/s of this q (units?)"
                )


def _check_counts(path: str, q: np.ndarray, counts_per_rev: object) -> None:
    """The angles of a log that states its encoder lie on that encoder's grid of counts (an
    offset allowed; 2 urad of printing tolerated): a wrong counts_per_rev would mislead the
    calibration's intervals."""
    if not isinstance(counts_per_rev, int) or isinstance(counts_per_rev, bool):
        return
    res = 2.0 * math.pi / counts_per_rev
    span = float(np.ptp(q))
    d = q - q[0]
    off = float(np.max(np.abs(d - res * np.round(d / res))))
    if off > max(0.01 * res, 2e-6) or 0.0 < span < 0.99 * res:
        raise _fail(
            path,
            f"q_rad is not on the grid of counts_per_rev {counts_per_rev} (one count {res:.4g} rad; "
            f"the angles move by {span:.4g} rad and lie up to {off:.3g} rad off it): the metadata "
            "states another encoder",
        )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of the runs of True at least MIN_RUN long."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a >= MIN_RUN]


def warn_saturation(log: MeasurementLog, drive_limit_v: float) -> list[str]:
    """Warnings (logged and returned) naming the time spans where u sat at the drive limit or q
    stayed at its extreme (a clipped sensor)."""
    out = []
    t = log.t_s
    for a, b in _runs(np.abs(log.u_v) >= drive_limit_v * (1 - 1e-9)):
        out.append(
            f"log {log.name}: u_V saturated at the {drive_limit_v:g} V drive limit from {t[a]:.3f} s to {t[b - 1]:.3f} s"
        )
    q = log.q_rad
    for ext in (q.max(), q.min()):
        at = q == ext
        if log.qdot_rad_s is not None:
            at &= np.abs(log.qdot_rad_s) > 0.5  # moving, yet the angle does not change
        for a, b in _runs(at):
            out.append(
                f"log {log.name}: q_rad clipped at {ext:.4f} rad from {t[a]:.3f} s to {t[b - 1]:.3f} s"
            )
    for w in out[:5]:
        _log.warning(w)
    return out


def load_log(path: str | Path, drive_limit_v: float | None = None, *, kind: str = "log") -> MeasurementLog:
    """Read and check a measurement log (or, ``kind="excitation"``, an excitation file)."""
    p = Path(path)
    name = str(p)
    if p.is_dir():
        raise _fail(name, "is a folder, not a file")
    if not p.is_file():
        raise _fail(name, "not found")
    if p.stat().st_size > MAX_BYTES:
        raise _fail(name, f"larger than {MAX_BYTES} bytes")
    try:
        text = p.read_bytes().decode("utf-8-sig")  # a spreadsheet's byte-order mark is no error
    except UnicodeDecodeError:
        raise _fail(name, "not a text (UTF-8) file") from None
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if len(lines) < 2:
        raise _fail(name, "empty (a metadata line, a header and rows are needed)")
    meta = _read_meta(name, lines[0], kind)
    body = [ln for ln in lines[1:] if not ln.lstrip().startswith("#")]
    if not body:
        raise _fail(name, "no header line")
    columns = (*REQUIRED, *OPTIONAL) if kind == "log" else ("t_s", "ref")
    cols = _read_table(name, body, columns)
    dt = float(meta["sample_time_s"])
    _check_time(name, cols["t_s"], dt)
    loop = _parse_loop(name, meta.get("loop"))
    if kind == "excitation":
        return MeasurementLog(
            cols["t_s"],
            np.zeros(0),
            np.zeros(0),
            None,
            cols["ref"],
            dt,
            meta.get("experiment", "other"),
            loop,
            meta,
            name,
        )
    limit = drive_limit_v if drive_limit_v is not None else meta.get("drive_limit_v")
    _check_units(name, cols, dt, None if limit is None else float(limit))
    _check_counts(name, cols["q_rad"], meta.get("counts_per_rev"))
    if loop is not None and loop.kind != "open" and "ref" not in cols:
        raise _fail(name, f"a {loop.kind} loop log needs its ref column (the loop's reference)")
    log = MeasurementLog(
        cols["t_s"],
        cols["u_V"],
        cols["q_rad"],
        cols.get("qdot_rad_s"),
        cols.get("ref"),
        dt,
        str(meta.get("experiment", "other")),
        loop,
        meta,
        name,
    )
    if limit is not None:
        warn_saturation(log, float(limit))
    return log


def refuse_same_samples(logs: list[MeasurementLog]) -> None:
    """LogError when two logs hold the same samples (a copy, or a link under another name): a
    held-out log that is also fitted would make its prediction error a fit residual."""
    import hashlib

    seen: dict[bytes, str] = {}
    for lg in logs:
        key = hashlib.sha256(lg.u_v.tobytes() + b"|" + lg.q_rad.tobytes()).digest()
        if key in seen:
            raise LogError(
                f"logs {seen[key]} and {lg.name} hold the same samples (a copy or a link): give each "
                "log once (a holdout log must not also be fitted)"
            )
        seen[key] = lg.name


def log_text(columns: dict[str, np.ndarray], metadata: dict[str, Any]) -> str:
    """The CSV text of a log (or excitation file): metadata line, header, rows (%.9g)."""
    meta = {"format": LOG_FORMAT, "version": LOG_VERSION, **metadata}
    names = list(columns)
    table = np.column_stack([np.asarray(columns[c], dtype=float) for c in names])
    buf = io.StringIO()
    buf.write(f"{META_PREFIX} {json.dumps(meta, allow_nan=False)}\n")
    buf.write(",".join(names) + "\n")
    np.savetxt(buf, table, delimiter=",", fmt="%.9g")
    return buf.getvalue()


def write_log(path: str | Path, columns: dict[str, np.ndarray], metadata: dict[str, Any]) -> Path:
    """Write a log atomically."""
    return write_text_atomic(path, log_text(columns, metadata))


def sensor_resolution_rad(log: MeasurementLog) -> float:
    """One count of the log's encoder (0 when the metadata states none)."""
    cpr = log.metadata.get("counts_per_rev")
    return 2.0 * math.pi / cpr if isinstance(cpr, int) and cpr > 0 else 0.0

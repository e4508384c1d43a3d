"""Validation of a serve controller on the twin before it goes on the robot.

``validate_controller`` answers "is this safe and good enough to put on the robot?":

1. **nominal**: one serve on the default twin with an ideal sensor; each check (drive
   bound, no safety buffer of eq. 8, interception, contact offset, hit velocity error,
   contact time error) passes or fails with its measured margin;
2. **sweeps**: one mismatch at a time over a stated range (racket and rotor inertia,
   drive gain, bearing friction, flex stiffness and damping, drop-sensor latency error,
   drive delay, release point, encoder quantization, noise and velocity estimator);
   each sweep passes when every point succeeds, and reports the tolerated range;
3. **combined**: ``random_serves`` serves with all mismatches drawn at once (seeded);
   the success rate with a Wilson confidence interval must have its lower bound at or
   above ``min_success_rate``;
4. **safety**: no serve of any kind may enter a buffer region or command more than the
   drive limit.

The controller passes when every check does. The worst serve found (smallest margin) is
run again with its trace and can be recorded to Rerun next to the nominal serve. A
passing controller can be exported in a hardware-friendly form (:func:`export_controller`).

The controller is built once on the nominal twin and then run on the mismatched twins,
as on hardware; the serves run through the study engine (:mod:`badminton.study`), in
parallel on all cores by default.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.study import (
    ERROR_CHECKS,
    PARAMETERS,
    ControllerSpec,
    Distribution,
    Fixed,
    Range,
    RunContext,
    ServeJob,
    StudyError,
    TaskSpec,
    Tolerances,
    Values,
    draw,
    grid_values,
    nominal_parameters,
    parse_distribution,
    preflight,
    rerun_serve,
    run_jobs,
    scenario_generator,
    wilson_interval,
)

#: Stated hardware uncertainty: each mismatch's range (sweeps: evenly spaced or listed values).
DEFAULT_SWEEPS: dict[str, Distribution] = {
    "racket_inertia_scale": Range(0.9, 1.1, 9),
    "rotor_inertia_scale": Range(0.9, 1.1, 9),
    "drive_gain_scale": Range(0.9, 1.1, 9),
    "bearing_friction_scale": Range(0.5, 2.0, 7),
    "flex_stiffness_scale": Range(0.8, 1.2, 5),
    "flex_damping_scale": Range(0.5, 2.0, 5),
    "sensor_latency_error_s": Range(-0.001, 0.001, 5),
    "drive_delay_s": Values((0.0, 0.001, 0.002)),
    "release_offset_x_m": Range(-0.005, 0.005, 5),
    "release_offset_y_m": Range(-0.005, 0.005, 5),
    "release_offset_z_m": Range(-0.005, 0.005, 5),
    "encoder_counts_per_rev": Values((0, 10000, 4096)),
    "angle_noise_std_rad": Values((0.0, 0.0005, 0.001)),
    "velocity_noise_std_rad_s": Values((0.0, 0.05, 0.1)),
    "velocity_estimator": Values(("ideal", "backward_difference")),
}

#: The combined draw: every mismatch at once (uniform over the sweep range unless listed).
DEFAULT_RANDOM: dict[str, Distribution] = {
    "racket_inertia_scale": Range(0.95, 1.05),
    "rotor_inertia_scale": Range(0.95, 1.05),
    "drive_gain_scale": Range(0.95, 1.05),
    "bearing_friction_scale": Range(0.7, 1.5),
    "flex_stiffness_scale": Range(0.9, 1.1),
    "flex_damping_scale": Range(0.7, 1.5),
    "sensor_latency_error_s": Range(-0.0005, 0.0005),
    "drive_delay_s": Values((0.0, 0.001)),
    "release_offset_x_m": Range(-0.003, 0.003),
    "release_offset_y_m": Range(-0.003, 0.003),
    "release_offset_z_m": Range(-0.003, 0.003),
    "encoder_counts_per_rev": Fixed(10000),
    "angle_noise_std_rad": Range(0.0, 0.0005),
    "velocity_noise_std_rad_s": Range(0.0, 0.05),
    "velocity_estimator": Fixed("ideal"),
}


@dataclass(frozen=True)
class ValidationSettings:
    """What a controller is validated against (all overridable from a TOML file, see
    :func:`load_settings`)."""

    tolerances: Tolerances = field(default_factory=Tolerances)
    sweeps: tuple[tuple[str, Distribution], ...] = tuple(DEFAULT_SWEEPS.items())
    random: tuple[tuple[str, Distribution], ...] = tuple(DEFAULT_RANDOM.items())
    random_serves: int = 300
    min_success_rate: float = 0.9  #: required lower bound of the success rate's interval
    confidence: float = 0.95
    seed: int = 0
    task: TaskSpec = field(default_factory=TaskSpec)
    scene: str | None = None

    def __post_init__(self) -> None:
        if self.random_serves < 1:
            raise StudyError(
                f"random.serves (--serves): must be >= 1, got {self.random_serves}: the combined-mismatch "
                "success rate is part of the verdict"
            )
        if not 0.0 <= self.min_success_rate <= 1.0:
            raise StudyError(f"random.min_success_rate: must be in [0, 1], got {self.min_success_rate}")
        if not 0.0 < self.confidence < 1.0:
            raise StudyError(f"random.confidence: must be in (0, 1), got {self.confidence}")

    def to_dict(self) -> dict[str, Any]:
        def dist(d: Distribution) -> Any:
            if isinstance(d, Fixed):
                return d.value
            if isinstance(d, Values):
                return {"values": list(d.values)}
            if isinstance(d, Range):
                return {"min": d.minimum, "max": d.maximum, **({"num": d.num} if d.num else {})}
            return {"mean": d.mean, "std": d.std}

        return {
            "tolerances": asdict(self.tolerances),
            "sweeps": {k: dist(v) for k, v in self.sweeps},
            "random": {
                "serves": self.random_serves,
                "min_success_rate": self.min_success_rate,
                "confidence": self.confidence,
                "seed": self.seed,
                "parameters": {k: dist(v) for k, v in self.random},
            },
            "task": {k: v for k, v in asdict(self.task).items() if v is not None},
            "scene": self.scene,
        }


def load_settings(path: str | Path) -> ValidationSettings:
    """Validation settings from TOML: ``[tolerances]``, ``[sweeps.<parameter>]`` (values or
    min/max/num; ``<parameter> = false`` drops a sweep), ``[random]`` (serves, seed,
    min_success_rate, confidence) and ``[random.parameters.<parameter>]``, ``[task]``."""
    path = Path(path)
    if not path.is_file():
        raise StudyError(f"validation settings file not found: {path}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: not valid TOML: {exc}") from None
    allowed = {"tolerances", "sweeps", "random", "task"}
    extra = sorted(set(data) - allowed)
    if extra:
        raise StudyError(f"{extra[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")
    s = ValidationSettings()
    tol = data.get("tolerances", {})
    if not isinstance(tol, dict):
        raise StudyError("tolerances: expected a table")
    names = {f.name for f in fields(Tolerances)}
    for k, v in tol.items():
        if k not in names:
            raise StudyError(f"tolerances.{k}: unknown key (allowed: {', '.join(sorted(names))})")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise StudyError(f"tolerances.{k}: expected a number >= 0, got {v!r}")
    s = replace(s, tolerances=Tolerances(**{k: float(v) for k, v in tol.items()}))
    sweeps = dict(s.sweeps)
    raw = data.get("sweeps", {})
    if not isinstance(raw, dict):
        raise StudyError("sweeps: expected a table")
    for k, v in raw.items():
        if k not in PARAMETERS:
            raise StudyError(f"sweeps.{k}: unknown parameter")
        if v is False:
            sweeps.pop(k, None)
        else:
            d = parse_distribution(f"sweeps.{k}", v, PARAMETERS[k], "grid")
            sweeps[k] = d
    s = replace(s, sweeps=tuple(sweeps.items()))
    rnd = data.get("random", {})
    if not isinstance(rnd, dict):
        raise StudyError("random: expected a table")
    for k in rnd:
        if k not in ("serves", "seed", "min_success_rate", "confidence", "parameters"):
            raise StudyError(f"random.{k}: unknown key")
    kw: dict[str, Any] = {}
    for k, t in (("serves", int), ("seed", int), ("min_success_rate", float), ("confidence", float)):
        if k in rnd:
            v = rnd[k]
            if isinstance(v, bool) or not isinstance(v, int | float) or (t is int and not isinstance(v, int)):
                raise StudyError(
                    f"random.{k}: expected {'an integer' if t is int else 'a number'}, got {v!r}"
                )
            kw["random_serves" if k == "serves" else k] = t(v)
    rpar = dict(s.random)
    rp = rnd.get("parameters", {})
    if not isinstance(rp, dict):
        raise StudyError("random.parameters: expected a table")
    for k, v in rp.items():
        if k not in PARAMETERS:
            raise StudyError(f"random.parameters.{k}: unknown parameter")
        rpar[k] = parse_distribution(f"random.parameters.{k}", v, PARAMETERS[k], "random")
    s = replace(s, random=tuple(rpar.items()), **kw)
    task = data.get("task", {})
    if not isinstance(task, dict):
        raise StudyError("task: expected a table")
    tnames = {f.name for f in fields(TaskSpec)}
    for k, v in task.items():
        if k not in tnames:
            raise StudyError(f"task.{k}: unknown key (allowed: {', '.join(sorted(tnames))})")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise StudyError(f"task.{k}: expected a finite number, got {v!r}")
    ts = TaskSpec(**{k: float(v) for k, v in task.items()})
    try:
        ts.build()
    except ValueError as exc:
        raise StudyError(f"task: {exc}") from None
    return replace(s, task=ts)


# ---------------------------------------------------------------------------- report
@dataclass(frozen=True)
class Check:
    name: str
    passed: bool
    value: Any  #: what was measured
    limit: Any  #: the bound it is held to
    margin: float | None  #: limit - |value| in the value's unit (>= 0 passes); None if not applicable
    detail: str = ""


@dataclass
class ValidationReport:
    controller: str
    passed: bool
    checks: list[Check]
    nominal: dict[str, Any]  #: the nominal serve's row
    sweeps: dict[str, dict[str, Any]]
    success_rate: float
    success_interval: tuple[float, float]
    n_random: int
    n_serves: int
    worst: dict[str, Any] | None  #: the worst serve's row
    settings: ValidationSettings
    worst_result: Any = None  #: its ServeResult (with trace), for the Rerun recording
    worst_twin: Any = None
    nominal_result: Any = None
    nominal_twin: Any = None

    def to_dict(self) -> dict[str, Any]:
        return jsonable(
            {
                "controller": self.controller,
                "passed": self.passed,
                "checks": [asdict(c) for c in self.checks],
                "nominal": self.nominal,
                "sweeps": self.sweeps,
                "success_rate": self.success_rate,
                "success_interval": list(self.success_interval),
                "confidence": self.settings.confidence,
                "n_random": self.n_random,
                "n_serves": self.n_serves,
                "worst": self.worst,
                "settings": self.settings.to_dict(),
            }
        )


def jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.generic):
        return x.item()
    return x


def _nominal_checks(row: dict[str, Any], tol: Tolerances) -> list[Check]:
    if row["status"] not in ("ok", "warning"):
        return [Check("nominal: serve ran", False, row["status"], "ok", None, row["error"] or "")]
    out = []
    limit = row["drive_limit_v"]
    out.append(
        Check(
            "nominal: drive bound |u| <= limit",
            bool(row["check_drive_bound"]),
            row["peak_abs_u_v"],
            limit,
            limit * (1.0 + tol.drive_limit_rel_tol) - row["peak_abs_u_v"],
            "V",
        )
    )
    out.append(
        Check(
            "nominal: no safety buffer (8) entered",
            bool(row["check_no_buffer"]),
            row["buffer_entered"],
            False,
            None,
        )
    )
    out.append(
        Check("nominal: shuttle intercepted", bool(row["check_intercepted"]), row["intercepted"], True, None)
    )
    units = {"contact_offset": "m", "hit_velocity_error": "rad/s", "contact_time_error": "s"}
    for name, key, attr in ERROR_CHECKS:
        v = row.get(key)
        bound = getattr(tol, attr)
        margin = None if v is None else bound - abs(v)
        out.append(
            Check(
                f"nominal: |{name}| <= tolerance", bool(row[f"check_{name}"]), v, bound, margin, units[name]
            )
        )
    if row["status"] == "warning":
        out.append(Check("nominal: no MuJoCo warnings", False, row["mujoco_warnings"], "", None))
    return out


def _tolerated(values: list[Any], ok: list[bool], nominal: Any) -> tuple[Any, Any] | None:
    """The contiguous run of passing sweep values around the nominal (sorted), or None."""
    order = sorted(range(len(values)), key=lambda i: values[i])
    vals = [values[i] for i in order]
    oks = [ok[i] for i in order]
    if isinstance(nominal, str):
        passing = [v for v, o in zip(vals, oks, strict=True) if o]
        return (passing, None) if passing else None
    k = int(np.argmin([abs(v - nominal) for v in vals]))
    if not oks[k]:
        return None
    lo = hi = k
    while lo > 0 and oks[lo - 1]:
        lo -= 1
    while hi < len(vals) - 1 and oks[hi + 1]:
        hi += 1
    return (vals[lo], vals[hi])


def _worst_key(row: dict[str, Any]) -> tuple[int, float]:
    """Sort key, smallest = worst: errors first, then misses, then the smallest margin."""
    if row["status"] not in ("ok", "warning"):
        return (0, 0.0)
    if not row["intercepted"] or row["min_margin"] is None:  # a miss: the later, the worse
        err = row["hit_time_error_s"]
        return (1, -abs(err) if err is not None else -math.inf)
    safety = 0.0 if (row["check_no_buffer"] and row["check_drive_bound"]) else -1.0
    return (2, safety + float(row["min_margin"]))


def validate_controller(
    controller: ControllerSpec,
    settings: ValidationSettings | None = None,
    *,
    workers: int | None = None,
    progress: bool = False,
    keep_worst: bool = True,
    factories: dict[str, Any] | None = None,
) -> ValidationReport:
    """Validate ``controller`` on the twin (see the module docstring)."""
    import os

    s = settings if settings is not None else ValidationSettings()
    workers = (os.cpu_count() or 1) if workers is None else workers
    ctx = RunContext((controller,), s.task, s.tolerances, s.scene, tuple((factories or {}).items()))
    preflight(ctx)  # bad input fails here, before anything runs
    nominal = nominal_parameters()
    jobs: list[ServeJob] = []
    tags: list[tuple[str, Any]] = []  # (group, value) of each job
    idx = 0

    def add(params: dict[str, Any], tag: tuple[str, Any]) -> None:
        nonlocal idx
        jobs.append(ServeJob(idx, controller.label, tuple(params.items()), s.seed))
        tags.append(tag)
        idx += 1

    add(dict(nominal), ("nominal", None))
    for name, dist in s.sweeps:
        for v in grid_values(dist, PARAMETERS[name]):
            add({**nominal, name: v}, (name, v))
    rnd = dict(s.random)
    for i in range(s.random_serves):
        rng = scenario_generator(s.seed, 1_000_000 + i, 0)
        add({n: draw(rnd.get(n, Fixed(p.nominal)), p, rng) for n, p in PARAMETERS.items()}, ("random", i))
    rows = run_jobs(
        ctx, jobs, workers=workers, chunk_size=20, progress=progress, desc=f"validate {controller.label}"
    )
    tol = s.tolerances

    checks = _nominal_checks(rows[0], tol)
    sweeps: dict[str, dict[str, Any]] = {}
    for name, _dist in s.sweeps:
        sel = [(t[1], r) for t, r in zip(tags, rows, strict=True) if t[0] == name]
        values = [v for v, _ in sel]
        ok = [bool(r["success"]) for _, r in sel]
        margins = [r["min_margin"] for _, r in sel]
        tolerated = _tolerated(values, ok, PARAMETERS[name].nominal)
        fails = [{"value": v, "why": _why(r, tol)} for v, r in sel if not r["success"]]
        sweeps[name] = {
            "values": values,
            "passed": ok,
            "min_margin": margins,
            "contact_offset_m": [r["contact_offset_m"] for _, r in sel],
            "hit_velocity_error_rad_s": [r["hit_velocity_error_rad_s"] for _, r in sel],
            "contact_time_error_s": [r["contact_time_error_s"] for _, r in sel],
            "tolerated": tolerated,
            "failures": fails,
        }
        finite = [m for m in margins if m is not None]
        checks.append(
            Check(
                f"sweep: {name} over [{_fv(min(values))}, {_fv(max(values))}]",
                all(ok),
                f"{sum(ok)}/{len(ok)} pass",
                "all",
                min(finite) if finite and len(finite) == len(margins) else None,
                ("tolerated " + _range_text(tolerated))
                if tolerated is not None
                else "fails at the nominal value",
            )
        )
    rand = [r for t, r in zip(tags, rows, strict=True) if t[0] == "random"]
    n_ok = sum(bool(r["success"]) for r in rand)
    lo, hi = wilson_interval(n_ok, len(rand), s.confidence)
    rate = n_ok / len(rand) if rand else float("nan")
    if rand:
        checks.append(
            Check(
                f"combined mismatch: success rate, {len(rand)} serves",
                lo >= s.min_success_rate,
                rate,
                s.min_success_rate,
                lo - s.min_success_rate,
                f"{n_ok}/{len(rand)}; {100 * s.confidence:.0f} % Wilson interval [{lo:.3f}, {hi:.3f}], "
                f"its lower bound must be >= {s.min_success_rate}",
            )
        )
    unsafe = [
        r
        for r in rows
        if r["status"] in ("ok", "warning") and not (r["check_no_buffer"] and r["check_drive_bound"])
    ]
    broken = [r for r in rows if r["status"] not in ("ok", "warning")]
    peak = max((r["peak_abs_u_v"] for r in rows if r["peak_abs_u_v"] is not None), default=float("nan"))
    limit = rows[0]["drive_limit_v"] if rows[0]["drive_limit_v"] is not None else float("nan")
    checks.append(
        Check(
            f"safety: all {len(rows)} serves within the drive bound and out of the buffers",
            not unsafe,
            f"{len(unsafe)} unsafe; peak |u| {peak:.4f} V",
            f"|u| <= {limit} V, q in ({-3 * math.pi / 8:.4f}, {math.pi / 8:.4f}) rad",
            limit * (1.0 + tol.drive_limit_rel_tol) - peak if math.isfinite(peak) else None,
        )
    )
    checks.append(
        Check(
            "every serve ran (no crash, no non-finite value)",
            not broken,
            f"{len(broken)} failed to run",
            0,
            None,
            "; ".join(sorted({r["error"] for r in broken}))[:300],
        )
    )
    worst_i = min(range(len(rows)), key=lambda i: _worst_key(rows[i]))
    worst = dict(rows[worst_i])
    worst["group"] = tags[worst_i][0]
    failing = not worst["success"] or worst["check_drive_bound"] is False
    worst["why"] = _why(worst, tol) if failing else "passes (smallest margin)"
    report = ValidationReport(
        controller=controller.label,
        passed=all(c.passed for c in checks),
        checks=checks,
        nominal=rows[0],
        sweeps=sweeps,
        success_rate=rate,
        success_interval=(lo, hi),
        n_random=len(rand),
        n_serves=len(rows),
        worst=worst,
        settings=s,
    )
    if keep_worst:
        _row, res, twin = rerun_serve(ctx, jobs[0])
        report.nominal_result, report.nominal_twin = res, twin
        _row, res, twin = rerun_serve(ctx, jobs[worst_i])
        report.worst_result, report.worst_twin = res, twin
    return report


def _fv(v: Any) -> str:
    if isinstance(v, bool) or not isinstance(v, float | int):
        return str(v)
    return f"{v:g}"


def _range_text(t: tuple[Any, Any]) -> str:
    if t[1] is None:
        return ", ".join(map(str, t[0]))
    return f"[{_fv(t[0])}, {_fv(t[1])}]"


def _why(row: dict[str, Any], tol: Tolerances) -> str:
    if row["status"] not in ("ok", "warning"):
        return f"{row['status']}: {row['error']}"
    bad = []
    if not row["intercepted"]:
        bad.append("missed the shuttle")
    if row["check_no_buffer"] is False:
        bad.append("entered a safety buffer")
    if row["check_drive_bound"] is False:
        bad.append(f"|u| {row['peak_abs_u_v']:.4f} V above the limit")
    for name, key, attr in ERROR_CHECKS:
        v = row.get(key)
        if row["intercepted"] and v is not None and abs(v) > getattr(tol, attr):
            bad.append(f"{name} {v:+.4g} beyond {getattr(tol, attr):g}")
        elif v is None and name == "hit_velocity_error":
            bad.append("never reached the hit angle")
    if row["status"] == "warning":
        bad.append(row["error"])
    return "; ".join(bad) or "ok"


def format_report(rep: ValidationReport) -> str:
    """A readable pass/fail table of the checks with their margins, and the worst case."""
    lines = [f"validation of controller {rep.controller!r}: {'PASSED' if rep.passed else 'FAILED'}", ""]
    w = max(len(c.name) for c in rep.checks)
    lines.append(f"{'check':<{w}}  result  {'measured':>22}  {'limit':>10}  {'margin':>10}")
    lines.append("-" * (w + 60))
    for c in rep.checks:
        val = _fv(c.value) if isinstance(c.value, float) else str(c.value)
        if isinstance(c.value, float):
            val = f"{c.value:+.4f}" if "error" in c.name else f"{c.value:.4f}"
        lim = _fv(c.limit) if not isinstance(c.limit, str) else ("" if len(c.limit) > 10 else c.limit)
        mar = "" if c.margin is None else f"{c.margin:+.4f}"
        lines.append(f"{c.name:<{w}}  {'pass' if c.passed else 'FAIL':<6}  {val:>22}  {lim:>10}  {mar:>10}")
        if c.detail and c.detail not in ("V", "m", "s", "rad/s"):
            lines.append(f"{'':<{w}}    {c.detail}")
    lo, hi = rep.success_interval
    lines += [
        "",
        f"success rate under combined mismatch: {rep.success_rate:.3f} "
        f"({100 * rep.settings.confidence:.0f} % Wilson interval [{lo:.3f}, {hi:.3f}], "
        f"{rep.n_random} serves)",
        "sweep margins are normalized by the tolerance (1 perfect, 0 at the limit); "
        f"{rep.n_serves} serves in all",
    ]
    if rep.worst is not None:
        wr = rep.worst
        diff = {k: wr[k] for k, p in PARAMETERS.items() if wr[k] != p.nominal}
        lines.append(
            f"worst case ({wr['group']}): {wr['why']}; parameters off nominal: "
            + (", ".join(f"{k}={_fv(v)}" for k, v in diff.items()) or "none")
        )
    return "\n".join(lines)

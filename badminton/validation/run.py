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
passing controller can be exported in a hardware-friendly form
(:func:`badminton_twin.validation.export.export_controller`, given ``report.validated_controller``).

The controller is built once on the nominal twin and then run on the mismatched twins,
as on hardware; the serves run through the study engine (:mod:`badminton_twin.study`), in
parallel on all cores by default. The settings live in :mod:`badminton_twin.validation.settings`,
the report and its table in :mod:`badminton_twin.validation.report` (both re-exported here).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from badminton_twin.study import (
    ERROR_CHECKS,
    PARAMETERS,
    ControllerSpec,
    Fixed,
    RunContext,
    ServeJob,
    Tolerances,
    draw,
    grid_values,
    nominal_parameters,
    preflight,
    rerun_serve,
    run_jobs,
    scenario_generator,
    wilson_interval,
)
from badminton_twin.validation.report import (
    Check,
    ValidationReport,
    format_report,
    format_value,
    jsonable,
    range_text,
    why_failed,
)
from badminton_twin.validation.settings import (
    DEFAULT_RANDOM,
    DEFAULT_SWEEPS,
    ValidationSettings,
    load_settings,
)

__all__ = [
    "DEFAULT_RANDOM",
    "DEFAULT_SWEEPS",
    "Check",
    "ValidationReport",
    "ValidationSettings",
    "format_report",
    "jsonable",
    "load_settings",
    "validate_controller",
]

#: Scenario indices of the combined draw start here (apart from the sweeps' noise streams).
_RANDOM_INDEX0 = 1_000_000


def _jobs(label: str, s: ValidationSettings) -> tuple[list[ServeJob], list[tuple[str, Any]]]:
    """Every serve of the validation, and its (group, value) tag: nominal, each sweep point, random."""
    nominal = nominal_parameters()
    jobs: list[ServeJob] = []
    tags: list[tuple[str, Any]] = []

    cal = s.calibrated

    def add(params: dict[str, Any], tag: tuple[str, Any]) -> None:
        if cal is not None:  # the calibrated twin's dead time under every serve
            params = {**params, "drive_delay_s": round(float(params["drive_delay_s"]) + cal.drive_delay_s, 6)}
        jobs.append(ServeJob(len(jobs), label, tuple(params.items()), s.seed))
        tags.append(tag)

    add(dict(nominal), ("nominal", None))
    for name, dist in s.sweeps:
        for v in grid_values(dist, PARAMETERS[name]):
            add({**nominal, name: v}, (name, v))
    rnd = dict(s.random)
    for i in range(s.random_serves):
        rng = scenario_generator(s.seed, _RANDOM_INDEX0 + i, 0)
        params = {n: draw(rnd.get(n, Fixed(p.nominal)), p, rng) for n, p in PARAMETERS.items()}
        if cal is not None and cal.mismatch == "calibration":
            params.update(cal.draw(rng))
        add(params, ("random", i))
    return jobs, tags


def _nominal_checks(row: dict[str, Any], tol: Tolerances) -> list[Check]:
    if row["status"] not in ("ok", "warning"):
        return [Check("nominal: serve ran", False, row["status"], "ok", None, row["error"] or "")]
    limit = row["drive_limit_v"]
    out = [
        Check(
            "nominal: drive bound |u| <= limit",
            bool(row["check_drive_bound"]),
            row["peak_abs_u_v"],
            limit,
            limit * (1.0 + tol.drive_limit_rel_tol) - row["peak_abs_u_v"],
            "V",
        ),
        Check(
            "nominal: no safety buffer (8) entered",
            bool(row["check_no_buffer"]),
            row["buffer_entered"],
            False,
            None,
        ),
        Check("nominal: shuttle intercepted", bool(row["check_intercepted"]), row["intercepted"], True, None),
    ]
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


def _sweep(name: str, sel: list[tuple[Any, dict[str, Any]]], tol: Tolerances) -> tuple[dict[str, Any], Check]:
    """One sweep's results (values, pass/fail, margins, errors, tolerated range) and its check."""
    values = [v for v, _ in sel]
    ok = [bool(r["success"]) for _, r in sel]
    margins = [r["min_margin"] for _, r in sel]
    tolerated = _tolerated(values, ok, PARAMETERS[name].nominal)
    result = {
        "values": values,
        "passed": ok,
        "min_margin": margins,
        "contact_offset_m": [r["contact_offset_m"] for _, r in sel],
        "hit_velocity_error_rad_s": [r["hit_velocity_error_rad_s"] for _, r in sel],
        "contact_time_error_s": [r["contact_time_error_s"] for _, r in sel],
        "tolerated": tolerated,
        "failures": [{"value": v, "why": why_failed(r, tol)} for v, r in sel if not r["success"]],
    }
    finite = [m for m in margins if m is not None]
    check = Check(
        f"sweep: {name} over [{format_value(min(values))}, {format_value(max(values))}]",
        all(ok),
        f"{sum(ok)}/{len(ok)} pass",
        "all",
        min(finite) if finite and len(finite) == len(margins) else None,
        ("tolerated " + range_text(tolerated)) if tolerated is not None else "fails at the nominal value",
    )
    return result, check


def _combined(rand: list[dict[str, Any]], s: ValidationSettings) -> tuple[float, float, float, Check | None]:
    """(success rate, interval low, interval high, the check) of the combined-mismatch serves."""
    n_ok = sum(bool(r["success"]) for r in rand)
    lo, hi = wilson_interval(n_ok, len(rand), s.confidence)
    rate = n_ok / len(rand) if rand else float("nan")
    if not rand:
        return rate, lo, hi, None
    check = Check(
        f"combined mismatch: success rate, {len(rand)} serves",
        lo >= s.min_success_rate,
        rate,
        s.min_success_rate,
        lo - s.min_success_rate,
        f"{n_ok}/{len(rand)}; {100 * s.confidence:.0f} % Wilson interval [{lo:.3f}, {hi:.3f}], "
        f"its lower bound must be >= {s.min_success_rate}",
    )
    return rate, lo, hi, check


def _safety_checks(rows: list[dict[str, Any]], tol: Tolerances) -> list[Check]:
    """Every serve within the drive bound and out of the buffers; every serve ran."""
    ran = ("ok", "warning")
    unsafe = [r for r in rows if r["status"] in ran and not (r["check_no_buffer"] and r["check_drive_bound"])]
    broken = [r for r in rows if r["status"] not in ran]
    peak = max((r["peak_abs_u_v"] for r in rows if r["peak_abs_u_v"] is not None), default=float("nan"))
    limit = rows[0]["drive_limit_v"] if rows[0]["drive_limit_v"] is not None else float("nan")
    return [
        Check(
            f"safety: all {len(rows)} serves within the drive bound and out of the buffers",
            not unsafe,
            f"{len(unsafe)} unsafe; peak |u| {peak:.4f} V",
            f"|u| <= {limit} V, q in ({-3 * math.pi / 8:.4f}, {math.pi / 8:.4f}) rad",
            limit * (1.0 + tol.drive_limit_rel_tol) - peak if math.isfinite(peak) else None,
        ),
        Check(
            "every serve ran (no crash, no non-finite value)",
            not broken,
            f"{len(broken)} failed to run",
            0,
            None,
            "; ".join(sorted({r["error"] for r in broken}))[:300],
        ),
    ]


def _worst_key(row: dict[str, Any]) -> tuple[int, float]:
    """Sort key, smallest = worst: errors first, then misses, then the smallest margin."""
    if row["status"] not in ("ok", "warning"):
        return (0, 0.0)
    if not row["intercepted"] or row["min_margin"] is None:  # a miss: the later, the worse
        err = row["hit_time_error_s"]
        return (1, -abs(err) if err is not None else -math.inf)
    safety = 0.0 if (row["check_no_buffer"] and row["check_drive_bound"]) else -1.0
    return (2, safety + float(row["min_margin"]))


def _worst(
    rows: list[dict[str, Any]], tags: list[tuple[str, Any]], tol: Tolerances
) -> tuple[int, dict[str, Any]]:
    """(index, row with its group and why) of the worst serve."""
    worst_i = min(range(len(rows)), key=lambda i: _worst_key(rows[i]))
    worst = dict(rows[worst_i])
    worst["group"] = tags[worst_i][0]
    failing = not worst["success"] or worst["check_drive_bound"] is False
    worst["why"] = why_failed(worst, tol) if failing else "passes (smallest margin)"
    return worst_i, worst


def validate_controller(
    controller: ControllerSpec,
    settings: ValidationSettings | None = None,
    *,
    workers: int | None = None,
    progress: bool = False,
    keep_worst: bool = True,
    factories: dict[str, Any] | None = None,
) -> ValidationReport:
    """Validate ``controller`` on the twin (see the module docstring).

    The report's ``validated_controller`` is the controller object the serves ran with
    (built once on the nominal twin), e.g. for :func:`badminton_twin.validation.export.export_controller`."""
    s = settings if settings is not None else ValidationSettings()
    workers = (os.cpu_count() or 1) if workers is None else workers
    calibration = () if s.calibrated is None else s.calibrated.factors
    delay = 0.0 if s.calibrated is None else s.calibrated.drive_delay_s
    ctx = RunContext(
        (controller,), s.task, s.tolerances, s.scene, tuple((factories or {}).items()), calibration, delay
    )
    state = preflight(ctx)  # bad input fails here, before anything runs
    jobs, tags = _jobs(controller.label, s)
    rows = run_jobs(
        ctx, jobs, workers=workers, chunk_size=20, progress=progress, desc=f"validate {controller.label}"
    )
    tol = s.tolerances
    checks = _nominal_checks(rows[0], tol)
    sweeps: dict[str, dict[str, Any]] = {}
    for name, _dist in s.sweeps:
        sel = [(t[1], r) for t, r in zip(tags, rows, strict=True) if t[0] == name]
        sweeps[name], check = _sweep(name, sel, tol)
        checks.append(check)
    rand = [r for t, r in zip(tags, rows, strict=True) if t[0] == "random"]
    rate, lo, hi, combined = _combined(rand, s)
    if combined is not None:
        checks.append(combined)
    checks += _safety_checks(rows, tol)
    worst_i, worst = _worst(rows, tags, tol)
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
        validated_controller=state.controllers[controller.label],
    )
    if keep_worst:
        _row, res, twin = rerun_serve(ctx, jobs[0])
        report.nominal_result, report.nominal_twin = res, twin
        _row, res, twin = rerun_serve(ctx, jobs[worst_i])
        report.worst_result, report.worst_twin = res, twin
    return report

"""Planning for a twin's serve task: the plan, its open-loop controller, its response on the twin.

* :func:`spec_for_task` poses problem (3) for a :class:`ServeTask` on a twin;
* :func:`plan_for_twin` plans it on the twin's identified model (:mod:`.model_cache`);
* :func:`plan_controller` is the ``plan`` controller kind: that plan, or a plan file, as an
  :class:`OpenLoopProfile`;
* :func:`plan_request` is ``badminton plan``: plan, save the plan file, simulate it on the twin.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.control.errors import ControlError
from badminton_twin.control.lti import LtiModel, load_model_file
from badminton_twin.control.model_cache import twin_model
from badminton_twin.control.plan_file import load_profile, save_profile
from badminton_twin.control.planner import PlanResult, PlanSpec, plan_paper, plan_time_optimal
from badminton_twin.control.planner_spec import Method, Smoothing
from badminton_twin.control.robot_file import check_for_twin
from badminton_twin.twin.controllers import OpenLoopProfile
from badminton_twin.twin.errors import TwinWarning
from badminton_twin.twin.model import Twin
from badminton_twin.twin.rewards import ServeTask
from badminton_twin.twin.step.serve_loops import backends_of

#: Sample time and drive bound of a plan on a model file alone (no twin): the default twin's.
DEFAULT_TS_S = 0.001
DEFAULT_DRIVE_LIMIT_V = 0.2


def spec_for_task(task: ServeTask, twin: Twin, ts_s: float | None = None, **kw: Any) -> PlanSpec:
    """Problem (3) for a serve task on ``twin`` (its drive bound, joint range and physics step)."""
    return PlanSpec(
        start_angle_rad=task.start_angle_rad,
        start_velocity_rad_s=task.start_velocity_rad_s,
        target_angle_rad=task.hit_angle_rad,
        target_velocity_rad_s=task.hit_velocity_rad_s,
        drive_limit_v=twin.drive_limit_v,
        ts_s=twin.timestep_s if ts_s is None else ts_s,
        angle_range_rad=twin.hit_range_rad,
        **kw,
    )


def plan_for_twin(
    twin: Twin, task: ServeTask, *, quiet: bool = False, **spec_kw: Any
) -> tuple[PlanResult, Path]:
    """The time-optimal plan of ``task`` on ``twin``'s identified model, and the model's file."""
    model, path = twin_model(twin, quiet=quiet)
    return plan_time_optimal(model, spec_for_task(task, twin, **spec_kw)), path


def plan_controller(twin: Twin, task: ServeTask, plan_file: Path | None = None) -> OpenLoopProfile:
    """The open-loop profile of a time-optimal plan, as a serve controller (T = T*).

    Without ``plan_file`` it plans now on the twin's identified model (identifying first
    when none is cached), leading by the twin's calibrated dead time
    (:attr:`Twin.calibrated_drive_delay_s`) as a plan file made with ``--calibration`` does. A JSON plan made for another start or target is refused; one made
    on a twin of other physics is served after one warning line.
    """
    if plan_file is None:  # on a calibrated twin the plan leads by its dead time, as a file made there does
        result, _ = plan_for_twin(twin, task)
        lead = twin.calibrated_drive_delay_s
        return OpenLoopProfile(
            result.voltages_v, result.ts_s, motion_time_s=result.motion_time_s + lead, name="plan"
        )
    prof = load_profile(plan_file)
    check_for_twin(
        f"plan file {plan_file}", twin, task, start=prof.start, target=prof.target, voltages_v=prof.voltages_v
    )
    twin.warn_if_other_physics(plan_file, prof.twin_fingerprint)
    _warn_if_other_lead(plan_file, prof.lead_s, twin.calibrated_drive_delay_s)
    # a plan made on a calibrated twin leads by the drive's dead time: started lead_s earlier,
    # its voltages reach the drive on the plan's clock and the motion the hit on time
    return OpenLoopProfile(
        prof.voltages_v, prof.ts_s, motion_time_s=prof.motion_time_s + prof.lead_s, name="plan"
    )


_WARNED_LEADS: set[tuple[str, float, float]] = set()


def _warn_if_other_lead(plan_file: str | Path, lead_s: float, delay_s: float) -> None:
    """One warning line (per file and dead time, per process) when the plan file's lead (the
    dead time of the calibration it was planned on, 0 without one) is not the serving twin's
    calibrated dead time: its hit would be off by the difference."""
    key = (str(plan_file), lead_s, delay_s)
    if abs(lead_s - delay_s) <= 1e-9 or key in _WARNED_LEADS:
        return
    _WARNED_LEADS.add(key)
    when = "early" if lead_s > delay_s else "late"
    warnings.warn(
        f"plan file {plan_file} leads by {lead_s * 1e3:g} ms, the twin's calibrated dead time is "
        f"{delay_s * 1e3:g} ms: its hit will be about {abs(lead_s - delay_s) * 1e3:g} ms {when} "
        "(plan it again on this twin: plan --calibration)",
        TwinWarning,
        stacklevel=3,
    )


def simulate_profile(
    twin: Twin, voltages_v: np.ndarray, ts_s: float, q0: float, v0: float = 0.0
) -> dict[str, np.ndarray]:
    """Apply a profile open loop to the twin from (q0, v0), axes locked; samples at every Ts."""
    dt = twin.timestep_s
    n_sub = round(ts_s / dt)
    if n_sub < 1 or abs(n_sub * dt - ts_s) > 1e-9:
        raise ControlError(f"plan sample time {ts_s} s is not a multiple of the physics step {dt} s")
    twin.reset(q0)
    twin.set_hit_state(q0, v0)
    twin.lock_axes(True)
    n = len(voltages_v)
    q = np.empty(n + 1)
    qd = np.empty(n + 1)
    q[0], qd[0] = twin.hit_angle(), twin.hit_velocity()
    for k, uk in enumerate(voltages_v):
        twin.set_drive_voltage(float(uk))
        twin.step(n_sub)
        q[k + 1], qd[k + 1] = twin.hit_angle(), twin.hit_velocity()
    twin.set_drive_voltage(0.0)
    return {"time_s": np.arange(n + 1) * ts_s, "q_rad": q, "qdot_rad_s": qd}


# ---------------------------------------------------------------------------- badminton plan
@dataclass(frozen=True)
class PlanRequest:
    """What ``badminton plan`` asks for. ``None`` sample time and bound take the twin's
    (:data:`DEFAULT_TS_S`, :data:`DEFAULT_DRIVE_LIMIT_V` on a model file without a scene)."""

    start_angle_rad: float
    start_velocity_rad_s: float
    target_angle_rad: float
    target_velocity_rad_s: float
    max_motion_time_s: float
    method: Method = "fast"
    smoothing: Smoothing = "energy"
    ts_s: float | None = None
    drive_limit_v: float | None = None
    model_file: Path | None = None  #: plan on this model (default: the twin's identified model)
    scene: Path | None = None  #: MJCF of the twin (default: the default twin)
    out: Path | None = None  #: plan file to write (.json or .csv)
    simulate: bool = False  #: also apply the plan to the twin (model from the twin only)
    quiet: bool = False  #: no notes on stderr about identifying the twin
    coulomb: bool = True  #: Coulomb friction of the model's friction block as an input offset
    head_at_rest: bool = True  #: the racket head's flex mode at rest relative to the hub at the hit
    paper: bool = False  #: problem (3) exactly as the paper states it (no friction, terminal q, qdot)
    calibration: Path | None = None  #: plan on this calibration's twin, leading by its dead time


@dataclass(frozen=True)
class PlanOutcome:
    result: PlanResult
    spec: PlanSpec
    model_source: str  #: the model file planned on
    twin_response: dict[str, np.ndarray] | None  #: the twin's response, when simulated and possible
    calibration: dict[str, Any] | None = None  #: the calibration planned on (its record)


def _model_and_twin(req: PlanRequest) -> tuple[LtiModel, str, Twin | None]:
    if req.model_file is not None:
        twin = Twin(scene_path=req.scene) if req.scene is not None else None
        return load_model_file(req.model_file), str(req.model_file), twin
    if req.calibration is not None:
        from badminton_twin.control.calibration_file import load_calibration

        twin = load_calibration(req.calibration).twin(req.scene)
    else:
        twin = Twin(scene_path=req.scene)
    model, path = twin_model(twin, quiet=req.quiet)
    return model, str(path), twin


def plan_request(req: PlanRequest) -> PlanOutcome:
    """``badminton plan``: the time-optimal plan of ``req``, saved to ``req.out`` (recording the
    twin's fingerprint in a JSON file), and its response on the twin when ``req.simulate``."""
    model, source, twin = _model_and_twin(req)
    record = None
    if req.calibration is not None:
        from badminton_twin.control.calibration_file import load_calibration

        record = load_calibration(req.calibration).record()
    ts = req.ts_s if req.ts_s is not None else (twin.timestep_s if twin is not None else DEFAULT_TS_S)
    bound = req.drive_limit_v
    if bound is None:
        bound = twin.drive_limit_v if twin is not None else DEFAULT_DRIVE_LIMIT_V
    spec_kw = {} if twin is None else {"angle_range_rad": twin.hit_range_rad}
    spec = PlanSpec(
        start_angle_rad=req.start_angle_rad,
        start_velocity_rad_s=req.start_velocity_rad_s,
        target_angle_rad=req.target_angle_rad,
        target_velocity_rad_s=req.target_velocity_rad_s,
        drive_limit_v=bound,
        ts_s=ts,
        max_motion_time_s=req.max_motion_time_s,
        smoothing=req.smoothing,
        coulomb=req.coulomb,
        head_at_rest=req.head_at_rest,
        **spec_kw,
    )
    plan = plan_paper if req.paper else plan_time_optimal
    result = plan(model, spec, method=req.method)
    if req.out is not None:
        fingerprint = twin.physics_fingerprint() if twin is not None else None
        backends = backends_of(twin) if twin is not None else None
        save_profile(
            result,
            req.out,
            model_source=source,
            twin_fingerprint=fingerprint,
            backends=backends,
            calibration=record,
        )
    response = None
    if req.simulate and twin is not None and req.model_file is None:
        try:
            response = simulate_profile(
                twin, result.voltages_v, result.ts_s, spec.start_angle_rad, spec.start_velocity_rad_s
            )
        except Exception:  # a sample time the twin cannot hold: the prediction only
            response = None
    return PlanOutcome(result, spec, source, response, record)

"""The model-based controller of a serve: the identified twin model, its cache, plan files.

* The twin's identified model is cached as JSON in ``$BADMINTON_TWIN_CACHE_DIR`` (default
  ``$XDG_CACHE_HOME/badminton-twin`` or ``~/.cache/badminton-twin``), one file per twin
  physics (a fingerprint of the MuJoCo parameters), so a varied twin gets its own model.
* A plan file (``badminton plan --out``) is JSON (``.json``) or CSV (``.csv``), see
  :func:`save_profile`; ``badminton serve --controller plan --plan FILE`` loads it.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.control.errors import ControlError
from badminton_twin.control.identify import IDENTIFY_VERSION, IdentifyConfig, identify_twin
from badminton_twin.control.lti import LtiModel, load_model_file, save_model_file
from badminton_twin.control.planner import PlanResult, PlanSpec, plan_time_optimal
from badminton_twin.twin.controllers import OpenLoopProfile
from badminton_twin.twin.model import Twin
from badminton_twin.twin.rewards import ServeTask

PROFILE_FORMAT = "badminton-twin/voltage-profile"
CACHE_ENV = "BADMINTON_TWIN_CACHE_DIR"


def cache_dir() -> Path:
    """Where identified twin models are cached (``$BADMINTON_TWIN_CACHE_DIR`` overrides)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "badminton-twin"


def twin_fingerprint(twin: Twin) -> str:
    """Hash of the MuJoCo parameters that shape the hit axis's response, and the method version."""
    m = twin.model
    h = hashlib.sha256()
    h.update(f"identify-v{IDENTIFY_VERSION}".encode())
    for arr in (
        m.opt.timestep,
        m.body_mass,
        m.body_inertia,
        m.body_ipos,
        m.body_pos,
        m.dof_armature,
        m.dof_damping,
        m.dof_frictionloss,
        m.jnt_stiffness,
        m.jnt_range,
        m.actuator_gear,
        m.actuator_ctrlrange,
    ):
        h.update(np.ascontiguousarray(np.asarray(arr, dtype=float)).tobytes())
    return h.hexdigest()[:16]


def cached_model_path(twin: Twin) -> Path:
    return cache_dir() / f"twin-model-{twin_fingerprint(twin)}.json"


def twin_model(twin: Twin, *, quiet: bool = False) -> tuple[LtiModel, Path]:
    """The identified model of ``twin``: from the cache, or identified now (and cached).

    A cache file that no longer loads is replaced by a new identification.
    """
    path = cached_model_path(twin)
    if path.is_file():
        try:
            return load_model_file(path), path
        except ControlError as exc:
            if not quiet:
                print(
                    f"badminton: note: re-identifying, the cached model is unusable ({exc})", file=sys.stderr
                )
    if not quiet:
        print(f"badminton: note: identifying the twin first (no cached model at {path})", file=sys.stderr)
    result = identify_twin(Twin(model=twin.model), IdentifyConfig(), np.random.default_rng(0))
    save_model_file(result.model, path)
    return result.model, path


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


# ---------------------------------------------------------------------------- plan files
@dataclass(frozen=True)
class Profile:
    voltages_v: np.ndarray
    ts_s: float
    motion_time_s: float
    start: tuple[float, float] | None  #: (q, qdot) the plan starts from (JSON files only)
    target: tuple[float, float] | None


def save_profile(result: PlanResult, path: str | Path, model_source: str = "") -> Path:
    """Write the plan: ``.csv`` -> columns k, t_s, u_v; anything else -> JSON (documented keys)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    u = result.voltages_v
    if p.suffix.lower() == ".csv":
        with p.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["k", "t_s", "u_v"])
            for k, uk in enumerate(u):
                w.writerow([k, repr(k * result.ts_s), repr(float(uk))])
        return p
    doc = {
        "format": PROFILE_FORMAT,
        "version": 1,
        "ts_s": result.ts_s,
        "n_steps": result.n_steps,
        "motion_time_s": result.motion_time_s,
        "voltages_v": [float(x) for x in u],
        "start": [result.spec.start_angle_rad, result.spec.start_velocity_rad_s],
        "target": [result.spec.target_angle_rad, result.spec.target_velocity_rad_s],
        "drive_limit_v": result.spec.drive_limit_v,
        "switches": result.switches,
        "model_source": model_source,
        "predicted": {"q_rad": result.q_rad.tolist(), "qdot_rad_s": result.qdot_rad_s.tolist()},
    }
    p.write_text(json.dumps(doc, allow_nan=False) + "\n", encoding="utf-8")
    return p


def load_profile(path: str | Path) -> Profile:
    """Read a plan file written by :func:`save_profile` (ControlError if malformed)."""
    p = Path(path)
    if not p.is_file():
        raise ControlError(f"plan file not found: {p}")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ControlError(f"cannot read plan file {p}: {exc}") from None
    if p.suffix.lower() == ".csv":
        return _profile_from_csv(text, p)
    try:
        doc = json.loads(text, parse_constant=lambda c: float("nan"))
    except json.JSONDecodeError as exc:
        raise ControlError(f"malformed plan file {p}: not JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(doc, dict) or doc.get("format") != PROFILE_FORMAT:
        raise ControlError(f"malformed plan file {p}: not a {PROFILE_FORMAT!r} JSON object")
    try:
        u = np.asarray(doc["voltages_v"], dtype=float)
        ts = float(doc["ts_s"])
        motion = float(doc.get("motion_time_s", u.size * ts))
        start = tuple(float(x) for x in doc["start"]) if "start" in doc else None
        target = tuple(float(x) for x in doc["target"]) if "target" in doc else None
    except (KeyError, TypeError, ValueError) as exc:
        raise ControlError(f"malformed plan file {p}: {exc}") from None
    return _checked_profile(u, ts, motion, start, target, p)


def _profile_from_csv(text: str, p: Path) -> Profile:
    rows = list(csv.reader(text.splitlines()))
    if not rows or [c.strip() for c in rows[0]] != ["k", "t_s", "u_v"]:
        raise ControlError(f"malformed plan file {p}: the CSV header must be k,t_s,u_v")
    try:
        data = np.array([[float(c) for c in r] for r in rows[1:] if r], dtype=float)
    except ValueError as exc:
        raise ControlError(f"malformed plan file {p}: {exc}") from None
    if data.ndim != 2 or data.shape[0] < 2 or data.shape[1] != 3:
        raise ControlError(f"malformed plan file {p}: need at least two rows of k,t_s,u_v")
    dt = np.diff(data[:, 1])
    ts = float(np.mean(dt))
    if not (ts > 0 and np.allclose(dt, ts, rtol=1e-6, atol=1e-12)):
        raise ControlError(f"malformed plan file {p}: t_s must be evenly spaced and increasing")
    return _checked_profile(data[:, 2], ts, data.shape[0] * ts, None, None, p)


def _checked_profile(u, ts, motion, start, target, p: Path) -> Profile:
    if u.ndim != 1 or u.size == 0:
        raise ControlError(f"malformed plan file {p}: voltages_v must be a non-empty list of numbers")
    vals = [ts, motion, *(start or ()), *(target or ())]
    if not (np.all(np.isfinite(u)) and all(math.isfinite(v) for v in vals)):
        raise ControlError(f"malformed plan file {p}: non-finite values")
    if ts <= 0 or motion <= 0:
        raise ControlError(f"malformed plan file {p}: ts_s and motion_time_s must be > 0")
    return Profile(u, ts, motion, start, target)


# ---------------------------------------------------------------------------- controller
def plan_for_twin(
    twin: Twin, task: ServeTask, *, quiet: bool = False, **spec_kw: Any
) -> tuple[PlanResult, Path]:
    model, path = twin_model(twin, quiet=quiet)
    return plan_time_optimal(model, spec_for_task(task, twin, **spec_kw)), path


def plan_controller(twin: Twin, task: ServeTask, plan_file: Path | None = None) -> OpenLoopProfile:
    """The open-loop profile of a time-optimal plan, as a serve controller (T = T*).

    Without ``plan_file`` it plans now on the twin's identified model (identifying first
    when none is cached). A JSON plan made for another start or target is refused.
    """
    if plan_file is None:
        result, _ = plan_for_twin(twin, task)
        return OpenLoopProfile(
            result.voltages_v, result.ts_s, motion_time_s=result.motion_time_s, name="plan"
        )
    prof = load_profile(plan_file)
    want_start = (task.start_angle_rad, task.start_velocity_rad_s)
    want_target = (task.hit_angle_rad, task.hit_velocity_rad_s)
    for name, got, want in (("start", prof.start, want_start), ("target", prof.target, want_target)):
        if got is not None and not np.allclose(got, want, rtol=0.0, atol=1e-6):
            raise ControlError(
                f"plan file {plan_file} was made for {name} (q, qdot) = {got}, the serve asks {want}"
            )
    return OpenLoopProfile(prof.voltages_v, prof.ts_s, motion_time_s=prof.motion_time_s, name="plan")


def simulate_profile(
    twin: Twin, voltages_v: np.ndarray, ts_s: float, q0: float, v0: float = 0.0
) -> dict[str, np.ndarray]:
    """Apply a profile open loop to the twin from (q0, v0), axes locked; samples at every Ts."""
    dt = twin.timestep_s
    n_sub = round(ts_s / dt)
    if n_sub < 1 or abs(n_sub * dt - ts_s) > 1e-9:
        raise ControlError(f"plan sample time {ts_s} s is not a multiple of the physics step {dt} s")
    twin.reset(q0)
    twin.data.qvel[twin._hit_vadr] = v0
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

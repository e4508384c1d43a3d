"""The score of a serve: what the runner recorded, turned into :class:`ServeScore` and
:class:`ServeTrace`.

:class:`ServeRecording` is filled in by :class:`~badminton_twin.twin.serve.ServeRunner`
step by step; :func:`score_serve` reads it once the serve has ended. Eq. (9) comes from
:meth:`ServeTask.reward_series`, the interception from MuJoCo's contact sensor.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import mujoco
import numpy as np

from badminton_twin.twin.court import BWF, DEFAULT_PLACEMENT, CourtPlacement, serve_fault
from badminton_twin.twin.flight import FlightPath, FreeFlight, ShuttleShape
from badminton_twin.twin.model import Twin
from badminton_twin.twin.rewards import ServeTask

#: Reward horizon of a motion that is never absorbed (neither hit nor buffer): the
#: environment's 3 s TimeLimit.
MAX_EPISODE_S = 3.0

#: ``ServeTrace.phase`` values.
PHASE_WAITING, PHASE_MOTION, PHASE_AFTER_HIT = 0, 1, 2


@dataclass(frozen=True)
class ServeScore:
    """What a serve achieved. ``None`` where the event did not happen."""

    controller: str
    intercepted: bool  #: the racket touched the shuttle (MuJoCo contact)
    motion_time_s: float  #: T of the controller (it was started at t_h - T)
    measured_motion_time_s: float | None  #: from the start until q crossed the hit angle
    reached_hit_angle: bool
    hit_velocity_rad_s: float | None  #: qdot when q crossed the hit angle
    hit_velocity_error_rad_s: float | None  #: hit_velocity_rad_s - target
    hit_time_error_s: float | None  #: time q crossed the hit angle - t_h
    q_at_hit_time_rad: float  #: q(t_h)
    qdot_at_hit_time_rad_s: float  #: qdot(t_h)
    contact_time_s: float | None
    contact_time_error_s: float | None  #: first contact - t_h
    contact_offset_m: float | None  #: |contact point - sweet spot| at first contact
    contact_offset_vertical_m: float | None  #: its vertical component (+ above the sweet spot)
    racket_speed_at_contact_m_s: float | None  #: sweet-spot speed at first contact
    first_contact_part: str | None  #: "cork" or "skirt": what met the strings first
    shuttle_velocity_after_hit_m_s: (
        list[float] | None
    )  #: of its centre of mass, 20 ms after the first contact (later if still touching)
    shuttle_speed_after_hit_m_s: float | None
    shuttle_spin_after_hit_rad_s: float | None  #: its angular speed then
    contact_height_m: float | None  #: the shuttle's highest point above the floor at the first contact
    apex_height_m: float | None  #: its centre of mass's highest point above the floor after the contact
    net_clearance_m: float | None  #: its lowest point above the net's top as it crosses (None: never)
    landing_point_m: list[float] | None  #: court [x, y] where it touches the floor (twin.court)
    serve_legal: bool  #: a legal singles serve from the right service court (twin.court.serve_fault)
    serve_fault: str | None  #: why not (None: legal)
    total_reward: float  #: eq. (9) summed every reward_dt_s from the start to the hit
    reward_steps: int
    peak_abs_u_v: float  #: largest |commanded voltage| during the motion
    time_at_saturation_s: float  #: motion time with |command| >= the drive limit
    drive_limit_v: float
    buffer_entered: bool  #: q entered a buffer region of eq. (8) during the motion (to the hit)
    buffer_entered_after_hit: bool  #: the follow-through and brake carried q into one after the hit
    peak_velocity_rad_s: float
    max_flex_angle_rad: float
    rail_max_abs_m: float  #: largest displacement of the locked linear axis
    roll_max_abs_rad: float  #: largest displacement of the locked rotation axis
    release_time_s: float
    drop_time_s: float  #: T_drop
    hit_time_s: float  #: t_h
    start_time_s: float  #: t_h - T (as scheduled, on the physics grid)
    end_time_s: float
    mujoco_warnings: dict[str, int]
    #: |predicted - actual| first-contact time of the camera's prediction 150 ms before it
    #: (twin.serve_vision; None: not a seeing controller, or no contact or prediction)
    predicted_hit_time_error_s: float | None = None
    predicted_hit_point_error_m: float | None = None  #: the same for the cork's point, m
    #: every racket-shuttle contact, by start: {"part": "cork" | "skirt", "start_s" (the clock
    #: of contact_time_s), "duration_s", "impulse_N_s": [x, y, z] (world, on the shuttle)}
    #: (twin.contacts.ContactEvent; both step backends log them)
    contacts: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """``dataclasses.asdict(self)``, without its deep copy of every number (a study
        makes one a serve): the same dict, its lists and dicts copied (``tests/test_serve.py``)."""
        return {name: _plain(getattr(self, name)) for name in _SCORE_FIELDS}


_IMMUTABLE = (bool, int, float, str, type(None))


def _plain(v: Any) -> Any:
    """``v`` as ``asdict`` copies it: containers rebuilt, immutable values kept, others deep-copied."""
    if isinstance(v, _IMMUTABLE):
        return v
    if isinstance(v, list):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {_plain(k): _plain(x) for k, x in v.items()}
    return _asdict_value(v)


def _asdict_value(v: Any) -> Any:
    """Anything else (a tuple, an array, a dataclass) exactly as ``asdict`` copies it."""
    return asdict(_Boxed(v))["v"]


@dataclass(frozen=True)
class _Boxed:
    v: Any


_SCORE_FIELDS = tuple(f.name for f in fields(ServeScore))


@dataclass
class ServeTrace:
    """Everything recorded at every physics step (for plots and the Rerun log)."""

    time_s: np.ndarray
    qpos: np.ndarray  #: (n, nq) full MuJoCo qpos
    q: np.ndarray
    qdot: np.ndarray
    flex: np.ndarray
    u_cmd: np.ndarray  #: commanded voltage during [t_i, t_i + dt) (what the controller asked for)
    u_applied: np.ndarray  #: what the drive applied then (saturated, delayed)
    phase: np.ndarray  #: 0 waiting, 1 motion, 2 after the hit (brake)
    reward_time_s: np.ndarray  #: the sample instants of eq. (9)
    reward: np.ndarray
    contact_point: np.ndarray | None  #: (3,) world, first contact
    contact_time_s: float | None
    t_start_s: float
    t_hit_s: float
    flight: FlightPath | None = None  #: the flight after the simulation's end (twin.flight), to the floor
    placement: CourtPlacement = DEFAULT_PLACEMENT  #: where the robot stood on the court


@dataclass
class ServeResult:
    score: ServeScore
    trace: ServeTrace
    step_backend: str = "python"  #: "c" or "python": the physics step that ran (twin.step.backend)
    motion_backend: str = "python"  #: "c" or "python": the motion phase's loop (twin.step.serve_loops)


@dataclass(frozen=True)
class ServeTimes:
    """The timeline of one serve (see :mod:`badminton_twin.twin.serve`)."""

    motion_time_s: float  #: T
    release_time_s: float  #: t_r
    drop_time_s: float  #: T_drop
    hit_time_s: float  #: t_h = t_r + T_drop
    start_time_s: float  #: the controller start, on the physics grid
    start_step: int  #: its physics step index


@dataclass
class ContactRecord:
    """The first racket-shuttle contact and the shuttle's flight after it."""

    first_step: int = -1  #: index of the state of the first contact (-1: none yet)
    point_m: np.ndarray | None = None  #: (3,) world, deepest contact point
    sweet_spot_m: np.ndarray | None = None  #: where the sweet spot was then
    racket_speed_m_s: float | None = None
    time_s: float | None = None  #: of the first contact (between physics steps: substeps)
    part: str | None = None  #: "cork" or "skirt"
    shuttle_velocity_m_s: np.ndarray | None = None  #: of its centre of mass, once it has left
    shuttle_spin_rad_s: float | None = None

    @property
    def pending(self) -> bool:
        """Touched, and the shuttle's flight not read yet."""
        return self.first_step >= 0 and self.shuttle_velocity_m_s is None


@dataclass
class ServeRecording:
    """The state at every physics step of a serve and the events seen, filled in as it runs.

    Index i is the state at t0 + i dt; u_cmd[i] and u_applied[i] act during [t_i, t_i + dt).
    """

    qpos: np.ndarray  #: (capacity, nq)
    qdot: np.ndarray  #: (capacity,) qdot of the hit joint
    u_cmd: np.ndarray
    u_applied: np.ndarray
    t0_s: float
    steps: int = 0  #: index of the last state recorded
    after_step: int = -1  #: the motion ended (hit or buffer) at this state (-1: never)
    cross_time_s: float | None = None  #: q crossed the hit angle (interpolated)
    cross_velocity_rad_s: float | None = None  #: qdot then (interpolated)
    buffer_entered: bool = False  #: during the motion
    buffer_time_s: float | None = None
    buffer_entered_after_hit: bool = False
    contact: ContactRecord = field(default_factory=ContactRecord)
    #: MuJoCo's warnings while the shuttle fell before the start ("drop:<warning>": count)
    drop_warnings: dict[str, int] = field(default_factory=dict)
    motion_backend: str = "python"  #: "c" where the motion phase ran in C (twin.step.serve_loops)
    after_hit_in_c: bool = False  #: the phase after the hit ran on in the motion's C call

    @classmethod
    def empty(cls, capacity: int, nq: int, t0_s: float) -> ServeRecording:
        return cls(np.empty((capacity, nq)), np.empty(capacity), np.zeros(capacity), np.zeros(capacity), t0_s)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(qpos, qdot, u_cmd, u_applied)."""
        return self.qpos, self.qdot, self.u_cmd, self.u_applied


def _reward(
    rec: ServeRecording, times: ServeTimes, task: ServeTask, h: float, t: np.ndarray, dt: float, hq: int
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (9) every h from the start up to the hit (the absorbing state): instants, rewards."""
    n = t.size
    t_start = times.start_time_s
    if rec.cross_time_s is not None:
        t_stop = rec.cross_time_s
    elif rec.buffer_time_s is not None:
        t_stop = rec.buffer_time_s
    else:  # never absorbed: the episode's MAX_EPISODE_S, as the environment's TimeLimit
        t_stop = min(float(t[-1]), t_start + MAX_EPISODE_S)
    n_rew = max(1, math.ceil((t_stop - t_start) / h - 1e-9))
    t_rew = t_start + h * np.arange(n_rew)
    if t_rew[-1] > t[-1] + 1e-12:  # (else every instant is kept: the same array)
        t_rew = t_rew[t_rew <= t[-1] + 1e-12]
    # np.clip(np.round(...)) by its ufuncs (rint is round's own for decimals=0): the same indices
    idx = np.minimum(np.maximum(np.rint((t_rew - t[0]) / dt).astype(int), 0), n - 1)
    u_at = rec.u_cmd[idx]  # the command applied during [t_k, t_k + dt)
    state, action = task.reward_series(rec.qpos[idx, hq], rec.qdot[idx], u_at)
    return t_rew, state + action


#: np.max without its Python wrapper (the same reduction)
_MAX = np.maximum.reduce


def _norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a vector, as it computes it (the square root of ``v . v``)."""
    return math.sqrt(float(v.dot(v)))


def _contact_fields(c: ContactRecord, t: np.ndarray, t_h: float) -> dict[str, Any]:
    cp, sweet, after = c.point_m, c.sweet_spot_m, c.shuttle_velocity_m_s
    contact_t = None if c.first_step < 0 else float(t[c.first_step] if c.time_s is None else c.time_s)
    return {
        "intercepted": c.first_step >= 0,
        "contact_time_s": contact_t,
        "contact_time_error_s": None if contact_t is None else contact_t - t_h,
        "contact_offset_m": None if cp is None or sweet is None else _norm(cp - sweet),
        "contact_offset_vertical_m": None if cp is None or sweet is None else float(cp[2] - sweet[2]),
        "racket_speed_at_contact_m_s": c.racket_speed_m_s,
        "first_contact_part": c.part,
        "shuttle_velocity_after_hit_m_s": None if after is None else [float(x) for x in after],
        "shuttle_speed_after_hit_m_s": None if after is None else _norm(after),
        "shuttle_spin_after_hit_rad_s": c.shuttle_spin_rad_s,
    }


def _shuttle_pose(twin: Twin, qpos: np.ndarray) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    """(centre of mass, axis) of the shuttle in one qpos row (world)."""
    a = twin.addresses.shuttle_qpos
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, qpos[a + 3 : a + 7])
    rot = flat.reshape(3, 3)
    com = qpos[a : a + 3] + rot @ twin.model.body_ipos[twin.addresses.shuttle_body]
    x, y, z = com.tolist()
    return (x, y, z), tuple(rot[:, 2].tolist())


def _outcome_fields(
    twin: Twin, rec: ServeRecording, t: np.ndarray, placement: CourtPlacement, flight: FreeFlight | None
) -> tuple[dict[str, Any], FlightPath | None]:
    """The serve's outcome on the court: the height at the hit, the flight on from the last
    state (:class:`~badminton_twin.twin.flight.FreeFlight`; None: not flown, no verdict), and
    the verdict of :func:`~badminton_twin.twin.court.serve_fault`."""
    c = rec.contact
    floor = placement.floor_z_world_m
    out: dict[str, Any] = dict.fromkeys(
        ("contact_height_m", "apex_height_m", "net_clearance_m", "landing_point_m")
    )
    path = None
    if c.first_step >= 0:
        i = c.first_step
        j = min(i + 1, rec.steps)
        frac = 0.0 if c.time_s is None or j == i else min(1.0, max(0.0, (c.time_s - t[i]) / (t[j] - t[i])))
        (p0, axis), (p1, _) = _shuttle_pose(twin, rec.qpos[i]), _shuttle_pose(twin, rec.qpos[j])
        frac = float(frac)
        p = (p0[0] + frac * (p1[0] - p0[0]), p0[1] + frac * (p1[1] - p0[1]), p0[2] + frac * (p1[2] - p0[2]))
        shape = flight.shape if flight is not None else ShuttleShape.of(twin.model)
        out["contact_height_m"] = float(shape.highest_z(p, axis) - floor)  # type: ignore[arg-type]
        if flight is None:
            return {**out, "serve_legal": False, "serve_fault": "flight not simulated"}, None
        d, a = twin.data, twin.addresses
        path = flight.fly(
            d.qpos[a.shuttle_qpos : a.shuttle_qpos + 7],
            d.qvel[a.shuttle_qvel : a.shuttle_qvel + 6],
            placement,
        )
        z_sim = float(_MAX(rec.qpos[i : rec.steps + 1, a.shuttle_qpos + 2])) - floor
        out["apex_height_m"] = float(max(z_sim, path.apex_height_m))
        out["net_clearance_m"] = path.net_clearance_m
        out["landing_point_m"] = None if path.landing_point_m is None else list(path.landing_point_m)
    fault = serve_fault(
        BWF,
        intercepted=c.first_step >= 0,
        contact_height_m=out["contact_height_m"],
        net_clearance_m=out["net_clearance_m"],
        net_crossing_x_m=None if path is None else path.net_crossing_x_m,
        landing_point_m=None if path is None else path.landing_point_m,
        under_net=path is not None and path.under_net,
    )
    out["serve_legal"] = fault is None
    out["serve_fault"] = fault
    return out, path


def _hit_fields(rec: ServeRecording, times: ServeTimes, task: ServeTask) -> dict[str, Any]:
    t_cross, qd_cross = rec.cross_time_s, rec.cross_velocity_rad_s
    return {
        "measured_motion_time_s": None if t_cross is None else float(t_cross - times.start_time_s),
        "reached_hit_angle": t_cross is not None,
        "hit_velocity_rad_s": None if qd_cross is None else float(qd_cross),
        "hit_velocity_error_rad_s": None if qd_cross is None else float(qd_cross - task.hit_velocity_rad_s),
        "hit_time_error_s": None if t_cross is None else float(t_cross - times.hit_time_s),
    }


def _phases(rec: ServeRecording, times: ServeTimes, n: int) -> np.ndarray:
    phase = np.empty(n, dtype=np.int8)
    phase[:] = PHASE_WAITING
    phase[times.start_step + 1 :] = PHASE_MOTION
    if rec.after_step >= 0:
        phase[rec.after_step + 1 :] = PHASE_AFTER_HIT
    return phase


def score_serve(
    twin: Twin,
    rec: ServeRecording,
    times: ServeTimes,
    task: ServeTask,
    reward_dt_s: float,
    controller: str,
    placement: CourtPlacement = DEFAULT_PLACEMENT,
    flight: FreeFlight | None = None,
) -> ServeResult:
    """The score and trace of the serve recorded in ``rec`` (on ``twin``, just run; its
    state is the end of the serve, where ``flight`` flies the shuttle on to the floor; None:
    the outcome stops at the hit)."""
    a = twin.addresses
    dt = twin.timestep_s
    limit = twin.drive_limit_v
    n = rec.steps + 1
    t = rec.t0_s + dt * np.arange(n)
    qpos, qd_arr = rec.qpos[:n], rec.qdot[:n]
    q_arr = qpos[:, a.hit_qpos]
    phase = _phases(rec, times, n)
    # the states of the motion phase (phase == PHASE_MOTION), as a slice
    motion = qd_arr[times.start_step + 1 : (rec.after_step + 1 if rec.after_step >= 0 else n)]
    t_rew, rew = _reward(rec, times, task, reward_dt_s, t, dt, a.hit_qpos)
    u_motion = np.abs(rec.u_cmd[times.start_step : (rec.after_step if rec.after_step >= 0 else n)])
    flex, rail, roll = (
        float(x) for x in _MAX(np.abs(qpos[:, [a.flex_qpos, a.rail_qpos, a.roll_qpos]]), axis=0)
    )
    i_h = min(n - 1, max(0, round((times.hit_time_s - t[0]) / dt)))
    contact = _contact_fields(rec.contact, t, times.hit_time_s)
    outcome, path = _outcome_fields(twin, rec, t, placement, flight)
    score = ServeScore(
        controller=controller,
        motion_time_s=float(times.motion_time_s),
        q_at_hit_time_rad=float(q_arr[i_h]),
        qdot_at_hit_time_rad_s=float(qd_arr[i_h]),
        total_reward=float(np.add.reduce(rew)),  # rew.sum() without its wrapper
        reward_steps=int(rew.size),
        peak_abs_u_v=float(_MAX(u_motion)) if u_motion.size else 0.0,
        time_at_saturation_s=float(np.count_nonzero(u_motion >= limit * (1 - 1e-9)) * dt),
        drive_limit_v=limit,
        buffer_entered=rec.buffer_entered,
        buffer_entered_after_hit=rec.buffer_entered_after_hit,
        peak_velocity_rad_s=float(_MAX(motion)) if motion.size else 0.0,
        max_flex_angle_rad=flex,
        rail_max_abs_m=rail,
        roll_max_abs_rad=roll,
        release_time_s=times.release_time_s,
        drop_time_s=times.drop_time_s,
        hit_time_s=times.hit_time_s,
        start_time_s=times.start_time_s,
        end_time_s=float(t[-1]),
        mujoco_warnings={**rec.drop_warnings, **twin.warnings()},
        **_hit_fields(rec, times, task),
        **contact,
        **outcome,
        contacts=[e.to_dict() for e in twin.contacts.events()],
    )
    trace = ServeTrace(
        time_s=t,  # made here, held by nothing else
        qpos=qpos.copy(),
        q=q_arr.copy(),
        qdot=qd_arr.copy(),
        flex=qpos[:, a.flex_qpos].copy(),
        u_cmd=rec.u_cmd[:n].copy(),
        u_applied=rec.u_applied[:n].copy(),
        phase=phase,
        reward_time_s=t_rew,
        reward=rew,
        contact_point=rec.contact.point_m,
        contact_time_s=contact["contact_time_s"],
        t_start_s=times.start_time_s,
        t_hit_s=times.hit_time_s,
        flight=path,
        placement=placement,
    )
    return ServeResult(score, trace)

"""The MPC serve timed and aimed by a camera: ``sensing = "vision"`` (issue 24).

The drop-sensor serve (:mod:`.mpc`) starts its motion at t_h - T, t_h the release time plus
a drop time simulated in advance, and hits at q = 0. This controller knows neither: it runs
from the moment the shuttle is released (the serve starts it then; before that the
shuttle hangs hidden in the drop mechanism and nothing reaches the camera), feeds every
frame of the stereo camera (:mod:`badminton_twin.twin.camera`) to the shuttle filter
(:mod:`.shuttle_filter`) and, every control period, takes its target from the predicted
crossing of the sweep's plane (time t_c, point c):

* **the rail** (world x, the racket's length at the hit) moves during the fall so that the
  sweep's circle passes through c: s = c_x - h_x - sqrt(R^2 - (c_y - h_y)^2) (h the hit
  axis, R the radius of the cork's place at the hit). Its reference is a time-optimal
  profile within ``rail_speed_m_s`` and ``rail_accel_m_s2`` (towards the latest target,
  braking so that it arrives at rest), from crossings whose x is known to
  ``rail_target_std_m`` (the first frames' velocity is too uncertain to extrapolate half a
  second); the target is frozen ``rail_commit_s`` before the
  hit motion starts and the rail is locked from the start (its reference no longer
  moves). Until the start the hit motor holds the racket at the start angle (a PD on the
  encoder, ``hold_kp_v_rad``, ``hold_kd_v_s_rad``) against the rail's acceleration;
* **the hit angle** q* = atan2(c_y - h_y, c_x - h_x - s) - phi_0 (phi_0 the angle of the
  cork's place at q = 0), kept ``buffer_margin_rad`` inside the buffers of eq. (8);
* **the hit time** t_c. The motion starts when t_c - t <= T (1 + stretch) + ``start_lead_s``,
  T the MPC's horizon at the task's hit angle, stretched by sqrt(distance / the task's
  distance) when q* lies further; from then the MPC solves, every period, the remaining
  fixed-end-time problem to (q*, the hit velocity, the racket head at rest) at t_c. Its
  horizon ends on the 1 ms sample grid, at the first sample at or after t_c, and its
  terminal angle lies past q* by the hit velocity times that sample's lead on t_c, so the
  racket passes q* at t_c itself (:meth:`VisionMpc._aim_between_steps`);
* both are re-targeted with every frame until ``commit_s`` before the predicted hit, and
  then kept (the last milliseconds of a shrinking horizon cannot absorb a new target).

The work is spread over the periods between frames, each within the control period's
budget: the period a frame arrives in pays the filter's correction only; the crossing and
the re-targeting follow in the next period (1 ms later; the frame is 10 ms old already);
the periods after that propagate the estimate ahead to the next frame's possible exposure
times (:meth:`.ShuttleFilter.prepare`, one a period).

Every prediction is logged (:meth:`VisionMpc.prediction_before`) so the serve can score
the one made 150 ms before the first contact; ``record_timings`` records the thread CPU
time of the estimator and the re-targeting per control period (``scripts/bench_vision.py``).
"""

from __future__ import annotations

import bisect
import math
import time
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from badminton_twin.control.errors import ControlError, require_positive
from badminton_twin.control.mpc import MpcConfig, MpcController, horizon_steps
from badminton_twin.control.planner_fast import terminal_conditions
from badminton_twin.control.shuttle_filter import Crossing, ShuttleFilter, ShuttleFilterConfig
from badminton_twin.twin.camera import Frame
from badminton_twin.twin.rewards import LOWER_BUFFER_RAD, UPPER_BUFFER_RAD

__all__ = ["SweepGeometry", "VisionConfig", "VisionMpc", "sweep_geometry", "vision_mpc_controller"]


@dataclass(frozen=True)
class VisionConfig:
    """The vision serve's decisions (module doc); defaults chosen on the twin's serves."""

    commit_s: float = 0.03  #: stop re-targeting when the predicted hit is this close
    start_lead_s: float = 0.004  #: start the motion this much earlier than its horizon
    min_frames: int = 5  #: frames before any decision is taken
    rail_speed_m_s: float = 1.0  #: the rail's speed limit
    rail_accel_m_s2: float = 5.0  #: the rail's acceleration limit
    rail_range_m: float = 0.2  #: how far from its home the rail may go
    rail_commit_s: float = 0.03  #: the rail's target is frozen this long before the motion start
    rail_target_std_m: float = 0.008  #: the rail follows crossings known this well in x (std)
    hold_kp_v_rad: float = 20.0  #: the racket held at the start angle before the motion, V/rad
    hold_kd_v_s_rad: float = 0.5  #: its damping, V s/rad
    buffer_margin_rad: float = 0.1  #: q* stays this far inside the buffers of eq. (8)
    filter: ShuttleFilterConfig = field(default_factory=ShuttleFilterConfig)

    def __post_init__(self) -> None:
        for name in ("commit_s", "rail_speed_m_s", "rail_accel_m_s2", "rail_range_m", "rail_target_std_m"):
            require_positive(name, getattr(self, name))
        for name in (
            "start_lead_s",
            "rail_commit_s",
            "hold_kp_v_rad",
            "hold_kd_v_s_rad",
            "buffer_margin_rad",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ControlError(f"{name} must be a finite number >= 0, got {v!r}")
        if not isinstance(self.min_frames, int) or self.min_frames < 1:
            raise ControlError(f"min_frames must be an integer >= 1, got {self.min_frames!r}")


@dataclass(frozen=True)
class SweepGeometry:
    """Where the sweep is: the hit axis (rail at home) and the cork's place at the hit."""

    axis_xy_m: tuple[float, float]  #: the hit joint's axis, world (x, y), the rail at 0
    cork_hit_m: tuple[float, float, float]  #: the cork centre at the hit (q = 0, rail at 0)

    @property
    def radius_m(self) -> float:
        return math.hypot(self.cork_hit_m[0] - self.axis_xy_m[0], self.cork_hit_m[1] - self.axis_xy_m[1])

    @property
    def angle0_rad(self) -> float:
        return math.atan2(self.cork_hit_m[1] - self.axis_xy_m[1], self.cork_hit_m[0] - self.axis_xy_m[0])

    def rail_for(self, point: np.ndarray) -> float:
        """The rail position whose sweep circle passes through ``point`` (x, y)."""
        dy = float(point[1]) - self.axis_xy_m[1]
        r = self.radius_m
        return float(point[0]) - self.axis_xy_m[0] - math.sqrt(max(r * r - dy * dy, 0.0))

    def angle_for(self, point: np.ndarray, rail_m: float) -> float:
        """The hit angle at which the cork's place at the hit is over ``point``, rail at ``rail_m``."""
        dx = float(point[0]) - self.axis_xy_m[0] - rail_m
        return math.atan2(float(point[1]) - self.axis_xy_m[1], dx) - self.angle0_rad


def sweep_geometry(twin: Any) -> SweepGeometry:
    """The :class:`SweepGeometry` of ``twin`` (its serve-ready keyframe, the rail at home)."""
    m = twin.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, twin.addresses.serve_ready_key)
    d.qpos[twin.addresses.rail_qpos] = 0.0
    mujoco.mj_kinematics(m, d)
    hub = d.xpos[m.body("racket_hub").id]
    c = twin.cork_hit_position()
    return SweepGeometry((float(hub[0]), float(hub[1])), (float(c[0]), float(c[1]), float(c[2])))


class VisionMpc:
    """The MPC with its target from the camera (implements ``twin.Controller`` and the
    serve's seeing-controller hooks: ``observe``, ``rail_reference_m``, ``target_hit_angle_rad``)."""

    sees_camera = True

    def __init__(
        self,
        mpc: MpcController,
        n_steps: int,
        geometry: SweepGeometry,
        config: VisionConfig | None = None,
        *,
        name: str = "mpc-vision",
    ) -> None:
        self.mpc, self.geometry = mpc, geometry
        self.config = config if config is not None else VisionConfig()
        self.name = name
        spec = mpc.spec
        ts = spec.ts_s
        self.control_dt_s = ts
        self.n_steps = n_steps
        self.motion_time_s = n_steps * ts  #: T at the task's hit angle (the motion is re-timed)
        self.q0, self.q_task = spec.start_angle_rad, spec.target_angle_rad
        self._hit_speed = spec.target_velocity_rad_s
        y0 = np.array([spec.target_angle_rad, spec.target_velocity_rad_s])
        _, _, y_t0 = terminal_conditions(mpc.model, y0, spec.head_at_rest)
        _, _, y_t1 = terminal_conditions(mpc.model, y0 + np.array([1.0, 0.0]), spec.head_at_rest)
        self._y_t0, self._dy = y_t0, y_t1 - y_t0  # the terminal rows are linear in q*
        lo, hi = LOWER_BUFFER_RAD[1], UPPER_BUFFER_RAD[0]
        margin = self.config.buffer_margin_rad
        self.angle_limits = (lo + margin, hi - margin)
        self.filter = ShuttleFilter(self.config.filter)
        self.record_timings = False
        self.reset()

    # ------------------------------------------------------------------ the serve's hooks
    def reset(self) -> None:
        self.mpc.reset()
        self.filter.reset()
        self._now = 0.0
        self._k_start: int | None = None
        self.motion_start_s: float | None = None
        self._hit_time: float | None = None
        self._hit_angle = self._aim_angle = self.q_task
        self.mpc.y_t = self._y_t0
        self._committed = False
        self._rail_target = 0.0
        self._rail_frozen = False
        self._rail, self._rail_v = 0.0, 0.0
        self._u_prev: float | None = None
        self._crossing_due = False  # a frame's crossing, for the period after it arrived
        self._plan = np.zeros(0)
        self._log_t: list[float] = []
        self._log: list[tuple[float, np.ndarray, float]] = []
        self._frames: list[tuple[float, np.ndarray, np.ndarray]] = []  # (exposure, point, its std)
        self._estimates: list[tuple[float, np.ndarray, np.ndarray]] = []  # (time, state, covariance)
        self.cpu_timings_s: list[float] = []  #: estimator + re-targeting, per control period
        self.frame_periods: list[bool] = []  #: whether a frame arrived in that period

    def observe(self, time_s: float, frames: list[Frame]) -> None:
        """The control period at ``time_s`` with the frames that arrived since the last one."""
        c0 = time.thread_time() if self.record_timings else 0.0
        self._now = time_s
        filt = self.filter
        pending = self._crossing_due
        for fr in frames:
            filt.update(fr.time_s, fr.position_m, fr.covariance_m2)
            self._frames.append((fr.time_s, fr.position_m, fr.covariance_m2))
        if frames and filt.x is not None and filt.p is not None:
            self._estimates.append((filt.time_s, filt.x, filt.p))  # new arrays each update: kept as they are
            self._crossing_due = filt.frames >= self.config.min_frames
        if pending:  # the last frame's (or this one's, if frames come in successive periods)
            self._crossing_due = False
            cross = filt.crossing(self.geometry.cork_hit_m[2])
            if cross is not None:
                self._log_t.append(time_s)
                self._log.append((cross.time_s, cross.point_m, cross.time_std_s))
                self._retarget(cross)
        elif not frames:
            filt.prepare()  # the next frame's prediction, ahead of it (one a period)
        self._drive_rail()
        if self.record_timings:
            self.cpu_timings_s.append(time.thread_time() - c0)
            self.frame_periods.append(bool(frames))

    @property
    def committed_hit_time_s(self) -> float | None:
        """The hit time the motion was aimed at last (None: it never started)."""
        return None if self._k_start is None else self._hit_time

    def rail_reference_m(self) -> float:
        return self._rail

    def target_hit_angle_rad(self) -> float:
        return self._hit_angle

    def vision_log(self) -> dict[str, np.ndarray]:
        """The last serve's frames, estimates and predictions (for the Rerun recording):
        ``frame_time_s`` (n,), ``frame_m`` (n, 3), ``frame_std_m`` (n, 3); ``estimate_time_s``,
        ``estimate_m``, ``estimate_std_m`` (per period with a frame); ``prediction_made_s``,
        ``predicted_hit_time_s``, ``predicted_hit_time_std_s``, ``predicted_hit_m`` (m, 3)."""

        def cols(rows: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
            if not rows:
                return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
            t = np.array([r[0] for r in rows])
            p = np.array([r[1][:3] for r in rows])
            sd = np.sqrt(np.array([np.diag(r[2])[:3] for r in rows]))
            return t, p, sd

        ft, fp, fs = cols(self._frames)
        et, ep, es = cols(self._estimates)
        return {
            "frame_time_s": ft,
            "frame_m": fp,
            "frame_std_m": fs,
            "estimate_time_s": et,
            "estimate_m": ep,
            "estimate_std_m": es,
            "prediction_made_s": np.array(self._log_t),
            "predicted_hit_time_s": np.array([r[0] for r in self._log]),
            "predicted_hit_time_std_s": np.array([r[2] for r in self._log]),
            "predicted_hit_m": np.array([r[1] for r in self._log]).reshape(-1, 3),
        }

    def prediction_before(self, time_s: float) -> tuple[float, np.ndarray, float] | None:
        """The last prediction (hit time, cork point, time std) made at or before ``time_s``."""
        i = bisect.bisect_right(self._log_t, time_s + 1e-12)
        return self._log[i - 1] if i > 0 else None

    # ------------------------------------------------------------------ decisions
    def _retarget(self, cross: Crossing) -> None:
        if self._committed:
            return
        if self._hit_time is not None and cross.time_s - self._now < self.config.commit_s:
            self._committed = True
            return
        g = self.geometry
        if not self._rail_frozen and cross.covariance[1, 1] < self.config.rail_target_std_m**2:
            r = self.config.rail_range_m
            self._rail_target = min(max(g.rail_for(cross.point_m), -r), r)
        lo, hi = self.angle_limits
        angle = min(max(g.angle_for(cross.point_m, self._rail_target), lo), hi)
        self._hit_time = cross.time_s
        self._hit_angle = angle

    def _start_lead_s(self) -> float:
        """How long before the hit the motion starts, for the current hit angle."""
        ratio = (self._hit_angle - self.q0) / (self.q_task - self.q0)
        return self.motion_time_s * math.sqrt(max(1.0, ratio)) + self.config.start_lead_s

    def _drive_rail(self) -> None:
        """One period of the rail's reference towards its target (module doc)."""
        c = self.config
        if self._k_start is not None:
            self._rail_v = 0.0
            return
        ahead = math.inf if self._hit_time is None else self._hit_time - self._now - self._start_lead_s()
        if ahead <= c.rail_commit_s:
            self._rail_frozen = True
        ts, a_max = self.control_dt_s, c.rail_accel_m_s2
        e = self._rail_target - self._rail
        v_want = math.copysign(min(c.rail_speed_m_s, math.sqrt(2.0 * a_max * abs(e))), e)
        a = min(max((v_want - self._rail_v) / ts, -a_max), a_max)
        self._rail_v += a * ts
        self._rail += self._rail_v * ts

    def _aim_between_steps(self) -> int:
        """The horizon n (samples) ending at the first sample at or after the hit time, and
        the terminal angle moved past q* by the hit velocity times the time from the hit to
        that sample: the racket then passes q* at the hit time itself, not on the 1 ms grid
        (a rounded horizon misses the cork's height by up to 0.5 ms x 4.3 m/s)."""
        mpc, ts = self.mpc, self.control_dt_s
        assert self._hit_time is not None
        togo = (self._hit_time - self._now) / ts
        if togo <= 1e-9:  # past the hit time, q* not reached: the overrun horizon to q* itself
            lead = 0.0
            n = mpc.overrun_steps
        else:
            n = math.ceil(togo - 1e-9)
            lead = (n - togo) * ts
            if n > mpc.n_steps:
                n, lead = mpc.n_steps, 0.0
        angle = self._hit_angle + self._hit_speed * lead
        if angle != self._aim_angle:
            self._aim_angle = angle
            mpc.y_t = self._y_t0 + (angle - self.q_task) * self._dy
        return n

    def voltage(self, k: int, q: float, qdot: float) -> float:
        mpc = self.mpc
        if self._k_start is None:
            if self._hit_time is None or self._hit_time - self._now > self._start_lead_s():
                u_hold = -self.config.hold_kp_v_rad * (q - self.q0) - self.config.hold_kd_v_s_rad * qdot
                return min(max(u_hold, -mpc.limit_v), mpc.limit_v)
            self._k_start, self.motion_start_s = k, self._now
            mpc.reset()
        if self._u_prev is not None:
            mpc.filter.predict(self._u_prev)
        x = mpc.filter.update(q, qdot)
        assert self._hit_time is not None
        n = self._aim_between_steps()
        tail = self._plan[1:] if self._plan.size == n + 1 else None
        self._plan = mpc.solve(x, n, tail)
        u = float(self._plan[0])
        u = mpc.limit_v if u > mpc.limit_v else (-mpc.limit_v if u < -mpc.limit_v else u)
        self._u_prev = u
        return u


def vision_mpc_controller(
    twin: Any,
    task: Any,
    config: MpcConfig | None = None,
    vision: VisionConfig | None = None,
    *,
    model_file: Any = None,
) -> VisionMpc:
    """The ``mpc`` kind with ``sensing = "vision"`` for ``task`` on ``twin`` (its identified model)."""
    from badminton_twin.control.lti import load_model_file
    from badminton_twin.control.model_cache import twin_model
    from badminton_twin.control.planner import plan_time_optimal
    from badminton_twin.control.twin_plan import spec_for_task

    config = config if config is not None else MpcConfig()
    spec = spec_for_task(task, twin)
    model = load_model_file(model_file) if model_file is not None else twin_model(twin)[0]
    plan = plan_time_optimal(model, spec)
    n = horizon_steps(plan.n_steps, config.margin)
    # room for a later hit and a longer sweep than the task's (the TerminalMap's reach)
    mpc = MpcController(model, spec, math.ceil(1.4 * n), config, plan_steps=plan.n_steps)
    return VisionMpc(mpc, n, sweep_geometry(twin), vision)

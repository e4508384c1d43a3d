"""The serve scenario (Section II-B, Figure 3) and its score.

Timeline of one serve, in simulation time:

* ``t_r``: the drop mechanism releases the shuttle (``release_time_s``);
* ``t_r + latency``: the optical sensor detects the release;
* ``t_h = t_r + T_drop``: the shuttle reaches the hit point; ``T_drop`` is measured once
  per twin by simulating the drop (:func:`measure_drop_time`);
* ``t_h - T``: the controller, whose motion takes T, is started (scheduled from the
  detection, compensating the sensor latency the scheduler assumes);
* the controller drives the hit motor until q crosses the hit angle (the absorbing state
  of eq. 8), or until a safety buffer of eq. (8) is entered; then the drive stops the
  racket (``brake_delay_s`` after the hit, full reverse voltage, proportional near rest);
* the simulation ends ``follow_through_s`` after the later of t_h and the hit.

The score comes from MuJoCo's racket-shuttle contact sensor, not from the joint angle.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import mujoco
import numpy as np

from badminton_twin.twin.controllers import Controller
from badminton_twin.twin.errors import TwinError, require_finite, require_non_negative, require_positive
from badminton_twin.twin.model import Twin
from badminton_twin.twin.rewards import ServeTask, in_buffer
from badminton_twin.twin.sensors import Encoder, EncoderConfig


@dataclass(frozen=True)
class ServeConfig:
    """Settings of a serve. Times in s, distances in m."""

    task: ServeTask = field(default_factory=ServeTask)
    release_time_s: float = 0.02  #: t_r
    release_sensor_latency_s: float = 0.002  #: true latency of the optical drop sensor
    assumed_sensor_latency_s: float | None = None  #: what the scheduler compensates (None: the true one)
    start_delay_s: float = 0.0  #: extra delay of the controller start (a timing error)
    drive_delay_s: float = 0.0  #: transport delay from the controller to the drive
    release_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: jitter of the release point
    release_tilt_deg: float = 0.0  #: the shuttle's tilt at release (Twin.release_shuttle)
    brake_delay_s: float = 0.03  #: from the hit to the post-hit brake
    follow_through_s: float = 0.10  #: simulated after the later of t_h and the hit
    reward_dt_s: float = 0.01  #: sampling time h at which eq. (9) is summed [paper, IV-B]
    encoder: EncoderConfig = field(default_factory=EncoderConfig)

    def __post_init__(self) -> None:
        require_non_negative("release_time_s", self.release_time_s)
        require_non_negative("release_sensor_latency_s", self.release_sensor_latency_s)
        if self.assumed_sensor_latency_s is not None:
            require_non_negative("assumed_sensor_latency_s", self.assumed_sensor_latency_s)
        require_finite("start_delay_s", self.start_delay_s)
        require_finite("release_tilt_deg", self.release_tilt_deg)
        require_non_negative("drive_delay_s", self.drive_delay_s)
        require_non_negative("brake_delay_s", self.brake_delay_s)
        require_positive("follow_through_s", self.follow_through_s)
        require_positive("reward_dt_s", self.reward_dt_s)
        if len(self.release_offset_m) != 3:
            raise TwinError("release_offset_m must have 3 components")
        for i, v in enumerate(self.release_offset_m):
            require_finite(f"release_offset_m[{i}]", v)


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

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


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


@dataclass
class ServeResult:
    score: ServeScore
    trace: ServeTrace


def measure_drop_time(twin: Twin, tilt_deg: float = 0.0) -> float:
    """T_drop: from release until the cork reaches its place at the hit (:meth:`Twin.drop_time_s`)."""
    return twin.drop_time_s(tilt_deg)


_WAIT, _MOTION, _AFTER = 0, 1, 2


class ServeRunner:
    """Runs serves on one twin with one configuration; T_drop is measured once."""

    def __init__(self, twin: Twin, config: ServeConfig | None = None) -> None:
        self.twin = twin
        self.config = config if config is not None else ServeConfig()
        lo, hi = twin.hit_range_rad
        task = self.config.task
        for name, q in (("start", task.start_angle_rad), ("hit", task.hit_angle_rad)):
            if not lo <= q <= hi:
                raise TwinError(f"{name} angle {q:.4f} rad outside the hit joint range [{lo:.4f}, {hi:.4f}]")
        self.drop_time_s = measure_drop_time(twin, self.config.release_tilt_deg)

    def run(self, controller: Controller, rng: np.random.Generator | None = None) -> ServeResult:
        """One serve with ``controller``; ``rng`` drives sensor noise (seeded by the caller)."""
        cfg = self.config
        task = cfg.task
        twin = self.twin
        m, d = twin.model, twin.data
        dt = twin.timestep_s
        rng = rng if rng is not None else np.random.default_rng(0)

        T = require_positive("controller motion time", controller.motion_time_s)
        n_ctrl = round(controller.control_dt_s / dt)
        if n_ctrl < 1 or abs(n_ctrl * dt - controller.control_dt_s) > 1e-9:
            raise TwinError(
                f"controller period {controller.control_dt_s} s is not a multiple of the physics step {dt} s"
            )
        n_delay = round(cfg.drive_delay_s / dt)
        if abs(n_delay * dt - cfg.drive_delay_s) > 1e-9:
            raise TwinError(f"drive delay {cfg.drive_delay_s} s is not a multiple of the physics step {dt} s")
        latency = cfg.release_sensor_latency_s
        assumed = latency if cfg.assumed_sensor_latency_s is None else cfg.assumed_sensor_latency_s
        t_r = cfg.release_time_s
        t_detect = t_r + latency
        t_h = t_r + self.drop_time_s
        t_start_wanted = t_detect - assumed + self.drop_time_s - T + cfg.start_delay_s
        if t_start_wanted < t_detect - 1e-12:
            raise TwinError(
                f"motion time T = {T:.3f} s exceeds the time between the drop detection and the "
                f"hit ({self.drop_time_s - assumed:.3f} s): raise the drop mechanism"
            )
        i_release = round(t_r / dt)
        i_start = max(round(t_start_wanted / dt), i_release + 1)
        t_start = i_start * dt
        n_follow = round(cfg.follow_through_s / dt)
        n_max = i_start + round((T + 3.0) / dt) + n_follow  # hard cap: 3 s beyond T

        twin.reset(task.start_angle_rad)
        d.qvel[twin._hit_vadr] = task.start_velocity_rad_s
        twin.lock_axes(True)
        controller.reset()
        encoder = Encoder(cfg.encoder, rng, controller.control_dt_s)

        hq, hv, fq, act = twin._hit_qadr, twin._hit_vadr, twin._flex_qadr, twin._hit_act
        contacts = twin.contacts
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        limit = twin.drive_limit_v
        q_hit = task.hit_angle_rad
        brake_gain = limit / 0.5  # saturates above 0.5 rad/s
        n_brake = round(cfg.brake_delay_s / dt)
        n_settle = round(0.02 / dt)

        cap = n_max + 2
        rec_qpos = np.empty((cap, m.nq))
        rec_qd = np.empty(cap)
        rec_ucmd = np.zeros(cap)
        rec_uapp = np.zeros(cap)
        rec_qpos[0] = qpos
        rec_qd[0] = qvel[hv]
        t0 = float(d.time)

        i = 0
        # ---- waiting: the shuttle is held, then falls; the racket rests at q0
        ctrl[act] = 0.0
        while i < i_start:
            if i == i_release:
                twin.release_shuttle(np.asarray(cfg.release_offset_m), cfg.release_tilt_deg)
            twin.step()
            i += 1
            rec_qpos[i] = qpos
            rec_qd[i] = qvel[hv]

        # ---- motion and after
        phase = _MOTION
        delay_line = [0.0] * n_delay
        u_cmd = 0.0
        k = 0
        i_after = i_brake = -1
        t_cross = None
        qd_cross = None
        buffer_entered = False  # during the motion: eq. (8)
        buffer_after_hit = False  # by the follow-through, after the hit
        t_buffer = None
        contact_i = -1
        shuttle_after = None
        spin_after = None
        i_end = n_max
        q_prev = qpos[hq]
        qd_prev = qvel[hv]
        t_prev = d.time
        while i < i_end:
            j = i - i_start
            if phase == _MOTION:
                if j % n_ctrl == 0:
                    qm, vm = encoder.read(qpos[hq], qvel[hv])
                    u_cmd = float(controller.voltage(k, qm, vm))
                    if not math.isfinite(u_cmd):
                        raise TwinError(
                            f"controller {controller.name} returned a non-finite voltage at step {k}"
                        )
                    k += 1
            else:
                u_cmd = 0.0 if i < i_brake else min(limit, max(-limit, -brake_gain * qvel[hv]))
            if n_delay:
                delay_line.append(u_cmd)
                u_drive = delay_line.pop(0)
            else:
                u_drive = u_cmd
            ctrl[act] = u_drive
            rec_ucmd[i] = u_cmd  # applied during [t_i, t_i + dt)
            rec_uapp[i] = limit if u_drive > limit else (-limit if u_drive < -limit else u_drive)
            twin.step()
            i += 1
            rec_qpos[i] = qpos
            rec_qd[i] = vel = qvel[hv]
            q = qpos[hq]
            if phase == _MOTION:
                if q >= q_hit and q_prev < q_hit:
                    frac = (q_hit - q_prev) / (q - q_prev)
                    t_cross = t_prev + frac * (d.time - t_prev)
                    qd_cross = qd_prev + frac * (vel - qd_prev)
                    i_after, i_brake = i, i + n_brake
                    phase = _AFTER
                    i_end = min(n_max, max(i, round(t_h / dt)) + n_follow)
                elif in_buffer(q):
                    buffer_entered = True
                    t_buffer = d.time
                    i_after, i_brake = i, i  # safety stop: brake at once
                    phase = _AFTER
                    i_end = min(n_max, max(i, round(t_h / dt)) + n_follow)
            elif not buffer_after_hit and in_buffer(q):
                buffer_after_hit = True
            # the twin logs string-bed contacts at every substep (a 1 ms contact falls
            # between two samples); the first is labelled with the sample before it.
            if contacts.first is not None and contact_i < 0:
                contact_i = min(i - 1, math.floor(contacts.first.time_s / dt + 1e-9))
            if not contacts.touching and contact_i >= 0 and shuttle_after is None and i - 1 - contact_i >= n_settle:
                # 20 ms after the first contact and not touching: a hit can be several
                # impacts while the racket still accelerates
                shuttle_after, spin_after = twin.shuttle_com_velocity(), twin.shuttle_spin_rad_s()
            q_prev, qd_prev, t_prev = q, vel, d.time
        if contact_i >= 0 and shuttle_after is None:
            mujoco.mj_forward(m, d)
            shuttle_after, spin_after = twin.shuttle_com_velocity(), twin.shuttle_spin_rad_s()
        n = i + 1

        t = t0 + dt * np.arange(n)
        q_arr, qd_arr = rec_qpos[:n, hq], rec_qd[:n]
        rec_phase = np.full(n, _WAIT, dtype=np.int8)
        rec_phase[i_start + 1 :] = _MOTION
        if i_after >= 0:
            rec_phase[i_after + 1 :] = _AFTER
        motion = rec_phase == _MOTION
        # eq. (9) every h from the start up to the hit (the absorbing state)
        h = cfg.reward_dt_s
        if t_cross is not None:
            t_stop = t_cross
        elif t_buffer is not None:
            t_stop = t_buffer
        else:  # never absorbed: the episode's 3 s, as the environment's TimeLimit
            t_stop = min(float(t[-1]), t_start + 3.0)
        n_rew = max(1, math.ceil((t_stop - t_start) / h - 1e-9))
        t_rew = t_start + h * np.arange(n_rew)
        t_rew = t_rew[t_rew <= t[-1] + 1e-12]
        idx = np.clip(np.round((t_rew - t[0]) / dt).astype(int), 0, n - 1)
        u_at = rec_ucmd[idx]  # the command applied during [t_k, t_k + dt)
        rew_state = -(
            task.q_weight * (q_hit - q_arr[idx]) ** 2
            + task.qdot_weight * (task.hit_velocity_rad_s - qd_arr[idx]) ** 2
        )
        rew = rew_state - task.u_weight * u_at**2

        u_motion = rec_ucmd[i_start : (i_after if i_after >= 0 else n)]
        i_h = min(n - 1, max(0, round((t_h - t[0]) / dt)))
        first = contacts.first
        cp = None if first is None else first.point_m
        contact_pos = cp
        offset = None if first is None else float(np.linalg.norm(first.point_m - first.sweet_spot_m))
        offset_z = None if first is None else float(first.point_m[2] - first.sweet_spot_m[2])
        contact_t = None if first is None else first.time_s
        racket_speed = None if first is None else first.racket_speed_m_s
        score = ServeScore(
            controller=controller.name,
            intercepted=contact_i >= 0,
            motion_time_s=float(T),
            measured_motion_time_s=None if t_cross is None else float(t_cross - t_start),
            reached_hit_angle=t_cross is not None,
            hit_velocity_rad_s=None if qd_cross is None else float(qd_cross),
            hit_velocity_error_rad_s=None if qd_cross is None else float(qd_cross - task.hit_velocity_rad_s),
            hit_time_error_s=None if t_cross is None else float(t_cross - t_h),
            q_at_hit_time_rad=float(q_arr[i_h]),
            qdot_at_hit_time_rad_s=float(qd_arr[i_h]),
            contact_time_s=contact_t,
            contact_time_error_s=None if contact_t is None else contact_t - t_h,
            contact_offset_m=offset,
            contact_offset_vertical_m=offset_z,
            racket_speed_at_contact_m_s=racket_speed,
            first_contact_part=None if first is None else first.part,
            shuttle_velocity_after_hit_m_s=None
            if shuttle_after is None
            else [float(x) for x in shuttle_after],
            shuttle_speed_after_hit_m_s=None
            if shuttle_after is None
            else float(np.linalg.norm(shuttle_after)),
            shuttle_spin_after_hit_rad_s=spin_after,
            total_reward=float(rew.sum()),
            reward_steps=int(rew.size),
            peak_abs_u_v=float(np.max(np.abs(u_motion))) if u_motion.size else 0.0,
            time_at_saturation_s=float(np.count_nonzero(np.abs(u_motion) >= limit * (1 - 1e-9)) * dt),
            drive_limit_v=limit,
            buffer_entered=buffer_entered,
            buffer_entered_after_hit=buffer_after_hit,
            peak_velocity_rad_s=float(np.max(qd_arr[motion])) if motion.any() else 0.0,
            max_flex_angle_rad=float(np.max(np.abs(rec_qpos[:n, fq]))),
            rail_max_abs_m=float(np.max(np.abs(rec_qpos[:n, twin._rail_qadr]))),
            roll_max_abs_rad=float(np.max(np.abs(rec_qpos[:n, twin._roll_qadr]))),
            release_time_s=t_r,
            drop_time_s=self.drop_time_s,
            hit_time_s=t_h,
            start_time_s=t_start,
            end_time_s=float(t[-1]),
            mujoco_warnings=twin.warnings(),
        )
        trace = ServeTrace(
            time_s=t.copy(),
            qpos=rec_qpos[:n].copy(),
            q=rec_qpos[:n, hq].copy(),
            qdot=qd_arr.copy(),
            flex=rec_qpos[:n, fq].copy(),
            u_cmd=rec_ucmd[:n].copy(),
            u_applied=rec_uapp[:n].copy(),
            phase=rec_phase,
            reward_time_s=t_rew,
            reward=rew,
            contact_point=contact_pos,
            contact_time_s=contact_t,
            t_start_s=t_start,
            t_hit_s=t_h,
        )
        return ServeResult(score, trace)

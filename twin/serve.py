"""The serve scenario (Section II-B, Figure 3); its score is computed in :mod:`.score`.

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

The score comes from the racket-shuttle contacts the twin logs at every (contact) substep,
not from the joint angle. The shuttle's fall before the motion starts is the same for every
controller of a scenario: it is simulated once per runner and the motion starts from the
cached state (:meth:`ServeRunner.fall`). An open-loop profile (the plan, the bang-bang
baseline) runs its motion in C where the twin's library is compiled (:mod:`.step.native`),
and every serve its phase after the hit: the same loops, the same serve to the last bit.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from badminton_twin.twin.camera import StereoCamera
from badminton_twin.twin.controllers import Controller
from badminton_twin.twin.drop import drop_raise_m, measure_drop_time
from badminton_twin.twin.errors import TwinError, require_positive
from badminton_twin.twin.flight import FreeFlight
from badminton_twin.twin.model import Twin
from badminton_twin.twin.rewards import in_buffer
from badminton_twin.twin.score import (
    ServeRecording,
    ServeResult,
    ServeScore,
    ServeTimes,
    ServeTrace,
    score_serve,
)
from badminton_twin.twin.sensors import Encoder
from badminton_twin.twin.serve_config import ServeConfig
from badminton_twin.twin.serve_contact import finish_contact, watch_contact
from badminton_twin.twin.serve_timeline import (
    FALL_STATE,
    Fall,
    Schedule,
    ShuttleAlone,
    grid_steps,
    simulate_fall,
)
from badminton_twin.twin.serve_vision import (
    on_from_release,
    seeing_motion,
    sees_camera,
    with_prediction_errors,
)
from badminton_twin.twin.step.serve_loops import after_hit, motion_runs_in_c, profile_motion

__all__ = [
    "ServeConfig",
    "ServeResult",
    "ServeRunner",
    "ServeScore",
    "ServeTrace",
    "measure_drop_time",
]

#: The simulation is cut this long after the motion time T at the latest (a hard cap).
MAX_OVERRUN_S = 3.0
#: The post-hit brake is proportional to qdot, saturating at the drive limit above this speed.
BRAKE_SATURATION_RAD_S = 0.5
#: The shuttle's flight is read this long after the first contact (once it is not touching):
#: a hit can be several impacts while the racket still accelerates.
SHUTTLE_SETTLE_S = 0.02
#: The seed sequence of ``np.random.default_rng(0)``, made once: a serve given no generator
#: draws from ``Generator(PCG64(_SEED_0))``, which is ``default_rng(0)`` to the bit without
#: hashing the seed again (nothing spawns from it)
_SEED_0 = np.random.SeedSequence(0)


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
        self._drop = (self.config.release_tilt_deg, self.config.drop_height_m)
        self.drop_time_s = measure_drop_time(twin, *self._drop)
        self._fall: Fall | None = None
        self._drop_warnings: tuple[Fall, int, dict[str, int]] | None = None  #: of the fall's start
        #: the recording's arrays, used again by the next serve of the same capacity (the score
        #: copies what it keeps; the C loops' struct then points to the same arrays)
        self._arrays: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        #: the last schedule and what it was made from (the configuration itself, frozen; the
        #: controller's T and period, T_drop, the twin's step): a serve like the last reuses it
        self._schedule_of: tuple[tuple[Any, ...], Schedule] | None = None
        #: simulate a new fall only up to the serve's start, not on to the hit (where runs rarely
        #: share a fall: a study's scenarios); the serves are the same to the last bit either way
        self.fall_to_start = False
        #: freeze the robot at its start state, hold the shuttle as the whole twin does (kept
        #: per start: it does not depend on the robot) and after the release let it fall alone
        #: (a model of the shuttle alone at the twin's step), computed once per release
        #: attitude and moved to each release point (ShuttleAlone): where nearly every serve
        #: has its own fall (a study's, validation's). The shuttle's coordinates are the full
        #: twin's to round-off (1e-16); the robot's rest, which settles by about 1e-8 rad in
        #: the full twin, is not simulated (docs/speed.md: the tolerance, the same verdicts)
        self.fall_alone = False
        self._alone: ShuttleAlone | None = None
        #: flies the shuttle on after the simulation's end, to the floor (twin.flight)
        stepper = twin.stepper
        self.free_flight = FreeFlight(
            twin.model, stepper.aero.config, shape=stepper.shape, step=stepper.backend
        )

    def run(self, controller: Controller, rng: np.random.Generator | None = None) -> ServeResult:
        """One serve with ``controller``; ``rng`` drives sensor noise (seeded by the caller)."""
        cfg = self.config
        seeing = sees_camera(controller)
        if rng is None and (seeing or cfg.encoder.noisy):  # else nothing draws: none made
            rng = np.random.Generator(np.random.PCG64(_SEED_0))
        plan = self._schedule(controller)
        if seeing:
            plan = on_from_release(plan, self.twin.timestep_s)
        rec = self._start(controller, plan)
        encoder = Encoder(cfg.encoder, rng, controller.control_dt_s)
        self._wait(rec, plan)
        delay_line = [0.0] * plan.drive_delay_steps
        if seeing:
            assert rng is not None
            camera = StereoCamera(cfg.camera, rng)
            plan = seeing_motion(
                self.twin, controller, encoder, camera, rec, plan, delay_line, self._after_hit
            )
        else:
            self._motion(controller, encoder, rec, plan, delay_line)
            if rec.after_step >= 0 and not rec.after_hit_in_c:
                self._after_hit(rec, plan, delay_line)
        finish_contact(self.twin, rec)
        result = score_serve(
            self.twin,
            rec,
            plan.times,
            cfg.task,
            cfg.reward_dt_s,
            controller.name,
            cfg.placement,
            self.free_flight,
        )
        result.step_backend, result.motion_backend = self.twin.stepper.backend, rec.motion_backend
        return with_prediction_errors(self.twin, controller, rec, result) if seeing else result

    # ------------------------------------------------------------------ timeline
    def _schedule(self, controller: Controller) -> Schedule:
        """When the shuttle is released, the controller started, the hit due (on the grid)."""
        cfg = self.config
        dt = self.twin.timestep_s
        if (cfg.release_tilt_deg, cfg.drop_height_m) != self._drop:  # the configuration was swapped
            self._drop = (cfg.release_tilt_deg, cfg.drop_height_m)
            self.drop_time_s = measure_drop_time(self.twin, *self._drop)
        T = require_positive("controller motion time", controller.motion_time_s)
        key = (cfg, T, controller.control_dt_s, self.drop_time_s, dt)
        memo = self._schedule_of
        if memo is not None and memo[0][0] is cfg and memo[0][1:] == key[1:]:
            return memo[1]
        plan = self._new_schedule(T, controller.control_dt_s)
        self._schedule_of = (key, plan)
        return plan

    def _new_schedule(self, T: float, control_dt_s: float) -> Schedule:
        cfg = self.config
        dt = self.twin.timestep_s
        n_ctrl = grid_steps(control_dt_s, dt, "controller period")
        if n_ctrl < 1:
            raise TwinError(
                f"controller period {control_dt_s} s is not a multiple of the physics step {dt} s"
            )
        n_delay = grid_steps(cfg.drive_delay_s, dt, "drive delay")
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
        n_follow = round(cfg.follow_through_s / dt)
        return Schedule(
            times=ServeTimes(T, t_r, self.drop_time_s, t_h, i_start * dt, i_start),
            release_step=i_release,
            ctrl_every=n_ctrl,
            drive_delay_steps=n_delay,
            brake_delay_steps=round(cfg.brake_delay_s / dt),
            follow_steps=n_follow,
            settle_steps=round(SHUTTLE_SETTLE_S / dt),
            hit_step=round(t_h / dt),
            max_steps=i_start + round((T + MAX_OVERRUN_S) / dt) + n_follow,
        )

    # ------------------------------------------------------------------ phases
    def _start(self, controller: Controller, plan: Schedule) -> ServeRecording:
        """The serve's recording from the ``serve_ready`` keyframe's time. The twin's start
        state (eq. 1: the racket at the task's start state, axes locked, the shuttle held) is
        the fall's state 0 (:func:`simulate_fall` resets the twin to it); :meth:`_wait` sets
        the twin to the fall's state at the motion's start (``mj_setState`` of everything a
        step reads, then ``mj_forward``), so no reset of the twin is needed here."""
        twin = self.twin
        controller.reset()
        t0 = float(twin.model.key_time[twin.addresses.serve_ready_key])  # mj_resetDataKeyframe's time
        capacity, nq = plan.max_steps + 2, twin.model.nq
        arrays = self._arrays
        if arrays is None or arrays[0].shape != (capacity, nq):
            arrays = self._arrays = ServeRecording.empty(capacity, nq, t0).arrays()
        else:  # the last serve's: every state a serve reads it writes first, the commands start at 0
            arrays[2].fill(0.0)
            arrays[3].fill(0.0)
        return ServeRecording(*arrays, t0)

    def _wait(self, rec: ServeRecording, plan: Schedule) -> None:
        """The shuttle is held, then falls; the racket rests at q0 until the start. The same
        for every controller: replayed from :meth:`fall` up to the start step."""
        fall = self.fall(plan)
        i_start = plan.times.start_step
        if i_start >= fall.qpos.shape[0]:  # later than the cached fall: simulate it
            self._fall = None
            fall = self.fall(plan, i_start)
        twin = self.twin
        rec.qpos[: i_start + 1] = fall.qpos[: i_start + 1]
        rec.qdot[: i_start + 1] = fall.qdot[: i_start + 1]
        mujoco.mj_setState(twin.model, twin.data, fall.states[i_start], FALL_STATE)
        twin.data.warning.number[:] = 0  # the fall's are in rec.drop_warnings; from here the serve's
        memo = self._drop_warnings  # the same for every serve from this fall
        if memo is None or memo[0] is not fall or memo[1] != i_start:
            memo = self._drop_warnings = (fall, i_start, fall.warnings_until(i_start))
        rec.drop_warnings = dict(memo[2])
        twin.data.ctrl[twin.addresses.ctrl_hit] = 0.0
        mujoco.mj_forward(twin.model, twin.data)
        twin.contacts.clear()
        twin.stepper.reset()
        twin.stepper.prescribe(fall.wrenches[i_start:])
        rec.steps = i_start

    def fall(self, plan: Schedule, last_step: int | None = None) -> Fall:
        """The waiting phase (release at ``plan.release_step``, racket at rest at the start
        state), simulated once up to ``last_step`` (default: the hit step) and cached for the
        runner's configuration and the twin's physics (:meth:`Twin.physics_key`, the values
        :meth:`Twin.physics_fingerprint` hashes):
        what the fall depends on, :meth:`fall_key` (a configuration differing in its sensors,
        delays or court placement only has the same fall). A fall resets the twin to the
        start state (:func:`simulate_fall`); nothing else before a serve does (:meth:`_start`)."""
        twin = self.twin
        key = self.fall_key()
        if self._fall is not None and self._fall.key == key:
            return self._fall
        cfg = self.config
        compiled = twin.stepper.aero.compiled
        n = max(plan.hit_step, plan.times.start_step) if last_step is None else last_step
        if self.fall_to_start and compiled and last_step is None:
            n = plan.times.start_step
        alone = None
        if self.fall_alone and compiled:
            if self._alone is None:
                aero, shape = twin.stepper.aero.config, twin.stepper.shape
                self._alone = ShuttleAlone(FreeFlight(twin.model, aero, twin.timestep_s, shape))
            alone = self._alone
        self._fall = simulate_fall(
            twin,
            n,
            # wrenches beyond t_h, replayed by the Python aerodynamics (the compiled plugin needs none)
            0 if compiled else plan.follow_steps + round(SHUTTLE_SETTLE_S / twin.timestep_s),
            (cfg.task.start_angle_rad, cfg.task.start_velocity_rad_s),
            plan.release_step,
            np.asarray(cfg.release_offset_m)
            + np.array([0.0, 0.0, drop_raise_m(twin, cfg.drop_height_m) + cfg.drop_height_error_m]),
            cfg.release_tilt_deg,
            key,
            alone,
        )
        return self._fall

    def fall_key(self) -> tuple[object, ...]:
        """Everything :func:`simulate_fall` reads: the start state, the release and the drop,
        the physics; with the Python aerodynamics also the follow-through (its wrenches)."""
        cfg, twin = self.config, self.twin
        return (
            cfg.task.start_angle_rad,
            cfg.task.start_velocity_rad_s,
            cfg.release_time_s,
            cfg.release_offset_m,
            cfg.release_tilt_deg,
            cfg.drop_height_m,
            cfg.drop_height_error_m,
            None if twin.stepper.aero.compiled else cfg.follow_through_s,
            twin.physics_key(),  # the fingerprint's values, exact
            self.fall_alone,
        )

    def _motion(
        self,
        controller: Controller,
        encoder: Encoder,
        rec: ServeRecording,
        plan: Schedule,
        delay: list[float],
    ) -> None:
        """From the start until q crosses the hit angle or enters a buffer (eq. 8), or the cap."""
        twin = self.twin
        d, a = twin.data, twin.addresses
        hq, hv, act = a.hit_qpos, a.hit_qvel, a.ctrl_hit
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        log, step = twin.contacts, twin.stepper.step  # twin.step() without its call
        r_qpos, r_qd, r_ucmd, r_uapp = rec.qpos, rec.qdot, rec.u_cmd, rec.u_applied
        contact = rec.contact
        limit = twin.drive_limit_v
        q_hit = self.config.task.hit_angle_rad
        i_start, n_ctrl, n_delay = plan.times.start_step, plan.ctrl_every, plan.drive_delay_steps
        u_cmd, k, i, n_max = 0.0, 0, rec.steps, plan.max_steps
        q_prev, qd_prev, t_prev = qpos[hq], qvel[hv], d.time
        watching = contact.pending
        native = twin.stepper.native
        if native is not None and motion_runs_in_c(controller, self.config, twin.stepper, watching):
            rec.motion_backend = "c"
            state = (i, k, u_cmd, q_prev, qd_prev, t_prev)
            brake_gain = limit / BRAKE_SATURATION_RAD_S  # _after_hit's: it may run on in the same call
            went_on = profile_motion(
                twin, native, controller, rec, plan, q_hit, state, encoder, delay, brake_gain
            )
            if went_on is None:  # ended in C
                return
            (i, k, u_cmd, q_prev, qd_prev, t_prev), watching = went_on
        while i < n_max:
            if (i - i_start) % n_ctrl == 0:
                qm, vm = encoder.read(qpos[hq], qvel[hv])
                u_cmd = float(controller.voltage(k, qm, vm))
                if not math.isfinite(u_cmd):
                    raise TwinError(f"controller {controller.name} returned a non-finite voltage at step {k}")
                k += 1
            if n_delay:
                delay.append(u_cmd)
                u_drive = delay.pop(0)
            else:
                u_drive = u_cmd
            ctrl[act] = u_drive
            r_ucmd[i] = u_cmd  # applied during [t_i, t_i + dt)
            r_uapp[i] = limit if u_drive > limit else (-limit if u_drive < -limit else u_drive)
            step(1, log)
            i += 1
            r_qpos[i] = qpos
            r_qd[i] = vel = qvel[hv]
            q = qpos[hq]
            ended = True
            if q >= q_hit and q_prev < q_hit:
                frac = (q_hit - q_prev) / (q - q_prev)
                rec.cross_time_s = t_prev + frac * (d.time - t_prev)
                rec.cross_velocity_rad_s = qd_prev + frac * (vel - qd_prev)
            elif in_buffer(q):
                rec.buffer_entered = True
                rec.buffer_time_s = d.time
            else:
                ended = False
            if watching or (log.first is not None and contact.first_step < 0):  # touched, flight not read
                watching = watch_contact(self.twin, contact, i, plan.settle_steps)
            if ended:
                rec.after_step = i
                break
            q_prev, qd_prev, t_prev = q, vel, d.time
        rec.steps = i

    def _after_hit(self, rec: ServeRecording, plan: Schedule, delay: list[float]) -> None:
        """After the hit: coast brake_delay_s, then brake (at once after a buffer stop), and
        follow through until follow_through_s after the later of t_h and the hit."""
        twin = self.twin
        d, a = twin.data, twin.addresses
        hq, hv, act = a.hit_qpos, a.hit_qvel, a.ctrl_hit
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        log, step = twin.contacts, twin.stepper.step  # twin.step() without its call
        r_qpos, r_qd, r_ucmd, r_uapp = rec.qpos, rec.qdot, rec.u_cmd, rec.u_applied
        contact = rec.contact
        limit = twin.drive_limit_v
        brake_gain = limit / BRAKE_SATURATION_RAD_S
        n_delay = plan.drive_delay_steps
        i = rec.steps
        i_brake = i if rec.buffer_entered else i + plan.brake_delay_steps
        i_end = min(plan.max_steps, max(i, plan.hit_step) + plan.follow_steps)
        if twin.stepper.native is not None:  # the same loop in C (twin/step/serve_loops.py)
            brake = (brake_gain, i_brake, i_end)
            rec.buffer_entered_after_hit = after_hit(twin, twin.stepper.native, rec, plan, delay, brake)
            return
        watching, in_buffer_after = contact.pending, False
        while i < i_end:
            u_cmd = 0.0 if i < i_brake else min(limit, max(-limit, -brake_gain * qvel[hv]))
            if n_delay:
                delay.append(u_cmd)
                u_drive = delay.pop(0)
            else:
                u_drive = u_cmd
            ctrl[act] = u_drive
            r_ucmd[i] = u_cmd
            r_uapp[i] = limit if u_drive > limit else (-limit if u_drive < -limit else u_drive)
            step(1, log)
            i += 1
            r_qpos[i] = qpos
            r_qd[i] = qvel[hv]
            if not in_buffer_after and in_buffer(qpos[hq]):
                in_buffer_after = True
            if watching or (log.first is not None and contact.first_step < 0):  # touched, flight not read
                watching = watch_contact(self.twin, contact, i, plan.settle_steps)
        rec.steps = i
        rec.buffer_entered_after_hit = in_buffer_after

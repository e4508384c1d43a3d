"""The serve's phases in C (``serve_loops.c`` beside this file, through :mod:`.native`):
when a serve's motion runs there (:func:`motion_runs_in_c`, the one predicate), and the
drivers of :meth:`ServeRunner._motion <badminton_twin.twin.serve.ServeRunner>` for an
open-loop profile (:func:`profile_motion`) and of ``_after_hit`` (:func:`after_hit`): the
same loops, run in C until a step needs Python (the first contact, the shuttle's flight
read once it settles, the hit, a buffer, the cap), whose end is then taken here as the
Python loop takes it. The drive's delay line goes in and out as a ring.

An open-loop profile reads no sensor: its voltages are the same whatever the encoder reads,
so the C loop takes no reading, and the encoder's generator is advanced by the draws the
readings would have made (:meth:`~badminton_twin.twin.sensors.Encoder.skip`): the serve,
and the generator after it, are the same to the last bit.

Every :class:`~badminton_twin.twin.serve.ServeConfig` field is either honoured by the C loop
(:data:`C_HONOURS`: it acts outside the motion phase, or the loop reads it) or refused by
the predicate (:data:`C_REFUSES`: the serve's motion then runs in Python);
``tests/test_step_drift.py`` fails on a field that is in neither.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeGuard

import numpy as np

from badminton_twin.twin.controllers import Controller, OpenLoopProfile
from badminton_twin.twin.model import Twin
from badminton_twin.twin.rewards import LOWER_BUFFER_RAD, UPPER_BUFFER_RAD
from badminton_twin.twin.score import ServeRecording
from badminton_twin.twin.sensors import Encoder
from badminton_twin.twin.serve_contact import watch_contact
from badminton_twin.twin.serve_timeline import GRID_TOL_S, Schedule
from badminton_twin.twin.step.native import NativeGuard
from badminton_twin.twin.step.stepper import ShuttleStepper

if TYPE_CHECKING:
    from badminton_twin.twin.serve_config import ServeConfig

__all__ = [
    "C_HONOURS",
    "C_REFUSES",
    "LoopState",
    "after_hit",
    "backends_of",
    "motion_runs_in_c",
    "profile_motion",
]

#: ServeConfig fields the C motion loop honours: the fall, the schedule and the score use them
#: alike on both paths, or the loop reads them (``task``'s hit angle is its q_hit).
C_HONOURS = frozenset(
    {
        "task",
        "release_time_s",
        "release_sensor_latency_s",
        "assumed_sensor_latency_s",
        "start_delay_s",
        "release_offset_m",
        "release_tilt_deg",
        "drop_height_m",
        "drop_height_error_m",  # the release point of the fall
        "camera",  # read only by a seeing controller's own loop (twin.serve_vision), never here
        "brake_delay_s",
        "follow_through_s",
        "reward_dt_s",
        "placement",
        "fly_to_floor",
        "drive_delay_s",  # the delay line, a ring in C
        "encoder",  # not read by an open-loop profile; its noise's draws are made (Encoder.skip)
    }
)
#: ServeConfig fields the C loop does not implement, each with the test of a value that
#: sends the serve's motion to Python (none now: a new field goes here or in C_HONOURS).
C_REFUSES: dict[str, Callable[[ServeConfig], bool]] = {}


def motion_runs_in_c(
    controller: Controller, config: ServeConfig, stepper: ShuttleStepper, watching: bool
) -> TypeGuard[OpenLoopProfile]:
    """Whether the motion phase of this serve runs in C: the C step, a plain open-loop
    profile (its voltages read no sensor), no contact being watched, and no field of
    ``config`` that the C loop refuses (:data:`C_REFUSES`)."""
    return (
        stepper.native is not None
        and not watching
        and isinstance(controller, OpenLoopProfile)
        and type(controller).voltage is OpenLoopProfile.voltage
        and not any(refuses(config) for refuses in C_REFUSES.values())
    )


def backends_of(twin: Twin) -> dict[str, Any]:
    """What an output file records beside ``twin_fingerprint``: the twin's step backend, and
    the motion loop of its open-loop serves (``"c"`` with the C step; a feedback
    controller's motion runs in Python)."""
    backend = twin.stepper.backend
    return {"step_backend": backend, "motion_backend": backend}


#: The motion loop's state: i, k, u_cmd, q_prev, qd_prev, t_prev
LoopState = tuple[int, int, float, float, float, float]


#: The ring of no delay line and the profile of the phase after the hit: never written (the C
#: loop writes the ring only with a delay), so one for every serve
_NONE = np.zeros(1)
_NONE.flags.writeable = False


def _ring(delay: list[float]) -> np.ndarray:
    """The delay line as the C loop's ring, read from its oldest (position 0)."""
    return np.array(delay, dtype=float) if delay else _NONE


def _unring(ring: np.ndarray, pos: int, delay: list[float]) -> None:
    """The ring back into the Python delay line (oldest first)."""
    if delay:
        delay[:] = ring[pos:].tolist() + ring[:pos].tolist()


def _loop_constants(twin: Twin, plan: Schedule, n_delay: int) -> dict[str, Any]:
    a = twin.addresses
    return {
        "i_start": plan.times.start_step,
        "n_ctrl": plan.ctrl_every,
        "act": a.ctrl_hit,
        "hq": a.hit_qpos,
        "hv": a.hit_qvel,
        "limit": twin.drive_limit_v,
        "buffer_low": LOWER_BUFFER_RAD[1],
        "buffer_high": UPPER_BUFFER_RAD[0],
        "settle_steps": plan.settle_steps,
        "n_delay": n_delay,
        "shuttle_body": a.shuttle_body,
        "spin_adr": a.shuttle_qvel + 3,
        "grid_tol": GRID_TOL_S,
    }


def _watch(twin: Twin, rec: ServeRecording, i: int, settle_steps: int, watching: bool) -> bool:
    """The Python loop's look at the contact after step i (where it would look)."""
    contact, log = rec.contact, twin.contacts
    if watching or (log.first is not None and contact.first_step < 0):
        return watch_contact(twin, contact, i, settle_steps)
    return watching


def _looked_back(twin: Twin, rec: ServeRecording, mo: Any, settle_steps: int, watching: bool) -> bool:
    """The looks of :func:`watch_contact` the C loop went on past, taken as the Python loop
    takes them at their steps: the first contact (at ``mo.first_seen``; the C loop goes on
    only where that look cannot also read the flight) and the flight once settled (read by
    the C loop at ``mo.settled_at`` as ``Twin.shuttle_com_velocity`` and
    ``Twin.shuttle_spin_rad_s`` read it). Returns whether to go on watching."""
    c = rec.contact
    if mo.first_seen >= 0:
        watching = watch_contact(twin, c, mo.first_seen, settle_steps)
        if c.first_step != mo.first_step or not watching:
            raise RuntimeError("the C loop's first contact is not the one Python notes")
    if mo.settled_at >= 0:
        if not c.pending:
            raise RuntimeError("the C loop read the shuttle's flight where Python would not")
        c.shuttle_velocity_m_s = np.array([mo.settle_v0, mo.settle_v1, mo.settle_v2])
        w = np.array([mo.settle_w0, mo.settle_w1, mo.settle_w2])
        c.shuttle_spin_rad_s = math.sqrt(float(w.dot(w)))  # np.linalg.norm's own sum, without its wrapper
        watching = c.pending
    return watching


def _contact_inputs(twin: Twin, rec: ServeRecording, watching: bool, mo: Any) -> None:
    """The contact's state into the C loop's struct ``mo``, as Python's loop sees it now."""
    log = twin.contacts
    mo.watching = int(watching)
    mo.first_step = rec.contact.first_step
    mo.want_first = int(log.first is None)
    mo.touching = int(log.touching)


def _motion_end(rec: ServeRecording, reason: int, q_hit: float, end: tuple[float, ...]) -> None:
    """The end of the motion as ``ServeRunner._motion`` notes it: ``reason`` 1 q crossed the
    hit angle, 2 a buffer; ``end``: (q, qdot, time) at the last step, and the loop's q_prev,
    qd_prev, t_prev then (the step before)."""
    q, vel, t, q_prev, qd_prev, t_prev = end
    if reason == 1:  # q crossed the hit angle
        frac = (q_hit - q_prev) / (q - q_prev)
        rec.cross_time_s = t_prev + frac * (t - t_prev)
        rec.cross_velocity_rad_s = qd_prev + frac * (vel - qd_prev)
    elif reason == 2:  # a buffer
        rec.buffer_entered = True
        rec.buffer_time_s = t


def profile_motion(
    twin: Twin,
    native: NativeGuard,
    controller: OpenLoopProfile,
    rec: ServeRecording,
    plan: Schedule,
    q_hit: float,
    state: LoopState,
    encoder: Encoder,
    delay: list[float],
    brake_gain: float | None = None,
) -> tuple[LoopState, bool] | None:
    """Run the motion from ``state``: None when it ended (``rec`` then holds the hit or the
    buffer, and its steps), else the loop's state to go on from in Python (a reading only
    Python takes: a non-finite angle at a quantized encoder) and whether the contact is
    being watched. ``delay``: the drive's delay line, updated in place. ``brake_gain``
    (``ServeRunner._after_hit``'s): the phase after the hit goes on in the same C call where
    no contact look is due at the motion's last step (``rec.after_hit_in_c`` then set, with
    the steps and ``buffer_entered_after_hit``), as :func:`after_hit` would run it."""
    d, a = twin.data, twin.addresses
    i, k, u_cmd, q_prev, qd_prev, t_prev = state
    watching = rec.contact.pending
    loop = {**_loop_constants(twin, plan, len(delay)), "phase": 0, "n_max": plan.max_steps, "q_hit": q_hit}
    chain = brake_gain is not None
    loop.update(quantized=int(encoder.quantized), i_brake=0, brake_gain=brake_gain or 0.0, in_buffer_after=0)
    loop.update(i=i, k=k, u_cmd=u_cmd, q_prev=q_prev, qd_prev=qd_prev, t_prev=t_prev, delay_pos=0)
    loop.update(chain=int(chain), brake_delay_steps=plan.brake_delay_steps, hit_step=plan.hit_step)
    loop.update(follow_steps=plan.follow_steps)
    ring = _ring(delay)
    mo = native.serve_phase(controller.voltages_v, rec.arrays(), ring, **loop)
    while True:  # the loop's state stays in mo from one call to the next
        _contact_inputs(twin, rec, watching, mo)
        native.run_phase(mo, twin.contacts)
        watching = _looked_back(twin, rec, mo, plan.settle_steps, watching)
        encoder.skip(mo.k - k)  # the readings the profile did not need
        if mo.hit_reason:  # the motion ended in this call, and the phase after the hit went on
            end = (mo.hit_q, mo.hit_vel, mo.hit_time, mo.hit_q_prev, mo.hit_qd_prev, mo.hit_t_prev)
            _motion_end(rec, mo.hit_reason, q_hit, end)
            rec.after_step = mo.hit_i
            watching = _watch(twin, rec, mo.i, plan.settle_steps, watching)
            rec.buffer_entered_after_hit = _after_hit_loop(twin, native, rec, plan, mo, ring, delay, watching)
            rec.after_hit_in_c = True
            return None
        i, k, u_cmd, pos = mo.i, mo.k, mo.u_cmd, mo.delay_pos
        if mo.reason in (1, 2):
            end = (d.qpos[a.hit_qpos], d.qvel[a.hit_qvel], d.time, mo.q_prev, mo.qd_prev, mo.t_prev)
            _motion_end(rec, mo.reason, q_hit, end)
        if mo.reason != 4:
            watching = _watch(twin, rec, i, plan.settle_steps, watching)
        q_prev, qd_prev, t_prev = mo.q_prev, mo.qd_prev, mo.t_prev
        if mo.reason in (0, 1, 2):  # the cap, the hit, a buffer
            _unring(ring, pos, delay)
            rec.steps = i
            if mo.reason:
                rec.after_step = i
            return None
        if mo.reason == 4:
            _unring(ring, pos, delay)
            return (i, k, u_cmd, q_prev, qd_prev, t_prev), watching


def after_hit(
    twin: Twin,
    native: NativeGuard,
    rec: ServeRecording,
    plan: Schedule,
    delay: list[float],
    brake: tuple[float, int, int],
) -> bool:
    """``ServeRunner._after_hit``'s loop from ``rec.steps`` with ``brake`` = (its gain, the
    step it starts, the last step): the steps, and whether q entered a buffer."""
    brake_gain, i_brake, i_end = brake
    loop = {**_loop_constants(twin, plan, len(delay)), "phase": 1, "n_max": i_end, "q_hit": 0.0}
    loop.update(quantized=0, i_brake=i_brake, brake_gain=brake_gain, k=0, u_cmd=0.0)
    loop.update(q_prev=0.0, qd_prev=0.0, t_prev=0.0, i=rec.steps, delay_pos=0, in_buffer_after=0)
    ring = _ring(delay)
    mo = native.serve_phase(_NONE, rec.arrays(), ring, **loop)
    return _after_hit_loop(twin, native, rec, plan, mo, ring, delay, rec.contact.pending, run=True)


def _after_hit_loop(
    twin: Twin,
    native: NativeGuard,
    rec: ServeRecording,
    plan: Schedule,
    mo: Any,
    ring: np.ndarray,
    delay: list[float],
    watching: bool,
    run: bool = False,
) -> bool:
    """The phase after the hit in ``mo`` (phase 1) from its step to its last (``mo.n_max``):
    ``run``, from its start; else it has run to ``mo.i`` (chained to the motion, its looks
    taken). The steps into ``rec``, the delay line into ``delay``; whether q entered a buffer."""
    i, i_end = (rec.steps if run else mo.i), mo.n_max
    while i < i_end:  # the loop's state stays in mo from one call to the next
        _contact_inputs(twin, rec, watching, mo)
        native.run_phase(mo, twin.contacts)
        watching = _looked_back(twin, rec, mo, plan.settle_steps, watching)
        i = mo.i
        watching = _watch(twin, rec, i, plan.settle_steps, watching)
    _unring(ring, mo.delay_pos, delay)
    rec.steps = i
    return bool(mo.in_buffer_after)

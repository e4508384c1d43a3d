"""The calibration's replay: a logged command played on the hit axis (:class:`.experiment.HitAxis`).

:func:`replay_input` drives the axis with the log's command through the drive delay, with or
without a weak correction towards the measured angle (``control/calibrate.py``: the search
replays with it, the refinement without). Its loop has two backends, the same angle to the
last bit (``tests/test_replay.py``, a random sweep): ``"c"``, ``twin/step/replay_loop.c``
(the optional extension ``badminton_twin.twin.step._replay_loop``), and ``"python"``,
:func:`_corrected_loop_python`, the reference and the fallback. Which one runs is decided
once, by :func:`.step.backend.choose_replay`: ``BADMINTON_TWIN_STEP`` as for the serve's step,
else C where it is installed. A physics step of the bench's logs costs about 2.0 us in C
(MuJoCo's profiling clock stopped while it runs; 2.9 us with it) and 3.8 us in Python (the
loop before either, on the axis with its geoms: about 5.5 us). ``mujoco.rollout`` runs the
plain replay to the same bits at about 3.2 us a step (it copies the state out every step):
measured, not kept (calibrate's CPU on three bench logs: 7.6-12.6 s in C, 11.8-18.7 s with
rollout and the Python corrected loop).
"""

from __future__ import annotations

import functools
import importlib
import math
from typing import Any

import mujoco
import numpy as np

from badminton_twin.twin.errors import TwinError, require_non_negative
from badminton_twin.twin.experiment import HitAxis
from badminton_twin.twin.step.backend import choose_replay

#: The replay's corrector (V/rad, V s/rad): identify's weak PD loop, about 0.3 Hz.
REPLAY_KP_V_RAD = 0.015
REPLAY_KD_V_S_RAD = 0.011


#: The corrector sees the angle error low-passed at this time constant (s): the replayed
#: axis's fast dynamics (the flex mode) stay its own.
REPLAY_FILTER_S = 0.05


def replay_input(
    axis: HitAxis,
    u_v: np.ndarray,
    q_meas: np.ndarray,
    sample_time_s: float,
    *,
    start_velocity_rad_s: float = 0.0,
    drive_delay_steps: float = 0.0,
    gains: tuple[float, float] = (REPLAY_KP_V_RAD, REPLAY_KD_V_S_RAD),
    start_angle_rad: float | None = None,
) -> np.ndarray:
    """The angle of ``axis`` driven by the logged command ``u_v`` (through the drive delay),
    plus a weak PD correction towards the measured angle so that a near double integrator
    with slightly wrong factors does not drift away over a long log::

        e_f = lowpass(q - q_meas)  (first order, REPLAY_FILTER_S)
        u_drive = u_v(t - delay) - kp e_f - kd de_f/dt

    With the right factors the correction only carries the sensor's (filtered) noise; with
    wrong ones the angle departs from the measured one in proportion to the error. The loop
    the robot ran needs no replaying: its command, the sensor noise it saw included, is u_v.
    ``start_angle_rad``: where the replay starts (default: the first measured angle).

    ``gains=(0, 0)`` is the plain replay: the logged command alone."""
    dt = axis.timestep_s
    sub = round(sample_time_s / dt)
    if sub < 1 or abs(sub * dt - sample_time_s) > 1e-9 * max(1.0, sample_time_s):
        raise TwinError(f"sample time {sample_time_s:g} s is not a multiple of the physics step {dt:g} s")
    delay = require_non_negative("drive delay (steps)", drive_delay_steps)
    lo, hi = axis.hit_range_rad
    q0 = float(q_meas[0]) if start_angle_rad is None else float(start_angle_rad)
    axis.prepare(min(max(q0, lo), hi), float(start_velocity_rad_s))
    applied = drive_commands(u_v, sub, delay)
    q = _corrected_loop(axis, applied, np.asarray(q_meas, dtype=float), sample_time_s, sub, gains)
    axis.data.ctrl[axis.ctrl_hit] = 0.0
    if not np.all(np.isfinite(q)):
        raise TwinError("the replay diverged on the twin (non-finite angle)")
    return q


def drive_commands(u_v: np.ndarray, sub: int, delay_steps: float) -> np.ndarray:
    """What the drive gets every physics step: each sample's command held for ``sub`` steps,
    ``delay_steps`` late (a fractional delay interpolates between its two whole neighbours)."""
    held = np.repeat(np.asarray(u_v, dtype=float), sub)
    if delay_steps == 0.0:
        return held
    n_del = math.floor(delay_steps)
    frac = delay_steps - n_del
    shifted = np.concatenate([np.zeros(n_del), held])[: held.size]
    before = np.concatenate([np.zeros(n_del + 1), held])[: held.size]
    return (1 - frac) * shifted + frac * before


def _corrected_loop(
    axis: HitAxis,
    applied: np.ndarray,
    q_meas: np.ndarray,
    sample_time_s: float,
    sub: int,
    gains: tuple[float, float],
) -> np.ndarray:
    """:func:`replay_input`'s loop: in C where the backend says (module doc), else
    :func:`_corrected_loop_python`."""
    native = compiled_replay()
    if native is None:
        return _corrected_loop_python(axis, applied, q_meas, sample_time_s, sub, gains)
    out = np.empty(q_meas.size)
    model, data = axis.model, axis.data
    native.corrected(
        model._address,
        data._address,
        axis.hit_qpos,
        axis.ctrl_hit,
        np.ascontiguousarray(applied, dtype=float),
        np.ascontiguousarray(q_meas, dtype=float),
        out,
        sub,
        sample_time_s / (REPLAY_FILTER_S + sample_time_s),
        float(gains[0]),
        float(gains[1]),
        float(sample_time_s),
    )
    return out


def _corrected_loop_python(
    axis: HitAxis,
    applied: np.ndarray,
    q_meas: np.ndarray,
    sample_time_s: float,
    sub: int,
    gains: tuple[float, float],
) -> np.ndarray:
    """The reference loop: the corrector once a sample, ``applied`` plus the correction into
    the drive every physics step (the axis prepared). Python floats and memoryviews of the
    data's arrays keep the interpreter's work per step small; the arithmetic is the one
    written, in that order."""
    m, d = axis.model, axis.data
    hq, act = axis.hit_qpos, axis.ctrl_hit
    qpos, ctrl = memoryview(d.qpos), memoryview(d.ctrl)
    step = mujoco.mj_step
    kp, kd = float(gains[0]), float(gains[1])
    alpha = sample_time_s / (REPLAY_FILTER_S + sample_time_s)
    out: list[float] = []
    keep = out.append
    ef = 0.0
    if sub == 1:
        for u, qm in zip(applied.tolist(), q_meas.tolist(), strict=True):
            qk = qpos[hq]
            keep(qk)
            ef_new = ef + alpha * (qk - qm - ef)
            corr = -kp * ef_new - kd * (ef_new - ef) / sample_time_s
            ef = ef_new
            ctrl[act] = u + corr
            step(m, d)
        return np.array(out)
    applied_l = applied.tolist()
    i = 0
    for qm in q_meas.tolist():
        qk = qpos[hq]
        keep(qk)
        ef_new = ef + alpha * (qk - qm - ef)
        corr = -kp * ef_new - kd * (ef_new - ef) / sample_time_s
        ef = ef_new
        for _ in range(sub):
            ctrl[act] = applied_l[i] + corr
            step(m, d)
            i += 1
    return np.array(out)


@functools.cache
def compiled_replay() -> Any:
    """The compiled loop's module where :func:`.step.backend.choose_replay` picks ``"c"``, else
    None (chosen once per process)."""
    try:
        module: Any = importlib.import_module("badminton_twin.twin.step._replay_loop")
    except ImportError:
        module = None
    return module if choose_replay(module is not None) == "c" else None

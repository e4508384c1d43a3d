"""The serve's timeline on the physics grid and its cached fall (:mod:`.serve`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from badminton_twin.twin.errors import TwinError
from badminton_twin.twin.flight import FreeFlight
from badminton_twin.twin.model import Twin
from badminton_twin.twin.score import ServeTimes

__all__ = ["FALL_STATE", "GRID_TOL_S", "Fall", "Schedule", "grid_steps", "simulate_fall"]

#: Tolerance of "a multiple of the physics step".
GRID_TOL_S = 1e-9


#: The part of MuJoCo's state a cached fall restores (everything the next step depends on).
FALL_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass(frozen=True)
class Fall:
    """The controller-independent waiting phase: state i at t0 + i dt."""

    qpos: np.ndarray  #: (n + 1, nq)
    qdot: np.ndarray  #: (n + 1,) of the hit joint
    states: np.ndarray  #: (n + 1, nstate) MuJoCo integration state
    wrenches: np.ndarray  #: (m, 6) the shuttle's aerodynamic wrench during step i -> i + 1
    key: tuple[Any, ...]  #: what it was simulated for (ServeRunner.fall_key: release, drop, physics)
    #: (n + 1, mjNWARNING) MuJoCo's warning counters at state i (an unstable model shows here)
    warning_counts: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=int))

    def warnings_until(self, i: int) -> dict[str, int]:
        """The warnings of the fall up to state ``i``, named ``drop:<warning>``; a non-finite
        state adds ``drop:nonfinite_state``."""
        out = {f"drop:{mujoco.mjtWarning(k).name}": int(c) for k, c in enumerate(self.warning_counts[i]) if c}
        if not np.all(np.isfinite(self.qpos[: i + 1])):
            out["drop:nonfinite_state"] = 1
        return out


@dataclass(frozen=True)
class Schedule:
    """The timeline of one serve on the physics grid (step counts of dt)."""

    times: ServeTimes
    release_step: int
    ctrl_every: int  #: physics steps per controller period
    drive_delay_steps: int
    brake_delay_steps: int
    follow_steps: int
    settle_steps: int
    hit_step: int  #: round(t_h / dt)
    max_steps: int  #: hard cap of the simulation


def grid_steps(duration_s: float, dt: float, what: str) -> int:
    n = round(duration_s / dt)
    if abs(n * dt - duration_s) > GRID_TOL_S:
        raise TwinError(f"{what} {duration_s} s is not a multiple of the physics step {dt} s")
    return n


def _offsets(m: mujoco.MjModel, spec: int) -> dict[int, int]:
    """Where each component (an mjtState bit) of MuJoCo's state ``spec`` starts in its vector."""
    out, at = {}, 0
    for k in range(32):
        bit = 1 << k
        if spec & bit:
            out[bit] = at
            at += mujoco.mj_stateSize(m, mujoco.mjtState(bit))
    return out


def _fall_alone(twin: Twin, alone: FreeFlight, arrays: tuple[np.ndarray, ...], r: int) -> None:
    """States r+1..n of the fall with the robot frozen at its state after the release (state
    r) and the shuttle flown alone (``alone``: a model of the shuttle alone at the twin's
    step, the flight's, :class:`~badminton_twin.twin.flight.FreeFlight`). Its coordinates
    are the full twin's to the last bit (the robot's rest does not reach them: tested); the
    robot's rest, which wanders by about 1e-9 rad in the full twin, is not simulated."""
    m, d = twin.model, twin.data
    qpos, qdot, states, counts = arrays
    n = qpos.shape[0] - 1
    if r >= n:
        return
    a = twin.addresses
    sq, sv = a.shuttle_qpos, a.shuttle_qvel
    full = np.empty(states.shape[1])
    mujoco.mj_getState(m, d, full, FALL_STATE)
    ma, da = alone.model, alone.data
    da.time = d.time
    da.warning.number[:] = 0  # this fall's own
    da.qpos[:] = d.qpos[sq : sq + 7]
    da.qvel[:] = d.qvel[sv : sv + 6]
    physics = mujoco.mjtState.mjSTATE_FULLPHYSICS
    first = np.empty(mujoco.mj_stateSize(ma, physics))
    mujoco.mj_getState(ma, da, first, physics)
    small = alone.roll(first, n - r)[0]  # the shuttle alone, in MuJoCo
    mine, its = _offsets(m, int(FALL_STATE)), _offsets(ma, int(physics))
    S = mujoco.mjtState
    rows = states[r + 1 :]
    rows[:] = full  # the shuttle's part of the warmstart stays the release's: it does not reach the serve
    rows[:, mine[S.mjSTATE_TIME]] = small[:, its[S.mjSTATE_TIME]]
    for bit, adr, size in ((S.mjSTATE_QPOS, sq, 7), (S.mjSTATE_QVEL, sv, 6)):
        rows[:, mine[bit] + adr : mine[bit] + adr + size] = small[:, its[bit] : its[bit] + size]
    qpos[r + 1 :] = d.qpos
    qpos[r + 1 :, sq : sq + 7] = small[:, its[S.mjSTATE_QPOS] : its[S.mjSTATE_QPOS] + 7]
    qdot[r + 1 :] = d.qvel[a.hit_qvel]
    counts[r + 1 :] = d.warning.number + da.warning.number  # the shuttle alone's, at its end


def _record(twin: Twin, arrays: tuple[np.ndarray, ...], i: int) -> None:
    """State i of the fall into ``arrays`` (qpos, qdot, states, warning counts)."""
    m, d = twin.model, twin.data
    qpos, qdot, states, counts = arrays
    qpos[i] = d.qpos
    qdot[i] = d.qvel[twin.addresses.hit_qvel]
    counts[i] = d.warning.number
    mujoco.mj_getState(m, d, states[i], FALL_STATE)


def simulate_fall(
    twin: Twin,
    n: int,
    n_more: int,
    start: tuple[float, float],
    release_step: int,
    release_offset_m: np.ndarray,
    release_tilt_deg: float,
    key: tuple[Any, ...],
    alone: FreeFlight | None = None,
) -> Fall:
    """The waiting phase on ``twin``: the racket at rest at ``start`` (q, qdot), the axes
    locked, the shuttle released at ``release_step`` (``Twin.release_shuttle``), states
    0..n recorded, and ``n_more`` aerodynamic wrenches beyond them. With the compiled step
    (and so the compiled aerodynamics, ``n_more`` = 0) the loop runs in C, in three parts
    around the release: the same fall to the last bit (tests/test_native.py). ``alone``
    (with the compiled aerodynamics only): after the release the robot is frozen and the
    shuttle falls alone in that model (:func:`_fall_alone`)."""
    m, d = twin.model, twin.data
    qpos = np.empty((n + 1, m.nq))
    qdot = np.empty(n + 1)
    states = np.empty((n + 1, mujoco.mj_stateSize(m, FALL_STATE)))
    wrenches = np.empty((n + n_more, 6))
    body = twin.addresses.shuttle_body
    twin.reset(start[0])
    twin.set_hit_state(*start)
    twin.lock_axes(True)
    d.ctrl[twin.addresses.ctrl_hit] = 0.0
    hv = twin.addresses.hit_qvel
    counts = np.zeros((n + 1, len(d.warning.number)), dtype=np.int64)
    native = twin.stepper.native
    if alone is not None and n_more == 0 and release_step <= n:
        arrays = (qpos, qdot, states, counts)
        wrenches[:] = 0.0  # MuJoCo computes them (the compiled aerodynamics)
        if native is not None and release_step > 0:
            native.record_steps(arrays, int(FALL_STATE), hv, 0, release_step - 1, release_step)
        else:
            for i in range(release_step):
                _record(twin, arrays, i)
                twin.step()
        _record(twin, arrays, release_step)
        twin.release_shuttle(release_offset_m, release_tilt_deg)
        _fall_alone(twin, alone, arrays, release_step)
        return Fall(qpos, qdot, states, wrenches, key, counts)
    if native is not None and n_more == 0:  # the same loop in C, the release between its parts
        wrenches[:] = 0.0  # MuJoCo computes them (the compiled aerodynamics)
        arrays, spec = (qpos, qdot, states, counts), int(FALL_STATE)
        if release_step > n:
            native.record_steps(arrays, spec, hv, 0, n, n)
        else:
            if release_step > 0:
                native.record_steps(arrays, spec, hv, 0, release_step - 1, release_step)
            native.record_steps(arrays, spec, hv, release_step, release_step, release_step)
            twin.release_shuttle(release_offset_m, release_tilt_deg)
            if release_step < n:
                twin.step()
                native.record_steps(arrays, spec, hv, release_step + 1, n, n)
        return Fall(qpos, qdot, states, wrenches, key, counts)
    for i in range(n + 1):
        _record(twin, (qpos, qdot, states, counts), i)
        if i == release_step:
            twin.release_shuttle(release_offset_m, release_tilt_deg)
        if i < n:
            twin.step()
            wrenches[i] = d.xfrc_applied[body]
    for i in range(n, n + n_more):  # the free fall goes on beside the resting racket
        twin.step()
        wrenches[i] = d.xfrc_applied[body]
    return Fall(qpos, qdot, states, wrenches, key, counts)

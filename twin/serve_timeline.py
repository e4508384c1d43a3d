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

__all__ = ["FALL_STATE", "GRID_TOL_S", "Fall", "Schedule", "ShuttleAlone", "grid_steps", "simulate_fall"]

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


class ShuttleAlone:
    """The shuttle alone (:class:`~badminton_twin.twin.flight.FreeFlight` at the twin's step)
    and its falls, computed once per release attitude and moved to each release point.

    Before it nears anything the shuttle's fall does not depend on where it is: gravity is
    uniform, the aerodynamics read its velocity and attitude, the model alone has no geom.
    So the fall from a release point ``p`` is the fall from the origin (its attitude, spin and
    time the same) moved by ``p``: the velocities and attitudes of the origin's fall, and the
    positions integrated from ``p`` by them as MuJoCo integrates them (``p_k = p_(k-1) + h
    v_k``, to the last bit). MuJoCo's own fall from ``p`` differs from it by round-off only
    (its arithmetic of the centre of mass's offset depends on the position's magnitude: about
    1e-16 m/s in velocity, 1e-16 m in position over a fall, ``tests/test_fall_alone.py``).
    Computing it from the origin, not from the first serve's release point, keeps every serve's
    fall independent of the serves before it (a study's rows of the worker count and order).
    A fall with a MuJoCo warning is not kept (it is rolled again, serve by serve).

    Before the release (:meth:`held`) the robot is frozen at its start state and the held
    shuttle's states are the whole twin's, recorded once per start and kept."""

    #: steps rolled beyond a longer fall of the same attitude (a later start reuses the roll)
    MARGIN_STEPS = 64
    #: the robot frozen from the start, not from the release (:meth:`ShuttleAlone.held`)
    held_frozen = True

    def __init__(self, flight: FreeFlight) -> None:
        self.flight = flight
        m = flight.model
        self._physics = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.size = mujoco.mj_stateSize(m, self._physics)
        at = _offsets(m, int(self._physics))
        S = mujoco.mjtState
        self.pos_at, self.vel_at = at[S.mjSTATE_QPOS], at[S.mjSTATE_QVEL]
        self.offsets = at
        self.twin_offsets: dict[int, int] | None = None  #: _offsets of the runner's twin (FALL_STATE)
        self._held_key: tuple[float, float, int] | None = None
        self._columns: tuple[np.ndarray, np.ndarray] | None = None  #: _robot_columns of the twin
        self._held: Any = None  #: (states 0..r, qpos 0..r, (start state, robot qpos, qdot))
        self._key: bytes | None = None
        self._states = np.empty((0, self.size))  #: the origin's fall: the states after each step
        self._warnings = np.zeros(0, dtype=np.int64)

    def fall(self, first: np.ndarray, nstep: int) -> tuple[np.ndarray, np.ndarray]:
        """(the states after each of ``nstep`` steps from ``first`` (full physics), the
        warning counts at the end): the origin's fall moved to ``first``'s position."""
        pa, va = self.pos_at, self.vel_at
        origin = first.copy()
        origin[pa : pa + 3] = 0.0
        key = origin.tobytes()
        if key != self._key or self._states.shape[0] < nstep:
            # a new attitude: this fall's steps (where each serve draws its own, no more);
            # the same one, longer: a margin for the starts after it
            more = self.MARGIN_STEPS if key == self._key else 0
            da = self.flight.data
            da.warning.number[:] = 0
            states = self.flight.roll(origin, nstep + more)[0]
            warnings = da.warning.number.copy()
            if warnings.any():  # not kept: this fall's own, from its own point
                da.warning.number[:] = 0
                return self.flight.roll(first, nstep)[0], da.warning.number.copy()
            self._key, self._states, self._warnings = key, states, warnings
        out = self._states[:nstep].copy()
        pos = out[:, pa : pa + 3]
        np.multiply(out[:, va : va + 3], self.flight.model.opt.timestep, out=pos)  # h v_k
        pos[0] += first[pa : pa + 3]
        np.cumsum(pos, axis=0, out=pos)  # p_k = p_(k-1) + h v_k, one after another
        return out, self._warnings

    def held(
        self, twin: Twin, arrays: tuple[np.ndarray, ...], r: int, start: tuple[float, float], fresh: Any
    ) -> None:
        """States 0..r of the fall (the shuttle held, then its release state r) with the robot
        frozen at its start state ``start`` (q, qdot). The held shuttle's part is the whole
        twin's (``fresh(arrays, r)``: reset the twin to the start and record its steps 0..r-1),
        which does not depend on the robot to the last bit (tested), and neither does the start
        state itself (the keyframe, q and qdot), so both are recorded once per start and kept;
        the robot's rest, which settles by about 1e-8 rad in these steps in the whole twin, is
        not simulated. The twin is left at state r (``mj_setState``: no reset where kept)."""
        m, d = twin.model, twin.data
        qpos, qdot, states, counts = arrays
        if self.twin_offsets is None:
            self.twin_offsets = _offsets(m, int(FALL_STATE))
        if self._columns is None:  # the runner's twin's, once
            self._columns = _robot_columns(twin, self.twin_offsets)
        cols, robot_q = self._columns
        key = (float(start[0]), float(start[1]), int(r))
        if key != self._held_key:
            first = fresh(arrays, r)  # the whole twin from its start, this serve's robot
            self._held_key = None if counts[: r + 1].any() else key  # a warning: not kept
            self._held = (states[: r + 1].copy(), qpos[: r + 1].copy(), first)
        held_states, held_qpos, (first_state, first_q, hit_v) = self._held
        states[: r + 1] = held_states
        states[: r + 1, cols] = first_state[cols]
        qpos[: r + 1] = held_qpos
        qpos[: r + 1, robot_q] = first_q[robot_q]
        qdot[: r + 1] = hit_v
        if self._held_key is not None:
            counts[: r + 1] = 0
        mujoco.mj_setState(m, d, states[r], FALL_STATE)
        d.warning.number[:] = 0  # as a reset leaves them (the fall's own are in ``counts``)


def _robot_columns(twin: Twin, offsets: dict[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(the robot's entries of a FALL_STATE vector: its qpos, qvel and warmstart; its qpos
    entries) -- everything but the shuttle's free joint."""
    m, a = twin.model, twin.addresses
    q = np.setdiff1d(np.arange(m.nq), np.arange(a.shuttle_qpos, a.shuttle_qpos + 7))
    v = np.setdiff1d(np.arange(m.nv), np.arange(a.shuttle_qvel, a.shuttle_qvel + 6))
    S = mujoco.mjtState
    cols = [offsets[S.mjSTATE_QPOS] + q, offsets[S.mjSTATE_QVEL] + v, offsets[S.mjSTATE_WARMSTART] + v]
    return np.concatenate(cols), q


def _fall_alone(twin: Twin, alone: ShuttleAlone, arrays: tuple[np.ndarray, ...], r: int) -> None:
    """States r+1..n of the fall with the robot frozen at its state at the release (state r;
    with :meth:`ShuttleAlone.held`, its start state) and the shuttle flown alone (``alone``: a model of the shuttle alone at the twin's
    step, the flight's, :class:`ShuttleAlone`). Its coordinates are the full twin's to
    round-off (to the last bit when computed from its own point; the robot's rest does not
    reach them: tested); the robot's rest, which wanders by about 1e-9 rad in the full twin,
    is not simulated."""
    m, d = twin.model, twin.data
    qpos, qdot, states, counts = arrays
    n = qpos.shape[0] - 1
    if r >= n:
        return
    a = twin.addresses
    sq, sv = a.shuttle_qpos, a.shuttle_qvel
    full = np.empty(states.shape[1])
    mujoco.mj_getState(m, d, full, FALL_STATE)
    da = alone.flight.data
    da.time = d.time
    da.qpos[:] = d.qpos[sq : sq + 7]
    da.qvel[:] = d.qvel[sv : sv + 6]
    first = np.empty(alone.size)
    mujoco.mj_getState(alone.flight.model, da, first, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    small, warned = alone.fall(first, n - r)  # the shuttle alone, in MuJoCo
    if alone.twin_offsets is None:
        alone.twin_offsets = _offsets(m, int(FALL_STATE))
    mine, its = alone.twin_offsets, alone.offsets
    S = mujoco.mjtState
    rows = states[r + 1 :]
    rows[:] = full  # the shuttle's part of the warmstart stays the release's: it does not reach the serve
    rows[:, mine[S.mjSTATE_TIME]] = small[:, its[S.mjSTATE_TIME]]
    for bit, adr, size in ((S.mjSTATE_QPOS, sq, 7), (S.mjSTATE_QVEL, sv, 6)):
        rows[:, mine[bit] + adr : mine[bit] + adr + size] = small[:, its[bit] : its[bit] + size]
    qpos[r + 1 :] = d.qpos
    qpos[r + 1 :, sq : sq + 7] = small[:, its[S.mjSTATE_QPOS] : its[S.mjSTATE_QPOS] + 7]
    qdot[r + 1 :] = d.qvel[a.hit_qvel]
    counts[r + 1 :] = d.warning.number + warned  # the shuttle alone's, at its end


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
    alone: ShuttleAlone | None = None,
) -> Fall:
    """The waiting phase on ``twin``: the racket at rest at ``start`` (q, qdot), the axes
    locked, the shuttle released at ``release_step`` (``Twin.release_shuttle``), states
    0..n recorded, and ``n_more`` aerodynamic wrenches beyond them. With the compiled step
    (and so the compiled aerodynamics, ``n_more`` = 0) the loop runs in C, in three parts
    around the release: the same fall to the last bit (tests/test_native.py). ``alone``
    (with the compiled aerodynamics only): the robot is frozen (from the start,
    :meth:`ShuttleAlone.held`; from the release without ``ShuttleAlone.held_frozen``) and after
    the release the shuttle falls alone in that model (:func:`_fall_alone`). The twin is reset
    to the start here, the one reset of a serve that simulates its fall (``ServeRunner._start``
    has none)."""
    m, d = twin.model, twin.data
    qpos = np.empty((n + 1, m.nq))
    qdot = np.empty(n + 1)
    states = np.empty((n + 1, mujoco.mj_stateSize(m, FALL_STATE)))
    wrenches = np.empty((n + n_more, 6))
    body = twin.addresses.shuttle_body
    hv = twin.addresses.hit_qvel
    counts = np.zeros((n + 1, len(d.warning.number)), dtype=np.int64)
    native = twin.stepper.native

    def to_start() -> None:
        twin.reset(start[0])
        twin.set_hit_state(*start)
        twin.lock_axes(True)
        d.ctrl[twin.addresses.ctrl_hit] = 0.0

    if alone is not None and n_more == 0 and release_step <= n:
        arrays = (qpos, qdot, states, counts)
        wrenches[:] = 0.0  # MuJoCo computes them (the compiled aerodynamics)

        def record(arrays: tuple[np.ndarray, ...], r: int) -> tuple[np.ndarray, np.ndarray, float]:
            """Reset to the start, record states 0..r; (the start's state, robot qpos, qdot)."""
            to_start()
            first = (np.empty(states.shape[1]), d.qpos.copy(), float(d.qvel[hv]))
            mujoco.mj_getState(m, d, first[0], FALL_STATE)
            if native is not None and r > 0:
                native.record_steps(arrays, int(FALL_STATE), hv, 0, r - 1, r)
            else:
                for i in range(r):
                    _record(twin, arrays, i)
                    twin.step()
            _record(twin, arrays, r)
            return first

        if alone.held_frozen:
            alone.held(twin, arrays, release_step, start, record)
        else:
            record(arrays, release_step)
        # the state only: _fall_alone reads it, ServeRunner._wait sets and forwards it again
        twin.release_shuttle(release_offset_m, release_tilt_deg, forward=False)
        _fall_alone(twin, alone, arrays, release_step)
        return Fall(qpos, qdot, states, wrenches, key, counts)
    to_start()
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

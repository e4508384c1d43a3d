"""One controller interface for every serve controller, and the bang-bang baseline.

A controller has a motion time ``motion_time_s`` (T: the serve starts it at t_h - T,
Section II-B), a zero-order-hold period ``control_dt_s``, and ``voltage(k, q, qdot)``,
the drive voltage for the k-th control period after the start given the encoder
reading. An open-loop profile (the model-based plan) ignores the reading; a
state-feedback policy (mNAC) uses it. The serve holds the output for one period, the
drive saturates it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from badminton_twin.twin.errors import TwinError, require_finite, require_positive
from badminton_twin.twin.model import Twin
from badminton_twin.twin.rewards import ServeTask


@runtime_checkable
class Controller(Protocol):
    name: str
    motion_time_s: float
    control_dt_s: float

    def reset(self) -> None: ...

    def voltage(self, k: int, q: float, qdot: float) -> float: ...


class OpenLoopProfile:
    """A voltage profile u_0..u_{N-1} held for ``sample_time_s`` each; 0 V afterwards."""

    def __init__(
        self,
        voltages_v: np.ndarray,
        sample_time_s: float,
        *,
        motion_time_s: float | None = None,
        name: str = "profile",
    ) -> None:
        u = np.array(voltages_v, dtype=float).ravel()  # a copy: the C motion reads it (read only)
        if u.size == 0:
            raise TwinError("a voltage profile needs at least one sample")
        if not np.all(np.isfinite(u)):
            raise TwinError("the voltage profile holds non-finite values")
        u.setflags(write=False)
        self.voltages_v = u
        self.control_dt_s = require_positive("sample_time_s", sample_time_s)
        self.motion_time_s = (
            require_positive("motion_time_s", motion_time_s)
            if motion_time_s is not None
            else u.size * self.control_dt_s
        )
        self.name = name
        self._u = u.tolist()  # list indexing is 10x faster than numpy scalar indexing

    def reset(self) -> None:
        pass

    def voltage(self, k: int, q: float, qdot: float) -> float:
        return self._u[k] if k < len(self._u) else 0.0


class StateFeedback:
    """u = policy(q, qdot), sampled every ``control_dt_s`` (e.g. a learned policy's mean)."""

    def __init__(
        self,
        policy: Callable[[float, float], float],
        control_dt_s: float,
        motion_time_s: float,
        *,
        name: str = "policy",
    ) -> None:
        self.policy = policy
        self.control_dt_s = require_positive("control_dt_s", control_dt_s)
        self.motion_time_s = require_positive("motion_time_s", motion_time_s)
        self.name = name

    def reset(self) -> None:
        pass

    def voltage(self, k: int, q: float, qdot: float) -> float:
        return float(self.policy(q, qdot))


@dataclass(frozen=True)
class BangBangSolution:
    """Minimum-time solution of the double integrator qddot = a u / u_max, |u| <= u_max."""

    first_sign: int  #: +1: full positive voltage first, then full negative (or -1, +1)
    switch_time_s: float
    motion_time_s: float
    peak_velocity_rad_s: float


def bang_bang_double_integrator(
    accel_rad_s2: float, q0: float, v0: float, q_target: float, v_target: float
) -> BangBangSolution:
    """Closed-form minimum time from (q0, v0) to (q_target, v_target) with |qddot| <= a.

    Pontryagin: one switch. With +a then -a the velocity at the switch is
    v1 = sqrt(a (q_T - q0) + (v0^2 + v_T^2) / 2), needing v1 >= max(v0, v_T); with -a then
    +a, v1 = -sqrt((v0^2 + v_T^2) / 2 - a (q_T - q0)), needing v1 <= min(v0, v_T).
    The shorter feasible one is the minimum-time solution.
    """
    a = require_positive("acceleration", accel_rad_s2)
    for name, v in (("q0", q0), ("v0", v0), ("q_target", q_target), ("v_target", v_target)):
        require_finite(name, v)
    dq = q_target - q0
    best: BangBangSolution | None = None
    for sign in (+1, -1):
        rad = sign * a * dq + 0.5 * (v0 * v0 + v_target * v_target)
        if rad < 0.0:
            continue
        v1 = sign * math.sqrt(rad)
        t1 = sign * (v1 - v0) / a
        t2 = sign * (v1 - v_target) / a
        if t1 < -1e-12 or t2 < -1e-12:
            continue
        t1, t2 = max(t1, 0.0), max(t2, 0.0)
        sol = BangBangSolution(sign, t1, t1 + t2, v1)
        if best is None or sol.motion_time_s < best.motion_time_s:
            best = sol
    if best is None:  # pragma: no cover - one branch is always feasible
        raise TwinError("no bang-bang solution")
    return best


def bang_bang_controller(
    accel_rad_s2: float,
    limit_v: float,
    q0: float,
    v0: float,
    q_target: float,
    v_target: float,
    sample_time_s: float,
) -> OpenLoopProfile:
    """The closed-form bang-bang profile as an open-loop controller.

    Each sample holds the mean of the continuous-time profile over its period, so the
    velocity impulse of every period is exact and the switch may fall between samples.
    """
    sol = bang_bang_double_integrator(accel_rad_s2, q0, v0, q_target, v_target)
    dt = require_positive("sample_time_s", sample_time_s)
    n = max(1, math.ceil(sol.motion_time_s / dt - 1e-9))
    edges = np.arange(n + 1) * dt
    t_first = np.clip(edges, 0.0, sol.switch_time_s)
    t_second = np.clip(edges, sol.switch_time_s, sol.motion_time_s)
    frac_first = np.diff(t_first) / dt
    frac_second = np.diff(t_second) / dt
    u = sol.first_sign * limit_v * (frac_first - frac_second)
    return OpenLoopProfile(u, dt, motion_time_s=sol.motion_time_s, name="bangbang")


def nominal_bang_bang(twin: Twin, task: ServeTask) -> OpenLoopProfile:
    """The baseline of ``badminton serve``: the bang-bang profile of ``twin``'s nominal double
    integrator (rigid, frictionless: :meth:`Twin.nominal_acceleration_rad_s2`) for ``task``,
    sampled at the physics step."""
    return bang_bang_controller(
        twin.nominal_acceleration_rad_s2(),
        twin.drive_limit_v,
        task.start_angle_rad,
        task.start_velocity_rad_s,
        task.hit_angle_rad,
        task.hit_velocity_rad_s,
        twin.timestep_s,
    )

"""The planner's problem statement and result: :class:`PlanSpec`, :class:`PlanResult`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from badminton_twin.control.errors import ControlError, require_finite, require_positive

Method = Literal["fast", "dpp", "reference"]
Smoothing = Literal["energy", "tv", "none"]
METHODS: tuple[str, ...] = ("fast", "dpp", "reference")
SMOOTHINGS: tuple[str, ...] = ("energy", "tv", "none")
MAX_STEPS = 200_000  #: hard cap on the horizon (memory and time stay bounded)
FEASIBILITY_RTOL = 1e-9  #: u_req <= u_max (1 + rtol) counts as feasible


@dataclass(frozen=True)
class PlanSpec:
    """Problem (3): start (3b), target (3c), drive bound (3f), sampling time, search limit."""

    start_angle_rad: float = -math.pi / 4.0
    start_velocity_rad_s: float = 0.0
    target_angle_rad: float = 0.0
    target_velocity_rad_s: float = 3.0
    drive_limit_v: float = 0.2
    ts_s: float = 0.001
    max_motion_time_s: float = 3.0  #: the bisection gives up beyond this (infeasible within N_max)
    angle_range_rad: tuple[float, float] = (-math.pi / 2.0, math.pi / 4.0)  #: hit joint range [paper, IV-B]
    smoothing: Smoothing = "energy"  #: final cost at N*: sum u^2 ("energy"), sum |du| ("tv"), none
    coulomb: bool = True  #: use the model's Coulomb friction (its friction block) as an input offset
    head_at_rest: bool = True  #: oscillatory modes at their uniform-motion values at T

    def __post_init__(self) -> None:
        for name in ("start_angle_rad", "start_velocity_rad_s", "target_angle_rad", "target_velocity_rad_s"):
            require_finite(name, getattr(self, name))
        require_positive("drive_limit_v", self.drive_limit_v)
        require_positive("ts_s", self.ts_s)
        require_positive("max_motion_time_s", self.max_motion_time_s)
        if len(self.angle_range_rad) != 2:
            raise ControlError("angle_range_rad must be (low, high)")
        lo, hi = (require_finite("angle range", v) for v in self.angle_range_rad)
        if not lo < hi:
            raise ControlError(f"angle range must be low < high, got {self.angle_range_rad}")
        for name in ("start_angle_rad", "target_angle_rad"):
            q = getattr(self, name)
            if not lo <= q <= hi:
                raise ControlError(
                    f"{name} = {q:.4f} rad is outside the hit joint range [{lo:.4f}, {hi:.4f}] rad"
                )
        if self.max_motion_time_s < self.ts_s:
            raise ControlError(
                f"max_motion_time_s {self.max_motion_time_s} s is shorter than one sample {self.ts_s} s"
            )
        if self.n_max > MAX_STEPS:
            raise ControlError(
                f"max_motion_time_s / ts_s = {self.n_max} steps exceeds {MAX_STEPS}: "
                "raise ts_s or lower the limit"
            )
        if self.smoothing not in SMOOTHINGS:
            raise ControlError(f"smoothing must be one of {', '.join(SMOOTHINGS)}, got {self.smoothing!r}")
        if (self.start_angle_rad, self.start_velocity_rad_s) == (
            self.target_angle_rad,
            self.target_velocity_rad_s,
        ):
            raise ControlError("the target equals the start state: nothing to plan")

    @property
    def n_max(self) -> int:
        return math.floor(self.max_motion_time_s / self.ts_s + 1e-9)

    @property
    def y_start(self) -> np.ndarray:
        return np.array([self.start_angle_rad, self.start_velocity_rad_s])

    @property
    def y_target(self) -> np.ndarray:
        return np.array([self.target_angle_rad, self.target_velocity_rad_s])


@dataclass(frozen=True)
class BisectionStep:
    n_steps: int
    feasible: bool
    solve_time_s: float  #: wall time of this feasibility decision (build + solve)
    required_peak_v: float | None = None  #: least peak |u| reaching the target in n_steps ("fast")


@dataclass(frozen=True)
class PlanResult:
    """The time-optimal plan and its checks."""

    spec: PlanSpec
    method: str
    n_steps: int  #: N*
    ts_s: float
    motion_time_s: float  #: T* = N* Ts
    voltages_v: np.ndarray  #: (N*,) u_k held over [k Ts, (k+1) Ts)
    time_s: np.ndarray  #: (N* + 1,)
    q_rad: np.ndarray  #: predicted by the model, (N* + 1,)
    qdot_rad_s: np.ndarray
    states: np.ndarray  #: (N* + 1, n)
    bisection: tuple[BisectionStep, ...]
    final_solver: str  #: how the smoothing solve at N* was done
    switches: int  #: sign changes of u (ignoring |u| < 1 % of the bound)
    saturated_fraction: float  #: samples with |u| >= 99 % of the bound
    transition_samples: int  #: samples with |u| < 99 % of the bound
    bang_bang_single_switch: (
        bool  #: saturated, one switch, unsaturated samples only in one run at it (Fig. 9)
    )
    first_sign: int  #: sign of the first saturated voltage
    peak_velocity_rad_s: float
    terminal_error: tuple[float, float]  #: predicted (q, qdot)(T) - target
    max_abs_u_v: float
    within_angle_range: bool  #: predicted q stays in spec.angle_range_rad
    monotone_guaranteed: bool  #: the start is a rest state of the model
    coulomb_v: float = 0.0  #: the Coulomb offset planned with
    terminal_rows: int = 2  #: equality rows at T: q, qdot (+ 2 per oscillatory mode, head at rest)
    head_modal_error: float = 0.0  #: max |M (x_N - x_ss)|, oscillatory modal coordinates at T
    min_velocity_rad_s: float = 0.0  #: least planned qdot
    timings_s: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The JSON summary printed by ``badminton plan --json``."""
        return {
            "motion_time_s": self.motion_time_s,
            "n_steps": self.n_steps,
            "ts_s": self.ts_s,
            "switches": self.switches,
            "bang_bang_single_switch": self.bang_bang_single_switch,
            "transition_samples": self.transition_samples,
            "saturated_fraction": self.saturated_fraction,
            "first_sign": self.first_sign,
            "peak_velocity_rad_s": self.peak_velocity_rad_s,
            "hit_velocity_overshoot_rad_s": self.peak_velocity_rad_s - self.spec.target_velocity_rad_s,
            "terminal_error": list(self.terminal_error),
            "max_abs_u_v": self.max_abs_u_v,
            "drive_limit_v": self.spec.drive_limit_v,
            "within_angle_range": self.within_angle_range,
            "monotone_guaranteed": self.monotone_guaranteed,
            "method": self.method,
            "smoothing": self.spec.smoothing,
            "final_solver": self.final_solver,
            "coulomb": self.spec.coulomb,
            "coulomb_v": self.coulomb_v,
            "head_at_rest": self.spec.head_at_rest,
            "terminal_rows": self.terminal_rows,
            "head_modal_error": self.head_modal_error,
            "start": [self.spec.start_angle_rad, self.spec.start_velocity_rad_s],
            "target": [self.spec.target_angle_rad, self.spec.target_velocity_rad_s],
            "bisection": [
                {"n_steps": s.n_steps, "feasible": s.feasible, "solve_time_s": s.solve_time_s}
                for s in self.bisection
            ],
            "timings_s": dict(self.timings_s),
        }

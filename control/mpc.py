"""Closed-loop time-optimal serve: a shrinking-horizon MPC on the identified model (issue 11).

The serve starts at t_h - T with T = (1 + margin) T*, T* the default plan's minimal time
(:func:`badminton_twin.control.planner.plan_time_optimal`: Coulomb offset, racket head
at rest). Every control period Ts (the model's sample time, 1 ms on the twin):

1. the Kalman filter (:mod:`.kalman`) predicts with the command it sent (as the drive
   saturates it, minus Coulomb friction) and updates with the encoder's (q, qdot);
2. every ``replan_period_s`` it re-solves the fixed-end-time problem from the estimate
   for the n = N - k samples left: reach the terminal rows (q = 0, qdot = 3 rad/s and the
   racket head at rest, exactly as the plan's) at t_h, |u| <= u_max, min sum u^2 (the
   plan's smoothing cost); in between it applies the samples of the last solution;
3. it applies the first input of that solution.

The remaining problem is the planner's fast path (:class:`TerminalMap`: y_N = f + G_n
(u - c), g_j independent of n; :func:`energy_box_solve`: the exact dual, m = 4
multipliers), warm-started from the previous multipliers. When it is infeasible (a weak
drive, the last milliseconds) the MPC still does the best it can within the bound: the
**soft** problem ``min sum u^2 + sum_i (e_i / s_i)^2`` s.t. |u| <= u_max, e = G u - r the
terminal miss, solved exactly by :func:`soft_box_solve` (its dual is strongly concave:
always a solution). The softness s_i are the weights of the weighted least-squares miss
(:class:`MpcConfig`): 1e-3 rad for q and the head rows (modal coordinates, in rad of q)
and 2e-2 rad/s for qdot, so a miss of 1 mrad in q at t_h weighs as 20 mrad/s in qdot.
**Interception first**: a racket late by dt at 3 rad/s misses the hit angle by 3 dt, and
the shuttle falling at about 4.3 m/s meets the strings 4.3 dt away from the sweet spot
(5 cm, the contact tolerance, is 12 ms), while a hit velocity off by 0.3 rad/s (the
tolerance, 10 %) still serves; so when the drive cannot be on time with the right speed,
the solve keeps the time and gives up speed: 1 ms late (3 mrad) costs as much as 60 mrad/s
too fast. Against sum u^2 ~ 5 V^2 any miss of more than a few mrad dominates. Chosen on the
harsh corner of ``scripts/mpc_break_point.py`` (rotor x1.08, friction x2.5, 4096 counts,
0.05 rad/s noise) and the validation sweeps: with 1e-3 rad/s for qdot (equal weights) the
MPC kept the speed and arrived 12-15 ms late below drive gain x0.82, missing the sweet spot
by over 5 cm; with 2e-2 it meets the shuttle down to about x0.74 (hit velocity 0.25 rad/s
fast there) and still passes ``badminton validate`` (the -10 % drive gain point of its
sweep hits within tolerance); 3e-2 hits 0.66 rad/s too fast at x0.78, and 1e-4 rad for q
and the head made the -10 % point of the sweep arrive too fast. It never stops: past t_h
(q not yet at the hit angle) it keeps solving with ``overrun_horizon_s`` to go. The output is always within +-u_max.

:func:`reference_step` solves the same remaining problem with cvxpy (the states as
variables, :func:`reference_problem`; the soft problem likewise; in
:mod:`.mpc_problem` with :func:`soft_box_solve`): the readable reference, tested to give
the same input.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.control.errors import ControlError, require_positive
from badminton_twin.control.kalman import FilterConfig
from badminton_twin.control.lti import LtiModel, model_from_json_dict
from badminton_twin.control.mpc_problem import reference_step, soft_box_solve
from badminton_twin.control.mpc_solver import filter_class, solver_class
from badminton_twin.control.planner_fast import (
    TerminalMap,
    discretize_zoh,
    initial_state,
    terminal_conditions,
)
from badminton_twin.control.planner_spec import PlanSpec

MPC_FORMAT = "badminton-twin/mpc"


#: The longest re-solve period: a second is longer than any serve's motion (T* is about 0.2 s).
MAX_REPLAN_PERIOD_S = 1.0


@dataclass(frozen=True)
class MpcConfig:
    """The MPC's options (defaults documented; ``margin`` and ``replan_period_s`` on the CLI)."""

    margin: float = 0.02  #: T = (1 + margin) T*, rounded up to the sample grid
    replan_period_s: float = 0.001  #: re-solve this often (a multiple of Ts; default every period)
    soft_q_rad: float = 1e-3  #: softness of the q row in the infeasible fallback (timing)
    soft_qdot_rad_s: float = 2e-2  #: softness of the qdot row: 20x the q row's, interception first
    soft_head_rad: float = 1e-3  #: softness of the head rows (modal coordinates, in rad of q)
    overrun_horizon_s: float = 0.005  #: past t_h: the horizon still given to reach the target
    hard_max_iter: int = 12  #: Newton iterations of the exact (hard) solve before the fallback
    soft_max_iter: int = 50
    filter: FilterConfig = field(default_factory=FilterConfig)

    def __post_init__(self) -> None:
        if not (
            isinstance(self.margin, (int, float)) and math.isfinite(self.margin) and 0 <= self.margin <= 1
        ):
            raise ControlError(f"margin must be a number in [0, 1] (a fraction of T*), got {self.margin!r}")
        for name in (
            "replan_period_s",
            "soft_q_rad",
            "soft_qdot_rad_s",
            "soft_head_rad",
            "overrun_horizon_s",
        ):
            require_positive(name, getattr(self, name))
        if self.replan_period_s > MAX_REPLAN_PERIOD_S:  # longer than any serve: never re-solved
            raise ControlError(
                f"replan_period_s must be in (0, {MAX_REPLAN_PERIOD_S:g}] s (longer than any serve's motion), "
                f"got {self.replan_period_s:g}"
            )
        for name in ("hard_max_iter", "soft_max_iter"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ControlError(f"{name} must be an integer >= 1")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["filter"] = self.filter.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MpcConfig:
        d = dict(d)
        filt = FilterConfig(**d.pop("filter", {}))
        return cls(filter=filt, **d)


class MpcController:
    """The shrinking-horizon MPC serve controller (implements ``twin.Controller``)."""

    def __init__(
        self,
        model: LtiModel,
        spec: PlanSpec,
        n_steps: int,
        config: MpcConfig | None = None,
        *,
        plan_steps: int | None = None,
        gain: np.ndarray | None = None,
        name: str = "mpc",
        solver: str | None = None,
    ) -> None:
        self.model, self.spec, self.config = model, spec, config if config is not None else MpcConfig()
        self.name = name
        if not isinstance(n_steps, int) or n_steps < 1:
            raise ControlError(f"the MPC horizon must be a positive number of samples, got {n_steps!r}")
        ts = spec.ts_s
        self.n_steps, self.plan_steps = n_steps, plan_steps
        self.control_dt_s = ts
        self.motion_time_s = n_steps * ts
        self.replan_every = replan_steps(self.config, ts)
        self.overrun_steps = max(1, round(self.config.overrun_horizon_s / ts))
        self.ad, self.bd = discretize_zoh(model, ts)
        self.x0, _ = initial_state(model, spec.y_start)
        self.offset_v = (
            float(model.friction.coulomb_v) if spec.coulomb and model.friction is not None else 0.0
        )
        self.limit_v = spec.drive_limit_v
        self.c_t, self.d_t, y_t = terminal_conditions(model, spec.y_target, spec.head_at_rest)
        n_max = n_steps + self.overrun_steps + 1
        self.terminal = TerminalMap(self.ad, self.bd, self.c_t, self.d_t, self.x0, n_max, self.offset_v)
        gen = self.terminal.generators
        cum = np.concatenate([np.zeros((gen.shape[0], 1)), np.cumsum(gen, axis=1)], axis=1)
        free = np.empty((n_max + 1, self.c_t.shape[0], self.ad.shape[0]))  # C_T Ad^n
        free[0] = self.c_t
        for n in range(n_max):
            free[n + 1] = free[n] @ self.ad
        rows = self.c_t.shape[0]
        self.soft = np.array(
            [self.config.soft_q_rad, self.config.soft_qdot_rad_s] + [self.config.soft_head_rad] * (rows - 2)
        )
        #: the remaining problem's solver, "c" or "python" (:mod:`.mpc_solver`: the choice)
        self.solver = solver_class(solver, rows)(
            np.ascontiguousarray(gen[:, ::-1]),  # column n_max - 1 - j is g_j
            free,
            cum,
            y_t,
            self.soft,
            limit_v=self.limit_v,
            offset_v=self.offset_v,
            hard_max_iter=self.config.hard_max_iter,
            soft_max_iter=self.config.soft_max_iter,
        )
        self.filter = filter_class(self.solver.name)(
            self.ad,
            self.bd,
            model.c,
            drive_limit_v=self.limit_v,
            coulomb_v=self.offset_v,
            config=self.config.filter,
            gain=gain,
        )
        self.record_timings = False
        self.reset()

    @property
    def y_t(self) -> np.ndarray:
        """y_T, the terminal rows' target (settable: the vision MPC turns the hit angle)."""
        return self.solver.y_t

    @y_t.setter
    def y_t(self, value: np.ndarray) -> None:
        self.solver.set_target(value)

    # ------------------------------------------------------------------ the controller
    def reset(self) -> None:
        """A new serve: the filter at the start (at rest), no plan, statistics cleared."""
        self.filter.reset(self.x0)
        self.solver.reset()
        self._u_prev: float | None = None
        self._plan = np.zeros(0)
        self._plan_k = 0
        self.stats = {"solves": 0, "soft_solves": 0}
        self.timings_s: list[float] = []  #: wall time of each call (when record_timings)
        self.cpu_timings_s: list[float] = []  #: thread CPU time of each call

    def voltage(self, k: int, q: float, qdot: float) -> float:
        t0 = time.perf_counter() if self.record_timings else 0.0
        c0 = time.thread_time() if self.record_timings else 0.0
        if self._u_prev is not None:
            self.filter.predict(self._u_prev)
        x = self.filter.update(q, qdot)
        j = k - self._plan_k
        if k % self.replan_every == 0 or j >= self._plan.size:
            n = self.n_steps - k
            tail = self._plan[j:] if 0 <= j < self._plan.size else None
            self._plan = self.solve(x, n if n >= 1 else self.overrun_steps, tail)
            self._plan_k, j = k, 0
        u = float(self._plan[j])
        u = self.limit_v if u > self.limit_v else (-self.limit_v if u < -self.limit_v else u)
        self._u_prev = u
        if self.record_timings:
            self.timings_s.append(time.perf_counter() - t0)
            self.cpu_timings_s.append(time.thread_time() - c0)
        return u

    # ------------------------------------------------------------------ the remaining problem
    def remaining(self, x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(G_n, r_n) of the remaining problem from state ``x`` with ``n`` samples to go:
        G_n u = r_n meets the terminal rows (columns in natural time order)."""
        return self.solver.remaining(x, n)

    def solve(self, x: np.ndarray, n: int, tail: np.ndarray | None = None) -> np.ndarray:
        """The inputs u_0..u_{n-1} (|u| <= u_max) from state ``x``: exact when feasible, else soft.

        With fewer inputs left than terminal rows the exact problem is solvable only on the
        previous solution's path: its ``tail`` is kept when it still meets the rows (it is
        then optimal, by the principle of optimality), else the soft problem is solved.
        Solved by :attr:`solver` (:mod:`.mpc_solver`: numpy, or its mirror in C)."""
        u, soft = self.solver.solve(x, n, tail)
        self.stats["solves"] += 1
        self.stats["soft_solves"] += int(soft)
        return u

    # ------------------------------------------------------------------ export
    def to_json_dict(self) -> dict[str, Any]:
        """Everything a robot needs to run this MPC on line (format ``badminton-twin/mpc``)."""
        return {
            "format": MPC_FORMAT,
            "version": 1,
            "name": self.name,
            "model": self.model.to_json_dict(),
            "problem": {
                "ts_s": self.spec.ts_s,
                "n_steps": self.n_steps,
                "plan_steps": self.plan_steps,
                "motion_time_s": self.motion_time_s,
                "start": [self.spec.start_angle_rad, self.spec.start_velocity_rad_s],
                "target": [self.spec.target_angle_rad, self.spec.target_velocity_rad_s],
                "drive_limit_v": self.limit_v,
                "angle_range_rad": list(self.spec.angle_range_rad),
                "coulomb": self.spec.coulomb,
                "coulomb_offset_v": self.offset_v,
                "head_at_rest": self.spec.head_at_rest,
                "terminal_rows": {
                    "C_T": self.c_t.tolist(),
                    "D_T": self.d_t.tolist(),
                    "y_T": self.y_t.tolist(),
                },
                "cost": "min sum u^2 s.t. terminal rows at t_h, |u| <= drive_limit_v",
            },
            "mpc": self.config.to_dict(),
            "solver": {
                "feasible": "exact dual of the energy problem (Newton on the terminal multipliers), "
                f"at most {self.config.hard_max_iter} iterations, warm-started",
                "infeasible": "soft problem min sum u^2 + sum ((G u - r) / soft)^2, |u| <= bound, exact dual, "
                f"at most {self.config.soft_max_iter} iterations",
                "soft": self.soft.tolist(),
            },
            "filter": self.filter.to_json_dict(),
        }


def mpc_from_json_dict(
    doc: Any, source: str = "MPC file", *, twin: Any = None, task: Any = None
) -> MpcController:
    """The MPC of :meth:`MpcController.to_json_dict` (ControlError on any defect).

    Checked before anything is allocated (:mod:`.robot_file`): the horizon and the plan's
    samples are bounded, and with ``twin``/``task`` the drive limit and angle range lie inside
    the twin's and the start and target are the task's."""
    from badminton_twin.control.robot_file import check_for_twin, check_samples

    if not isinstance(doc, dict) or doc.get("format") != MPC_FORMAT:
        raise ControlError(f"{source}: not a {MPC_FORMAT} document")
    try:
        model = model_from_json_dict(doc["model"], source=f"{source}: model")
        p = doc["problem"]
        spec = PlanSpec(
            start_angle_rad=float(p["start"][0]),
            start_velocity_rad_s=float(p["start"][1]),
            target_angle_rad=float(p["target"][0]),
            target_velocity_rad_s=float(p["target"][1]),
            drive_limit_v=float(p["drive_limit_v"]),
            ts_s=float(p["ts_s"]),
            angle_range_rad=(float(p["angle_range_rad"][0]), float(p["angle_range_rad"][1])),
            coulomb=bool(p["coulomb"]),
            head_at_rest=bool(p["head_at_rest"]),
        )
        n_steps = check_samples(source, "problem.n_steps (the horizon)", p["n_steps"], spec.ts_s)
        if p.get("plan_steps") is not None:
            check_samples(source, "problem.plan_steps", p["plan_steps"], spec.ts_s)
        check_for_twin(
            source,
            twin,
            task,
            start=(spec.start_angle_rad, spec.start_velocity_rad_s),
            target=(spec.target_angle_rad, spec.target_velocity_rad_s),
            drive_limit_v=spec.drive_limit_v,
            angle_range_rad=spec.angle_range_rad,
        )
        config = MpcConfig.from_dict(doc["mpc"])
        gain = np.asarray(doc["filter"]["L"], dtype=float)
        return MpcController(
            model,
            spec,
            n_steps,
            config,
            plan_steps=p.get("plan_steps"),
            gain=gain,
            name=doc["name"],
        )
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        if isinstance(exc, ControlError):
            raise
        raise ControlError(f"{source}: malformed MPC document ({type(exc).__name__}: {exc})") from None


def replan_steps(config: MpcConfig, ts_s: float) -> int:
    """Samples between re-solves: ``replan_period_s`` / Ts (ControlError unless a whole number)."""
    every = config.replan_period_s / ts_s
    n = round(every)
    if n < 1 or abs(every - n) > 1e-6:
        raise ControlError(
            f"replan period {config.replan_period_s:g} s is not a multiple of the sample time {ts_s:g} s"
        )
    return n


def horizon_steps(plan_steps: int, margin: float) -> int:
    """N = ceil((1 + margin) N*), the MPC's horizon on the plan's grid."""
    return max(plan_steps, math.ceil((1.0 + margin) * plan_steps - 1e-9))


def mpc_for_model(
    model: LtiModel,
    spec: PlanSpec,
    config: MpcConfig | None = None,
    name: str = "mpc",
    *,
    solver: str | None = None,
) -> MpcController:
    """Plan T* on ``model`` (the default plan), then the MPC with T = (1 + margin) T*
    (``solver``: see :mod:`.mpc_solver`)."""
    from badminton_twin.control.planner import plan_time_optimal

    config = config if config is not None else MpcConfig()
    plan = plan_time_optimal(model, spec)
    n_steps = horizon_steps(plan.n_steps, config.margin)
    return MpcController(model, spec, n_steps, config, plan_steps=plan.n_steps, name=name, solver=solver)


def mpc_controller(
    twin: Any, task: Any, config: MpcConfig | None = None, *, model_file: str | Path | None = None
) -> MpcController:
    """The ``mpc`` controller kind: the MPC for ``task`` on ``twin``'s identified model (from
    the model cache, identified first when none is cached), or on the model of ``model_file``."""
    from badminton_twin.control.lti import load_model_file
    from badminton_twin.control.model_cache import twin_model
    from badminton_twin.control.twin_plan import spec_for_task

    config = config if config is not None else MpcConfig()
    spec = spec_for_task(task, twin)
    replan_steps(config, spec.ts_s)  # bad options fail before the twin is identified
    model = load_model_file(model_file) if model_file is not None else twin_model(twin)[0]
    return mpc_for_model(model, spec, config)


__all__ = [
    "MPC_FORMAT",
    "MpcConfig",
    "MpcController",
    "horizon_steps",
    "mpc_controller",
    "mpc_for_model",
    "mpc_from_json_dict",
    "reference_step",
    "replan_steps",
    "soft_box_solve",
]

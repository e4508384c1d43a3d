"""The time-optimal serve, problem (3), solved as the paper does (Section III, footnote 1).

Problem (3) with the horizon T free is non-convex. With T = N Ts fixed and the cost
dropped it is a linear feasibility problem; feasibility is monotone in N when the motion
starts at rest (a plan of N steps, preceded by one step of u = 0 at the rest state, is a
plan of N + 1 steps), so bisection on N finds the least feasible N* at sampling-time
accuracy. A last solve at N* adds a convex smoothing cost (footnote 1).

Discretization (ZOH, exact for a voltage held over each sample)::

    x_{k+1} = Ad x_k + Bd u_k,   Ad = e^{A Ts},  Bd = int_0^Ts e^{A s} ds B
    (q, qdot)_k = C x_k + D u_k,  and at T: (q, qdot)_N = C x_N + D u_{N-1}

Three ways to decide feasibility at a given N, all returning the same N* (tested):

* ``"reference"``: the readable cvxpy problem with the states as variables, rebuilt for
  every N and solved by HiGHS (this is also the plain approach of the benchmark);
* ``"dpp"``: the states eliminated, compiled once by cvxpy with DPP parameters (the bound
  mask and the target) and re-solved by HiGHS for every N;
* ``"fast"`` (default): the states eliminated and the tiny dual solved exactly. With
  time-to-go j = N - 1 - k the terminal outputs are y_N = C Ad^N x0 + sum_j g_j v_j with
  g_j = C Ad^j Bd (+ D for j = 0) independent of N, so only 2 equality rows remain:
  G_N v = r_N. By LP duality the least peak voltage that meets them is

      u_req(N) = min ||v||_inf s.t. G_N v = r_N  =  1 / min_{lambda' r_N = 1} ||G_N' lambda||_1,

  and on the line lambda' r_N = 1 (one free scalar s) the dual objective is
  sum_j |a_j + s b_j|: a weighted median, O(N log N). Feasible iff u_req(N) <= u_max.

The final smoothing solve at N* (footnote 1) is the cvxpy problem (``"reference"``: the
states as variables; ``"dpp"``: the eliminated form). The ``"fast"`` method solves the
default energy smoothing (min sum u^2) exactly through its 2-variable dual
(:func:`energy_smoothing_dual`; the cvxpy problem is its fallback and, in the tests, its
check); ``final_solve="cvxpy"`` forces the cvxpy problem.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import cvxpy as cp
import numpy as np

from badminton_twin.control.errors import ControlError, require_finite, require_positive
from badminton_twin.control.lti import LtiModel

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
            "start": [self.spec.start_angle_rad, self.spec.start_velocity_rad_s],
            "target": [self.spec.target_angle_rad, self.spec.target_velocity_rad_s],
            "bisection": [
                {"n_steps": s.n_steps, "feasible": s.feasible, "solve_time_s": s.solve_time_s}
                for s in self.bisection
            ],
            "timings_s": dict(self.timings_s),
        }


# ---------------------------------------------------------------------------- model pieces
def expm_small(m: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix: scaling and squaring with an order-18 Taylor series.

    After scaling to ||M / 2^s||_1 <= 1/2 the truncation error is below 0.5^19 / 19! ~ 1e-23
    (relative), i.e. exact in double precision. (scipy.linalg.expm is exact too, but on this
    machine its first BLAS call per process step can cost ~10 ms in OpenBLAS thread start-up;
    this costs ~50 us.)
    """
    norm = float(np.max(np.sum(np.abs(m), axis=0))) if m.size else 0.0
    if not math.isfinite(norm):
        raise ControlError("the model matrices overflow at this sampling time")
    s = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    a = m / 2.0**s
    term = np.eye(m.shape[0])
    out = term.copy()
    for k in range(1, 19):
        term = term @ a / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def discretize_zoh(model: LtiModel, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of the zero-order-hold discretization at ``ts_s``."""
    n = model.n_states
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = model.a
    m[:n, n:] = model.b
    e = expm_small(m * ts_s)
    ad, bd = e[:n, :n], e[:n, n:]
    if not (np.all(np.isfinite(ad)) and np.all(np.isfinite(bd))):
        raise ControlError(
            f"the model's discretization at Ts = {ts_s} s overflows (unstable poles too fast?)"
        )
    return ad, bd


def initial_state(model: LtiModel, y0: np.ndarray) -> tuple[np.ndarray, bool]:
    """The model state with outputs ``y0`` = (q, qdot), as close to rest as possible.

    Solves min ||A x||^2 s.t. C x = y0 (least norm on ties). Returns (x0, at_rest) where
    at_rest means A x0 = 0 (an equilibrium under u = 0). A start at rest (qdot = 0) that
    the model cannot hold (no integrating pole) is rejected.
    """
    a, c = model.a, model.c
    n = model.n_states
    kkt = np.block([[a.T @ a, c.T], [c, np.zeros((2, 2))]])
    rhs = np.concatenate([np.zeros(n), y0])
    sol, *_ = np.linalg.lstsq(kkt, rhs, rcond=None)
    x0 = sol[:n]
    scale = max(1.0, float(np.max(np.abs(y0))))
    if np.max(np.abs(c @ x0 - y0)) > 1e-8 * scale:
        raise ControlError(
            "the model's outputs cannot take the start state: its C matrix does not observe q and qdot"
        )
    resid = float(np.linalg.norm(a @ x0))
    at_rest = resid <= 1e-9 * scale * max(1.0, float(np.linalg.norm(a)))
    if y0[1] == 0.0 and not at_rest:
        raise ControlError(
            f"the model cannot rest at q = {y0[0]:.4f} rad with u = 0 (it has no integrating pole): "
            "the planner needs a start at rest"
        )
    return x0, at_rest


class TerminalMap:
    """The states eliminated: terminal outputs y_N = f_N + G_N v, v in time-to-go order.

    ``generators[:, j]`` = C Ad^j Bd (+ D for j = 0), computed by doubling up to n_max.
    """

    def __init__(
        self, ad: np.ndarray, bd: np.ndarray, c: np.ndarray, d: np.ndarray, x0: np.ndarray, n_max: int
    ) -> None:
        w = bd.copy()
        p = ad.copy()
        while w.shape[1] < n_max:
            w = np.hstack([w, p @ w])
            p = p @ p
        self.generators = c @ w[:, :n_max]
        self.generators[:, 0] += d[:, 0]
        if not np.all(np.isfinite(self.generators)):
            raise ControlError("the model's response overflows within the horizon (unstable model?)")
        self._ad, self._c, self._x0 = ad, c, x0
        self._at_rest = bool(np.allclose(ad @ x0, x0, rtol=0.0, atol=1e-12 * max(1.0, np.max(np.abs(x0)))))
        self._free0 = c @ x0

    def free_response(self, n: int) -> np.ndarray:
        """C Ad^n x0, the outputs at step n under u = 0."""
        if self._at_rest:
            return self._free0
        return self._c @ (np.linalg.matrix_power(self._ad, n) @ self._x0)

    def g(self, n: int) -> np.ndarray:
        """G_N in natural time order: column k multiplies u_k."""
        return self.generators[:, :n][:, ::-1]

    def required_peak_v(self, n: int, y_target: np.ndarray) -> float:
        """The least ||u||_inf that reaches ``y_target`` in ``n`` steps (inf if none does)."""
        r = y_target - self.free_response(n)
        rr = float(r @ r)
        if rr == 0.0:
            return 0.0
        if n == 0:
            return math.inf
        gen = self.generators[:, :n]
        r_perp = np.array([-r[1], r[0]]) / math.sqrt(rr)
        a = (r @ gen) / rr
        b = r_perp @ gen
        big = np.abs(b) > 1e-13 * max(float(np.max(np.abs(b))), 1e-300)
        const = float(np.sum(np.abs(a[~big])))
        if not np.any(big):
            dual = const
        else:
            t = -a[big] / b[big]
            w = np.abs(b[big])
            order = np.argsort(t)
            cw = np.cumsum(w[order])
            k = int(np.searchsorted(cw, 0.5 * cw[-1]))
            s = t[order[min(k, t.size - 1)]]
            dual = float(np.sum(np.abs(a + s * b)))
        return math.inf if dual <= 0.0 else 1.0 / dual


# ---------------------------------------------------------------------------- cvxpy problems
def reference_problem(
    ad: np.ndarray,
    bd: np.ndarray,
    c: np.ndarray,
    d: np.ndarray,
    x0: np.ndarray,
    y_target: np.ndarray,
    limit_v: float,
    n: int,
    smoothing: Smoothing | None = None,
) -> tuple[cp.Problem, cp.Variable]:
    """Problem (3) at fixed T = n Ts, states as variables (the readable reference)."""
    nx = ad.shape[0]
    x = cp.Variable((n + 1, nx), name="x")
    u = cp.Variable(n, name="u")
    u_col = cp.reshape(u, (n, 1), order="C")
    start = [x[0] == x0]  # (3b)
    dynamics = [x[1:] == x[:-1] @ ad.T + u_col @ bd.T]  # (3d), ZOH
    target = [c @ x[n] + d[:, 0] * u[n - 1] == y_target]  # (3c) through the outputs (3e)
    drive = [u <= limit_v, u >= -limit_v]  # (3f)
    problem = cp.Problem(_objective(u, smoothing), start + dynamics + target + drive)
    return problem, u


def eliminated_problem(
    g_n: np.ndarray, r_n: np.ndarray, limit_v: float, smoothing: Smoothing | None
) -> tuple[cp.Problem, cp.Variable]:
    """Problem (3) at fixed T with the states eliminated: G_N u = r_N, |u| <= u_max."""
    n = g_n.shape[1]
    u = cp.Variable(n, name="u")
    target = [g_n @ u == r_n]  # (3b)-(3e): terminal outputs as a function of the inputs
    drive = [u <= limit_v, u >= -limit_v]  # (3f)
    return cp.Problem(_objective(u, smoothing), target + drive), u


def _objective(u: cp.Variable, smoothing: Smoothing | None) -> cp.Minimize:
    if smoothing == "energy":
        return cp.Minimize(cp.sum_squares(u))
    if smoothing == "tv" and u.shape[0] > 1:
        return cp.Minimize(cp.norm1(cp.diff(u)))
    return cp.Minimize(0)


def _solver_for(smoothing: Smoothing | None) -> str:
    if smoothing != "energy":
        silence_highs_banner()
    return cp.CLARABEL if smoothing == "energy" else cp.HIGHS


_BANNER_SILENCED = False


def silence_highs_banner() -> None:
    """HiGHS prints a copyright banner to the C-level stdout at its first construction in a
    process, which would corrupt ``--json`` output; construct it once with stdout muted."""
    global _BANNER_SILENCED
    if _BANNER_SILENCED:
        return
    import os
    import sys

    import highspy

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    _BANNER_SILENCED = True


def _status_feasible(problem: cp.Problem, what: str) -> bool:
    if problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return True
    if problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return False
    raise ControlError(f"the solver could not decide {what}: status {problem.status}")


class DppFeasibility:
    """States eliminated, compiled once with DPP parameters (bound mask, target), re-solved per N."""

    def __init__(self, terminal: TerminalMap, y_target: np.ndarray, limit_v: float, n_max: int) -> None:
        self.terminal, self.y_target, self.limit_v = terminal, y_target, limit_v
        self.bound = cp.Parameter(n_max, nonneg=True, name="bound")  # u_max for j < N, 0 beyond
        self.r = cp.Parameter(2, name="r")
        self.v = cp.Variable(n_max, name="v")  # inputs in time-to-go order
        target = [terminal.generators @ self.v == self.r]
        drive = [self.v <= self.bound, -self.bound <= self.v]
        self.problem = cp.Problem(cp.Minimize(0), target + drive)
        self._j = np.arange(n_max)

    def __call__(self, n: int) -> bool:
        self.bound.value = np.where(self._j < n, self.limit_v, 0.0)
        self.r.value = self.y_target - self.terminal.free_response(n)
        self.problem.solve(solver=cp.HIGHS)
        return _status_feasible(self.problem, f"feasibility at N = {n}")


def energy_smoothing_dual(
    g_n: np.ndarray, r_n: np.ndarray, limit_v: float, max_iter: int = 100
) -> np.ndarray | None:
    """min sum u^2 s.t. G_N u = r_N, |u| <= u_max, exactly, through its 2-variable dual.

    The minimizer is u(lambda) = clip(G_N' lambda, -u_max, u_max), with lambda the maximizer
    of the concave, piecewise-quadratic dual D(lambda) = lambda' r - sum_j phi(g_j' lambda),
    phi(z) = z^2 / 2 for |z| <= u_max, u_max |z| - u_max^2 / 2 beyond. Newton steps on the
    2 x 2 generalized Hessian (the unsaturated samples) with backtracking. Returns None when
    it does not converge (the caller then solves the cvxpy problem).
    """

    def dual(lam: np.ndarray) -> tuple[float, np.ndarray]:
        z = lam @ g_n
        az = np.abs(z)
        phi = np.where(az <= limit_v, 0.5 * z * z, limit_v * az - 0.5 * limit_v * limit_v)
        return float(lam @ r_n - phi.sum()), z

    scale = np.abs(r_n) + limit_v * np.sum(np.abs(g_n), axis=1)
    gram = g_n @ g_n.T
    try:
        lam = np.linalg.solve(gram, r_n)  # the unconstrained minimum-norm solution's multiplier
    except np.linalg.LinAlgError:
        return None
    val, z = dual(lam)
    for _ in range(max_iter):
        u = np.clip(z, -limit_v, limit_v)
        grad = r_n - g_n @ u
        if np.all(np.abs(grad) <= 1e-12 * scale):
            return u
        free = np.abs(z) < limit_v
        if not np.any(free):
            return None
        gf = g_n[:, free]
        hess = gf @ gf.T
        try:
            step = np.linalg.solve(hess + 1e-14 * np.trace(hess) * np.eye(2), grad)
        except np.linalg.LinAlgError:
            return None
        t = 1.0
        while t > 1e-12:
            new = lam + t * step
            new_val, new_z = dual(new)
            if new_val >= val + 1e-4 * t * float(grad @ step):
                break
            t *= 0.5
        else:
            return None
        lam, val, z = new, new_val, new_z
    return None


# ---------------------------------------------------------------------------- bisection
def minimal_horizon(
    test: Callable[[int], tuple[bool, float | None]], n_max: int
) -> tuple[int | None, list[BisectionStep]]:
    """Least N in [1, n_max] with test(N) feasible: doubling to bracket, then bisection.

    Always terminates: at most 2 log2(n_max) + 2 tests. Returns (None, log) if even
    n_max is infeasible.
    """
    log: list[BisectionStep] = []

    def run(n: int) -> bool:
        t0 = time.perf_counter()
        ok, peak = test(n)
        log.append(BisectionStep(n, ok, time.perf_counter() - t0, peak))
        return ok

    lo, n = 0, 1  # N = 0 is infeasible: the target differs from the start
    while not run(n):
        lo = n
        if n >= n_max:
            return None, log
        n = min(2 * n, n_max)
    hi = n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if run(mid):
            hi = mid
        else:
            lo = mid
    return hi, log


# ---------------------------------------------------------------------------- the plan
def plan_time_optimal(
    model: LtiModel, spec: PlanSpec | None = None, method: Method = "fast", *, final_solve: str = "cvxpy"
) -> PlanResult:
    """Solve problem (3) for ``model``: bisection on N, then the smoothing solve at N*.

    ``final_solve``: "cvxpy" (default) solves the smoothing problem at N* with cvxpy
    (eliminated states for "fast" and "dpp", the states as variables for "reference"), as
    footnote 1 of the paper; "auto" solves the energy smoothing of the fast method exactly
    through its 2-variable dual (0.25 ms instead of about 5 ms; falls back to cvxpy if the
    dual does not converge). Both give the same profile to solver tolerance (tested).
    """
    spec = spec if spec is not None else PlanSpec()
    if method not in METHODS:
        raise ControlError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if final_solve not in ("auto", "cvxpy"):
        raise ControlError(f"final_solve must be 'auto' or 'cvxpy', got {final_solve!r}")
    timings: dict[str, float] = {}
    t_all = time.perf_counter()
    ad, bd = discretize_zoh(model, spec.ts_s)
    x0, at_rest = initial_state(model, spec.y_start)
    y_t, limit, n_max = spec.y_target, spec.drive_limit_v, spec.n_max
    c, d = model.c, model.d
    terminal = TerminalMap(ad, bd, c, d, x0, n_max) if method != "reference" else None
    timings["setup"] = time.perf_counter() - t_all

    t0 = time.perf_counter()
    if method == "fast":
        assert terminal is not None

        def test(n: int) -> tuple[bool, float | None]:
            peak = terminal.required_peak_v(n, y_t)
            return peak <= limit * (1.0 + FEASIBILITY_RTOL), peak

    elif method == "dpp":
        assert terminal is not None
        silence_highs_banner()
        dpp = DppFeasibility(terminal, y_t, limit, n_max)

        def test(n: int) -> tuple[bool, float | None]:
            return dpp(n), None

    else:

        def test(n: int) -> tuple[bool, float | None]:
            problem, _ = reference_problem(ad, bd, c, d, x0, y_t, limit, n)
            silence_highs_banner()
            problem.solve(solver=cp.HIGHS)
            return _status_feasible(problem, f"feasibility at N = {n}"), None

    n_star, log = minimal_horizon(test, n_max)
    timings["bisection"] = time.perf_counter() - t0
    if n_star is None:
        extra = ""
        if terminal is not None:
            need = terminal.required_peak_v(n_max, y_t)
            extra = f" (it would need |u| up to {need:.4g} V)" if math.isfinite(need) else " (unreachable)"
        raise ControlError(
            f"infeasible within N_max = {n_max} steps ({spec.max_motion_time_s:g} s): no input with "
            f"|u| <= {limit:g} V reaches q = {y_t[0]:g} rad, qdot = {y_t[1]:g} rad/s{extra}"
        )

    t0 = time.perf_counter()
    smoothing = None if spec.smoothing == "none" else spec.smoothing
    u_val = None
    final_solver = f"cvxpy+{_solver_for(smoothing).lower()}"
    if method == "fast" and smoothing == "energy" and final_solve == "auto":
        assert terminal is not None
        u_val = energy_smoothing_dual(terminal.g(n_star), y_t - terminal.free_response(n_star), limit)
        if u_val is not None:
            final_solver = "exact dual (Newton, 2 variables)"
    for n_try in (n_star, n_star + 1):  # N* + 1 only if the solver's tolerance disagrees at the boundary
        if u_val is not None:
            break
        if method == "reference":
            problem, u = reference_problem(ad, bd, c, d, x0, y_t, limit, n_try, smoothing)
        else:
            assert terminal is not None
            r_n = y_t - terminal.free_response(n_try)
            problem, u = eliminated_problem(terminal.g(n_try), r_n, limit, smoothing)
        problem.solve(solver=_solver_for(smoothing))
        if _status_feasible(problem, f"the smoothing solve at N = {n_try}") and u.value is not None:
            u_val = np.clip(np.asarray(u.value, dtype=float), -limit, limit)
            n_star = n_try
            break
    if u_val is None:
        raise ControlError(f"the smoothing solve at N* = {n_star} found no solution")
    timings["smoothing"] = time.perf_counter() - t0

    # ---- check the plan by simulating the discrete model (not trusting the solver)
    n = n_star
    xs = np.empty((n + 1, model.n_states))
    xs[0] = x0
    for k in range(n):
        xs[k + 1] = ad @ xs[k] + bd[:, 0] * u_val[k]
    u_out = np.append(u_val, u_val[-1])
    y = xs @ c.T + np.outer(u_out, d[:, 0])
    err = (float(y[-1, 0] - y_t[0]), float(y[-1, 1] - y_t[1]))
    tol_q = 1e-5 * max(1.0, abs(y_t[0] - spec.y_start[0]))
    tol_v = 1e-4 * max(1.0, abs(y_t[1]) + abs(spec.y_start[1]))
    if abs(err[0]) > tol_q or abs(err[1]) > tol_v:
        raise ControlError(
            f"the solver's plan misses the target by (q, qdot) = ({err[0]:.2e}, {err[1]:.2e}): "
            "numerical trouble"
        )
    big = u_val[np.abs(u_val) > 0.01 * limit]
    switches = int(np.count_nonzero(np.diff(np.sign(big)) != 0)) if big.size else 0
    sat = np.abs(u_val) >= 0.99 * limit
    first_sign = int(np.sign(u_val[sat][0])) if sat.any() else int(np.sign(big[0])) if big.size else 0
    unsat = np.flatnonzero(~sat)
    one_run = unsat.size == 0 or unsat[-1] - unsat[0] + 1 == unsat.size
    bang_bang = bool(
        switches == 1 and sat[0] and sat[-1] and np.sign(u_val[0]) != np.sign(u_val[-1]) and one_run
    )
    lo, hi = spec.angle_range_rad
    timings["total"] = time.perf_counter() - t_all
    return PlanResult(
        spec=spec,
        method=method,
        n_steps=n,
        ts_s=spec.ts_s,
        motion_time_s=n * spec.ts_s,
        voltages_v=u_val,
        time_s=np.arange(n + 1) * spec.ts_s,
        q_rad=y[:, 0].copy(),
        qdot_rad_s=y[:, 1].copy(),
        states=xs,
        bisection=tuple(log),
        final_solver=final_solver,
        switches=switches,
        saturated_fraction=float(np.mean(sat)),
        transition_samples=int(unsat.size),
        bang_bang_single_switch=bang_bang,
        first_sign=first_sign,
        peak_velocity_rad_s=float(np.max(y[:, 1])),
        terminal_error=err,
        max_abs_u_v=float(np.max(np.abs(u_val))),
        within_angle_range=bool(np.all((y[:, 0] >= lo - 1e-9) & (y[:, 0] <= hi + 1e-9))),
        monotone_guaranteed=at_rest,
        timings_s=timings,
    )

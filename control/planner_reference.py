"""The planner's cvxpy problems: the readable reference and the DPP-compiled feasibility LP.

``reference_problem`` keeps the states as variables (problem (3) as written, plus the
Coulomb offset and the head rows); ``eliminated_problem`` is the same problem with the
states eliminated (G_N u = r_N); ``DppFeasibility`` compiles the eliminated feasibility
LP once with DPP parameters (the bound mask and the right-hand side) and re-solves it.
These are the checked references of the exact path in ``planner_fast.py``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import cvxpy as cp
import numpy as np

from badminton_twin.control.errors import ControlError
from badminton_twin.control.planner_fast import TerminalMap

Smoothing = Literal["energy", "tv", "none"]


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
    offset_v: float = 0.0,
) -> tuple[cp.Problem, cp.Variable]:
    """Problem (3) at fixed T = n Ts, states as variables (the readable reference).

    ``c``, ``d``, ``y_target`` are the terminal rows (q, qdot, and the head condition's
    modal rows); ``offset_v`` is the Coulomb offset: the model is driven by u - c.
    """
    nx = ad.shape[0]
    # the same LP in scaled states x~ = S x, S = diag(max_j |c_ji|), so that C~ = C S^-1 is of
    # order one (an identified realization can have |C| ~ 1e6 and states ~ 1e-6)
    sc = np.abs(c).max(axis=0)
    sc = np.where(sc > 1e-12 * max(float(sc.max()), 1e-300), sc, 1.0)
    ad, bd, c, x0 = sc[:, None] * ad / sc[None, :], sc[:, None] * bd, c / sc[None, :], sc * x0
    x = cp.Variable((n + 1, nx), name="x")
    u = cp.Variable(n, name="u")
    u_col = cp.reshape(u, (n, 1), order="C")
    start = [x[0] == x0]  # (3b)
    dynamics = [x[1:] == x[:-1] @ ad.T + (u_col - offset_v) @ bd.T]  # (3d), ZOH, Coulomb offset
    target = [c @ x[n] + d[:, 0] * (u[n - 1] - offset_v) == y_target]  # (3c) via the outputs (3e)
    drive = [u <= limit_v, u >= -limit_v]  # (3f)
    problem = cp.Problem(objective(u, smoothing), start + dynamics + target + drive)
    return problem, u


def eliminated_problem(
    g_n: np.ndarray, r_n: np.ndarray, limit_v: float, smoothing: Smoothing | None
) -> tuple[cp.Problem, cp.Variable]:
    """Problem (3) at fixed T with the states eliminated: G_N u = r_N, |u| <= u_max."""
    n = g_n.shape[1]
    u = cp.Variable(n, name="u")
    w = 1.0 / np.maximum(np.abs(g_n).max(axis=1), 1e-300)  # rows scaled to order one
    target = [(w[:, None] * g_n) @ u == w * r_n]  # (3b)-(3e): terminal outputs as a function of the inputs
    drive = [u <= limit_v, u >= -limit_v]  # (3f)
    return cp.Problem(objective(u, smoothing), target + drive), u


def objective(u: cp.Variable, smoothing: Smoothing | None) -> cp.Minimize:
    if smoothing == "energy":
        return cp.Minimize(cp.sum_squares(u))
    if smoothing == "tv" and u.shape[0] > 1:
        return cp.Minimize(cp.norm1(cp.diff(u)))
    return cp.Minimize(0)


def solver_for(smoothing: Smoothing | None) -> str:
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
        with Path(os.devnull).open("w") as null:
            os.dup2(null.fileno(), 1)
            highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    _BANNER_SILENCED = True


def decide_feasibility(problem: cp.Problem, what: str) -> bool:
    """Solve a feasibility LP with HiGHS; if HiGHS cannot decide (it can report UNKNOWN right
    at the boundary, where the problem is nearly degenerate), ask Clarabel."""
    silence_highs_banner()
    try:
        problem.solve(solver=cp.HIGHS)
        if problem.status in (cp.OPTIMAL, cp.INFEASIBLE):
            return problem.status == cp.OPTIMAL
    except (cp.error.SolverError, ValueError):
        pass
    try:
        problem.solve(solver=cp.CLARABEL)
    except (cp.error.SolverError, ValueError):
        raise ControlError(f"the solvers could not decide {what}") from None
    return status_feasible(problem, what)


def status_feasible(problem: cp.Problem, what: str) -> bool:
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
        self.r = cp.Parameter(terminal.generators.shape[0], name="r")
        self.v = cp.Variable(n_max, name="v")  # inputs in time-to-go order
        self.w = 1.0 / np.maximum(np.abs(terminal.generators).max(axis=1), 1e-300)  # row scaling
        target = [(self.w[:, None] * terminal.generators) @ self.v == self.r]
        drive = [self.v <= self.bound, -self.bound <= self.v]
        self.problem = cp.Problem(cp.Minimize(0), target + drive)
        self._j = np.arange(n_max)

    def __call__(self, n: int) -> bool:
        self.bound.value = np.where(self._j < n, self.limit_v, 0.0)
        self.r.value = self.w * self.terminal.rhs(n, self.y_target)
        return decide_feasibility(self.problem, f"feasibility at N = {n}")

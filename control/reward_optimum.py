"""The optimum of reward (9) itself: the best any policy can do under the paper's reward.

Plant: the rigid-body-plus-friction part of the identified model, qddot = K (u - c sign(qdot)
- b qdot), with the rigid gain K and the friction pole sigma = b K of the model
(:func:`~badminton_twin.control.friction.friction_pole`) and the Coulomb offset c of its
friction block (0 without one); the racket's flex mode is left out. Sampled as the learner
sees it: u held for h = 0.01 s, reward r_k of eq. (9) on x_k and u_k, discount gamma, the
episode ends when q crosses the hit angle (absorbing, value 0), |u| <= the drive bound.

Method (exact for this plant, instead of gridded dynamic programming): from the fixed start
state a deterministic plant's optimal policy is an optimal open-loop sequence, so the
optimum is max over N of the best sequence u_0..u_{N-1} that crosses the hit angle in step
N (the best return over N is unimodal, measured; the search stops three steps past its peak). While qdot >= 0 (imposed; a serve never runs backwards) the dynamics are affine in u,
so every x_k is affine in the sequence and the discounted return is a concave quadratic:
for each N one convex QP (cvxpy) with the crossing (q_{N-1} <= 0 <= q_N), qdot_k >= 0,
q_k out of the lower buffer of eq. (8) and the drive bound as linear constraints. The
motion time is (N - 1 + f) h with f the crossing fraction interpolated as the environment
does; ``total_reward`` is the undiscounted sum, as the environment and serves report it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal

from badminton_twin.control.errors import ControlError
from badminton_twin.control.friction import friction_pole
from badminton_twin.control.lti import LtiModel
from badminton_twin.twin.rewards import LOWER_BUFFER_RAD, ServeTask


@dataclass(frozen=True)
class RewardOptimumSettings:
    """The learner's sampling, discount and the range of step counts searched."""

    control_dt_s: float = 0.01  #: h [paper, IV-B]
    gamma: float = 0.95  #: discount [paper, IV-B]
    drive_limit_v: float = 0.2
    min_steps: int = 10
    max_steps: int = 100


@dataclass(frozen=True)
class RewardOptimum:
    """The eq. (9) optimum: its motion, return and the best return of every crossing step N."""

    motion_time_s: float
    total_reward: float  #: undiscounted sum of r_k (as serves and the environment report it)
    discounted_return: float
    hit_velocity_rad_s: float
    peak_velocity_rad_s: float
    voltages_v: np.ndarray
    steps: int
    rigid_gain_rad_s2_v: float
    friction_pole_rad_s: float
    coulomb_v: float
    by_steps: dict[int, float] = field(default_factory=dict)  #: N -> best discounted return

    def summary(self) -> dict[str, float | int]:
        return {
            "motion_time_s": self.motion_time_s,
            "total_reward": self.total_reward,
            "discounted_return": self.discounted_return,
            "hit_velocity_rad_s": self.hit_velocity_rad_s,
            "peak_velocity_rad_s": self.peak_velocity_rad_s,
            "steps": self.steps,
            "rigid_gain_rad_s2_v": self.rigid_gain_rad_s2_v,
            "friction_pole_rad_s": self.friction_pole_rad_s,
            "coulomb_v": self.coulomb_v,
        }


def _double_integrator_gain(model: LtiModel) -> float:
    """K of a model u -> q = K / s^2 (times a unit-gain rest): no friction pole."""
    num, den = scipy.signal.ss2tf(model.a, model.b, model.c[:1], np.zeros((1, 1)))
    poles = np.roots(den)
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    rest = [p for p in poles if abs(p) > 1e-7 * scale]
    if len(rest) != poles.size - 2:
        raise ControlError("the model is neither a double integrator nor one with a friction pole")
    d_rest = np.real(np.poly(rest)) * den[0] if rest else np.array([float(den[0])])
    return float(np.polyval(np.real(num[0]), 0.0) / np.polyval(d_rest, 0.0))


def rigid_friction_plant(model: LtiModel) -> tuple[float, float, float]:
    """(K rad/s^2 per V, sigma 1/s, c V) of qddot = K (u - c) - sigma qdot, from ``model``."""
    try:
        _num, _den, sigma, gain = friction_pole(model)
    except ControlError:  # no friction pole: a double integrator
        sigma, gain = 0.0, _double_integrator_gain(model)
    c = 0.0 if model.friction is None else float(model.friction.coulomb_v)
    if not (gain > 0 and math.isfinite(gain) and sigma >= 0):
        raise ControlError(f"the model's rigid part is not usable: K = {gain}, sigma = {sigma}")
    return gain, sigma, c


def _sampled(gain: float, sigma: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """x_{k+1} = Ad x_k + Bd (u_k - c) for x = (q, qdot), u held over h (exact)."""
    m = np.zeros((3, 3))
    m[0, 1], m[1, 1], m[1, 2] = 1.0, -sigma, gain
    e = scipy.linalg.expm(m * h)
    return e[:2, :2], e[:2, 2]


def _qp(
    n: int, ad: np.ndarray, bd: np.ndarray, c: float, task: ServeTask, s: RewardOptimumSettings
) -> tuple[float, np.ndarray] | None:
    import cvxpy as cp

    u = cp.Variable(n)
    x0 = np.array([task.start_angle_rad, task.start_velocity_rad_s])
    # x_k = Ad^k x0 + sum_{j<k} Ad^(k-1-j) Bd (u_j - c): stacked affine maps for k = 0..n
    powers = [np.eye(2)]
    for _ in range(n):
        powers.append(ad @ powers[-1])
    free = np.array([p @ x0 for p in powers])  # (n + 1, 2)
    gmat = np.zeros((n + 1, 2, n))
    for k in range(1, n + 1):
        for j in range(k):
            gmat[k, :, j] = powers[k - 1 - j] @ bd
    off = gmat.sum(axis=2) * c  # the Coulomb offset's share
    q = free[:, 0] - off[:, 0] + gmat[:, 0, :] @ u
    v = free[:, 1] - off[:, 1] + gmat[:, 1, :] @ u
    w = s.gamma ** np.arange(n)
    cost = (
        w @ (task.q_weight * cp.square(task.hit_angle_rad - q[:n]))
        + w @ (task.qdot_weight * cp.square(task.hit_velocity_rad_s - v[:n]))
        + w @ (task.u_weight * cp.square(u))
    )
    cons = [cp.abs(u) <= s.drive_limit_v, v[1:] >= 0.0, q[1:n] >= LOWER_BUFFER_RAD[1] + 1e-6]
    cons += [q[n - 1] <= task.hit_angle_rad - 1e-9, q[n] >= task.hit_angle_rad]
    prob = cp.Problem(cp.Minimize(cost), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return None
    if prob.status not in ("optimal", "optimal_inaccurate") or u.value is None:
        return None
    return -float(prob.value), np.clip(np.asarray(u.value, dtype=float), -s.drive_limit_v, s.drive_limit_v)


def _rollout(u: np.ndarray, ad: np.ndarray, bd: np.ndarray, c: float, task: ServeTask) -> np.ndarray:
    x = [np.array([task.start_angle_rad, task.start_velocity_rad_s])]
    for uk in u:
        x.append(ad @ x[-1] + bd * (uk - c))
    return np.array(x)


def reward_optimum(
    model: LtiModel, task: ServeTask | None = None, settings: RewardOptimumSettings | None = None
) -> RewardOptimum:
    """The best motion under eq. (9) on the rigid-body-plus-friction part of ``model``."""
    task = ServeTask() if task is None else task
    s = RewardOptimumSettings() if settings is None else settings
    gain, sigma, c = rigid_friction_plant(model)
    ad, bd = _sampled(gain, sigma, s.control_dt_s)
    best: tuple[float, np.ndarray] | None = None
    by_steps: dict[int, float] = {}
    worse = 0  # the best return over N is unimodal: stop 3 steps after its peak
    for n in range(s.min_steps, s.max_steps + 1):
        sol = _qp(n, ad, bd, c, task, s)
        if sol is None:
            continue
        by_steps[n] = sol[0]
        if best is None or sol[0] > best[0]:
            best, worse = sol, 0
        else:
            worse += 1
            if worse >= 3:
                break
    if best is None:
        raise ControlError("no sequence within the drive bound reaches the hit angle in the steps searched")
    ret, u = best
    x = _rollout(u, ad, bd, c, task)
    n = u.size
    q0, q1 = x[n - 1, 0], x[n, 0]
    f = (task.hit_angle_rad - q0) / (q1 - q0)
    v_hit = x[n - 1, 1] + f * (x[n, 1] - x[n - 1, 1])
    r = task.reward_series(x[:n, 0], x[:n, 1], u)
    return RewardOptimum(
        motion_time_s=float((n - 1 + f) * s.control_dt_s),
        total_reward=float(np.sum(r[0] + r[1])),
        discounted_return=ret,
        hit_velocity_rad_s=float(v_hit),
        peak_velocity_rad_s=float(max(x[:n, 1].max(), v_hit)),
        voltages_v=u,
        steps=n,
        rigid_gain_rad_s2_v=gain,
        friction_pole_rad_s=sigma,
        coulomb_v=c,
        by_steps=by_steps,
    )

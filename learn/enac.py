"""Episodic Natural Actor-Critic (eNAC, Peters & Schaal [9]): the baseline the paper tried first.

Same policy, gate and forgetting as :mod:`badminton_twin.learn.mnac` (both use
:mod:`~badminton_twin.learn.actor`, :mod:`~badminton_twin.learn.critic` and
:mod:`~badminton_twin.learn.state`), but the critic is one regression per episode instead of
LSTD-Q(lambda) over the steps: summing the compatible approximation along an episode, the
discounted return of episode e is

    R_e = sum_k gamma^k r_k  ~  (sum_k gamma^k grad log pi(u_k | x_k))^T w + J

(J: the value of the start state), so with Phi_e = [sum_k gamma^k grad log pi; 1] the
statistics are A <- A + Phi_e Phi_e^T, b <- b + Phi_e R_e and [w; J] = A^{-1} b. Then, as
in mNAC: theta <- theta + alpha w when angle(w_e, w_{e-1}) <= epsilon, and
A <- beta A + (1 - beta) A_0, b <- beta b.

There is no value basis, so every episode gives one equation for n_theta + 2 unknowns:
eNAC needs about as many episodes as parameters between updates, which is why it learns
slowly with an RBF policy (the paper: "no satisfactory learning performance").
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from badminton_twin.learn.actor import SIGMA_RULES, angle_between, build_policy, update_problem
from badminton_twin.learn.critic import forget, safe_solve
from badminton_twin.learn.envs import episode_step_limit
from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.rollout import collect_episode
from badminton_twin.learn.state import (
    EpisodeCallback,
    TrainResult,
    TrainState,
    finish_episode,
    initial_state,
    log_event,
    reject_nonfinite_samples,
    resume_state,
)


@dataclass(frozen=True)
class ENACConfig:
    """Hyperparameters of eNAC; defaults as mNAC's (the paper's where given)."""

    alpha: float = 0.002
    gamma: float = 0.95
    epsilon_rad: float = 0.15
    beta: float = 0.65
    delta: float = 0.1  #: A_0 = delta I
    sigma_min: float = 0.02
    sigma_max: float = 0.0667
    sigma_init: float = 0.0667
    sigma_rule: str = "natural-gradient"
    policy_centres: tuple[int, ...] = (9, 17)
    width_factor: float = 1.0
    theta_init: float = 0.0
    obs_low: tuple[float, ...] | None = None
    obs_high: tuple[float, ...] | None = None
    min_rcond: float = 1e-14
    max_abs_theta: float = 10.0
    max_episode_steps: int = 1000

    def __post_init__(self) -> None:
        for name in ("alpha", "delta", "sigma_min", "min_rcond", "max_abs_theta", "width_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise LearnError(f"{name} must be > 0, got {v}")
        if not 0.0 < self.gamma < 1.0:
            raise LearnError(f"gamma must be in (0, 1), got {self.gamma}")
        if not 0.0 <= self.beta <= 1.0:
            raise LearnError(f"beta must be in [0, 1], got {self.beta}")
        if not 0.0 <= self.epsilon_rad <= math.pi:
            raise LearnError(f"epsilon must be in [0, pi] rad, got {self.epsilon_rad}")
        if not self.sigma_min <= self.sigma_init <= self.sigma_max:
            raise LearnError("need sigma_min <= sigma_init <= sigma_max")
        if self.sigma_rule not in SIGMA_RULES:
            raise LearnError(f"sigma_rule must be one of {SIGMA_RULES}, got {self.sigma_rule!r}")
        if self.sigma_rule != "fixed" and not self.sigma_max > self.sigma_min:
            raise LearnError("sigma_rule 'natural-gradient' needs sigma_max > sigma_min")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("policy_centres", "obs_low", "obs_high"):
            if d[k] is not None:
                d[k] = list(d[k])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ENACConfig:
        d = dict(d)
        for k in ("policy_centres", "obs_low", "obs_high"):
            if d.get(k) is not None:
                d[k] = tuple(d[k])
        try:
            return cls(**d)
        except TypeError as exc:
            raise LearnError(f"bad eNAC configuration: {exc}") from None


def train_enac(
    env: gym.Env,
    config: ENACConfig,
    episodes: int,
    *,
    seed: int = 0,
    state: TrainState | None = None,
    callback: EpisodeCallback | None = None,
) -> TrainResult:
    """Run eNAC on ``env`` until ``episodes`` episodes are done in total (see :func:`train_mnac`)."""
    policy, _ = build_policy(env, config)
    n_w = policy.n_params
    A0 = config.delta * np.eye(n_w + 1)
    rng = np.random.default_rng(seed)
    if state is None:
        state = initial_state("enac", policy, n_w + 1, config.delta, rng)
    else:
        resume_state(state, policy, rng, n_w + 1)
    max_steps = episode_step_limit(env, config.max_episode_steps)

    for _e in range(state.episode, episodes):
        sigma_used = policy.sigma
        ep = collect_episode(env, policy, rng, max_steps)
        if reject_nonfinite_samples(state, ep):
            finish_episode(state, policy, rng, ep, sigma_used, math.nan, False, callback)
            continue
        # Critic: Phi_e = [sum_k gamma^k grad log pi(u_k|x_k); 1],  R_e = sum_k gamma^k r_k
        disc = config.gamma ** np.arange(ep.steps)
        g = policy.compatible_features(ep.psi, ep.actions)
        phi_e = np.append(disc @ g, 1.0)
        R_e = float(disc @ ep.rewards)
        state.A = state.A + np.outer(phi_e, phi_e)
        state.b = state.b + phi_e * R_e
        sol = safe_solve(state.A, state.b, config.min_rcond)
        w = None if sol.x is None else sol.x[:n_w]
        if sol.problem is not None:
            log_event(state, "critic", sol.problem)
        # Actor: theta += alpha w if angle(w_e, w_{e-1}) <= epsilon; then forget.
        angle = angle_between(w, state.w_prev)
        updated = False
        if w is not None and angle <= config.epsilon_rad:
            new_params = policy.params() + config.alpha * w
            problem = update_problem(policy, new_params, config.max_abs_theta)
            if problem is None:
                policy.set_params(new_params)
                updated = True
            else:
                log_event(state, "actor", problem)
                w = None
            state.A, state.b, state.z = forget(state.A, state.b, state.z, A0, config.beta)
        state.w_prev = w
        finish_episode(state, policy, rng, ep, sigma_used, angle, updated, callback)
    return TrainResult(state=state, policy=policy)

"""The switching-curve policy of :mod:`badminton_twin.learn.switching`, and its deterministic episodes.

    v_ref(q) = sqrt(v_c^2 + 2 a_c max(0, q_c - q))
    u(q, qdot) = clip(K s (v_ref(q) - qdot), u_low, u_high),   s = (u_high - u_low) / 2

(q, qdot) are the observation's entries ``angle_index`` and ``velocity_index``, q_c the
target angle, [u_low, u_high] the action space's bounds. Below the curve v_ref the error
is large and u saturates at the top bound (accelerate); once qdot reaches the curve, the
policy follows it down, braking with about a_c, and arrives at q_c with qdot = v_c. With
a large gain K this is the bang-bang law with one switch (on the braking parabola) that
Pontryagin's principle gives for a double integrator; the three parameters (a_c, v_c, K)
are what is learned. No model of the plant is used: a_c, v_c and K are found from episode
returns alone.

**The sampled law** (``period_s`` = h, the control period the policy acts at; written by
``train --algo switching`` since issue 25's third release, absent in earlier files, which
keep the law above): the gain is capped, K <= 1 / (a_c h), and below the curve the command is
at least u_high (v_ref - qdot) / (2 a_c h):

    u = clip(max(min(K, 1/(a_c h)) s g,  u_high g / (2 a_c h) if g > 0),  u_low, u_high),  g = v_ref(q) - qdot

The second term is the time-weighted mix of full drive and the curve's command over the
period in which the state crosses the curve (the fraction before the crossing, the gap
closing at about 2 a_c at full drive), so the switch falls within the period; the cap keeps
the braking loop, closed once per h, from a limit cycle. Both use only the policy's own a_c
and h (why, with the figures: :mod:`badminton_twin.learn.switching`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.features import GaussianPolicy
from badminton_twin.learn.rollout import Episode, evaluate_policy, run_episode

#: The parameter names, in the order of the search vector (its coordinates are
#: (ln a_c, v_c, ln K)).
PARAMETERS = ("accel_rad_s2", "velocity_rad_s", "gain_per_rad_s")


@dataclass(frozen=True)
class SwitchingPolicy:
    """u = clip(K s (sqrt(v_c^2 + 2 a_c max(0, q_c - q)) - qdot), u_low, u_high); see the module."""

    accel_rad_s2: float  #: a_c, the deceleration along the braking curve
    velocity_rad_s: float  #: v_c, the velocity the curve ends with at q_c
    gain_per_rad_s: float  #: K, relative to the half range s of the action
    u_low: float  #: the action space's bounds
    u_high: float
    target_angle: float = 0.0  #: q_c
    angle_index: int = 0
    velocity_index: int = 1
    #: h, the control period the policy switches within (None: at the readings only, the
    #: releases before issue 25's third; see the module)
    period_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("accel_rad_s2", "gain_per_rad_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise LearnError(f"switching policy: {name} must be a positive number, got {v!r}")
        for name in ("velocity_rad_s", "u_low", "u_high", "target_angle"):
            if not math.isfinite(getattr(self, name)):
                raise LearnError(f"switching policy: {name} must be finite, got {getattr(self, name)!r}")
        if not self.u_high > self.u_low:
            raise LearnError(f"switching policy: need u_high > u_low, got {self.u_low}, {self.u_high}")
        h = self.period_s
        if h is not None and (isinstance(h, bool) or not isinstance(h, int | float) or not 0 < h <= 1):
            raise LearnError(f"switching policy: period_s must be a number in (0, 1] s or null, got {h!r}")

    @classmethod
    def from_search(cls, x: np.ndarray, **fixed: Any) -> SwitchingPolicy:
        """The policy of the search coordinates x = (ln a_c, v_c, ln K)."""
        x = np.asarray(x, dtype=np.float64)
        return cls(float(np.exp(x[0])), float(x[1]), float(np.exp(x[2])), **fixed)

    def search_vector(self) -> np.ndarray:
        return np.array([math.log(self.accel_rad_s2), self.velocity_rad_s, math.log(self.gain_per_rad_s)])

    def reference_velocity(self, q: float) -> float:
        """v_ref(q), the velocity of the switching (braking) curve at angle q."""
        return math.sqrt(self.velocity_rad_s**2 + 2.0 * self.accel_rad_s2 * max(0.0, self.target_angle - q))

    def action(self, obs: np.ndarray) -> float:
        """The deterministic action u(x) (saturated to the bounds)."""
        q, qdot = float(obs[self.angle_index]), float(obs[self.velocity_index])
        s = 0.5 * (self.u_high - self.u_low)
        gap = self.reference_velocity(q) - qdot
        h = self.period_s
        if h is None:
            u = self.gain_per_rad_s * s * gap
        else:  # the sampled law (see the module): the gain capped, the switch within the period
            a_h = self.accel_rad_s2 * h
            u = min(self.gain_per_rad_s, 1.0 / a_h) * s * gap
            if gap > 0.0:
                u = max(u, self.u_high * gap / (2.0 * a_h))
        return min(self.u_high, max(self.u_low, u))

    def mean(self, x: np.ndarray) -> float:
        """As :meth:`GaussianPolicy.mean`: the action the controller applies."""
        return self.action(x)

    def to_dict(self) -> dict[str, Any]:
        period = {} if self.period_s is None else {"period_s": self.period_s}
        return period | {
            "accel_rad_s2": self.accel_rad_s2,
            "velocity_rad_s": self.velocity_rad_s,
            "gain_per_rad_s": self.gain_per_rad_s,
            "u_low": self.u_low,
            "u_high": self.u_high,
            "target_angle": self.target_angle,
            "angle_index": self.angle_index,
            "velocity_index": self.velocity_index,
        }

    @classmethod
    def from_dict(cls, d: Any, where: str = "switching policy") -> SwitchingPolicy:
        if not isinstance(d, dict):
            raise LearnError(f"{where}: 'policy' must be an object")
        floats = ("accel_rad_s2", "velocity_rad_s", "gain_per_rad_s", "u_low", "u_high", "target_angle")
        kw: dict[str, Any] = {}
        for k in floats:
            v = d.get(k)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise LearnError(f"{where}: {k!r} must be a number, got {v!r}")
            kw[k] = float(v)
        for k in ("angle_index", "velocity_index"):
            v = d.get(k, 0 if k == "angle_index" else 1)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise LearnError(f"{where}: {k!r} must be a non-negative integer, got {v!r}")
            kw[k] = v
        h = d.get("period_s")
        if h is not None and (isinstance(h, bool) or not isinstance(h, int | float)):
            raise LearnError(f"{where}: 'period_s' must be a number or null, got {h!r}")
        return cls(**kw, period_s=None if h is None else float(h))


def action_bounds(env: gym.Env) -> tuple[float, float]:
    """The bounds of a scalar Box action space (finite), else a LearnError."""
    act = env.action_space
    if not isinstance(act, gym.spaces.Box) or act.shape != (1,):
        raise LearnError(f"the switching learner needs a Box action space of shape (1,), got {act}")
    # a float32 bound as its shortest decimal (0.2, not 0.20000000298): never beyond the drive's limit
    lo, hi = (float(np.format_float_positional(b, unique=True)) for b in (act.low[0], act.high[0]))
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise LearnError(f"the switching learner needs a bounded action space, got [{lo}, {hi}]")
    return lo, hi


def evaluate_deterministic(
    env: gym.Env, policy: GaussianPolicy | SwitchingPolicy, max_steps: int, env_seed: int = 0
) -> Episode:
    """One deterministic episode of either kind of learned policy (its mean action)."""
    if isinstance(policy, SwitchingPolicy):
        return run_episode(env, policy.action, max_steps, env_seed)
    return evaluate_policy(env, policy, max_steps, env_seed=env_seed)

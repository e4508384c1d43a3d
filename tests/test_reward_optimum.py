"""The eq. (9) optimum (control/reward_optimum.py): no policy does better on its plant, and the
twin follows its motion."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from badminton_twin import twin
from badminton_twin.control.lti import double_integrator_model
from badminton_twin.control.model_cache import twin_model
from badminton_twin.control.reward_optimum import RewardOptimumSettings, _rollout, _sampled, reward_optimum
from badminton_twin.twin import ServeTask, Twin


def _discounted(u: np.ndarray, ad, bd, c: float, task: ServeTask, gamma: float) -> float:
    """The eq. (9) return of a sequence, ended when q crosses the hit angle (as the environment)."""
    x = _rollout(u, ad, bd, c, task)
    total = 0.0
    for k, uk in enumerate(u):
        total += gamma**k * task.reward(x[k, 0], x[k, 1], uk)
        if x[k + 1, 0] >= task.hit_angle_rad:
            return total
    return -math.inf


def test_no_other_policy_earns_more_under_eq9_on_the_same_plant() -> None:
    model = double_integrator_model(235.0)
    task = ServeTask()
    opt = reward_optimum(model, task)
    ad, bd = _sampled(opt.rigid_gain_rad_s2_v, opt.friction_pole_rad_s, 0.01)
    assert _discounted(opt.voltages_v, ad, bd, 0.0, task, 0.95) == pytest.approx(
        opt.discounted_return, rel=1e-6
    )
    rng = np.random.default_rng(0)
    for gain in (0.05, 0.1, 0.2, 0.5):  # velocity-tracking feedbacks, rolled out on the same plant
        u, x = [], np.array([task.start_angle_rad, 0.0])
        for _ in range(100):
            u.append(float(np.clip(gain * (3.0 - x[1]) + 0.02, -0.2, 0.2)))
            x = ad @ x + bd * u[-1]
            if x[0] >= 0:
                break
        assert _discounted(np.array(u), ad, bd, 0.0, task, 0.95) <= opt.discounted_return + 1e-9
    for _ in range(20):  # perturbed optima
        u = np.clip(opt.voltages_v + 0.01 * rng.standard_normal(opt.steps), -0.2, 0.2)
        assert _discounted(u, ad, bd, 0.0, task, 0.95) <= opt.discounted_return + 1e-9
    # eq. (9) does not want the time-optimal motion: slower than bang-bang, no overshoot
    assert opt.motion_time_s > 0.25
    assert opt.peak_velocity_rad_s < 3.1


def test_the_twin_follows_the_optimum_of_its_identified_model() -> None:
    tw = Twin()
    model, _ = twin_model(tw, quiet=True)
    opt = reward_optimum(model, settings=RewardOptimumSettings())
    env = gym.make(twin.ENV_ID)
    env.reset(seed=0)
    total = 0.0
    for uk in opt.voltages_v:
        _, r, term, _, info = env.step(np.array([uk]))
        total += r
        if term:
            break
    assert info["target_reached"]
    assert info["motion_time_s"] == pytest.approx(opt.motion_time_s, abs=0.01)
    assert total == pytest.approx(opt.total_reward, rel=0.1)

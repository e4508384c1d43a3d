"""``BadmintonHitMinTime-v0``: the time-optimal task beside eq. (9)'s ``BadmintonHit-v0``."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from badminton_twin import twin
from badminton_twin.twin import MinTimeReward, TwinError

TERMS = ("reward_time", "reward_hit", "reward_failure", "reward_action")


def _episode(env: gym.Env, policy, steps: int = 400) -> tuple[float, list[dict], bool, bool]:
    obs, _ = env.reset(seed=0)
    total, infos = 0.0, []
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(np.array([policy(obs)]))
        assert math.isclose(sum(info[k] for k in TERMS), r, rel_tol=0, abs_tol=1e-12)
        total += r
        infos.append(info)
        if term or trunc:
            return total, infos, term, trunc
    raise AssertionError("episode did not end")


def _switching(accel: float, v_end: float = 2.6, gain: float = 0.8):
    """Full drive up to the braking parabola, then along it (a near time-optimal serve)."""
    return lambda x: min(0.2, max(-0.2, gain * (math.sqrt(v_end**2 + 2.0 * accel * max(0.0, -x[0])) - x[1])))


def test_registered_beside_the_eq9_env_with_the_same_spaces() -> None:
    assert twin.ENV_ID in gym.registry
    assert twin.MIN_TIME_ENV_ID in gym.registry
    a, b = gym.make(twin.ENV_ID), gym.make(f"badminton_twin.twin:{twin.MIN_TIME_ENV_ID}")
    assert a.observation_space == b.observation_space
    assert a.action_space == b.action_space
    assert b.spec.max_episode_steps == a.spec.max_episode_steps == 300
    a.reset(seed=0)
    info = a.step(np.array([0.1]))[4]
    assert "reward_state" in info  # eq. (9) stays the default task


def test_terms_sum_to_the_reward_and_price_time_and_hit_velocity() -> None:
    env = gym.make(twin.MIN_TIME_ENV_ID)
    total, infos, term, _ = _episode(env, _switching(38.0))
    last = infos[-1]
    assert term
    assert last["target_reached"]
    T, ev = last["motion_time_s"], last["hit_velocity_error_rad_s"]
    # -10 per 10 ms step, the fraction of the last: -1000 per second of motion
    assert sum(i["reward_time"] for i in infos) == pytest.approx(-1000.0 * T, abs=1e-9)
    assert last["reward_hit"] == pytest.approx(-100.0 * ev**2)
    assert all(i["reward_hit"] == 0.0 for i in infos[:-1])
    assert all(i["reward_failure"] == 0.0 for i in infos)
    assert sum(i["reward_action"] for i in infos) == pytest.approx(
        -0.2 * sum(i["applied_voltage_v"] ** 2 for i in infos)  # commands within the bound: sent = applied
    )
    # a faster hit at the right speed earns more than a slow one
    slow, *_ = _episode(gym.make(twin.MIN_TIME_ENV_ID), lambda x: 0.2 if x[1] < 3.0 else 0.0)
    assert total > slow


def test_buffer_entry_and_time_out_are_penalised_not_free() -> None:
    env = gym.make(twin.MIN_TIME_ENV_ID)
    back, infos, term, _ = _episode(env, lambda x: -0.2)
    assert term
    assert infos[-1]["buffer_entered"]
    assert [i["reward_failure"] for i in infos].count(-500.0) == 1
    assert infos[-1]["reward_failure"] == -500.0
    hit, *_ = _episode(env, _switching(38.0))
    assert back < hit - 250.0  # ending in a buffer is much worse than any sensible hit
    idle, infos, term, trunc = _episode(env, lambda x: 0.0)
    assert trunc
    assert not term
    assert infos[-1]["timed_out"]
    assert infos[-1]["reward_failure"] == -500.0
    assert idle == pytest.approx(-10.0 * 300 - 500.0)


def test_reward_weights_are_checked() -> None:
    with pytest.raises(TwinError):
        MinTimeReward(failure_penalty=-1.0)

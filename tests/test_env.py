"""The gymnasium environment of the hit motion."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from badminton_twin import twin
from badminton_twin.twin import HitEnvConfig, HitMotionEnv, TwinError, bang_bang_controller


def test_env_passes_gymnasiums_checker():
    check_env(HitMotionEnv(), skip_render_check=True)


def test_registered_env_truncates_after_3_s():
    env = gym.make(twin.ENV_ID)
    env.reset(seed=0)
    steps, truncated, terminated = 0, False, False
    while not (truncated or terminated):
        _, _, terminated, truncated, _ = env.step(np.array([0.0]))
        steps += 1
    assert truncated and not terminated
    assert steps == 300


def test_reward_terms_sum_to_the_reward_and_follow_eq_9():
    env = HitMotionEnv()
    obs, _ = env.reset(seed=1)
    for u in (0.2, 0.35, -0.1, 0.0):
        q, qd = obs
        obs, r, *_, info = env.step(np.array([u]))
        assert info["reward_state"] + info["reward_action"] == pytest.approx(r)
        assert info["reward_state"] == pytest.approx(-(1.0 * (0 - q) ** 2 + 10.0 * (3 - qd) ** 2))
        assert info["reward_action"] == pytest.approx(-0.2 * u * u)  # the command, not the saturated u
        assert info["applied_voltage_v"] == pytest.approx(max(-0.2, min(0.2, u)))


def test_reset_is_deterministic_and_starts_at_x0():
    env = HitMotionEnv()
    a, _ = env.reset(seed=3)
    env.step(np.array([0.2]))
    b, _ = env.reset(seed=3)
    assert np.array_equal(a, b)
    assert a == pytest.approx([-math.pi / 4, 0.0])


def test_same_seed_same_noisy_episode():
    from badminton_twin.twin import EncoderConfig

    cfg = HitEnvConfig(encoder=EncoderConfig(angle_noise_std_rad=1e-3, velocity_noise_std_rad_s=0.05))

    def episode(seed):
        env = HitMotionEnv(cfg)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(10):
            obs, *_ = env.step(np.array([0.2]))
            out.append(obs)
        return np.array(out)

    assert np.array_equal(episode(5), episode(5))
    assert not np.array_equal(episode(5), episode(6))


def test_bang_bang_episode_reaches_the_target_with_the_papers_reward():
    env = HitMotionEnv()
    env.reset(seed=0)
    tw = env.twin
    prof = bang_bang_controller(tw.nominal_acceleration_rad_s2(), 0.2, -math.pi / 4, 0, 0, 3, 0.01)
    total, k, terminated = 0.0, 0, False
    while not terminated:
        _, r, terminated, truncated, info = env.step(np.array([prof.voltage(k, 0, 0)]))
        total += r
        k += 1
        assert not truncated
    assert info["target_reached"]
    assert info["motion_time_s"] == pytest.approx(0.21, abs=0.02)
    assert abs(info["hit_velocity_error_rad_s"]) < 0.5
    assert -1000 < total < -600  # the paper: about -800 for the model-based motion


def test_driving_backwards_ends_in_the_buffer_region():
    env = HitMotionEnv()
    env.reset(seed=0)
    terminated = False
    for _ in range(100):
        obs, _, terminated, _, info = env.step(np.array([-1.0]))
        if terminated:
            break
    assert terminated and info.get("buffer_entered")
    assert obs[0] <= -3 * math.pi / 8 + 1e-9


def test_env_steps_the_mujoco_twin():
    env = HitMotionEnv()
    env.reset(seed=0)
    env.step(np.array([0.2]))
    assert env.twin.data.time == pytest.approx(0.01)
    assert env.twin.hit_angle() == pytest.approx(env._q)


def test_non_finite_action_is_refused():
    env = HitMotionEnv()
    env.reset(seed=0)
    with pytest.raises(TwinError, match="finite"):
        env.step(np.array([np.nan]))


def test_control_period_must_be_a_multiple_of_the_physics_step():
    with pytest.raises(TwinError, match="multiple"):
        HitMotionEnv(HitEnvConfig(control_dt_s=0.0125))

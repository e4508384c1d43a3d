"""The gymnasium environment of the hit motion."""

from __future__ import annotations

import dataclasses
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from badminton_twin import twin
from badminton_twin.twin import HitEnvConfig, HitMotionEnv, TwinError, bang_bang_controller


def test_registered_env_truncates_after_3_s():
    env = gym.make(twin.ENV_ID)
    env.reset(seed=0)
    steps, truncated, terminated = 0, False, False
    while not (truncated or terminated):
        _, _, terminated, truncated, _ = env.step(np.array([0.0]))
        steps += 1
    assert truncated
    assert not terminated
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
    assert terminated
    assert info.get("buffer_entered")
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


# ---------------------------------------------------------------------- the RL ecosystem's view


def _no_warnings(fn):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn()
    assert [str(w.message) for w in caught] == []
    return out


def test_check_env_passes_without_a_warning():
    _no_warnings(lambda: check_env(HitMotionEnv(), skip_render_check=True))
    _no_warnings(lambda: check_env(gym.make(twin.ENV_ID).unwrapped, skip_render_check=True))


def test_action_space_is_the_drives_limit_from_the_model():
    env = HitMotionEnv()
    m = env.twin.model
    lo, hi = m.actuator_ctrlrange[m.actuator("hit_motor").id]
    space = env.action_space
    assert isinstance(space, gym.spaces.Box)
    assert space.shape == (1,)
    assert space.dtype == np.float32
    assert space.low[0] == np.float32(lo)
    assert space.high[0] == np.float32(hi)


def _trajectory(env, actions, **reset):
    env.reset(seed=0, **reset)
    out = []
    for a in actions:
        obs, r, term, _, info = env.step(np.array([a]))
        out.append((obs, r, info))
        if term:
            break
    return out


def test_out_of_range_commands_move_the_racket_as_the_saturated_ones_and_cost_what_was_sent():
    env = HitMotionEnv()
    big = _trajectory(env, [0.7] * 8 + [-3.0] * 4)
    sat = _trajectory(env, [0.2] * 8 + [-0.2] * 4)
    for (ob, rb, ib), (os_, rs, is_) in zip(big, sat, strict=True):
        assert np.array_equal(ob, os_)
        assert ib["applied_voltage_v"] == is_["applied_voltage_v"]
        assert ib["reward_state"] == is_["reward_state"]
        assert rb < rs  # R u^2 of the larger command
    assert big[0][2]["reward_action"] == pytest.approx(-0.2 * 0.7**2)


@pytest.mark.parametrize(
    "action",
    [
        np.array([np.nan]),
        np.array([np.inf]),
        np.array([-np.inf]),
        np.zeros(2),
        np.zeros((1, 1)),
        np.zeros(0),
        0.1,
        np.array([0.1 + 0.0j]),
        None,
        "0.1",
        np.array(["0.1"]),
        [[0.1, 0.2], [0.3]],
        {"u": 0.1},
    ],
)
def test_invalid_actions_raise_one_clear_error(action):
    from badminton_twin.twin.env import InvalidActionError

    env = HitMotionEnv()
    env.reset(seed=0)
    with pytest.raises(InvalidActionError, match=r"shape \(1,\).*\[-0\.2, 0\.2\]") as exc:
        env.step(action)
    assert isinstance(exc.value, TwinError)
    assert isinstance(exc.value, ValueError)
    env.step(np.array([0.1]))  # the episode goes on: the bad action changed nothing


def test_real_actions_of_any_precision_are_accepted():
    env = HitMotionEnv()
    a = _trajectory(env, [0.15] * 3)
    for conv in (lambda u: np.array([u], np.float32), lambda u: [u], lambda u: np.array([u], np.float64)):
        env.reset(seed=0)
        obs, *_ = env.step(conv(0.15))
        assert obs == pytest.approx(a[0][0], abs=1e-6)
    env.reset(seed=0)
    env.step(np.array([0]))  # an integer array is a real number too


def test_stepping_after_the_end_needs_a_reset():
    env = HitMotionEnv()
    with pytest.raises(TwinError, match="reset"):
        env.step(np.array([0.2]))
    env.reset(seed=0)
    terminated = False
    while not terminated:
        *_, terminated, _, _ = env.step(np.array([0.2]))
    with pytest.raises(TwinError, match=r"terminated.*reset"):
        env.step(np.array([0.2]))
    env.reset(seed=0)
    env.step(np.array([0.2]))


# ---------------------------------------------------------------------- wrappers and vector envs


def test_rescale_and_clip_action_wrappers():
    from gymnasium.wrappers import ClipAction, RescaleAction

    # float32 bounds, as the action space's (python floats make gymnasium warn of a lowered precision)
    env = _no_warnings(lambda: RescaleAction(gym.make(twin.ENV_ID), np.float32(-1.0), np.float32(1.0)))
    env.reset(seed=0)
    *_, info = env.step(np.array([1.0], np.float32))
    assert info["applied_voltage_v"] == pytest.approx(0.2)
    *_, info = env.step(np.array([-0.5], np.float32))
    assert info["applied_voltage_v"] == pytest.approx(-0.1)
    clip = ClipAction(gym.make(twin.ENV_ID))
    clip.reset(seed=0)
    *_, info = clip.step(np.array([5.0], np.float32))
    assert info["reward_action"] == pytest.approx(-0.2 * 0.2**2, rel=1e-6)  # clipped before the env


def test_normalize_observation_and_episode_statistics():
    from gymnasium.wrappers import NormalizeObservation, RecordEpisodeStatistics

    env = RecordEpisodeStatistics(NormalizeObservation(gym.make(twin.ENV_ID)))
    env.reset(seed=0)
    total, n, done = 0.0, 0, False
    while not done:
        obs, r, term, trunc, info = env.step(np.array([0.2], np.float32))
        assert np.all(np.isfinite(obs))
        total += r
        n += 1
        done = term or trunc
    assert info["episode"]["l"] == n
    assert info["episode"]["r"] == pytest.approx(total)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_step_like_single_envs(mode):
    envs = gym.make_vec(twin.ENV_ID, num_envs=2, vectorization_mode=mode)
    try:
        obs, _ = envs.reset(seed=[0, 1])
        single = HitMotionEnv()
        ref = [single.reset(seed=0)[0]]
        acts = [0.2, 0.05]
        for _ in range(5):
            obs, *_ = envs.step(np.array([[acts[0]], [acts[1]]], np.float32))
            ref.append(single.step(np.array([np.float32(acts[0])]))[0])
        assert obs.shape == (2, 2)
        assert obs[0] == pytest.approx(ref[-1])
        assert obs[1][0] < obs[0][0]  # the lower voltage moved less
    finally:
        envs.close()


# ---------------------------------------------------------------------- reset options


def test_start_options_set_the_start_state():
    env = HitMotionEnv()
    obs, _ = env.reset(seed=0, options={"start_angle_rad": -0.6, "start_velocity_rad_s": 1.5})
    assert obs == pytest.approx([-0.6, 1.5])
    assert env.twin.hit_angle() == pytest.approx(-0.6)
    assert env.twin.hit_velocity() == pytest.approx(1.5)
    obs, _ = env.reset(seed=0)  # options hold for one episode
    assert obs == pytest.approx([-math.pi / 4, 0.0])


def test_hit_angle_option_moves_the_target_and_the_end():
    env = HitMotionEnv()
    env.reset(seed=0, options={"hit_angle_rad": -0.4})
    terminated, k = False, 0
    while not terminated:
        _, _, terminated, _, info = env.step(np.array([0.2]))
        k += 1
    assert info["target_reached"]
    assert env.twin.hit_angle() >= -0.4 > env.twin.hit_angle() - 0.2  # ended at the first crossing
    nominal = _trajectory(HitMotionEnv(), [0.2] * 100)
    assert k < len(nominal)


def test_hit_velocity_option_changes_the_reward_target():
    env = HitMotionEnv()
    obs, _ = env.reset(seed=0, options={"hit_velocity_rad_s": 5.0})
    _, _, _, _, info = env.step(np.array([0.0]))
    q, qd = obs
    assert info["reward_state"] == pytest.approx(-((0.0 - q) ** 2 + 10.0 * (5.0 - qd) ** 2))


def test_variation_option_changes_the_physics_for_one_episode():
    env = HitMotionEnv()
    nominal = _trajectory(env, [0.2] * 10)
    heavy = _trajectory(env, [0.2] * 10, options={"variation": {"racket_inertia_scale": 3.0}})
    assert heavy[-1][0][1] < nominal[-1][0][1]  # more inertia, less speed
    again = _trajectory(env, [0.2] * 10)
    assert np.array_equal(again[-1][0], nominal[-1][0])  # nominal restored
    strong = _trajectory(env, [0.2] * 10, options={"variation": {"drive_gain_scale": 1.5}})
    assert strong[-1][0][1] > nominal[-1][0][1]


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"start_angle": -0.5}, "unknown reset option"),
        ({"variation": {"racket_mass_scale": 2.0}}, "unknown variation"),
        ({"variation": {"racket_inertia_scale": -1.0}}, "racket_inertia_scale"),
        ({"variation": 2.0}, "dict"),
        ({"hit_angle_rad": 1.0}, "hit angle"),
        ({"start_angle_rad": 0.3}, "start angle"),
        ({"start_velocity_rad_s": float("nan")}, "finite"),
    ],
)
def test_bad_reset_options_are_refused(options, match):
    env = HitMotionEnv()
    with pytest.raises(TwinError, match=match):
        env.reset(seed=0, options=options)
    with pytest.raises(TwinError, match="reset"):
        env.step(np.array([0.1]))


def test_every_varied_parameter_returns_to_nominal_after_a_varied_episode():
    from badminton_twin.twin import ModelVariation, Twin

    env = HitMotionEnv()
    nominal = Twin().physics_fingerprint()
    scales = {f.name: 1.3 for f in dataclasses.fields(ModelVariation)}
    env.reset(seed=0, options={"variation": scales})
    assert env.twin.physics_fingerprint() == Twin(variation=ModelVariation(**scales)).physics_fingerprint()
    assert env.twin.physics_fingerprint() != nominal
    env.reset(seed=0, options={"variation": {"drive_gain_scale": 0.5}})  # not compounded
    assert (
        env.twin.physics_fingerprint()
        == Twin(variation=ModelVariation(drive_gain_scale=0.5)).physics_fingerprint()
    )
    env.reset(seed=0)
    assert env.twin.physics_fingerprint() == nominal

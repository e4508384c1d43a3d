"""``sensing = "vision"`` in the gymnasium environment (control.vision_env): the real fall, camera
and filter, the prediction in the observation held to the fall itself."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from badminton_twin.control.errors import ControlError
from badminton_twin.control.vision_env import VISION_ENV_ID, VisionHitEnv, make_env
from badminton_twin.twin.serve_vision import cork_position

ID = f"badminton_twin.control.vision_env:{VISION_ENV_ID}"


def test_check_env_passes_without_a_warning() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make(ID).unwrapped, skip_render_check=True)
    assert [str(w.message) for w in caught] == []


def test_the_prediction_observed_is_the_falls_own() -> None:
    """A release 3 cm off across the sweep and 2 cm along the racket, 3 cm higher than told,
    tilted 20 deg: 0.3-0.4 s into the fall (from 150 ms before the crossing) the observed time to the crossing and the hit
    angle are those of the cork's actual crossing of the sweep's plane (found in the same
    episode's MuJoCo states), within 2 ms and 5 mrad, and their stds are small but not nil."""
    env = VisionHitEnv()
    obs, info = env.reset(
        seed=4,
        options={
            "release_offset_m": (0.02, 0.03, 0.0),
            "drop_height_error_m": 0.03,
            "release_tilt_deg": 20.0,
        },
    )
    assert info["frames"] == 0  # nothing known yet
    assert obs[4] == obs[5] == 1.0
    plane = env.geometry.cork_hit_m[2]
    seen, cork, times = [], [], []
    for _ in range(60):
        obs, _r, terminated, _t, info = env.step(np.array([0.0]))  # the racket waits
        assert not terminated
        t = float(env.data.time)
        times.append(t)
        cork.append(cork_position(env.twin, env.data.qpos))
        if 0.3 <= t <= 0.4:
            seen.append((t, obs.copy()))
    cork_a, times_a = np.array(cork), np.array(times)
    i = int(np.argmax(cork_a[:, 2] < plane))
    f = (cork_a[i - 1, 2] - plane) / (cork_a[i - 1, 2] - cork_a[i, 2])
    t_cross = times_a[i - 1] + f * (times_a[i] - times_a[i - 1])
    p_cross = cork_a[i - 1] + f * (cork_a[i] - cork_a[i - 1])
    angle = env.geometry.angle_for(p_cross, 0.0)
    assert angle > 0.02  # the offset across the sweep: not the task's hit angle (0)
    assert len(seen) >= 9
    for t, o in seen:
        assert t + o[2] == pytest.approx(t_cross, abs=0.002)
        assert o[3] == pytest.approx(angle, abs=0.005)
        assert 0.0 < o[4] < 0.005
        assert 0.0 < o[5] < 0.01
        assert env.observation_space.contains(o)
    assert info["frames"] > 60  # 150 Hz over 0.6 s, 2 % lost


def test_reset_seed_reproduces_the_episode() -> None:
    """The camera's phase, pixel noise and dropouts and the encoder draw from the environment's
    generator: the same seed and actions give the same observations, another seed others."""

    def run(seed: int) -> np.ndarray:
        env = gym.make(ID)
        obs, _ = env.reset(seed=seed, options={"release_offset_m": [0.0, 0.02, 0.0]})
        out = [obs]
        for k in range(30):
            obs, *_ = env.step(np.array([0.2 if k >= 20 else 0.0], dtype=np.float32))
            out.append(obs)
        return np.array(out)

    a, b, c = run(11), run(11), run(12)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_sensing_option() -> None:
    """``sensing``: "vision" (this id's default) and "drop-sensor" (BadmintonHit-v0 itself); any
    other value is one ValueError naming both."""
    assert gym.make(ID).observation_space.shape == (6,)
    assert gym.make(ID, sensing="drop-sensor").observation_space.shape == (2,)
    with pytest.raises(ValueError, match="sensing must be one of drop-sensor, vision, got 'eyes'"):
        make_env(sensing="eyes")
    with pytest.raises(ValueError, match="drop-sensor, vision"):
        gym.make(ID, sensing="camera")


@pytest.mark.parametrize(
    "options",
    [{"release_tilt_deg": float("nan")}, {"release_offset_m": (0.0, 0.1)}, {"drop_height_error_m": 2.0}],
)
def test_bad_fall_options(options) -> None:
    env = VisionHitEnv()
    with pytest.raises(ControlError):
        env.reset(seed=0, options=options)

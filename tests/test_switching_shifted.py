"""Issue 25's second release of the switching learner's final check (learn/switching_check.py):
its backward-difference reading is the twin's encoder's, its candidates are the incumbent and
the last mean with v_c shifted, and the returned policy follows the rule from the logged episodes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_switching import Slider  # tests/ is on sys.path (pytest's prepend import mode)
from test_switching_check import SLIDER, ErrSlider

from badminton_twin.learn import SwitchingConfig, SwitchingPolicy, make_env, train_switching
from badminton_twin.learn.rollout import run_episode
from badminton_twin.learn.switching import CHECK, MEAN
from badminton_twin.learn.switching_explore import check_actor
from badminton_twin.twin.sensors import EncoderConfig

MIN_TIME = "badminton_twin.twin:BadmintonHitMinTime-v0"


def test_the_difference_reading_is_the_twins_backward_difference_encoder() -> None:
    """The check differentiates the angle it observes over the control period; the twin's
    encoder with ``velocity_estimator="backward_difference"`` does the same inside the plant:
    the two episodes are one, and the lag makes the hit slower than the nominal serve's."""
    env = make_env(MIN_TIME)
    bd_env = make_env(MIN_TIME, encoder=EncoderConfig(velocity_estimator="backward_difference"))
    lo, hi = float(env.action_space.low[0]), float(env.action_space.high[0])
    pol = SwitchingPolicy(accel_rad_s2=35.0, velocity_rad_s=2.8, gain_per_rad_s=3.0, u_low=lo, u_high=hi)
    ours = run_episode(env, check_actor(pol, "difference", 1.0, env.unwrapped.dt, 0.5), 400, 0)
    twins = run_episode(bd_env, pol.action, 400, 0)
    nominal = run_episode(env, pol.action, 400, 0)
    np.testing.assert_allclose(ours.actions, twins.actions, rtol=0, atol=1e-9)
    assert ours.info["hit_velocity_rad_s"] == pytest.approx(twins.info["hit_velocity_rad_s"], abs=1e-9)
    assert ours.info["hit_velocity_rad_s"] < nominal.info["hit_velocity_rad_s"] - 0.05
    env.close()
    bd_env.close()


def test_the_weak_condition_scales_the_command() -> None:
    pol = SwitchingPolicy(accel_rad_s2=3.0, velocity_rad_s=1.0, gain_per_rad_s=2.0, u_low=-1.0, u_high=1.0)
    env = Slider()
    x, _ = env.reset(seed=0)
    act = check_actor(pol, "weak", 0.85, None, 0.5)
    x2, *_ = env.step(np.array([act(x)]))
    assert x2[1] - x[1] == pytest.approx(Slider.ACCEL * 0.85 * pol.action(x) * Slider.H)


STEPS = ((0.18, 0.0, 0.4), (0.18, 0.1, 0.4))


@pytest.mark.parametrize("steps", [(), STEPS])
def test_the_shifted_check_returns_the_policy_its_rule_picks_from_the_logged_episodes(steps) -> None:
    cfg = SwitchingConfig(
        **SLIDER, check_episodes=12, check_shift_rad_s=0.2, check_margin_rad_s=0.3, check_steps=steps
    )
    st = train_switching(ErrSlider(), cfg, 60, seed=4).state
    assert st.episode == 60  # every rollout counted, the check's too
    assert st.kinds[-12:] == [CHECK] * 12
    first = 48
    means = [k for k in range(first) if st.kinds[k] == MEAN]
    xs = [np.array(st.candidates[i]) for i in range(first, 60, 3)]
    for i in range(first, 60, 3):  # one candidate per three episodes
        assert st.candidates[i] == st.candidates[i + 1] == st.candidates[i + 2]
    assert any(np.array_equal(xs[0], st.candidates[k]) for k in means)  # the incumbent
    last = np.array(st.candidates[means[-1]])
    moves = [(0.0, 0.2 * k, 0.0) for k in (-1, 0, 1)[: 3 - len(steps)]] + list(steps)
    for d, x in zip(moves, xs[1:], strict=True):  # the last mean, v_c shifted by k steps, then moved
        np.testing.assert_allclose(x, last + np.array(d))
    # the nominal episode of a candidate is its deterministic episode
    pol = SwitchingPolicy.from_search(xs[2], u_low=-1.0, u_high=1.0, target_angle=0.5)
    assert run_episode(ErrSlider(), pol.action, 200, 0).total_reward == pytest.approx(st.returns[first + 6])
    rows = []
    for i in range(first, 60, 3):
        e = st.hit_errors[i : i + 3]
        miss = max(abs(v) for v in e) if all(math.isfinite(v) for v in e) else math.inf
        rows.append((miss, st.returns[i], i))
    ok = [r for r in rows if r[0] <= 0.3]
    want = max(ok, key=lambda r: r[1])[2] if ok else min(rows, key=lambda r: r[0])[2]
    assert st.policy_index == want
    assert st.history["policy_motion_time_s"][-1] == st.history["motion_time_s"][want]


def test_a_checkpoint_of_the_pair_release_resumes_with_its_check(tmp_path) -> None:
    """A checkpoint written before the shifted check has none of its fields: it loads with the
    pair check it ran, and its resumed run is its uninterrupted run."""
    from badminton_twin.learn import load_switching_checkpoint, save_switching_checkpoint

    new = {"final_check", "check_shift_rad_s", "check_margin_rad_s"}
    pair = SwitchingConfig(**SLIDER, final_check="pair", check_episodes=4)
    old = {k: v for k, v in pair.to_dict().items() if k not in new}
    legacy = SwitchingConfig.from_dict(old)
    assert legacy.final_check == "pair"
    assert legacy.check_episodes == 4
    full = train_switching(ErrSlider(), pair, 40, seed=6)
    ckpt = tmp_path / "old.npz"

    class Stop(Exception):
        pass

    def crash(st, row):
        if st.episode == 38:  # inside the pair check (episodes 36..39)
            save_switching_checkpoint(ckpt, st, config=old)
            raise Stop

    with pytest.raises(Stop):
        train_switching(ErrSlider(), legacy, 40, seed=6, callback=crash)
    state, meta = load_switching_checkpoint(ckpt)
    resumed = train_switching(ErrSlider(), SwitchingConfig.from_dict(meta["config"]), 40, state=state)
    assert resumed.policy == full.policy
    assert resumed.state.returns == full.state.returns
